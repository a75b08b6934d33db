"""One throughput measurement of a visnav env, also runnable on its own against another checkout.

``visnav bench env --against REV`` runs this file's source with ``python -c`` in a checkout of an
earlier commit (the working directory comes first on ``sys.path``, so ``import visnav`` is that
commit's code). It therefore imports nothing of visnav but the package itself and uses only what
every version offers: ``gym.make(env_id, width=..., height=...)``, ``reset`` and ``step``.

Command line: ``ENV_ID WIDTH HEIGHT STEPS SEED``; prints the figures of :func:`measure` as JSON.
"""

from __future__ import annotations

import json
import sys
import time

import gymnasium as gym
import numpy as np


def measure(env_id: str, width: int, height: int, steps: int, seed: int, **kwargs) -> dict[str, float]:
    """Steps per second of ``env_id`` under uniformly random actions, one process.

    Args:
        env_id: a registered visnav env (``visnav`` must be imported already).
        width: camera width.
        height: camera height.
        steps: timed steps.
        seed: seed of the first reset (later resets continue the env's RNG) and of the actions.
        **kwargs: further env options.

    Returns:
        ``step``: steps per second of the ``step()`` calls alone; ``with_resets``: steps per
        second of wall clock including every ``reset()`` after an episode ended; ``episodes``:
        episodes that ended during the timed steps.
    """
    env = gym.make(env_id, width=width, height=height, **kwargs)
    n_actions = int(env.action_space.n)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(50):  # warm-up (compiled kernels are loaded on first use)
        _, _, term, trunc, _ = env.step(int(rng.integers(n_actions)))
        if term or trunc:
            env.reset()
    step_time = 0.0
    episodes = 0
    actions = rng.integers(0, n_actions, size=steps).tolist()
    t_start = time.perf_counter()
    for action in actions:
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        step_time += time.perf_counter() - t0
        if term or trunc:
            env.reset()
            episodes += 1
    total = time.perf_counter() - t_start
    env.close()
    return {"step": steps / step_time, "with_resets": steps / total, "episodes": episodes}


if __name__ == "__main__":
    import visnav  # noqa: F401  (registers the env IDs of the checkout being measured)

    env_id, width, height, steps, seed = sys.argv[1:6]
    print(json.dumps(measure(env_id, int(width), int(height), int(steps), int(seed))))
