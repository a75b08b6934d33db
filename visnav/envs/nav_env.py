"""The visnav Gymnasium environment: first-person RGB-D navigation along a reference route."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from visnav.envs.config import EnvConfig, env_config_from_kwargs
from visnav.envs.core import NavCore
from visnav.envs.observations import observation_space
from visnav.envs.scenario_source import Instance, ScenarioSource
from visnav.sim.simulator import BatchSimulator


class VisNavEnv(gym.Env):
    """First-person RGB-D navigation of a differential-drive robot.

    Observations: ``Dict(rgb=uint8 (3,H,W), depth=uint8 (1,H,W), state=float32 (8,))``;
    depth is metres scaled to 0–255 over the camera range. Actions: ``Discrete(6)`` by default
    (``action_mode="continuous"`` or ``"interpolation"`` for Box actions). Each ``reset``
    draws a new scenario instance from the environment's seeded RNG (:attr:`np_random`).

    The env is a batch of one of the shared step (:class:`~visnav.envs.core.NavCore`), so
    ``reset(seed=s)`` followed by the same actions gives exactly what instance 0 of a
    :class:`~visnav.envs.vector.VisNavVectorEnv` gives after ``reset(seed=s)``: the same scenarios,
    rewards and observations, rain and sensor noise included (its sensor stream is
    :func:`~visnav.sim.noise.sensor_rng` of the seed; an unseeded first reset uses the seed Gymnasium
    drew, :attr:`np_random_seed`; later unseeded resets continue the stream).

    Args:
        layout: ``straight | curve | dense | urban | suite``.
        render_mode: ``None`` or ``"rgb_array"`` (camera view beside the top-down map).
        config: a ready :class:`EnvConfig` (then no other kwargs).
        source: where instances come from; default: procedural instances of ``layout`` (or
            the suite). Pass e.g. a :class:`~visnav.envs.scenario_source.FixedSource` to drive
            a world you built yourself.
        **kwargs: flat config fields, e.g. ``width=160, height=120, weather="fog"``; see
            :func:`visnav.envs.config.env_config_from_kwargs`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, layout: str = "straight", render_mode: str | None = None,
                 config: EnvConfig | None = None, source: ScenarioSource | None = None, **kwargs: Any) -> None:
        if config is not None and kwargs:
            raise ValueError("pass either config= or keyword options, not both")
        self.cfg = config if config is not None else env_config_from_kwargs(layout, kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._core = NavCore(self.cfg, 1, source, track=render_mode is not None)
        self.action_space = self._core.actions.space
        self.observation_space = observation_space(self.cfg)
        self._sensors_seeded = False

    @property
    def sim(self) -> BatchSimulator:
        """The simulator (one instance, index 0)."""
        return self._core.sim

    @property
    def source(self) -> ScenarioSource:
        """Where the scenario instances come from."""
        return self._core.source

    @property
    def instance(self) -> Instance | None:
        """The running scenario instance (``None`` before the first ``reset``)."""
        return self._core.instances[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None or not self._sensors_seeded:
            self._core.seed_sensors(0, self.np_random_seed)
            self._sensors_seeded = True
        self._core.start(0, self._core.source.draw(self.np_random))
        info = self._core.info(0)
        info["scenario"] = self.scenario_info()
        return _first(self._core.observe(np.zeros(1, dtype=np.int64), start=True)), info

    def step(self, action):
        if self.instance is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        result = self._core.step(np.asarray(action)[None])
        info = self._core.info(0)
        obs = _first(self._core.observe())
        return obs, float(result.rewards[0]), bool(result.terminated[0]), bool(result.truncated[0]), info

    def scenario_info(self) -> dict[str, Any]:
        """Description of the current instance (layout, seed, route length, conditions)."""
        return self._core.scenario_info(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.instance is None:
            return None
        return self._core.render()

    def camera_image(self) -> np.ndarray:
        """The current camera frame (after rain and noise) as (H, W, 3) uint8."""
        return self._core.camera_image()

    def map_image(self, size: int = 256, window: float | None = 24.0) -> np.ndarray:
        """Top-down map around the robot (``window`` metres across; ``None`` = the whole world)."""
        return self._core.map_image(size, window)


def _first(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v[0] for k, v in batch.items()}
