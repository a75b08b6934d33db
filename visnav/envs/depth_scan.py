"""The optional ``scan`` observation: a virtual laser scan computed from the depth image.

A convolutional encoder has to find, in a 64×64 perspective depth image, how far the nearest obstacle is
in each direction: the one quantity a swerve decision turns on, and one it loses in its pooling. A robot
with a depth camera usually computes it directly instead — ROS's ``depthimage_to_laserscan`` turns a depth
image into a planar scan for the navigation stack. ``scan`` does the same: for every image column it
back-projects the pixels through the camera model (:class:`~visnav.sim.camera.CameraConfig`, lens
distortion included), keeps those whose point lies between ``SCAN_MIN_HEIGHT_M`` and ``SCAN_MAX_HEIGHT_M``
above the ground plane (the floor lies below that band, a tunnel's ceiling above it), and reports the
ground-plane range of the nearest one divided by the depth range (1 = nothing within range). It is a
function of the sensed depth frame alone (after weather and noise, so rain streaks and noise show up in it
as they would on a robot), not privileged state. Off by default (SPEC §2); ask for it with
``observation_keys=(..., "scan")``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from visnav.sim.camera import CameraConfig

if TYPE_CHECKING:
    from visnav.envs.config import EnvConfig

SCAN_KEY = "scan"
#: points lower than this above the ground are floor (depth quantisation moves a floor point by < 0.04 m)
SCAN_MIN_HEIGHT_M = 0.1
#: points higher than this are above the robot (a tunnel's ceiling is at 2.4 m)
SCAN_MAX_HEIGHT_M = 1.5


class DepthScan:
    """Turns batches of uint8 depth frames of one camera into (n, W) float32 scans.

    Args:
        camera: the camera that took the frames (resolution, field of view, mounting height, range,
            distortion).
    """

    def __init__(self, camera: CameraConfig) -> None:
        self.camera = camera
        if camera.distorted:  # the pinhole coordinate each pixel shows
            u, v = camera.distortion_maps()
        else:
            v, u = np.mgrid[0:camera.height, 0:camera.width]
        x, y = camera.pixel_rays(u, v)  # right and down, per unit forward distance
        norm = np.sqrt(1.0 + x**2 + y**2)
        # a pixel's depth code k is the Euclidean distance k/255·range; per code unit: the height below the
        # camera and the ground-plane range (forward distance · sqrt(1 + x²))
        metres = camera.depth_range / 255.0
        self._drop = (y * metres / norm).astype(np.float32)
        self._ground = (metres * np.sqrt(1.0 + x**2) / norm).astype(np.float32)

    @classmethod
    def for_config(cls, cfg: EnvConfig) -> DepthScan | None:
        """The scan an env with :class:`~visnav.envs.config.EnvConfig` ``cfg`` needs (``None`` without the
        ``scan`` key)."""
        return cls(cfg.camera) if SCAN_KEY in cfg.observation_keys else None

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        """(n, W) float32 scans in [0, 1] of (n, 1, H, W) uint8 depth frames."""
        if depth.ndim != 4 or depth.shape[1:] != (1, self.camera.height, self.camera.width):
            raise ValueError(f"depth frames must be (n, 1, {self.camera.height}, {self.camera.width}), "
                             f"got {depth.shape}")
        code = depth[:, 0].astype(np.float32)
        height = self.camera.mount_height - code * self._drop
        hit = (depth[:, 0] < 255) & (height > SCAN_MIN_HEIGHT_M) & (height < SCAN_MAX_HEIGHT_M)
        ground_range = np.where(hit, code * self._ground, np.inf).min(axis=1)
        return np.minimum(ground_range / self.camera.depth_range, 1.0).astype(np.float32)
