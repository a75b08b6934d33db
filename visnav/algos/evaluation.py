"""Greedy evaluation on held-out seeds: one episode per env instance, all instances in one batch."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from visnav.algos.envs import finished_episodes, make_vector_env

ActFn = Callable[[Any], np.ndarray]


class Evaluator:
    """Runs the first episode of each of ``episodes`` instances seeded ``seed, seed + 1, ...``.

    Taking exactly one episode per instance (rather than the first ``episodes`` to finish) keeps
    short failures from biasing the success rate; the same seeds every time make successive
    evaluations comparable. On visnav's suite env, instance ``i`` runs the ``i``-th scenario of
    the split (so ``episodes=200`` on the test split covers each test scenario exactly once).

    Args:
        env_id: env to evaluate on.
        env_kwargs: its kwargs (e.g. the suite's ``split: test``).
        episodes: number of episodes (= parallel instances).
        seed: first seed.
        vectorization: as :func:`~visnav.algos.envs.make_vector_env`.
        max_steps: safety cap for envs without a time limit.
    """

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], episodes: int, seed: int,
                 vectorization: str = "auto", max_steps: int = 100_000) -> None:
        self.env = make_vector_env(env_id, episodes, env_kwargs, vectorization)
        self.episodes, self.seed, self.max_steps = episodes, seed, max_steps
        #: per-instance success flags of the last call (instance order), for paired comparisons
        self.last_successes: np.ndarray | None = None

    def __call__(self, act: ActFn) -> dict[str, float]:
        """Evaluates ``act`` (batched observation → actions).

        Returns:
            ``success_rate`` (NaN when the env reports no success flag), ``episodic_return``,
            ``episodic_length`` (means).
        """
        cfg = getattr(self.env, "cfg", None)
        options = {"instances": list(range(self.episodes))} if getattr(cfg, "layout", None) == "suite" else None
        obs, _ = self.env.reset(seed=self.seed, options=options)
        results: dict[int, tuple[float, int, bool | None]] = {}
        for _ in range(self.max_steps):
            obs, _, _, _, info = self.env.step(act(obs))
            for i, ret, length, success in finished_episodes(info):
                results.setdefault(i, (ret, length, success))
            if len(results) == self.episodes:
                break
        rets = [r[0] for r in results.values()]
        lens = [r[1] for r in results.values()]
        succ = [r[2] for r in results.values() if r[2] is not None]
        flags = [results[i][2] for i in sorted(results)]
        complete = len(results) == self.episodes and None not in flags
        self.last_successes = np.array(flags, dtype=bool) if complete else None
        return {
            "success_rate": float(np.mean(succ)) if succ else float("nan"),
            "episodic_return": float(np.mean(rets)) if rets else float("nan"),
            "episodic_length": float(np.mean(lens)) if lens else float("nan"),
        }

    def close(self) -> None:
        self.env.close()
