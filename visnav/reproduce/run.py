"""Runs one preset of the pipeline: ``visnav reproduce --preset NAME`` and ``visnav demo`` (the ``main`` preset)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from visnav.reproduce import main_job, paper
from visnav.reproduce.pipeline import Stage, run_stages
from visnav.reproduce.presets import STAGES, MainJob, Preset


def plan(preset: Preset | MainJob, out: str | Path, progress: bool = True) -> list[Stage]:
    """The stages of ``preset`` writing into ``out``, in run order."""
    if isinstance(preset, MainJob):
        return main_job.plan(preset, out, progress)
    return paper.plan(preset, out)


def _one_thread() -> None:
    torch.set_num_threads(1)


def run_preset(preset: Preset | MainJob, out: str | Path, progress: bool = True, stages: Sequence[str] | None = None,
               log: Callable[[str], None] | None = None, ray: str | bool | None = None) -> dict[str, Any]:
    """Runs (or resumes) ``preset`` into ``out``: every stage whose inputs changed or whose outputs are missing.

    Args:
        preset: what to run (:data:`visnav.reproduce.presets.PRESETS` or one of your own).
        out: its folder (created).
        progress: progress bars of the main job's training and evaluations.
        stages: run only these groups of :data:`~visnav.reproduce.presets.STAGES` (default: all).
        log: receives one line before and after each stage that runs.
        ray: run the stages as Ray tasks (:mod:`visnav.reproduce.distributed`): ``True`` on a Ray instance of
            this machine started for this run (and shut down after it), a string on the cluster at that address.

    Returns:
        ``{"out", "seconds": {stage: wall seconds of the stages that ran}, "report": path of report.md,
        "summary": the contents of out/summary.json (the main job's success rates), or {} without one}``.

    Raises:
        ValueError: an unknown stage group.
        visnav.algos.checkpoint.CheckpointError: the preset evaluates the pretrained policy and none is installed.
        visnav.reproduce.pipeline.StagesFailed: with ``ray``, the stages that failed (the others ran).
    """
    unknown = [s for s in stages or () if s not in STAGES]
    if unknown:
        raise ValueError(f"unknown stages {unknown}; choose from {', '.join(STAGES)}")
    # One thread: with the cores shared, spin-waiting OpenMP threads make torch up to 50x slower
    # (see CommonConfig.torch_threads); trainings set it too, but a resumed run may skip them all.
    torch.set_num_threads(1)
    out = Path(out)
    job = plan(preset, out, progress)
    if ray:
        from visnav.reproduce.distributed import RayPool  # lazy: Ray is imported only for --ray

        with RayPool(address=ray if isinstance(ray, str) else None, init=_one_thread) as pool:
            seconds = run_stages(out, job, stages, log, pool=pool)
    else:
        seconds = run_stages(out, job, stages, log)
    summary = out / "summary.json"
    return {"out": str(out), "seconds": seconds, "report": str(out / "report.md"),
            "summary": json.loads(summary.read_text()) if summary.exists() else {}}
