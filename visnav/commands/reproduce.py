"""``visnav reproduce``: one preset of the pipeline, end to end on the embedded simulator.

    visnav reproduce --preset main  --out runs/main          # the main job (= visnav demo)
    visnav reproduce --preset smoke --out runs/repro_smoke
    visnav reproduce --preset quick --out runs/repro_quick --seeds 0,1,2
    visnav reproduce --preset quick --out runs/repro_quick --ray             # stages as Ray tasks, all CPUs
    visnav reproduce --preset full  --out /shared/runs/full --ray HEAD:6379  # on a running Ray cluster

The paper's presets write ``OUT/report.md`` with Tables 2–10 (CSV + Markdown), Figs 8–12 (PNG) and
one episode GIF per suite; ``main`` writes the main job's report. Running it again on the same
``--out`` redoes only the stages whose inputs changed and finishes those that were interrupted.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from visnav.commands import CLIError, seed_list, writing_to
from visnav.reproduce.presets import PRESETS, STAGES, MainJob, Preset


def run_and_print(preset: Preset | MainJob, out: str | Path, progress: bool = True,
                  stages: Sequence[str] | None = None, ray: str | bool | None = None) -> Mapping[str, Any]:
    """Runs ``preset`` into ``out`` (stage lines on stderr unless ``progress`` is off), then prints each
    agent's success rate of the main job's summary, where the report is and how long this took.

    ``ray`` runs the stages as Ray tasks (``True``: a local instance for this run; a string: that cluster).

    Raises:
        CLIError: Ray is not installed or the cluster cannot be reached; stages failed (all are named; the
            others have run, and a rerun redoes only the failed ones).
    """
    # lazy: the pipeline imports torch, pandas and matplotlib (seconds), which building the CLI (every
    # verb, --help) should not pay for
    from visnav.reproduce.pipeline import StagesFailed
    from visnav.reproduce.run import run_preset

    # whether Ray is installed, without importing it: the pool sets Ray's auth environment before the import
    if ray and importlib.util.find_spec("ray") is None:
        raise CLIError("--ray needs Ray: pip install 'visnav[ray]'")
    started = time.perf_counter()
    try:
        with writing_to("--out", out):  # a file in the way, a place that cannot be written, a full disk
            result = run_preset(preset, out, progress=progress, stages=stages, ray=ray,
                                log=(lambda line: print(line, file=sys.stderr, flush=True)) if progress else None)
    except StagesFailed as exc:
        raise CLIError(f"{exc}; rerun the same command to redo them") from exc
    except ConnectionError as exc:  # ray.init on an address where no cluster answers
        raise CLIError(f"--ray {ray}: {exc}") from exc
    for key, value in result["summary"].items():
        print(f"{key.removesuffix('_nsr'):16s} NSR {value:5.1f} %  (sim suite, test split)")
    print(f"report: {result['report']}  ({(time.perf_counter() - started) / 60:.1f} min)")
    return result


def _run(args: argparse.Namespace) -> None:
    preset = PRESETS[args.preset]
    if args.seeds:
        try:
            preset = preset.with_seeds(args.seeds)
        except ValueError as exc:
            raise CLIError(str(exc)) from exc
    stages = [s.strip() for s in args.stages.split(",")] if args.stages else None
    if stages:
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise CLIError(f"--stages: unknown {', '.join(unknown)} (choose from {', '.join(STAGES)})")
    run_and_print(preset, args.out, progress=not args.no_progress, stages=stages, ray=args.ray)


def register(sub: argparse._SubParsersAction) -> None:
    presets = "; ".join(f"{p.name}: {p.description}" for p in PRESETS.values())
    p = sub.add_parser("reproduce", help="run a preset of the pipeline: the main job or the paper's experiments",
                       description="Run one preset of the staged pipeline. 'main' is the main job (visnav demo). "
                                   "The paper's presets train every algorithm of the paper's tables (and the "
                                   "ablation variants), evaluate them and the classical planner on every suite, "
                                   "compute the statistics and write OUT/report.md with Tables 2-10 (CSV + "
                                   "Markdown), Figs 8-12 (PNG) and an episode GIF per suite. Re-running on the same "
                                   "OUT redoes only the stages whose inputs changed and finishes interrupted ones.")
    p.add_argument("--preset", required=True, choices=list(PRESETS), help=f"what to run ({presets})")
    p.add_argument("--out", required=True, help="run directory (created; an existing one is resumed)")
    p.add_argument("--seeds", type=seed_list,
                   help="comma-separated training seeds (>= 0) instead of the preset's (e.g. 0,1,2; at "
                        "least two for the statistics; one for main)")
    p.add_argument("--stages", help=f"comma-separated subset of the stages {','.join(STAGES)} (later stages read "
                                    "what earlier ones wrote)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars or stage lines on stderr")
    p.add_argument("--ray", nargs="?", const=True, default=None, metavar="ADDR",
                   help="run the trainings and evaluations as Ray tasks, one CPU each: without ADDR on a Ray "
                        "instance of this machine (its CPUs, 127.0.0.1, no dashboard, stopped at exit); with "
                        "ADDR (HOST:PORT of `ray start --head`) on that cluster, whose nodes must see OUT at the "
                        "same path. The outputs are those of the run without --ray")
    p.set_defaults(func=_run)
