"""Are a policy's time-outs deadlocks it could drive out of, or traps? A release probe on the sim test split.

Nearly every time-out of the trained policies is the robot standing still for hundreds of decisions until the
time limit (session 16, docs/training.md). A deterministic reactive policy that has stopped sees an unchanging
scene and keeps choosing brake; the robot cannot reverse and turns no tighter than ~0.6 m, so stopped close in
front of an obstacle it may also be trapped for good. This script drives a checkpoint as ``visnav evaluate``
does and, once the robot has stood still (odometry speed below ``STOPPED_SPEED``) for ``--after`` decisions,
releases it for ``--hold`` decisions:

* ``--release none``: never (the policy as it drives; counts its standing time-outs);
* ``--release policy``: the policy's own most probable action other than brake (a recovery behaviour a robot
  could run: it needs only the wheel odometry);
* ``--release planner``: the privileged planner's action (if even it cannot get out, the stop is a trap).

A release that turns the time-outs into successes would be a cheap deployment fix; one that turns them into
collisions (policy) or leaves them standing (planner) says the policy stops too late, not that it fails to
start again.

Example::

    python benchmarks/stall_release.py --checkpoint runs/pretrained_s1 --release policy
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from visnav.agents import load_agent
from visnav.algos.planner import PlannerAgent
from visnav.envs.stuck import STOPPED_SPEED
from visnav.eval.metrics import ended_standing, episode_outcome
from visnav.eval.runner import evaluate
from visnav.sim import kernels as K
from visnav.sim.robot import BRAKE_ACTION

RELEASES = ("none", "policy", "planner")


class ReleasedAgent:
    """A trained policy that, after standing still for ``after`` decisions, is released for ``hold`` decisions.

    Args:
        env: the single env the agent drives (its robot's speed is read as odometry).
        policy: the loaded :class:`visnav.agents.PolicyAgent` (arg-max decision rule).
        release: one of :data:`RELEASES`.
        after: decisions standing still before a release.
        hold: decisions a release lasts.
    """

    def __init__(self, env, policy, release: str, after: int, hold: int) -> None:
        self.env, self.policy, self.release, self.after, self.hold = env, policy, release, after, hold
        self.planner = PlannerAgent(env) if release == "planner" else None
        self.releases = 0
        self._still = self._left = 0

    def reset(self) -> None:
        self._still = self._left = 0
        if self.planner is not None:
            self.planner.reset()

    def act(self, obs, deterministic: bool = True) -> int:
        del deterministic
        speed = abs(float(self.env.unwrapped.sim.robot[0][K.R_SPEED]))
        self._still = self._still + 1 if speed < STOPPED_SPEED else 0
        planned = self.planner.act() if self.planner is not None else None  # it follows every decision
        if self.release != "none" and self._still >= self.after and self._left == 0:
            self._left = self.hold
            self.releases += 1
        if self._left == 0:
            return self.policy.act(obs)
        self._left -= 1
        if planned is not None:
            return planned
        logits = self.policy.logits(obs).astype(np.float64)
        logits[BRAKE_ACTION] = -np.inf
        return int(logits.argmax())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True, help="checkpoint file or run folder (improved-reinforce)")
    parser.add_argument("--release", choices=RELEASES, default="policy",
                        help="what drives a stalled robot: nothing, the policy without brake, or the planner")
    parser.add_argument("--after", type=int, default=30, help="decisions standing still before a release (15 Hz)")
    parser.add_argument("--hold", type=int, default=8, help="decisions a release lasts")
    parser.add_argument("--episodes", type=int, default=200, help="first N instances of the sim test split")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = load_agent(args.checkpoint)
    agents: list[ReleasedAgent] = []

    def factory(env):
        agents.append(ReleasedAgent(env, policy, args.release, args.after, args.hold))
        return agents[-1]

    start = time.perf_counter()
    traces = evaluate(factory, "sim", "test", episodes=args.episodes, algo="released-policy",
                      env_kwargs=policy.env_kwargs, progress=False)
    outcomes: dict[str, int] = {}
    standing = 0
    for trace in traces:
        outcome = episode_outcome(trace)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
        standing += outcome == "timeout" and ended_standing(trace)
    print(json.dumps({"checkpoint": args.checkpoint, "release": args.release, "after": args.after,
                      "hold": args.hold, "episodes": len(traces),
                      "success_rate": float(np.mean([t.success for t in traces])), "outcomes": outcomes,
                      "timeouts_standing": standing, "releases": sum(a.releases for a in agents),
                      "wall_s": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
