"""``visnav bench env|model|train|ros2``: performance figures."""

from __future__ import annotations

import argparse
import json

from visnav.commands import count, count_list, seed


def _run(args: argparse.Namespace) -> None:
    if args.what == "env":
        from visnav.bench import env as bench_env

        results = bench_env.run(steps=args.steps, seed=args.seed, extra={} if args.sunny_only else None,
                                against=args.against, repeats=args.repeats)
        print(json.dumps(results, indent=2) if args.json else bench_env.to_markdown(results))
    elif args.what == "model":
        from visnav.bench import model as bench_model

        results = bench_model.run(json_output=args.json)
        if args.json:
            print(json.dumps(results, indent=2))
    elif args.what == "train":
        from visnav.bench import train as bench_train

        if args.workers:
            modes = ("sync", "async") if args.worker_mode == "both" else (args.worker_mode,)
            results = bench_train.run_workers(list(args.workers), steps=args.steps, modes=modes,
                                              repeats=args.repeats, json_output=args.json)
        else:
            results = bench_train.run(steps=args.steps, json_output=args.json)
        if args.json:
            print(json.dumps(results, indent=2))
    elif args.what == "ros2":
        from visnav.bench import ros2 as bench_ros2

        results = bench_ros2.run(episodes=args.episodes, json_output=args.json)
        if args.json:
            print(json.dumps(results, indent=2))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure performance",
                       description="Measure throughput and latency; figures go into docs/benchmarks.md.")
    p.add_argument("what", choices=["env", "model", "train", "ros2"],
                   help="env: simulator steps/s; model: policy size, FLOPs, latency, memory; "
                        "train: training env-steps/s of improved-reinforce vs SB3 A2C and PPO; ros2: the ROS 2 drive "
                        "node's latency from the last input message to the published Twist (sim and drive as two "
                        "processes over loopback DDS)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON instead of Markdown")
    p.add_argument("--steps", type=count, default=20_000, help="env and train: env steps per measurement")
    p.add_argument("--seed", type=seed, default=0, help="env only: seed of the scenes and random actions")
    p.add_argument("--sunny-only", action="store_true",
                   help="env only: skip the second scene (heavy rain with every sensor noise on)")
    p.add_argument("--against", metavar="REV",
                   help="env only: also measure git commit REV (in a temporary worktree) beside this checkout "
                        "and print the ratios")
    p.add_argument("--repeats", type=count, default=3,
                   help="env: interleaved repeats of the ViZDoom and --against comparisons; train --workers: of every "
                        "row (medians)")
    p.add_argument("--workers", type=count_list, metavar="N1,N2",
                   help="train only: measure the shipped recipe in-process and with each of these numbers of "
                        "rollout workers (Ray, local instance on 127.0.0.1) instead of the SB3 comparison")
    p.add_argument("--episodes", type=count, default=3,
                   help="ros2 only: scenarios of the sim test split played per camera resolution (default 3)")
    p.add_argument("--worker-mode", choices=["sync", "async", "both"], default="both",
                   help="train --workers only: which worker modes to measure")
    p.set_defaults(func=_run)
