"""Presets of the one pipeline (``visnav reproduce --preset NAME``): what is trained, how long, and what
it is evaluated on.

Presets are plain data; :mod:`visnav.reproduce.run` turns one into stages and runs them. Two kinds:

- :class:`Preset` (``smoke``, ``quick``, ``full``): the paper's experiments. The trained policies are
  :class:`Variant` objects named after the rows of the paper's tables; ``extra_agents`` adds
  already-trained checkpoints (e.g. the pretrained policy) to the evaluations without training anything.
- :class:`MainJob` (``main``, also ``visnav demo`` and ``make run``): the shipped policy and the
  classical planner on the ``sim`` test split, a short training with the pretrained recipe, one report.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

OURS = "improved_reinforce"
"""The variant that is "ours" in every table: improved REINFORCE with the ResBlock + attention encoder."""
STAGES = ("train", "evaluate", "curves", "resources", "tables", "figures", "gifs", "report")
"""Stage names in run order (``--stages`` picks a subset; later stages read earlier outputs)."""
PLANNER = "planner"
"""Key of the classical planner (privileged reference, evaluated on every suite when enabled)."""


@dataclass(frozen=True)
class Variant:
    """One trained policy family (trained once per seed).

    Attributes:
        name: key used in paths and records (``trace.algo``), e.g. ``improved_reinforce``.
        label: the row name in the tables, after the paper (e.g. ``Improved REINFORCE (ours)``).
        algo: the ``visnav train`` algorithm.
        config: config fields for :func:`visnav.train.train` on top of the preset's common ones.
    """

    name: str
    label: str
    algo: str
    config: Mapping[str, Any] = field(default_factory=dict)


VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant(OURS, "Improved REINFORCE (ours)", "improved-reinforce", {"encoder": "res_attn_lite"}),
    Variant("ir_aca", "+ACA", "improved-reinforce", {"encoder": "paper_cnn"}),
    Variant("ir_resblock", "+ACA +ResBlock", "improved-reinforce", {"encoder": "res_noattn"}),
    Variant("ir_attention_only", "+ACA +attention", "improved-reinforce", {"encoder": "res_attnonly"}),
    # the paper's comparison setting for REINFORCE: lr 1e-3, γ 0.98 (configs/reinforce_comparison.yaml)
    Variant("reinforce", "REINFORCE", "reinforce", {"encoder": "paper_cnn", "learning_rate": 1e-3, "gamma": 0.98}),
    Variant("ddpg", "DDPG", "ddpg"),
    Variant("dqn", "DQN (double)", "dqn"),
    Variant("ppo", "PPO", "ppo"),
    Variant("sac", "SAC", "sac"),
    Variant("transformer_ppo", "Transformer-DRL", "transformer-ppo"),
)}
"""Every variant the paper's tables need (Table 6's "+ACA +ResBlock +attention" row is ``OURS``)."""

TABLE_VARIANTS: dict[str, tuple[str, ...]] = {
    "table2": (OURS, "reinforce", "ddpg", "dqn"),
    "table6": ("reinforce", "ir_aca", "ir_resblock", "ir_attention_only", OURS),
    "table7": ("ppo", "sac", "transformer_ppo", OURS),
    "table8": (OURS, "reinforce", "ddpg", "transformer_ppo"),
    "curves": (OURS, "reinforce", "ddpg", "dqn"),
}
"""Rows of each table (the paper's algorithm sets); Tables 3 and 4 use Table 2's, Table 5 all main ones."""

MAIN_VARIANTS = (OURS, "reinforce", "ddpg", "dqn", "ppo", "sac", "transformer_ppo")
"""The algorithms compared (not the ablation-only variants)."""

SUITE_VARIANTS: dict[str, tuple[str, ...]] = {
    "sim": tuple(VARIANTS),
    "extreme": TABLE_VARIANTS["table2"],
    "robustness": TABLE_VARIANTS["table8"],
    "urban": MAIN_VARIANTS,
}
"""Which variants each suite evaluates (what its tables need)."""


def _frozen(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class Preset:
    """Everything one ``visnav reproduce`` run does.

    Attributes:
        name: ``smoke``, ``quick``, ``full`` or a custom name.
        description: one line for ``--help`` and the report.
        expected_minutes: wall-clock estimate on the 2-core reference machine (see docs/reproduce.md).
        seeds: training seeds (at least two for the statistics of Table 5).
        variants: variant names to train (keys of :data:`VARIANTS`).
        env_id: training env.
        env_kwargs: env options of every training and evaluation (the camera resolution).
        common: config fields of every training (``num_envs``, ``eval_episodes``, ...).
        steps: ``total_steps`` per variant.
        algo_config: config fields per ``visnav train`` algorithm (learning rate, buffer size, ...).
        suites: variants evaluated per suite (a variant that is not trained is skipped).
        episodes_per_group: instances per suite group (``None``: every instance of the split).
        split: evaluation split.
        expert_suites: suites whose evaluations carry the planner's expert labels (decision accuracy).
        planner: also evaluate the classical planner (privileged reference) on every suite.
        max_episode_steps: cap on decisions per evaluation episode (``None``: the env's time limit).
        curve_points: checkpoints per training evaluated for the learning curves (Figs 8–11).
        curve_variants: variants with learning curves.
        curve_seeds: how many of the seeds get learning curves.
        curve_episodes_per_group: ``sim`` test instances per group for each learning-curve point.
        latency_runs: timed calls per latency figure in Table 9.
        rss_variants: variants whose torch-process peak RSS Table 9 measures (``None``: all).
        gif_max_frames: frames per episode GIF (the episode is subsampled to fit).
        extra_agents: ``{label: checkpoint path or "pretrained"}`` evaluated like a trained variant
            (one "seed", 0) on every suite; nothing is trained for them.
    """

    name: str
    description: str
    expected_minutes: float
    seeds: tuple[int, ...]
    variants: tuple[str, ...]
    env_id: str = "VisNav-Suite-v0"
    env_kwargs: Mapping[str, Any] = field(default_factory=lambda: _frozen({"width": 32, "height": 32}))
    common: Mapping[str, Any] = field(default_factory=dict)
    steps: Mapping[str, int] = field(default_factory=dict)
    algo_config: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    suites: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: _frozen(SUITE_VARIANTS))
    episodes_per_group: Mapping[str, int | None] = field(default_factory=dict)
    split: str = "test"
    expert_suites: tuple[str, ...] = ("sim",)
    planner: bool = True
    max_episode_steps: int | None = None
    curve_points: int = 4
    curve_variants: tuple[str, ...] = TABLE_VARIANTS["curves"]
    curve_seeds: int = 1
    curve_episodes_per_group: int = 4
    latency_runs: int = 100
    rss_variants: tuple[str, ...] | None = None
    gif_max_frames: int = 120
    extra_agents: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise ValueError(f"preset {self.name}: unknown variants {unknown}; known: {', '.join(VARIANTS)}")
        if not self.seeds:
            raise ValueError(f"preset {self.name}: needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"preset {self.name}: seeds repeat: {self.seeds}")
        missing = [v for v in self.variants if v not in self.steps]
        if missing:
            raise ValueError(f"preset {self.name}: no step count for {missing}")
        if self.curve_points < 1:
            raise ValueError(f"preset {self.name}: curve_points must be at least 1")

    def with_seeds(self, seeds: tuple[int, ...]) -> Preset:
        """The same preset with other training seeds."""
        return replace(self, seeds=tuple(seeds))

    def train_config(self, variant: str, seed: int) -> dict[str, Any]:
        """The full :func:`visnav.train.train` config of one training run."""
        v = VARIANTS[variant]
        steps = int(self.steps[variant])
        every = max(1, steps // self.curve_points)
        cfg: dict[str, Any] = {"env_id": self.env_id, "env_kwargs": dict(self.env_kwargs),
                               "checkpoint_every": every, "keep_checkpoints": self.curve_points + 2}
        cfg.update(self.common)
        cfg.update(self.algo_config.get(v.algo, {}))
        cfg.update(v.config)
        cfg.update({"total_steps": steps, "seed": int(seed)})
        return cfg

    def evaluated(self, suite: str) -> tuple[str, ...]:
        """Trained variants evaluated on ``suite``."""
        return tuple(v for v in self.suites.get(suite, ()) if v in self.variants)


_IR = ("improved_reinforce", "ir_aca", "ir_resblock", "ir_attention_only")
PRETRAINED_EXTRA = _frozen({"pretrained": "pretrained"})
"""The policy shipped with visnav (visnav/assets/pretrained), evaluated beside the trained variants at its own
resolution and observation keys."""

SMOKE = Preset(
    name="smoke",
    description="tiny trainings and 1-2 episodes per suite group: checks the whole pipeline (about 5 min)",
    expected_minutes=5,
    seeds=(0, 1),
    variants=tuple(VARIANTS),
    common=_frozen({"num_envs": 4, "eval_every": 0, "eval_episodes": 2, "log_every": 128, "progress": False}),
    steps=_frozen({**dict.fromkeys(_IR, 768), "reinforce": 768, "ppo": 512, "transformer_ppo": 256,
                   "sac": 384, "ddpg": 384, "dqn": 384}),
    algo_config=_frozen({
        "improved-reinforce": {"learning_rate": 5e-4, "reward_scale": 0.01},
        "reinforce": {"episodes_per_iteration": 4, "test_every": 0},
        "ppo": {"n_steps": 32, "n_epochs": 2},
        "transformer-ppo": {"n_steps": 32, "n_epochs": 1},
        "sac": {"buffer_size": 2_000, "learning_starts": 128},
        "ddpg": {"buffer_size": 2_000, "learning_starts": 128},
        "dqn": {"buffer_size": 2_000, "learning_starts": 128, "target_update_interval": 256},
    }),
    episodes_per_group=_frozen({"sim": 2, "extreme": 1, "robustness": 1, "urban": 2}),
    max_episode_steps=450,
    curve_points=2,
    curve_seeds=1,
    curve_episodes_per_group=1,
    latency_runs=20,
    rss_variants=(OURS, "reinforce"),
    gif_max_frames=40,
)
"""≤ 5 min on 2 cores: every stage runs, the numbers mean nothing (policies barely trained, episodes capped)."""

QUICK = Preset(
    name="quick",
    description="short trainings (2 seeds, 32x32) and 2-10 test instances per suite group (under 60 min)",
    expected_minutes=55,
    seeds=(0, 1),
    variants=tuple(VARIANTS),
    common=_frozen({"num_envs": 8, "eval_every": 0, "eval_episodes": 8, "log_every": 1_000, "progress": True}),
    steps=_frozen({**dict.fromkeys(_IR, 30_000), "reinforce": 30_000, "ppo": 20_000, "transformer_ppo": 8_000,
                   "sac": 8_000, "ddpg": 8_000, "dqn": 10_000}),
    algo_config=_frozen({
        "improved-reinforce": {"learning_rate": 5e-4, "reward_scale": 0.01},
        "reinforce": {"episodes_per_iteration": 8, "test_every": 0},
        "ppo": {"n_steps": 128},
        "transformer-ppo": {"n_steps": 128},
        "sac": {"buffer_size": 20_000, "learning_starts": 500},
        "ddpg": {"buffer_size": 20_000, "learning_starts": 500},
        "dqn": {"buffer_size": 20_000, "learning_starts": 500},
    }),
    episodes_per_group=_frozen({"sim": 10, "extreme": 4, "robustness": 2, "urban": 10}),
    curve_points=4,
    curve_seeds=1,
    curve_episodes_per_group=3,
    latency_runs=100,
    gif_max_frames=120,
    extra_agents=PRETRAINED_EXTRA,
)
"""≤ 60 min on 2 cores: policies that learn something; too few instances for tight confidence intervals."""

FULL = Preset(
    name="full",
    description="the paper's protocol at 64x64: 5 seeds, long trainings, every test instance (days; see docs)",
    expected_minutes=5 * 24 * 60,
    seeds=(0, 1, 2, 3, 4),
    variants=tuple(VARIANTS),
    env_kwargs=_frozen({"width": 64, "height": 64}),
    common=_frozen({"num_envs": 16, "eval_every": 50_000, "eval_episodes": 16, "progress": True}),
    steps=_frozen({**dict.fromkeys(_IR, 1_000_000), "reinforce": 1_000_000, "ppo": 1_000_000,
                   "transformer_ppo": 500_000, "sac": 300_000, "ddpg": 300_000, "dqn": 500_000}),
    algo_config=_frozen({"reinforce": {"test_every": 0}}),
    episodes_per_group=_frozen({"sim": None, "extreme": None, "robustness": None, "urban": None}),
    curve_points=10,
    curve_seeds=5,
    curve_episodes_per_group=10,
    latency_runs=200,
    gif_max_frames=200,
    extra_agents=PRETRAINED_EXTRA,
)
"""The paper's protocol (5 seeds, every test instance, 64×64); not meant for the 2-core machine."""



@dataclass(frozen=True)
class MainJob:
    """The main job: the pretrained policy, the planner and a short training on the ``sim`` test split.

    Attributes:
        name: the preset's name.
        description: one line for ``--help``.
        expected_minutes: wall-clock estimate on the 2-core reference machine.
        episodes: test-split instances evaluated per agent (``None``: all 200).
        train_steps: env steps of the short training (the pretrained recipe, shortened).
        train_imitation_steps: of those, the planner-labelled warm start.
        curve_every: evaluate (and checkpoint) the short training every this many steps.
        curve_episodes: test instances per learning-curve point.
        seed: seed of the short training.
        gif_frames: frames of the episode GIF.
        planner_env_kwargs: the planner's camera (it plans on the privileged map; the camera only
            feeds the records).
        progress: progress bars of the training and the evaluations.
    """

    name: str = "main"
    description: str = ("the main job (visnav demo): the pretrained policy and the planner on the 200 sim test "
                        "scenarios, a 40k-step training with the pretrained recipe, report.md (about 9 min)")
    expected_minutes: float = 9
    episodes: int | None = None
    train_steps: int = 40_000
    train_imitation_steps: int = 36_000
    curve_every: int = 10_000
    curve_episodes: int = 50
    seed: int = 1
    gif_frames: int = 150
    planner_env_kwargs: Mapping[str, Any] = field(default_factory=lambda: _frozen({"width": 64, "height": 64}))
    progress: bool = True

    def __post_init__(self) -> None:
        if self.episodes is not None and not 1 <= self.episodes <= 200:
            raise ValueError(f"preset {self.name}: episodes must be in 1..200, got {self.episodes}")
        if not 0 <= self.train_imitation_steps <= self.train_steps:
            raise ValueError(f"preset {self.name}: train_imitation_steps must be in 0..train_steps "
                             f"({self.train_steps}), got {self.train_imitation_steps}")
        if not 1 <= self.curve_every <= self.train_steps:
            raise ValueError(f"preset {self.name}: curve_every must be in 1..train_steps ({self.train_steps}), "
                             f"got {self.curve_every}")

    def with_seeds(self, seeds: tuple[int, ...]) -> MainJob:
        """The same job with another training seed.

        Raises:
            ValueError: not exactly one seed.
        """
        if len(seeds) != 1:
            raise ValueError(f"preset {self.name} trains one seed, got {len(seeds)}: {seeds}")
        return replace(self, seed=int(seeds[0]))


MAIN = MainJob()
"""``make run``: about 9 min on 2 cores (the whole test split, a 40k-step training)."""

PRESETS: dict[str, Preset | MainJob] = {p.name: p for p in (MAIN, SMOKE, QUICK, FULL)}
