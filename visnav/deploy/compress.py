"""Make a trained policy small: structured pruning, then distillation from the unpruned teacher.

The result is an ordinary visnav checkpoint (safetensors + JSON, written atomically) whose
weights have the pruned widths; :func:`visnav.algos.torch_base.load_policy` (and so
``visnav.load_agent``, ``visnav evaluate``, ``visnav export``) resizes a freshly built policy to
them, so no pickled module is ever stored.

Distillation data are first the teacher's own states: the teacher drives the training env (greedy,
with a little ε so that states off its path are covered too), and the student learns the teacher's
action distribution and value on them (:func:`visnav.models.pruning.finetune_distill`). A pruned
student then errs where the teacher never drove, and its errors compound; with ``rounds`` > 1 each
further round lets the *student* drive, adds the states it visits (labelled by the teacher) to the
set, and distils again — DAgger applied to distillation (Ross et al. 2011), as in on-policy policy
distillation.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import torch

from visnav.algos.checkpoint import module_tensors, save_checkpoint
from visnav.algos.envs import make_vector_env
from visnav.algos.torch_base import load_policy, obs_tensor
from visnav.models.pruning import count_params, finetune_distill, prune_policy


def visited_states(policy: torch.nn.Module, env_id: str, env_kwargs: dict[str, Any], frames: int, num_envs: int = 16,
                   epsilon: float = 0.1, seed: int = 0) -> dict[str, torch.Tensor]:
    """``frames`` observations visited by ``policy`` (greedy, ε-random) on ``env_id``, as uint8/float tensors."""
    envs = make_vector_env(env_id, num_envs, env_kwargs)
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=seed)
    chunks: list[dict[str, np.ndarray]] = []
    n_actions = int(envs.single_action_space.n)
    try:
        for _ in range(-(-frames // num_envs)):
            chunks.append({k: np.array(v) for k, v in obs.items()})
            with torch.no_grad():
                action = policy.act(obs_tensor(obs), deterministic=True).numpy()
            explore = rng.random(num_envs) < epsilon
            action[explore] = rng.integers(0, n_actions, int(explore.sum()))
            obs, *_ = envs.step(action)
    finally:
        envs.close()
    return {k: torch.from_numpy(np.concatenate([c[k] for c in chunks])[:frames]) for k in chunks[0]}


def compress_checkpoint(checkpoint: str | Path, out_dir: str | Path, ratio: float = 0.5, frames: int = 20_000,
                        steps: int = 2_000, batch_size: int = 128, lr: float = 1e-3, seed: int = 0,
                        rounds: int = 1, half: bool = False, trust_env_module: bool = False) -> dict[str, Any]:
    """Prunes the policy of ``checkpoint`` by ``ratio`` and distils it; writes a checkpoint into ``out_dir``.

    Args:
        checkpoint: an ``improved-reinforce`` / ``reinforce`` checkpoint file or run folder (the teacher).
        out_dir: folder for the compressed checkpoint (one ``step_*.safetensors`` + ``.json`` pair).
        ratio: fraction of channels removed from every prunable group.
        frames: states collected for distillation per round (the teacher drives the first round, the
            student the later ones).
        steps: distillation Adam steps per round.
        batch_size: distillation minibatch size.
        lr: distillation learning rate.
        seed: seed of the state collection and the minibatches.
        rounds: distillation rounds (1 = on the teacher's states only).
        half: store the floating-point weights as float16 (half the bytes; loading casts them back to
            float32, so the policy computes in float32 with weights rounded to 11 significant bits).
        trust_env_module: allow a checkpoint whose ``env_id`` is ``module:EnvId`` outside visnav to import that
            module (see :func:`visnav.algos.checkpoint.load_checkpoint`).

    Returns:
        A summary: parameters and weight MB before/after, the final distillation loss, the written path.
    """
    if rounds < 1:
        raise ValueError(f"rounds={rounds} must be at least 1")
    teacher, meta = load_policy(checkpoint, trust_env_module)
    cfg = meta["config"]
    torch.manual_seed(seed)
    student = copy.deepcopy(teacher).train()
    report = prune_policy(student, ratio)
    env_id, env_kwargs = cfg["env_id"], dict(cfg.get("env_kwargs") or {})
    states = visited_states(teacher, env_id, env_kwargs, frames, seed=seed)
    losses = finetune_distill(student, teacher, states, steps=steps, batch_size=batch_size, lr=lr, seed=seed)
    for r in range(1, rounds):
        more = visited_states(student.eval(), env_id, env_kwargs, frames, seed=seed + r)
        states = {k: torch.cat([states[k], more[k]]) for k in states}
        student.train()
        losses = finetune_distill(student, teacher, states, steps=steps, batch_size=batch_size, lr=lr, seed=seed + r)
    student.eval()
    weights = module_tensors("policy", student.state_dict())
    if half:
        weights = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    summary = {
        "teacher": str(checkpoint), "teacher_step": int(meta.get("step", 0)), "prune_ratio": ratio,
        "params_before": report.params_before, "params_after": count_params(student),
        "weights_mb_before": 4 * report.params_before / 1e6,
        "weights_mb_after": sum(t.numel() * t.element_size() for t in weights.values()) / 1e6,
        "distill_frames": frames * rounds, "distill_steps": steps * rounds,
        "distill_rounds": rounds,
        "weights_dtype": "float16" if half else "float32", "distill_loss_final": float(np.mean(losses[-50:])),
    }
    path = save_checkpoint(out_dir, int(meta.get("step", 0)), weights,
                           {"algo": meta.get("algo", "improved-reinforce"), "config": cfg, "compressed": summary},
                           keep=1)
    return {**summary, "checkpoint": str(path)}
