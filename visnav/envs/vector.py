"""Native batched vector env: N instances stepped and rendered in one compiled call.

The EnvPool idea without threads or subprocesses: no pickling, no per-instance Python in the
hot loop. Follows Gymnasium's ``VectorEnv`` API with same-step autoreset: when an instance
ends, the returned observation is already the first one of its next episode, and the last
observation and info of the finished episode are in ``info["final_obs"]`` /
``info["final_info"]`` (masked by ``info["_final_obs"]``), so learners can bootstrap on
truncation. The step itself is :class:`~visnav.envs.core.NavCore`'s, shared with the single env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from visnav.envs.config import EnvConfig, env_config_from_kwargs
from visnav.envs.core import NavCore
from visnav.envs.observations import observation_space
from visnav.envs.scenario_source import Instance, ScenarioSource
from visnav.sim.simulator import BatchSimulator


class VisNavVectorEnv(VectorEnv):
    """N visnav instances in one batch.

    Every instance has its own seed and, from it, its own random streams: its scenario draws
    (``default_rng(seed)``) and its rain and sensor noise (:func:`~visnav.sim.noise.sensor_rng` of the
    seed). ``reset(seed=s)`` gives instance ``i`` the seed ``s + i`` (a list gives each its own);
    before the first seeded reset instance ``i`` has the seed ``i``. Autoreset episodes continue their
    instance's streams. So an instance seeded ``s`` sees exactly what a
    :class:`~visnav.envs.nav_env.VisNavEnv` after ``reset(seed=s)`` sees under the same actions, whatever
    the other instances of the batch do.

    Args:
        num_envs: number of instances.
        layout: ``straight | curve | dense | urban | suite``.
        config: a ready :class:`EnvConfig` (then no other kwargs).
        render_mode: ``None`` or ``"rgb_array"`` (instance 0's camera beside its map).
        source: where instances come from; default: procedural instances of ``layout`` (or the suite).
        **kwargs: flat config fields as for :class:`~visnav.envs.nav_env.VisNavEnv`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, layout: str = "straight", config: EnvConfig | None = None,
                 render_mode: str | None = None, source: ScenarioSource | None = None, **kwargs: Any) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be at least 1")
        if config is not None and kwargs:
            raise ValueError("pass either config= or keyword options, not both")
        self.cfg = config if config is not None else env_config_from_kwargs(layout, kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self._core = NavCore(self.cfg, num_envs, source, track=render_mode is not None)
        self.single_action_space = self._core.actions.space
        self.single_observation_space = observation_space(self.cfg)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [seeding.np_random(i)[0] for i in range(num_envs)]

    @property
    def sim(self) -> BatchSimulator:
        """The simulator of all instances."""
        return self._core.sim

    @property
    def source(self) -> ScenarioSource:
        """Where the scenario instances come from."""
        return self._core.source

    @property
    def instances(self) -> list[Instance | None]:
        """The scenario instance each slot is running."""
        return self._core.instances

    @property
    def episode_returns(self) -> np.ndarray:
        """(num_envs,) return of each running episode so far."""
        return self._core.episode_returns

    @property
    def episode_lengths(self) -> np.ndarray:
        """(num_envs,) decisions of each running episode so far."""
        return self._core.episode_lengths

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Starts every instance's episode.

        Args:
            seed: one seed (instance ``i`` gets ``seed + i``) or one per instance; ``None`` keeps every
                instance's streams going.
            options: ``{"instances": [k_0, ..., k_{N-1}]}`` starts instance ``i`` on the ``k_i``-th
                scenario of a ``suite`` layout's selection (deterministic suite evaluation); later
                episodes are drawn as usual.
        """
        source = self._core.source
        indices = (options or {}).get("instances")
        if indices is not None:
            if self.cfg.layout != "suite":
                raise ValueError("options['instances'] needs layout='suite' (VisNav-Suite-v0)")
            indices = [int(k) % len(source) for k in indices]
            if len(indices) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} instance indices, got {len(indices)}")
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [seed + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
            for i, s in enumerate(seeds):
                self._rngs[i] = seeding.np_random(s)[0]
                self._core.seed_sensors(i, s)
        for i in range(self.num_envs):
            self._core.start(i, source.draw(self._rngs[i]) if indices is None else source.instance(indices[i]))
        return self._core.observe(start=True), {}

    def step(self, actions):
        core = self._core
        result = core.step(actions)
        info: dict[str, Any] = core.batch_info()
        obs = core.observe()
        done = result.done
        if done.any():
            ended = np.flatnonzero(done)
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            for i in ended:
                final_obs[i] = {k: v[i].copy() for k, v in obs.items()}
                final_info[i] = {**core.info(i), "episode": core.episode(i)}
                core.start(i, core.source.draw(self._rngs[i]))
            fresh = core.observe(ended, start=True)
            for k in obs:
                obs[k][done] = fresh[k]
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
        return obs, result.rewards.astype(np.float64), result.terminated, result.truncated, info

    def render(self) -> np.ndarray | None:
        """Instance 0's camera view beside its top-down map, (H, W, 3) uint8; ``None`` without a render mode.

        One frame, not Gymnasium's tuple of one frame per sub-environment: only instance 0's path is tracked
        for the map.
        """
        if self.render_mode is None or self.instances[0] is None:
            return None
        return self._core.render()
