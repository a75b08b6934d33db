"""``visnav debias``: a trained policy with its average action preference taken out (post-hoc logit adjustment)."""

from __future__ import annotations

import argparse
import json
import sys

from visnav.commands import CLIError, add_trust_env_module, count, writing_to


def _taus(text: str) -> list[float]:
    try:
        taus = [float(t) for t in text.split(",") if t.strip()]
    except ValueError as exc:
        raise CLIError(f"--tau expects comma-separated numbers, got {text!r}") from exc
    if not taus or any(t < 0 for t in taus):
        raise CLIError(f"--tau expects numbers >= 0, got {text!r}")
    return taus


def _run(args: argparse.Namespace) -> None:
    from visnav.algos.checkpoint import CheckpointError
    from visnav.deploy.logit_adjustment import adjust_checkpoint

    taus = _taus(args.tau)
    if not 0.0 < args.alpha < 1.0:
        raise CLIError(f"--alpha must be in (0, 1), got {args.alpha}")
    log = None if args.json else (lambda line: print(line, file=sys.stderr, flush=True))
    try:
        with writing_to("--out", args.out):
            summary = adjust_checkpoint(args.checkpoint, args.out, taus, episodes=args.episodes, alpha=args.alpha,
                                        progress=log, trust_env_module=args.trust_env_module)
    except CheckpointError as exc:
        raise CLIError(str(exc)) from exc
    if args.json:
        print(json.dumps(summary))
        return
    tau = f"{summary['tau']:g}"
    print(f"tau {tau} (training-split success {100 * summary['train_success'][tau]:.1f} %)")
    print(f"wrote {summary['checkpoint']}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("debias", help="take a policy's average action preference out of its greedy choice",
                       description="Post-hoc logit adjustment (Menon et al. 2021): drive the policy greedily on the "
                                   "first --episodes training-split scenarios, take its mean action distribution "
                                   "pi_bar, and add -tau * log(pi_bar) to its logits, folded into the actor's output "
                                   "bias. With several --tau values each is driven on the same training-split "
                                   "scenarios and the most successful is kept, if it beats tau 0 significantly (exact "
                                   "McNemar test, --alpha); the test split is never used. Writes a "
                                   "checkpoint that visnav evaluate / export / load_agent read like any other.")
    p.add_argument("--checkpoint", required=True,
                   help="improved-reinforce / reinforce checkpoint file or run folder (compressed or not)")
    p.add_argument("--out", required=True, help="folder for the adjusted checkpoint")
    p.add_argument("--tau", default="0,0.25,0.5,0.75",
                   help="adjustment strength, or comma-separated candidates to choose from on the training split "
                        "(0 = unchanged; default 0,0.25,0.5,0.75)")
    p.add_argument("--episodes", type=count, default=800,
                   help="training-split scenarios (the first N, one greedy episode each) for the prior and for each "
                        "candidate (default 800, the whole split: ~3.5 min per candidate on one core)")
    p.add_argument("--alpha", type=float, default=0.05,
                   help="significance a candidate needs over tau 0 to be kept (exact McNemar test; default 0.05)")
    add_trust_env_module(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object (no progress lines)")
    p.set_defaults(func=_run)
