"""The paper's experiments as stages of the one pipeline (the ``smoke``, ``quick`` and ``full`` presets).

One stage per training (``train/VARIANT/seedS``), per evaluation of one agent on one suite
(``evaluate/SUITE/AGENT/seedS``), per learning curve (``curves/VARIANT/seedS``) and per episode GIF
(``gifs/SUITE``), then ``resources``, ``tables``, ``figures`` and ``report``. Adding a seed adds its
stages and redoes only those that read them (tables, figures, report).
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path
from typing import Any

from visnav.reproduce import figures as F
from visnav.reproduce import stages as S
from visnav.reproduce.pipeline import Stage, group_seconds
from visnav.reproduce.presets import OURS, PLANNER, VARIANTS, Preset
from visnav.reproduce.report import write_report
from visnav.sim.suite import SUITE_NAMES, suite_groups
from visnav.util import atomic_write_text

PLANNER_ENV_KWARGS = {"width": 32, "height": 32}
"""The planner's camera: it plans on the privileged map, the camera only feeds its records."""


def _resources(out: Path) -> dict[str, Any] | None:
    path = out / "resources.json"
    return json.loads(path.read_text()) if path.exists() else None


def _learning_curve(run: Path, folder: Path, preset: Preset) -> None:
    """The learning curve of one run, with ``folder/curve.json`` (its rows) written last."""
    rows = S.learning_curve(run, folder, preset.curve_episodes_per_group, preset.split, preset.max_episode_steps)
    atomic_write_text(folder / "curve.json", json.dumps(rows, indent=1))


def plan(preset: Preset, out: str | Path) -> list[Stage]:
    """The stages of ``preset`` in run order, writing into ``out`` (layout: :mod:`visnav.reproduce.stages`)."""
    out = Path(out)
    stages: list[Stage] = []
    first = preset.seeds[0]

    def train_name(variant: str, seed: int) -> str:
        return f"train/{variant}/seed{seed}"

    for variant in preset.variants:
        for seed in preset.seeds:
            folder = S.run_dir(out, variant, seed)
            algo, config = VARIANTS[variant].algo, preset.train_config(variant, seed)
            stages.append(Stage(train_name(variant, seed), partial(S.train_variant, algo, folder, config),
                                outputs=(folder / "result.json",), inputs={"algo": algo, "config": config},
                                workspace=(folder,)))

    # (agent, seed) -> (factory, env kwargs, inputs, needs); agents load on first use
    agents: dict[tuple[str, int], tuple[Any, Any, dict[str, Any], tuple[str, ...]]] = {}
    for variant in preset.variants:
        for seed in preset.seeds:
            agents[(variant, seed)] = (*S.agent_factory(S.run_dir(out, variant, seed)), {},
                                       (train_name(variant, seed),))
    extra_digests = {name: S.checkpoint_digest(ckpt) for name, ckpt in preset.extra_agents.items()}
    for name, ckpt in preset.extra_agents.items():
        agents[(name, 0)] = (*S.agent_factory(ckpt), {"checkpoint": extra_digests[name]}, ())
    agents[(PLANNER, 0)] = (S.planner_factory, PLANNER_ENV_KWARGS, {"env_kwargs": PLANNER_ENV_KWARGS}, ())

    evaluations: list[str] = []
    for suite in SUITE_NAMES:
        keys = [(v, s) for v in preset.evaluated(suite) for s in preset.seeds]
        keys += [(name, 0) for name in preset.extra_agents] + ([(PLANNER, 0)] if preset.planner else [])
        episodes, expert = preset.episodes_per_group.get(suite), suite in preset.expert_suites
        for agent, seed in keys:
            factory, kwargs, inputs, needs = agents[(agent, seed)]
            name = f"evaluate/{suite}/{agent}/seed{seed}"
            evaluations.append(name)
            stages.append(Stage(
                name, partial(S.evaluate_suite, factory, agent, seed, suite, out, episodes, preset.split, kwargs,
                              expert, preset.max_episode_steps),
                outputs=tuple(S.records_path(out, suite, g.name, agent, seed) for g in suite_groups(suite)),
                inputs={**inputs, "episodes_per_group": episodes, "split": preset.split, "planner_labels": expert,
                        "max_steps": preset.max_episode_steps},
                needs=needs))

    curves: list[str] = []
    for variant in (v for v in preset.curve_variants if v in preset.variants):
        for seed in preset.seeds[:preset.curve_seeds]:
            folder = out / "curves" / variant / f"seed{seed}"
            curves.append(f"curves/{variant}/seed{seed}")
            stages.append(Stage(curves[-1], partial(_learning_curve, S.run_dir(out, variant, seed), folder, preset),
                                outputs=(folder / "curve.json",), workspace=(folder,),
                                inputs={"episodes_per_group": preset.curve_episodes_per_group, "split": preset.split,
                                        "max_steps": preset.max_episode_steps},
                                needs=(train_name(variant, seed),)))

    checkpoints = {v: S.run_dir(out, v, first) for v in preset.variants}
    checkpoints.update(preset.extra_agents)
    stages.append(Stage(
        "resources", lambda: S.measure_resources(checkpoints, out / "resources.json", preset.latency_runs,
                                                 preset.rss_variants),
        outputs=(out / "resources.json",),
        inputs={"runs": preset.latency_runs, "torch_rss": preset.rss_variants, "extra": extra_digests},
        needs=tuple(train_name(v, first) for v in preset.variants), exclusive=True))

    stages.append(Stage(
        "tables", lambda: S.write_tables(S.build_tables(S.load_records(out), _resources(out)), out / "tables"),
        outputs=tuple(out / "tables" / f"{n}.csv" for n in S.TABLE_FILES), workspace=(out / "tables",),
        needs=(*evaluations, "resources")))

    trainings = tuple(train_name(v, s) for v in preset.variants for s in preset.seeds)
    stages.append(Stage(
        "figures", lambda: S.write_figures(out, S.load_records(out), out / "figures"),
        outputs=tuple(out / "figures" / f"{n}.png" for n in F.FIGURES), needs=(*trainings, *evaluations, *curves)))

    gifs: list[str] = []
    if OURS in preset.variants:
        factory, kwargs, _, needs = agents[(OURS, first)]
        for suite in SUITE_NAMES:
            path = out / "gifs" / f"{suite}.gif"
            gifs.append(f"gifs/{suite}")
            stages.append(Stage(
                gifs[-1], partial(S.episode_gif, factory, suite, path, kwargs, preset.gif_max_frames,
                                  preset.max_episode_steps, preset.split),
                outputs=(path,), needs=needs,
                inputs={"frames": preset.gif_max_frames, "max_steps": preset.max_episode_steps,
                        "split": preset.split}))

    stages.append(Stage(
        "report", lambda: write_report(out, preset, S.build_tables(S.load_records(out), _resources(out)),
                                       _resources(out), group_seconds(out)),
        outputs=(out / "report.md",), inputs={"preset": preset}, needs=("tables", "figures", *gifs)))
    return stages
