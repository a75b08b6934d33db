"""``visnav demo``: the main job — the pretrained policy and the planner on the test split, a short
training with its learning curve, and a report (``make run``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from visnav.commands import CLIError


def _run(args: argparse.Namespace) -> None:
    from visnav.algos.checkpoint import CheckpointError
    from visnav.demo import MainJob, run_main

    if args.episodes is not None and not 1 <= args.episodes <= 200:
        raise CLIError(f"--episodes must be in 1..200, got {args.episodes}")
    if args.train_steps < 2_000:
        raise CLIError(f"--train-steps must be at least 2000, got {args.train_steps}")
    job = MainJob(episodes=args.episodes, train_steps=args.train_steps,
                  train_imitation_steps=int(0.9 * args.train_steps), curve_every=max(1_000, args.train_steps // 4),
                  seed=args.seed)
    try:
        summary = run_main(Path(args.out), job)
    except CheckpointError as exc:
        raise CLIError(str(exc)) from exc
    for key, value in summary.items():
        if key.endswith("_nsr"):
            print(f"{key[:-4]:16s} NSR {value:5.1f} %  (sim suite, test split)")
    print(f"report: {Path(summary['out']) / 'report.md'}  ({summary['seconds'] / 60:.1f} min)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: pretrained policy vs planner, a short training, a report",
                       description="Evaluate the shipped pretrained policy and the classical planner on the 200 "
                                   "out-of-distribution test scenarios of the sim suite, train improved-reinforce "
                                   "briefly with the pretrained recipe to show its learning curve, and write "
                                   "report.md (table as Markdown + CSV, learning-curve PNG, episode GIF). "
                                   "Resumes an interrupted run in the same --out.")
    p.add_argument("--out", default="runs/main", help="output directory (default runs/main)")
    p.add_argument("--episodes", type=int, default=None, help="evaluate only the first N test scenarios (default all)")
    p.add_argument("--train-steps", type=int, default=40_000, help="env steps of the short training (default 40000)")
    p.add_argument("--seed", type=int, default=1, help="seed of the short training")
    p.set_defaults(func=_run)
