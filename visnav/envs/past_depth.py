"""The optional ``past_depth`` observation: the depth frame the robot saw a few decisions ago.

One depth frame tells a policy where things are, not where they are going: a pedestrian about to
step onto the road and one standing still on the pavement look the same, and so do a vehicle
that waits and one that comes on. The classical planner sees the agents' velocities; a policy
from pixels needs at least two frames. ``past_depth`` is the sensed depth (after weather and
noise, exactly as ``depth`` was then) from ``past_depth_lag`` decisions earlier — at 15 Hz the
default lag of 3 is 0.2 s, over which a walking pedestrian moves about 0.3 m, a few depth codes
at 20 m range; one decision (0.1 m) would be below the depth quantisation. At an episode's start
it is the first frame (no motion seen yet). The image encoder stacks it after ``rgb`` and
``depth`` (a fifth channel), so the convolution can form the temporal difference itself; this is
the frame-stacking of pixel-based RL (DQN's four frames), cut to the one stream that carries
motion in metres. Off by default (SPEC §2); ask for it with ``observation_keys=(..., "past_depth")``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from visnav.envs.config import EnvConfig

PAST_DEPTH_KEY = "past_depth"


class PastDepth:
    """A ring of the last ``lag`` depth frames of ``n`` instances that step together.

    Args:
        n: number of instances.
        lag: how many decisions back the returned frame is (>= 1).
        shape: shape of one depth frame, ``(1, H, W)``.
    """

    def __init__(self, n: int, lag: int, shape: tuple[int, ...]) -> None:
        if lag < 1:
            raise ValueError(f"past_depth_lag={lag} must be >= 1")
        self.lag = lag
        self._frames = np.zeros((n, lag, *shape), dtype=np.uint8)
        self._cursor = 0

    @classmethod
    def for_config(cls, cfg: EnvConfig, n: int) -> PastDepth | None:
        """The ring an env with :class:`~visnav.envs.config.EnvConfig` ``cfg`` and ``n`` instances needs
        (``None`` without the ``past_depth`` key)."""
        if PAST_DEPTH_KEY not in cfg.observation_keys:
            return None
        return cls(n, cfg.past_depth_lag, (1, cfg.camera.height, cfg.camera.width))

    def start(self, indices: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """New episodes of ``indices`` begin with frames ``depth``; returns their past depth (the same frames)."""
        self._frames[indices] = depth[:, None]
        return depth.copy()

    def push(self, depth: np.ndarray) -> np.ndarray:
        """Every instance sensed ``depth`` (n, 1, H, W); returns the frames of ``lag`` decisions ago."""
        # the slot under the cursor was written exactly ``lag`` pushes ago (or at the episode start)
        past = self._frames[:, self._cursor].copy()
        self._frames[:, self._cursor] = depth
        self._cursor = (self._cursor + 1) % self.lag
        return past
