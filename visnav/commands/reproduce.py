"""``visnav reproduce``: the paper's experiments end to end on the embedded simulator.

    visnav reproduce --preset smoke --out runs/repro_smoke
    visnav reproduce --preset quick --out runs/repro_quick --seeds 0,1,2

Writes ``OUT/report.md`` with Tables 2–10 (CSV + Markdown), Figs 8–12 (PNG) and one episode GIF per
suite. Running it again on the same ``--out`` resumes: finished stages are skipped.
"""

from __future__ import annotations

import argparse
import sys

from visnav.commands import CLIError


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError as exc:
        raise CLIError(f"--seeds expects comma-separated integers, got {text!r}") from exc
    if not seeds:
        raise CLIError("--seeds is empty")
    return seeds


def _run(args: argparse.Namespace) -> None:
    from visnav.reproduce.presets import PRESETS, STAGES
    from visnav.reproduce.stages import run_preset

    preset = PRESETS[args.preset]
    if args.seeds:
        try:
            preset = preset.with_seeds(_seeds(args.seeds))
        except ValueError as exc:
            raise CLIError(str(exc)) from exc
    stages = [s.strip() for s in args.stages.split(",")] if args.stages else None
    if stages:
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise CLIError(f"--stages: unknown {', '.join(unknown)} (choose from {', '.join(STAGES)})")
    result = run_preset(preset, args.out, progress=not args.no_progress, stages=stages,
                        log=None if args.no_progress else (lambda line: print(line, file=sys.stderr)))
    print(f"report: {result['report']}")


def register(sub: argparse._SubParsersAction) -> None:
    from visnav.reproduce.presets import PRESETS, STAGES

    presets = "; ".join(f"{p.name}: {p.description}" for p in PRESETS.values())
    p = sub.add_parser("reproduce", help="run the paper's experiments and write a report with tables and figures",
                       description="Train every algorithm of the paper's tables (and the ablation variants), "
                                   "evaluate them and the classical planner on every suite, compute the statistics "
                                   "and write OUT/report.md with Tables 2-10 (CSV + Markdown), Figs 8-12 (PNG) and "
                                   "an episode GIF per suite. Re-running on the same OUT resumes where it stopped.")
    p.add_argument("--preset", required=True, choices=list(PRESETS), help=f"how much to run ({presets})")
    p.add_argument("--out", required=True, help="run directory (created; an existing one is resumed)")
    p.add_argument("--seeds", help="comma-separated training seeds instead of the preset's (e.g. 0,1,2; at least "
                                   "two for the statistics)")
    p.add_argument("--stages", help=f"comma-separated subset of the stages {','.join(STAGES)} (later stages read "
                                    "what earlier ones wrote)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars or stage times on stderr")
    p.set_defaults(func=_run)
