"""Test doubles for the perception tests (the real env is developed elsewhere)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from visnav.sim.camera import CameraConfig


class FakeVisnavEnv(gym.Env):
    """Emits random frames in visnav's raw observation format (the real env lives elsewhere)."""

    def __init__(self, height: int = 64, width: int = 64) -> None:
        self.camera = CameraConfig(width=width, height=height, k1=-0.15)
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (3, height, width), np.uint8),
                "depth": spaces.Box(0, 255, (1, height, width), np.uint8),
                "state": spaces.Box(-np.inf, np.inf, (8,), np.float32),
            }
        )
        self.action_space = spaces.Discrete(6)
        self._t = 0

    def _obs(self):
        return self.observation_space.sample()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.observation_space.seed(seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        return self._obs(), 0.0, False, self._t >= 5, {}
