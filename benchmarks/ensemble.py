"""Are a policy's failures its own, or shared by every seed? Greedy test success of checkpoints alone,
of their ensemble (the mean of their action log-probabilities) and of their averaged weights.

If seeds fail on different scenarios, the ensemble beats its members (variance: more data, more
seeds or regularisation help); if they fail on the same ones, it does not (the observation, the
labels or the method is the limit). The weight average ("uniform soup") only makes sense for
checkpoints of one run (e.g. its last few).

Example::

    python benchmarks/ensemble.py runs/a/checkpoints/step_000500000.safetensors runs/b --members
    python benchmarks/ensemble.py runs/a/checkpoints/step_000460000.safetensors \\
        runs/a/checkpoints/step_000480000.safetensors runs/a --average

Each evaluation is the training-time one: one greedy episode on each of the 200 sim test-split
scenarios (``visnav.algos.evaluation.Evaluator``, seed 1,000,000).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch

from visnav.algos.evaluation import Evaluator
from visnav.algos.torch_base import load_policy, obs_tensor


def success(policies: list[torch.nn.Module], env_kwargs: dict, episodes: int) -> float:
    """Greedy success rate of the mean log-probability of ``policies`` on the first ``episodes`` test scenarios."""

    def act(obs) -> np.ndarray:
        with torch.no_grad():
            o = obs_tensor(obs)
            return sum(torch.log_softmax(p(o)[0], 1) for p in policies).argmax(1).numpy()

    evaluator = Evaluator("VisNav-Suite-v0", {**env_kwargs, "split": "test"}, episodes, 1_000_000)
    try:
        return evaluator(act)["success_rate"]
    finally:
        evaluator.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", help="checkpoint files or run folders (improved-reinforce)")
    parser.add_argument("--members", action="store_true", help="also evaluate every checkpoint alone")
    parser.add_argument("--average", action="store_true", help="also evaluate the average of the weights")
    parser.add_argument("--episodes", type=int, default=200, help="test scenarios (the first N)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    loaded = [load_policy(path) for path in args.checkpoints]
    policies = [p for p, _ in loaded]
    env_kwargs = dict(loaded[0][1]["config"]["env_kwargs"])
    rows = [("ensemble", policies)]
    if args.members:
        rows += [(path, [p]) for path, p in zip(args.checkpoints, policies, strict=True)]
    if args.average:
        soup = copy.deepcopy(policies[0])
        states = [p.state_dict() for p in policies]
        soup.load_state_dict({k: sum(s[k].float() for s in states) / len(states) for k in states[0]})
        rows.append(("weight average", [soup]))
    for name, members in rows:
        start = time.perf_counter()
        rate = success(members, env_kwargs, args.episodes)
        print(f"{name}: success {100 * rate:.1f} % ({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
