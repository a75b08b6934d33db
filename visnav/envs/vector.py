"""Native batched vector env: N instances stepped and rendered in one compiled call.

The EnvPool idea without threads or subprocesses: no pickling, no per-instance Python in the
hot loop. Follows Gymnasium's ``VectorEnv`` API with same-step autoreset: when an instance
ends, the returned observation is already the first one of its next episode, and the last
observation and info of the finished episode are in ``info["final_obs"]`` /
``info["final_info"]`` (masked by ``info["_final_obs"]``), so learners can bootstrap on
truncation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from visnav.envs.action import ACTION_PARTS
from visnav.envs.config import EnvConfig, env_config_from_kwargs
from visnav.envs.nav_env import make_source, step_info
from visnav.envs.observations import ObservationAssembler, observation_space
from visnav.envs.scenario_source import report_outcome
from visnav.envs.stuck import StuckMonitor
from visnav.sim import kernels as K
from visnav.sim.noise import apply_noise
from visnav.sim.simulator import BatchSimulator
from visnav.sim.weather import apply_rain

# Per-step info arrays of the vector env (name → quantity column).
_VECTOR_INFO = {
    "cte": K.Q_CTE,
    "speed": K.Q_SPEED,
    "clearance": K.Q_CLEARANCE,
    "route_completion": K.Q_PROGRESS,
}


class VisNavVectorEnv(VectorEnv):
    """N visnav instances in one batch.

    Args:
        num_envs: number of instances.
        layout: ``straight | curve | dense | urban | suite``.
        config: a ready :class:`EnvConfig` (then no other kwargs).
        render_mode: ``None`` or ``"rgb_array"`` (instance 0's camera beside its map).
        **kwargs: flat config fields as for :class:`~visnav.envs.nav_env.VisNavEnv`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, layout: str = "straight", config: EnvConfig | None = None,
                 render_mode: str | None = None, **kwargs: Any) -> None:
        if num_envs < 1:
            raise ValueError("num_envs must be at least 1")
        if config is not None and kwargs:
            raise ValueError("pass either config= or keyword options, not both")
        self.cfg = config if config is not None else env_config_from_kwargs(layout, kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.sim = BatchSimulator(num_envs, self.cfg.camera, self.cfg.robot, self.cfg.reward.vector())
        self._actions = ACTION_PARTS[self.cfg.action.mode](self.cfg.action, self.cfg.robot, num_envs)
        self.single_action_space = self._actions.space
        self.single_observation_space = observation_space(self.cfg)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._source = make_source(self.cfg)
        self._rngs = [np.random.default_rng(i) for i in range(num_envs)]
        self._noise_rng = np.random.default_rng(0)
        self._assemble = ObservationAssembler(self.cfg, num_envs)
        self._stuck = StuckMonitor.for_config(self.cfg, num_envs)
        self.instances: list = [None] * num_envs
        self.episode_returns = np.zeros(num_envs)
        self.episode_lengths = np.zeros(num_envs, dtype=np.int64)

    def _start_episode(self, i: int, index: int | None = None) -> None:
        inst = self._source.draw(self._rngs[i]) if index is None else self._source.instance(index)
        self.instances[i] = inst
        self.sim.set_conditions(i, inst.weather, inst.lighting)
        self.sim.load_world(i, inst.world)
        self.sim.reset_instance(i)
        self._actions.reset(i)
        if self._stuck is not None:
            self._stuck.start(np.array([i]))
        self.episode_returns[i] = 0.0
        self.episode_lengths[i] = 0

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Starts every instance's episode.

        Args:
            seed: one seed (instance ``i`` gets ``seed + i``) or one per instance.
            options: ``{"instances": [k_0, ..., k_{N-1}]}`` starts instance ``i`` on the ``k_i``-th
                scenario of a ``suite`` layout's selection (deterministic suite evaluation); later
                episodes are drawn as usual.
        """
        indices = (options or {}).get("instances")
        if indices is not None:
            if self.cfg.layout != "suite":
                raise ValueError("options['instances'] needs layout='suite' (VisNav-Suite-v0)")
            indices = [int(k) % len(self._source) for k in indices]
            if len(indices) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} instance indices, got {len(indices)}")
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [seed + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            self._noise_rng = seeding.np_random(seeds[0] + 7919)[0]
        for i in range(self.num_envs):
            self._start_episode(i, None if indices is None else indices[i])
        return self._observation(np.arange(self.num_envs), start=True), {}

    def step(self, actions):
        wheels = self._actions.wheels(np.asarray(actions))
        self.sim.step(wheels)
        q = self.sim.quant
        rewards = self.sim.terms.sum(axis=1)
        terminated = (q[:, K.Q_SUCCESS] + q[:, K.Q_COLLISION] + q[:, K.Q_BATTERY_OUT]) > 0
        truncated = q[:, K.Q_TIMEOUT] > 0
        stuck = None
        if self._stuck is not None:
            stuck = self._stuck.update(q[:, K.Q_SPEED]) & ~terminated
            truncated = truncated | stuck
        self.episode_returns += rewards
        self.episode_lengths += 1
        info: dict[str, Any] = {name: q[:, col].copy() for name, col in _VECTOR_INFO.items()}
        info["success"] = q[:, K.Q_SUCCESS] > 0
        info["collision"] = q[:, K.Q_COLLISION] > 0
        if stuck is not None:
            info["stuck"] = stuck
        done = terminated | truncated
        obs = self._observation()
        if done.any():
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = {k: v[i].copy() for k, v in obs.items()}
                fi = step_info(q[i], self.sim.terms[i], self.sim.robot[i])
                fi["episode"] = {"r": float(self.episode_returns[i]), "l": int(self.episode_lengths[i])}
                if stuck is not None:
                    fi["stuck"] = bool(stuck[i])
                    fi["timeout"] = fi["timeout"] or fi["stuck"]
                final_info[i] = fi
                report_outcome(self._source, self.instances[i], bool(info["success"][i]))
                self._start_episode(i)
            fresh = self._observation(np.flatnonzero(done), start=True)
            for k in obs:
                obs[k][done] = fresh[k]
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
        return obs, rewards.astype(np.float64), terminated, truncated, info

    def _observation(self, idx: np.ndarray | None = None, start: bool = False) -> dict[str, np.ndarray]:
        """Observations of instances ``idx`` (all by default); ``start``: their episodes just began
        (otherwise every instance has stepped and ``idx`` must be ``None``)."""
        sel = np.arange(self.num_envs) if idx is None else idx
        rgb = self.sim.rgb[sel]  # fancy indexing: already a copy
        depth = self.sim.depth[sel]
        for k, i in enumerate(sel):
            weather = self.instances[i].weather
            if weather.precipitation > 0.0 and not self.sim.under_roof(i):
                apply_rain(rgb[k], depth[k], weather.precipitation, self._noise_rng, self.cfg.camera.depth_range,
                           out_rgb=rgb[k], out_depth=depth[k])
        if self.cfg.noise.enabled:
            rgb, depth = apply_noise(rgb, depth, self.cfg.noise, self._noise_rng, self.cfg.camera.depth_range)
        return self._assemble(self.sim, sel, rgb, depth, start)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.instances[0] is None:
            return None
        from visnav.envs.nav_env import side_by_side
        from visnav.sim.topdown import top_down

        r = self.sim.robot[0]
        cam = np.ascontiguousarray(self.sim.rgb[0].transpose(1, 2, 0))
        top = top_down(self.instances[0].world, self.sim.worlds.obstacles[0, : self.sim.worlds.obs_n[0]],
                       (r[K.R_X], r[K.R_Y], r[K.R_YAW]))
        return side_by_side(cam, top)
