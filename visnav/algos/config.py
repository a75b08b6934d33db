"""Options every algorithm shares; each algorithm's config dataclass extends :class:`CommonConfig`.

CleanRL style: a plain ``@dataclass`` whose fields each carry a docstring. Build one from YAML or
flags with :func:`visnav.config.from_dict` (unknown keys raise ``ConfigError`` naming the key).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from visnav.config import ConfigError


@dataclass
class CommonConfig:
    """Run-level options of every ``visnav train`` algorithm."""

    env_id: str = "VisNav-Straight-v0"
    """Gymnasium ID (``VisNav-*-v0``, ``CartPole-v1``, ...) or ``module:EnvId`` (the module is imported first)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for ``gymnasium.make`` / ``make_vec`` (e.g. ``{width: 32, height: 32}``)."""
    total_steps: int = 1_000_000
    """Environment steps to train for (summed over the parallel envs)."""
    seed: int = 0
    """Seeds torch, NumPy, Python's ``random`` and the training envs (env i gets ``seed + i``)."""
    num_envs: int = 16
    """Parallel environment instances."""
    vectorization: str = "auto"
    """``auto`` (the env's native batched vector env when it autoresets on the same step, else ``sync``),
    ``native``, ``sync`` (in-process loop) or ``async`` (one subprocess per env, for heavy third-party envs)."""
    encoder: str = "paper_cnn"
    """Image encoder (``paper_cnn``, ``res_attn``, ``res_attn_lite``, ``transformer``); vector
    observations always use the MLP encoder."""
    image_keys: tuple[str, ...] | None = None
    """Observation keys fed to the image encoder (``obs`` for an env whose observation is a bare Box); every
    other key is flattened into the vector beside it. ``null``: a 3-D Box (or a 2-D uint8 Box) with both sides
    of at least 8 pixels is an image, anything else (1-D, float 2-D tables, small grids) a vector; ``[]``
    feeds everything to the MLP encoder."""
    torch_threads: int = 1
    """``torch.set_num_threads``. 1 by default: on the 2-core reference machine, 2 threads are ~1.3× faster when
    the machine is otherwise idle but up to 50× slower when another process competes for the cores (OpenMP
    threads spin-waiting on a descheduled peer); 1 thread never falls off that cliff."""
    eval_every: int = 50_000
    """Greedy evaluation on held-out seeds every this many env steps (0 = only at the end)."""
    eval_episodes: int = 16
    """Episodes per evaluation (run in parallel, one episode per instance, so short failures do not bias it)."""
    eval_seed: int = 1_000_000
    """First seed of the evaluation envs; training envs use ``seed ...seed + num_envs - 1`` and draw every
    further episode from those streams, so evaluation scenes are held out."""
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra kwargs for the evaluation env (``VisNav-Suite-v0`` evaluates on ``split: test`` unless set here)."""
    checkpoint_every: int = 100_000
    """Checkpoint every this many env steps (and always at the end)."""
    keep_checkpoints: int = 3
    """Keep the newest this many checkpoints (older ones are deleted)."""
    log_every: int = 2_000
    """Write ``charts/SPS`` and the latest losses every this many env steps."""
    progress: bool = True
    """Show a tqdm progress bar."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "num_envs", "eval_episodes", "keep_checkpoints", "torch_threads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be at least 1, got {getattr(self, name)}")
        for name in ("eval_every", "checkpoint_every", "log_every"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name}: must not be negative")
        if not 0 <= self.seed < 2**32:  # NumPy's and Gymnasium's seeds are unsigned 32-bit
            raise ConfigError(f"seed: must be in [0, 2**32), got {self.seed}")
        if self.vectorization not in ("auto", "native", "sync", "async"):
            raise ConfigError(f"vectorization: {self.vectorization!r} is not one of auto, native, sync, async")


def field_docs(cls: type) -> dict[str, str]:
    """The docstring of every field of a config dataclass (its own and inherited ones), CleanRL style."""
    import ast
    import inspect
    import textwrap

    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not hasattr(klass, "__dataclass_fields__"):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for node, nxt in zip(body, body[1:], strict=False):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                    and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs
