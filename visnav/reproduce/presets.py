"""Presets of ``visnav reproduce``: which policies are trained, how long, and what they are evaluated on.

A :class:`Preset` is plain data. The stages (:mod:`visnav.reproduce.stages`) take their arguments
from it, so another job can build its own preset (or call the stages directly) instead of using
:data:`PRESETS`. The trained policies are :class:`Variant` objects named after the rows of the
paper's tables; ``extra_agents`` adds already-trained checkpoints (e.g. a pretrained policy) to
the evaluations without training anything.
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

PRESETS: dict[str, Preset] = {p.name: p for p in (SMOKE, QUICK, FULL)}
