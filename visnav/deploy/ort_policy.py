"""ONNX Runtime inference of an exported policy."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import onnxruntime as ort


def make_session(path: str | Path, intra_op_threads: int = 1) -> ort.InferenceSession:
    """A CPU ONNX Runtime session with full graph optimisation.

    Args:
        path: the ``.onnx`` file.
        intra_op_threads: threads per operator; 1 is the embedded-deployment setting (and avoids
            thread-pool wake-up latency, which dominates at batch 1 for small models).
    """
    options = ort.SessionOptions()
    options.intra_op_num_threads = intra_op_threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])


class OnnxPolicy:
    """Runs an exported policy on preprocessed observations.

    Example:
        >>> policy = OnnxPolicy("policy.onnx")
        >>> logits, value = policy(obs)          # obs: dict of float32 arrays, batched or not
        >>> action = policy.act(obs)             # greedy action(s)
    """

    def __init__(self, path: str | Path, intra_op_threads: int = 1) -> None:
        """Args:
        path: the ``.onnx`` file written by :func:`visnav.deploy.export_onnx`.
        intra_op_threads: ONNX Runtime intra-op threads.
        """
        self.session = make_session(path, intra_op_threads)
        self.input_names = [i.name for i in self.session.get_inputs()]
        self._ranks = {i.name: len(i.shape) for i in self.session.get_inputs()}
        self.output_names = [o.name for o in self.session.get_outputs()]

    def __call__(self, obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Logits and value for one observation (unbatched → batch of 1) or a batch.

        Returns:
            ``(logits (B, n), value (B,))`` as float32 arrays.
        """
        feed = {}
        for name in self.input_names:
            x = np.asarray(obs[name], dtype=np.float32)
            if x.ndim == self._ranks[name] - 1:
                x = x[None]
            feed[name] = x
        logits, value = self.session.run(self.output_names, feed)
        return logits, value

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Greedy actions (B,) (argmax of the logits)."""
        logits, _ = self(obs)
        return logits.argmax(axis=-1)
