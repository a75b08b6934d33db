"""How well does the *local mean* of the planner's soft targets drive? A bound on reactive imitation.

Session 12 (docs/training.md) found that a policy fitted to the planner's soft targets learns their local
mean: states a camera cannot tell apart get the average of their targets. This script drives that mean
directly, without any learning: at every decision the planner (memoryless, so that the extra evaluations
leave no trace in its state) prices its 6 first actions at the true robot pose and at ``--samples − 1``
poses jittered by ``N(0, σ_xy)`` in position and ``N(0, σ_yaw)`` in heading, the soft targets
``softmax(−(c − min c) / T)`` of all of them are averaged, and the robot drives their arg-max.

If the blurred teacher drives about as well as the trained policies (~82 % on the sim test split), the
limit of the imitation recipe is the teacher's decision function under blur, and no learner fits its way
past it; if it still drives near the planner's ~98 %, the learner loses on its own (its own errors
compound, or it blurs more than pose jitter does).

Example::

    python benchmarks/smoothed_teacher.py --episodes 100 --samples 8 --sigma-xy 0.05 --sigma-yaw 3
    python benchmarks/smoothed_teacher.py --episodes 100 --samples 1   # the memoryless planner itself
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from visnav.algos.imitation import cost_logits, soft_targets
from visnav.algos.planner import ClassicalPlanner, LocalPlannerConfig, PlannerConfig
from visnav.commands import parse_assignments
from visnav.config import from_dict
from visnav.eval.metrics import ended_standing, episode_outcome
from visnav.eval.runner import evaluate
from visnav.sim import kernels as K

AGGREGATES = ("soft", "cost", "logcost")


class SmoothedPlannerAgent:
    """Drives the arg-max of the planner's soft targets averaged over jittered robot poses.

    Args:
        env: the single env the agent drives (the planner reads its simulator, instance 0).
        samples: poses priced per decision, the true one first.
        sigma_xy: standard deviation of the position jitter, metres.
        sigma_yaw_deg: standard deviation of the heading jitter, degrees.
        temperature: soft-target temperature (cost units; the recipe's 0.15).
        seed: seed of the jitter.
        local: the planner's local-search settings (default: as it drives).
        aggregate: what is averaged over the poses: ``soft`` (the soft targets, what a policy fitted with
            cross-entropy learns; drive their arg-max), ``cost`` (each action's excess cost over the
            pose's cheapest; drive the arg-min: the decision that minimises the expected cost under the
            blur) or ``logcost`` (``log1p(excess / T)``, the same with collisions damped).
    """

    def __init__(self, env, samples: int, sigma_xy: float, sigma_yaw_deg: float, temperature: float,
                 seed: int, local: LocalPlannerConfig | None = None, aggregate: str = "soft") -> None:
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
        self.aggregate = aggregate
        self.env = env
        self.planner = ClassicalPlanner(PlannerConfig(local=local or LocalPlannerConfig()).memoryless())
        self.samples, self.sigma_xy, self.sigma_yaw = samples, sigma_xy, math.radians(sigma_yaw_deg)
        self.temperature = temperature
        self.rng = np.random.default_rng(seed)
        self.planning_time_s = float("nan")

    def reset(self) -> None:
        self.planner.reset(self.env)

    def act(self, obs=None, deterministic: bool = True) -> int:
        del obs, deterministic
        start = time.perf_counter()
        sim = self.env.unwrapped.sim
        robot = sim.robot[0]
        true_pose = robot[[K.R_X, K.R_Y, K.R_YAW]].copy()
        mean = np.zeros(6)
        try:
            for k in range(self.samples):
                if k > 0:
                    robot[K.R_X] = true_pose[0] + self.rng.normal(0.0, self.sigma_xy)
                    robot[K.R_Y] = true_pose[1] + self.rng.normal(0.0, self.sigma_xy)
                    robot[K.R_YAW] = true_pose[2] + self.rng.normal(0.0, self.sigma_yaw)
                self.planner.act(self.env)
                costs = self.planner.last_action_costs
                if self.aggregate == "soft":
                    mean -= soft_targets(costs[None], self.temperature)[0]
                elif self.aggregate == "cost":
                    mean += costs - costs.min()
                else:
                    mean -= cost_logits(costs[None], self.temperature)[0]
        finally:
            robot[K.R_X], robot[K.R_Y], robot[K.R_YAW] = true_pose
        self.planning_time_s = time.perf_counter() - start
        return int(mean.argmin())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200, help="first N instances of the sim test split")
    parser.add_argument("--samples", type=int, default=8, help="poses priced per decision (1 = no blur)")
    parser.add_argument("--sigma-xy", type=float, default=0.05, help="position jitter, metres (std)")
    parser.add_argument("--sigma-yaw", type=float, default=3.0, help="heading jitter, degrees (std)")
    parser.add_argument("--temperature", type=float, default=0.15, help="soft-target temperature (cost units)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the jitter")
    parser.add_argument("--aggregate", choices=AGGREGATES, default="soft",
                        help="averaged over the poses: soft targets (arg-max), excess costs or log1p(excess/T) "
                             "(arg-min)")
    parser.add_argument("--planner-set", action="append", default=[], metavar="KEY=VALUE",
                        help="a LocalPlannerConfig setting of the teacher (repeatable), e.g. trap_cost=1000")
    args = parser.parse_args()
    local = from_dict(LocalPlannerConfig, parse_assignments(args.planner_set, "--planner-set"), "--planner-set")

    def factory(env):
        return SmoothedPlannerAgent(env, args.samples, args.sigma_xy, args.sigma_yaw, args.temperature, args.seed,
                                    local, args.aggregate)

    start = time.perf_counter()
    traces = evaluate(factory, "sim", "test", episodes=args.episodes, algo="smoothed-planner",
                      env_kwargs={"width": 32, "height": 32}, progress=False)
    outcomes: dict[str, int] = {}
    failed, standing = [], 0
    for trace in traces:
        outcome = episode_outcome(trace)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        if not trace.success:
            failed.append(trace.scenario_id)
        standing += outcome == "timeout" and ended_standing(trace)
    print(json.dumps({"episodes": len(traces), "samples": args.samples, "sigma_xy": args.sigma_xy,
                      "sigma_yaw_deg": args.sigma_yaw, "temperature": args.temperature,
                      "aggregate": args.aggregate,
                      "planner": args.planner_set, "success_rate": float(np.mean([t.success for t in traces])),
                      "outcomes": outcomes,
                      "timeouts_standing": standing, "failed": failed,
                      "wall_s": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
