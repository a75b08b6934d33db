"""``visnav demo``: the main job (``make run``) — the ``main`` preset of ``visnav reproduce`` with its sizes
as options: the pretrained policy and the planner on the test split, a short training with its
learning curve, and a report."""

from __future__ import annotations

import argparse
from dataclasses import replace

from visnav.commands import CLIError, int_range, seed
from visnav.commands.reproduce import run_and_print
from visnav.reproduce.presets import MAIN, MainJob


def sized_job(episodes: int | None, train_steps: int, seed: int) -> MainJob:
    """The ``main`` preset with these sizes: 90 % of the training is the warm start (as in the recipe) and the
    learning curve has four points (at least 1,000 steps apart); the defaults give the preset itself.

    Raises:
        CLIError: ``episodes`` outside 1..200 or fewer than 2,000 training steps.
    """
    if episodes is not None and not 1 <= episodes <= 200:
        raise CLIError(f"--episodes must be in 1..200, got {episodes}")
    if train_steps < 2_000:
        raise CLIError(f"--train-steps must be at least 2000, got {train_steps}")
    return replace(MAIN, episodes=episodes, train_steps=train_steps, train_imitation_steps=int(0.9 * train_steps),
                   curve_every=max(1_000, train_steps // 4), seed=seed)


def _run(args: argparse.Namespace) -> None:
    run_and_print(sized_job(args.episodes, args.train_steps, args.seed), args.out)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: pretrained policy vs planner, a short training, a report",
                       description="Evaluate the shipped pretrained policy and the classical planner on the 200 "
                                   "out-of-distribution test scenarios of the sim suite, train improved-reinforce "
                                   "briefly with the pretrained recipe to show its learning curve, and write "
                                   "report.md (table as Markdown + CSV, learning-curve PNG, episode GIF). "
                                   "The same as 'visnav reproduce --preset main' with these sizes. A rerun in the "
                                   "same --out redoes only the stages whose inputs changed and resumes an "
                                   "interrupted one.")
    p.add_argument("--out", default="runs/main", help="output directory (default runs/main)")
    # the ranges that sized_job checks, here too: a bad value is refused before anything is imported
    p.add_argument("--episodes", type=int_range(1, 200), default=None,
                   help="evaluate only the first N test scenarios (1..200; default all)")
    p.add_argument("--train-steps", type=int_range(2_000), default=40_000,
                   help="env steps of the short training (at least 2000; default 40000)")
    p.add_argument("--seed", type=seed, default=1, help="seed of the short training")
    p.set_defaults(func=_run)
