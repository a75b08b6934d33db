"""``visnav demo``: scripted episodes on every layout, written as GIFs and maps."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> None:
    from visnav.demo import run_demo

    summary = run_demo(Path(args.out), episodes_per_env=args.episodes, seed=args.seed, width=args.width,
                       height=args.height)
    for key, row in summary.items():
        outcome = "goal" if row["success"] else (f"collision ({row['collision']})" if row["collision"] else "timeout")
        print(f"{key:24s} return {row['return']:8.1f}  steps {row['steps']:4d}  {outcome}")
    print(f"GIFs and top-down maps written to {Path(args.out).resolve()}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="drive each layout with a scripted lane keeper; write GIFs and maps",
                       description="Drive episodes on each layout with a scripted lane-keeping policy and write an "
                                   "episode GIF (camera beside map) and a top-down PNG for each.")
    p.add_argument("--out", default="runs/demo", help="output directory")
    p.add_argument("--episodes", type=int, default=1, help="episodes per layout")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--width", type=int, default=64, help="camera width in pixels")
    p.add_argument("--height", type=int, default=64, help="camera height in pixels")
    p.set_defaults(func=_run)
