"""The optional ``flow`` observation: optical-flow motion features of the sensed colour stream.

The perception front-end's obstacle-motion trend features (:class:`visnav.envs.optical_flow.FlowFeatureExtractor`:
OpenCV's DIS optical flow between consecutive frames, pooled per cell of a 3×3 image grid into the mean
flow, its divergence and the inverse time-to-contact), one extractor per instance. One frame shows where
things are, not where they go; these features hand a policy the motion between consecutive frames as a
short vector.

The flow is computed on the colour frames exactly as the policy receives them (after rain and sensor
noise), so a robot computes the same from its camera; the first frame of an episode has no
predecessor and gives zeros. Each feature is divided by :data:`FLOW_FEATURE_SCALE`, about its standard
deviation while driving the training split, so that the policy's vector input is of unit scale like the
standardised ``state``, and clipped to ``±STATE_CLIP``. Off by default; ask for it with
``observation_keys=(..., "flow")``.
"""

from __future__ import annotations

import numpy as np

from visnav.envs.config import EnvConfig
from visnav.envs.optical_flow import FlowConfig, FlowFeatureExtractor
from visnav.sim.kernels import STATE_CLIP

#: the observation key of the motion features (in the env and in the perception pipeline)
FLOW_KEY = "flow"

#: per region: mean flow x, y (image widths / s), divergence, inverse time-to-contact (1 / s); the standard
#: deviations of 3 episodes of random driving on the training split (0.21, 0.10, 0.61, 0.43), rounded
FLOW_FEATURE_SCALE = np.array([0.2, 0.1, 0.6, 0.4], dtype=np.float32)


def flow_config_for(cfg: EnvConfig) -> FlowConfig:
    """The flow features of an env: the perception default grid at the robot's decision rate."""
    return FlowConfig(fps=cfg.robot.decision_hz)


class FlowFeatures:
    """One flow-feature extractor per instance of ``n`` that step together.

    Args:
        n: number of instances.
        config: grid, frame rate and DIS preset of every extractor.
    """

    def __init__(self, n: int, config: FlowConfig) -> None:
        self.config = config
        self._extractors = [FlowFeatureExtractor(config) for _ in range(n)]

    @property
    def dim(self) -> int:
        """Length of one instance's feature vector."""
        return self.config.feature_dim

    @classmethod
    def for_config(cls, cfg: EnvConfig, n: int) -> FlowFeatures | None:
        """The extractors an env with ``cfg`` and ``n`` instances needs (``None`` without the ``flow`` key)."""
        if FLOW_KEY not in cfg.observation_keys:
            return None
        return cls(n, flow_config_for(cfg))

    def start(self, indices: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        """New episodes of ``indices`` begin with frames ``rgb`` (k, 3, H, W); returns their features (zeros)."""
        for index, frame in zip(indices, rgb, strict=True):
            extractor = self._extractors[int(index)]
            extractor.reset()
            extractor(frame)
        return np.zeros((len(indices), self.dim), dtype=np.float32)

    def _scaled(self, features: np.ndarray) -> np.ndarray:
        regions = features.reshape(-1, self.config.FEATURES_PER_REGION) / FLOW_FEATURE_SCALE
        return np.clip(regions, -STATE_CLIP, STATE_CLIP).reshape(features.shape)

    def push(self, rgb: np.ndarray) -> np.ndarray:
        """Every instance sensed ``rgb`` (n, 3, H, W); returns the (n, dim) motion features since its last frame."""
        pairs = zip(self._extractors, rgb, strict=True)
        return np.stack([self._scaled(extractor(frame)) for extractor, frame in pairs])
