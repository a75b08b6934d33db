"""Preprocessing + optical-flow features + frame history as one stateful per-stream pipeline."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from visnav.envs.flow_features import FLOW_KEY
from visnav.envs.optical_flow import FlowConfig, FlowFeatureExtractor
from visnav.perception.config import PreprocessConfig
from visnav.perception.history import FrameHistory
from visnav.perception.preprocess import Preprocessor, rgb_to_unit_chw
from visnav.sim.camera import CameraConfig

#: extra observation keys the pipeline can add (besides :data:`~visnav.envs.flow_features.FLOW_KEY`)
RGB_HISTORY_KEY = "rgb_history"
DEPTH_HISTORY_KEY = "depth_history"


class PerceptionPipeline:
    """Everything between the raw camera observation and the policy's input tensors.

    The training wrapper (:class:`visnav.perception.PerceptionWrapper`) and the deployed agent use
    this same object, so a policy sees identical inputs in both places. It holds per-stream state
    (previous frame, history), hence :meth:`reset` at every episode start.
    """

    def __init__(
        self,
        preprocess: PreprocessConfig | None = None,
        camera: CameraConfig | None = None,
        flow: FlowConfig | None = None,
        history: int = 0,
    ) -> None:
        """Args:
        preprocess: preprocessing switches (all on by default).
        camera: camera model for undistortion (``None`` = no undistortion).
        flow: add a ``flow`` key with :class:`FlowFeatureExtractor` features when given.
        history: add ``rgb_history`` (3K,H,W) and ``depth_history`` (K,H,W) keys when K >= 1.
        """
        self.preprocessor = Preprocessor(preprocess, camera)
        self.flow = FlowFeatureExtractor(flow) if flow is not None else None
        self.rgb_history = FrameHistory(history) if history > 0 else None
        self.depth_history = FrameHistory(history) if history > 0 else None
        self.history = history

    def reset(self) -> None:
        """Clears the flow and history state (call at episode start)."""
        if self.flow is not None:
            self.flow.reset()
        if self.rgb_history is not None:
            self.rgb_history.reset()
            self.depth_history.reset()

    def __call__(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """Processes one raw observation (updating the stream state)."""
        out = dict(obs)
        enhanced = self.preprocessor.enhance_rgb(obs["rgb"])
        out["rgb"] = rgb_to_unit_chw(enhanced)
        out["depth"] = self.preprocessor.process_depth(obs["depth"])
        if self.flow is not None:
            out[FLOW_KEY] = self.flow(enhanced)
        if self.rgb_history is not None:
            out[RGB_HISTORY_KEY] = self.rgb_history.push(out["rgb"])
            out[DEPTH_HISTORY_KEY] = self.depth_history.push(out["depth"])
        return out

    def observation_space(self, raw: spaces.Dict) -> spaces.Dict:
        """The space of the processed observation, given the raw env's Dict space."""
        rgb_shape = raw["rgb"].shape
        depth_shape = raw["depth"].shape
        unit = dict(low=0.0, high=1.0, dtype=np.float32)
        entries: dict[str, spaces.Space] = {}
        for key, space in raw.spaces.items():
            if key == "rgb":
                entries[key] = spaces.Box(shape=rgb_shape, **unit)
            elif key == "depth":
                entries[key] = spaces.Box(shape=depth_shape, **unit)
            else:
                entries[key] = space
        if self.flow is not None:
            if FLOW_KEY in raw.spaces:
                raise ValueError(f"the env already has a {FLOW_KEY!r} key (observation_keys); "
                                 "drop it or the pipeline's flow")
            clip = self.flow.config.clip
            entries[FLOW_KEY] = spaces.Box(-clip, clip, shape=(self.flow.feature_dim,), dtype=np.float32)
        if self.history > 0:
            k = self.history
            entries[RGB_HISTORY_KEY] = spaces.Box(shape=(k * rgb_shape[0], *rgb_shape[1:]), **unit)
            entries[DEPTH_HISTORY_KEY] = spaces.Box(shape=(k * depth_shape[0], *depth_shape[1:]), **unit)
        return spaces.Dict(entries)
