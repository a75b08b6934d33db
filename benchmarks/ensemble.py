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

``--veto THETA`` combines two checkpoints another way: the first (cross-entropy imitation) drives its
arg-max among the actions that the second, trained with ``imitation_objective: cost_regression`` (its logits
regress ``−log1p(excess cost / T)``), predicts within ``THETA`` of its best action — a cost model vetoing the
imitator's choice::

    python benchmarks/ensemble.py visnav/assets/pretrained runs/creg_s1 --veto 1.0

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


def success(policies: list[torch.nn.Module], env_kwargs: dict, episodes: int, veto: float | None = None) -> float:
    """Greedy success rate of the mean log-probability of ``policies`` on the first ``episodes`` test scenarios
    (with ``veto``: of the first policy, among the actions the second predicts within ``veto`` of its best)."""

    def act(obs) -> np.ndarray:
        with torch.no_grad():
            o = obs_tensor(obs)
            if veto is None:
                return sum(torch.log_softmax(p(o)[0], 1) for p in policies).argmax(1).numpy()
            logits, cost_logits = policies[0](o)[0], policies[1](o)[0]
            excess = cost_logits.max(1, keepdim=True).values - cost_logits
            return logits.masked_fill(excess > veto, -float("inf")).argmax(1).numpy()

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
    parser.add_argument("--veto", type=float, default=None, metavar="THETA",
                        help="two checkpoints: the first's arg-max among the actions the second (cost regression) "
                             "predicts within THETA (log1p units) of its best, instead of the ensemble")
    parser.add_argument("--episodes", type=int, default=200, help="test scenarios (the first N)")
    args = parser.parse_args()
    if args.veto is not None and len(args.checkpoints) != 2:
        parser.error("--veto takes exactly two checkpoints: the imitator, then the cost-regression policy")
    torch.set_num_threads(1)
    loaded = [load_policy(path) for path in args.checkpoints]
    policies = [p for p, _ in loaded]
    env_kwargs = dict(loaded[0][1]["config"]["env_kwargs"])
    rows = [(f"veto {args.veto:g}" if args.veto is not None else "ensemble", policies, args.veto)]
    if args.members:
        rows += [(path, [p], None) for path, p in zip(args.checkpoints, policies, strict=True)]
    if args.average:
        soup = copy.deepcopy(policies[0])
        states = [p.state_dict() for p in policies]
        soup.load_state_dict({k: sum(s[k].float() for s in states) / len(states) for k in states[0]})
        rows.append(("weight average", [soup], None))
    for name, members, veto in rows:
        start = time.perf_counter()
        rate = success(members, env_kwargs, args.episodes, veto)
        print(f"{name}: success {100 * rate:.1f} % ({time.perf_counter() - start:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
