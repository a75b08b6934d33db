"""Robot-side agent: raw observation → perception pipeline → ONNX Runtime policy → action."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from visnav.deploy.ort_policy import OnnxPolicy
from visnav.envs.decision import DecisionRule
from visnav.perception.pipeline import PerceptionPipeline


class OnnxAgent:
    """Acts on raw env observations with an exported policy (no torch needed).

    The pipeline must be configured as in training (same preprocessing, flow and history
    options), since the ONNX graph only sees its output.

    Example:
        >>> agent = OnnxAgent("policy.onnx", PerceptionPipeline(camera=env.unwrapped.cfg.camera))
        >>> agent.reset()
        >>> action = agent.act(raw_obs)
    """

    def __init__(self, onnx_path: str | Path, pipeline: PerceptionPipeline, intra_op_threads: int = 1,
                 decision: DecisionRule | None = None) -> None:
        """Args:
        onnx_path: the exported policy.
        pipeline: the perception pipeline the policy was trained behind.
        intra_op_threads: ONNX Runtime threads.
        decision: how the action distribution becomes the command (arg-max by default); with
            ``interpolation`` :meth:`act` returns the interpolation action mode's score vector and the
            robot (or env) must run that mode (``decision.env_kwargs()``), which does the blending and smoothing.
        """
        self.policy = OnnxPolicy(onnx_path, intra_op_threads)
        self.pipeline = pipeline
        self.decision = decision or DecisionRule()

    def reset(self) -> None:
        """Call at episode start: clears flow and history state."""
        self.pipeline.reset()

    def act(self, obs: Mapping[str, Any], deterministic: bool = True,
            rng: np.random.Generator | None = None) -> int | np.ndarray:
        """The command for one raw observation: by the decision rule, or an action sampled from the softmax."""
        logits, _ = self.policy(self.pipeline(obs))
        logits = logits[0].astype(np.float64)
        if deterministic:
            return self.decision.command(logits)
        probs = np.exp(logits - logits.max())
        probs /= probs.sum()
        return int((rng or np.random.default_rng()).choice(len(probs), p=probs))
