"""Gymnasium wrapper applying the perception pipeline to a visnav environment."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from visnav.envs.optical_flow import FlowConfig
from visnav.perception.config import PreprocessConfig
from visnav.perception.pipeline import PerceptionPipeline
from visnav.sim.camera import CameraConfig


def find_camera(env: gym.Env) -> CameraConfig | None:
    """The env's camera model: ``env.unwrapped.cfg.camera`` (visnav), ``.camera`` or ``.camera_config``."""
    base = env.unwrapped
    candidates = [getattr(getattr(base, "cfg", None), "camera", None)]
    candidates += [getattr(base, name, None) for name in ("camera", "camera_config")]
    return next((cam for cam in candidates if isinstance(cam, CameraConfig)), None)


class PerceptionWrapper(gym.ObservationWrapper):
    """Preprocesses every observation (float32 rgb/depth in [0, 1]) and adds optional keys.

    Options:
        * ``flow=True`` (or a :class:`FlowConfig`): a ``flow`` key with the DIS motion features;
        * ``history=K``: ``rgb_history`` (3K,H,W) and ``depth_history`` (K,H,W), oldest first.

    The camera model for undistortion is taken from ``env.unwrapped.camera`` when the env has
    one (``env.unwrapped.cfg.camera``), unless passed explicitly.
    """

    def __init__(
        self,
        env: gym.Env,
        preprocess: PreprocessConfig | None = None,
        camera: CameraConfig | None = None,
        flow: bool | FlowConfig = False,
        history: int = 0,
    ) -> None:
        """Args:
        env: an env with the visnav Dict observation (``rgb``, ``depth``, ``state``).
        preprocess: preprocessing switches.
        camera: camera model; defaults to the env's own.
        flow: add the flow feature key (``True`` = default :class:`FlowConfig`).
        history: frame-history length K (0 = off).
        """
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Dict):
            raise TypeError("PerceptionWrapper needs a Dict observation space with rgb and depth")
        flow_config = FlowConfig() if flow is True else (flow or None)
        self.pipeline = PerceptionPipeline(preprocess, camera or find_camera(env), flow_config, history)
        self.observation_space = self.pipeline.observation_space(env.observation_space)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Resets the env and the pipeline's per-episode state."""
        self.pipeline.reset()
        return super().reset(seed=seed, options=options)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """Applies the pipeline to one observation."""
        return self.pipeline(observation)
