"""Vector-env version of the perception wrapper: one pipeline (flow/history state) per instance."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from visnav.envs.optical_flow import FlowConfig
from visnav.perception.config import PreprocessConfig
from visnav.perception.pipeline import PerceptionPipeline
from visnav.perception.wrapper import find_camera
from visnav.sim.camera import CameraConfig


class PerceptionVectorWrapper(VectorWrapper):
    """Applies :class:`PerceptionPipeline` to every instance of a Gymnasium ``VectorEnv``.

    Per-instance flow and history state restarts with each instance's episode, following the env's
    autoreset mode: with ``SAME_STEP`` (visnav's native vector env) the pipeline first processes
    ``info["final_obs"]`` (so learners bootstrap on a preprocessed final observation), then resets
    and processes the returned first observation of the next episode; with ``NEXT_STEP`` it resets
    on the step after the episode ended; with ``DISABLED`` on ``reset(options={"reset_mask": m})``.
    """

    def __init__(
        self,
        env: VectorEnv,
        preprocess: PreprocessConfig | None = None,
        camera: CameraConfig | None = None,
        flow: bool | FlowConfig = False,
        history: int = 0,
    ) -> None:
        """Args: as :class:`visnav.perception.PerceptionWrapper`, for a vector env."""
        super().__init__(env)
        flow_config = FlowConfig() if flow is True else (flow or None)
        camera = camera or find_camera(env)
        self.pipelines = [PerceptionPipeline(preprocess, camera, flow_config, history) for _ in range(env.num_envs)]
        self.single_observation_space = self.pipelines[0].observation_space(env.single_observation_space)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)
        self._mode = AutoresetMode(env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP))
        self._reset_next = np.zeros(env.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Resets the env and the pipelines of the instances that were reset."""
        obs, info = self.env.reset(seed=seed, options=options)
        mask = (options or {}).get("reset_mask")
        for i, pipeline in enumerate(self.pipelines):
            if mask is None or mask[i]:
                pipeline.reset()
                self._reset_next[i] = False
        return self._process(obs), info

    def step(self, actions):
        """Steps the env and preprocesses every instance's observation."""
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        done = np.logical_or(terminated, truncated)
        if self._mode == AutoresetMode.NEXT_STEP:
            for i in np.flatnonzero(self._reset_next):
                self.pipelines[i].reset()
            self._reset_next = done.copy()
        elif self._mode == AutoresetMode.SAME_STEP:
            if "final_obs" in info:
                info = dict(info)
                final = info["final_obs"].copy()
                for i in np.flatnonzero(info["_final_obs"]):
                    final[i] = self.pipelines[i](final[i])
                info["final_obs"] = final
            for i in np.flatnonzero(done):
                self.pipelines[i].reset()
        return self._process(obs), rewards, terminated, truncated, info

    def _process(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        per_env = [pipeline({k: v[i] for k, v in obs.items()}) for i, pipeline in enumerate(self.pipelines)]
        return {k: np.stack([o[k] for o in per_env]) for k in self.single_observation_space.spaces}
