"""Frame history: the last K preprocessed frames stacked along the channel axis."""

from __future__ import annotations

from collections import deque

import numpy as np


class FrameHistory:
    """Keeps the last ``k`` frames of one stream and stacks them oldest → newest.

    After :meth:`reset` the buffer is filled with copies of the first frame, so the stacked array
    always has the full ``k × C`` channels (a policy never sees a shape change at episode start).
    """

    def __init__(self, k: int) -> None:
        """Args:
        k: number of frames kept (>= 1).
        """
        if k < 1:
            raise ValueError(f"history length k={k} must be >= 1")
        self.k = k
        self._frames: deque[np.ndarray] = deque(maxlen=k)

    def reset(self) -> None:
        """Empties the buffer (call at episode start)."""
        self._frames.clear()

    def push(self, frame: np.ndarray) -> np.ndarray:
        """Adds a (C, H, W) frame and returns the (k·C, H, W) stack."""
        if not self._frames:
            self._frames.extend([frame] * self.k)
        else:
            self._frames.append(frame)
        return np.concatenate(list(self._frames), axis=0)
