"""``visnav sweep``: a grid of config values × seeds as Ray Tune trials, one table and one plot.

    visnav sweep --config configs/improved_reinforce.yaml --grid learning_rate=1e-4,3e-4 --seeds 1,2,3 \\
        --steps 200000 --out runs/sweep_lr
    visnav sweep --config configs/pretrained.yaml --grid imitation_temperature=0.1,0.15,0.3 --seeds 1,2 \\
        --out /shared/runs/sweep_temp --ray HEAD:6379

Writes ``OUT/sweep.md``, ``OUT/sweep.csv`` and ``OUT/sweep.png``; each trial's run folder is
``OUT/trials/<setting>/seed<S>``. A re-run skips the trials that finished.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys

from visnav.commands import CLIError, count, seed_list, writing_to


def _run(args: argparse.Namespace) -> None:
    from visnav.config import load_yaml
    from visnav.reproduce.sweep import parse_grid, run_sweep

    if importlib.util.find_spec("ray") is None:
        raise CLIError("visnav sweep needs Ray Tune: pip install 'visnav[ray]'")
    config = load_yaml(args.config) if args.config else {}
    if args.steps:
        config["total_steps"] = args.steps
    grid = parse_grid(args.grid)
    try:
        with writing_to("--out", args.out):
            result = run_sweep(args.algo, config, grid, args.seeds, args.out, metric=args.metric, address=args.ray,
                               cpus_per_trial=args.cpus_per_trial,
                               log=lambda line: print(line, file=sys.stderr, flush=True))
    except ConnectionError as exc:  # ray.init on an address where no cluster answers
        raise CLIError(f"--ray {args.ray}: {exc}") from exc
    print(result["table"].read_text())
    if result["failed"]:
        raise CLIError(f"{len(result['failed'])} trials failed (in the table's last column); rerun the same "
                       f"command to redo them")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="train a grid of config values x seeds as Ray Tune trials; one table, one plot",
                       description="Train one config under every combination of --grid values, each with every "
                                   "seed, as Ray Tune trials; write OUT/sweep.md and .csv (per setting: the final "
                                   "evaluation's mean over seeds, its 95 %% t-interval, each seed, failed trials) and "
                                   "OUT/sweep.png. Finished trials are skipped on a re-run.")
    p.add_argument("--algo", default="improved-reinforce", help="the visnav train algorithm (default: %(default)s)")
    p.add_argument("--config", help="YAML config every trial starts from (unknown keys are an error)")
    p.add_argument("--grid", action="append", required=True, metavar="KEY=V1,V2",
                   help="a config key and its values (YAML syntax; dotted keys reach into mappings, e.g. "
                        "env_kwargs.width=32,64); repeatable: the grid is every combination")
    p.add_argument("--seeds", type=seed_list, required=True, help="comma-separated training seeds, e.g. 1,2,3")
    p.add_argument("--steps", type=count, help="total env steps of every trial (else the config's)")
    p.add_argument("--out", required=True, help="sweep folder (created; an existing one is resumed)")
    p.add_argument("--metric", choices=["success_rate", "episodic_return"], default="success_rate",
                   help="what the table compares: the runs' final greedy evaluation (default: %(default)s)")
    p.add_argument("--cpus-per-trial", type=count, default=1, help="CPUs Ray Tune reserves for each trial")
    p.add_argument("--ray", metavar="ADDR",
                   help="run the trials on this Ray cluster (HOST:PORT of `ray start --head`; its nodes must see "
                        "OUT at the same path); without it, on a Ray instance of this machine (its CPUs, "
                        "127.0.0.1, no dashboard, stopped at exit)")
    p.set_defaults(func=_run)
