"""The ``visnav`` command line. Every verb has ``--help``; errors print one line and exit 2."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from visnav.config import ConfigError


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage otherwise)
        raise CLIError(f"{self.prog}: {message}")


def _cmd_bench(args: argparse.Namespace) -> None:
    if args.what == "env":
        from visnav.bench import env as bench_env

        extra = {}
        if args.with_noise:
            extra["rain + all noise"] = {
                "weather": "rain",
                "noise": {"rgb_snr_db": 20.0, "salt_pepper_density": 0.03, "depth_sigma_at_range": 0.3},
            }
        results = bench_env.run(steps=args.steps, seed=args.seed, extra=extra)
        print(json.dumps(results, indent=2) if args.json else bench_env.to_markdown(results))
    elif args.what == "model":
        from visnav.bench import model as bench_model

        results = bench_model.run(json_output=args.json)
        if args.json:
            print(json.dumps(results, indent=2))


def _cmd_demo(args: argparse.Namespace) -> None:
    from visnav.demo import run_demo

    summary = run_demo(Path(args.out), episodes_per_env=args.episodes, seed=args.seed, width=args.width,
                       height=args.height)
    for key, row in summary.items():
        outcome = "goal" if row["success"] else (f"collision ({row['collision']})" if row["collision"] else "timeout")
        print(f"{key:24s} return {row['return']:8.1f}  steps {row['steps']:4d}  {outcome}")
    print(f"GIFs and top-down maps written to {Path(args.out).resolve()}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="visnav", description="Vision-based RL navigation for small driving robots.")
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)

    bench = sub.add_parser("bench", help="measure performance (SPEC §7)",
                           description="Measure throughput; figures go into docs/benchmarks.md.")
    bench.add_argument("what", choices=["env", "model"], help="env: simulator steps/s; model: policy size/latency")
    bench.add_argument("--json", action="store_true", help="print the figures as JSON instead of Markdown")
    bench.add_argument("--steps", type=int, default=20_000, help="env steps per measurement (env only)")
    bench.add_argument("--seed", type=int, default=0, help="seed of the scenes and random actions")
    bench.add_argument("--with-noise", action="store_true",
                       help="env only: also measure rain with every sensor noise on")
    bench.set_defaults(func=_cmd_bench)

    demo = sub.add_parser("demo", help="drive each layout with a scripted lane keeper; write GIFs and maps",
                          description="Drive one episode per layout with a scripted lane-keeping policy and "
                                      "write an episode GIF (camera beside map) and a top-down PNG for each.")
    demo.add_argument("--out", default="runs/demo", help="output directory")
    demo.add_argument("--episodes", type=int, default=1, help="episodes per layout")
    demo.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    demo.add_argument("--width", type=int, default=64, help="camera width in pixels")
    demo.add_argument("--height", type=int, default=64, help="camera height in pixels")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        func: Callable[[argparse.Namespace], None] = args.func
        func(args)
    except (CLIError, ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
