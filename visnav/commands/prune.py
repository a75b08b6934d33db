"""``visnav prune``: a trained policy made small (structured pruning + distillation), as a checkpoint."""

from __future__ import annotations

import argparse
import json

from visnav.commands import CLIError, add_trust_env_module, count, seed, writing_to


def _run(args: argparse.Namespace) -> None:
    from visnav.algos.checkpoint import CheckpointError
    from visnav.deploy.compress import compress_checkpoint

    if not 0.0 < args.ratio < 1.0:
        raise CLIError(f"--ratio must be in (0, 1), got {args.ratio}")
    try:
        with writing_to("--out", args.out):
            summary = compress_checkpoint(args.checkpoint, args.out, ratio=args.ratio, frames=args.frames,
                                          steps=args.steps, seed=args.seed, rounds=args.rounds, half=args.half,
                                          trust_env_module=args.trust_env_module)
    except CheckpointError as exc:
        raise CLIError(str(exc)) from exc
    if args.json:
        print(json.dumps(summary))
        return
    print(f"parameters {summary['params_before']:,} -> {summary['params_after']:,}; weights "
          f"{summary['weights_mb_before']:.3f} MB -> {summary['weights_mb_after']:.3f} MB")
    print(f"wrote {summary['checkpoint']}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("prune", help="prune a trained policy and distil it (a small checkpoint)",
                       description="Remove a fraction of the channels of every prunable layer group (Torch-Pruning, "
                                   "with the spatial-attention pass-through), then fine-tune the pruned policy to "
                                   "match the original's actions and values on states the original visits (and, with "
                                   "--rounds > 1, on states the pruned policy itself visits). Writes "
                                   "a checkpoint that visnav evaluate / export / load_agent read like any other.")
    p.add_argument("--checkpoint", required=True, help="improved-reinforce / reinforce checkpoint file or run folder")
    p.add_argument("--out", required=True, help="folder for the pruned checkpoint")
    p.add_argument("--ratio", type=float, default=0.5, help="fraction of channels removed per group (default 0.5)")
    p.add_argument("--frames", type=count, default=20_000, help="states collected for distillation per round")
    p.add_argument("--steps", type=count, default=2_000, help="distillation Adam steps per round")
    p.add_argument("--rounds", type=count, default=1,
                   help="distillation rounds: the teacher drives the first, the pruned student each later one and "
                        "its states are added (DAgger-style; default 1)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the state collection and minibatches")
    p.add_argument("--half", action="store_true",
                   help="store the weights as float16: half the file size; they are cast back to float32 on loading")
    add_trust_env_module(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_run)
