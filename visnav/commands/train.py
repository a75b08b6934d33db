"""``visnav train``: train a policy.

    visnav train --algo improved-reinforce --env VisNav-Straight-v0 --steps 200000 --seed 0 --out runs/ir
    visnav train --algo ppo --env CartPole-v1 --steps 100000 --out runs/ppo --set env_kwargs={}
    visnav train --algo improved-reinforce --out runs/ir --resume --steps 400000   # continue, extend
    visnav train --algo improved-reinforce --out runs/ir --resume-from runs/ir/checkpoints/step_000380000.json
    visnav train --algo improved-reinforce --config configs/pretrained.yaml --workers 2 --out runs/ir_w2

Precedence: the algorithm's defaults < ``--config FILE`` < ``--set KEY=VALUE`` < the named flags.
With ``--resume`` the run's saved ``config.yaml`` replaces the defaults. When the newest checkpoint is
corrupt, ``--resume`` refuses and names the newest valid one, which ``--resume-from`` takes.
"""

from __future__ import annotations

import argparse
import json

from visnav.commands import CLIError, count, int_range, parse_assignments, seed, writing_to


def _run(args: argparse.Namespace) -> None:
    from visnav.train import train

    if (args.workers or args.worker_mode or args.ray_address) and args.algo != "improved-reinforce":
        raise CLIError(f"--workers/--worker-mode/--ray-address: only improved-reinforce trains with rollout "
                       f"workers, not {args.algo}")
    overrides = parse_assignments(args.set or [])
    flags = {"env_id": args.env, "total_steps": args.steps, "seed": args.seed, "num_envs": args.num_envs,
             "eval_every": args.eval_every, "encoder": args.encoder, "workers": args.workers,
             "worker_mode": args.worker_mode, "ray_address": args.ray_address}
    overrides.update({k: v for k, v in flags.items() if v is not None})
    if args.no_progress:
        overrides["progress"] = False
    with writing_to("--out", args.out):  # a file in the way, a place that cannot be written, a full disk
        result = train(args.algo, args.out, config=args.config, resume=args.resume,
                       resume_from=args.resume_from, **overrides)
    if args.json:
        print(json.dumps(result, default=float))
    else:
        ev = result.get("eval", {})
        success = ev.get("success_rate", float("nan"))
        shown = f"{success:.1f} %" if success == success else "n/a"
        print(f"{args.algo}: {result.get('step')} steps, greedy success {shown}, "
              f"return {ev.get('episodic_return', float('nan')):.1f}; checkpoint {result.get('checkpoint')}")


def register(sub: argparse._SubParsersAction) -> None:
    from visnav.algos import available_algorithms

    p = sub.add_parser("train", help="train a policy (improved-reinforce, reinforce, SB3 baselines)",
                       description="Train a navigation policy; the run folder gets config, versions, metrics.csv, "
                                   "TensorBoard events and checkpoints.")
    p.add_argument("--algo", required=True, choices=available_algorithms(), help="algorithm")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--env", help="env ID (VisNav-Straight-v0, CartPole-v1, module:EnvId, ...)")
    p.add_argument("--steps", type=count, help="total env steps")
    p.add_argument("--seed", type=seed, help="random seed (>= 0)")
    p.add_argument("--config", help="YAML file with config fields (unknown keys are an error)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--resume-from", metavar="CHECKPOINT",
                   help="continue from this checkpoint of --out (implies --resume); the newer ones move to "
                        "checkpoints/abandoned/")
    p.add_argument("--num-envs", type=count, help="parallel env instances")
    p.add_argument("--eval-every", type=int_range(0), help="greedy evaluation every N env steps (0: only at the end)")
    p.add_argument("--encoder", help="image encoder (paper_cnn, res_attn, res_attn_lite, transformer)")
    p.add_argument("--workers", type=int_range(0), metavar="N",
                   help="improved-reinforce: N rollout workers (Ray actors, one CPU each) step the --num-envs "
                        "instances between them; without an address a local Ray instance on 127.0.0.1 is started "
                        "and stopped (0: all in this process, Ray not imported)")
    p.add_argument("--worker-mode", choices=["sync", "async"],
                   help="with --workers: sync (each update gathers every worker's gradient; reproducible for a "
                        "seed; the default) or async (workers never wait; the learner corrects stale rollouts "
                        "with V-trace)")
    p.add_argument("--ray-address", metavar="HOST:PORT",
                   help="with --workers: join this Ray cluster (as `ray start --head` prints it) instead of "
                        "starting one")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any config field, value in YAML syntax; dotted keys reach into mappings "
                        "(e.g. --set env_kwargs.width=32); repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
