"""The robot's forward RGB-D pinhole camera: intrinsics, range and optional radial distortion."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visnav.config import ConfigError


@dataclass(frozen=True)
class CameraConfig:
    """Forward-looking RGB-D camera mounted on the robot.

    Pixel convention: pixel ``(u, v)`` has its centre at ``u + 0.5``; the principal point is the
    image centre ``(W/2, H/2)`` in those continuous coordinates, i.e. ``cx = W/2 - 0.5`` in
    OpenCV's integer-centre convention used by :meth:`camera_matrix`.

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        hfov_deg: horizontal field of view in degrees; square pixels (fx == fy).
        mount_height: camera height above the ground in metres.
        depth_range: maximum depth in metres; depth is stored as uint8 ``round(255·min(d, range)/range)``.
        k1: first radial distortion coefficient (OpenCV/Brown model); 0 means a pure pinhole.
        k2: second radial distortion coefficient.
    """

    width: int = 64
    height: int = 64
    hfov_deg: float = 90.0
    mount_height: float = 0.5
    depth_range: float = 20.0
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 1024 and 16 <= self.height <= 1024):
            raise ConfigError(f"camera resolution {self.width}x{self.height} outside 16..1024")
        if not (20.0 <= self.hfov_deg <= 150.0):
            raise ConfigError(f"hfov_deg={self.hfov_deg} outside 20..150")
        if self.depth_range <= 0 or self.mount_height <= 0:
            raise ConfigError("depth_range and mount_height must be positive")

    @property
    def focal(self) -> float:
        """Focal length in pixels (fx == fy)."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    def pixel_rays(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pinhole ray through pixel coordinates ``(u, v)`` (indices or any float pixel positions) as
        ``(x, y)``: metres right and down per metre of forward distance (the pixel convention above)."""
        f = self.focal
        return (np.asarray(u, dtype=np.float64) + 0.5 - self.width / 2.0) / f, \
            (np.asarray(v, dtype=np.float64) + 0.5 - self.height / 2.0) / f

    @property
    def distorted(self) -> bool:
        return self.k1 != 0.0 or self.k2 != 0.0

    def camera_matrix(self) -> np.ndarray:
        """3×3 intrinsic matrix K in OpenCV's convention (integer pixel centres)."""
        f = self.focal
        return np.array(
            [[f, 0.0, self.width / 2.0 - 0.5], [0.0, f, self.height / 2.0 - 0.5], [0.0, 0.0, 1.0]]
        )

    def dist_coeffs(self) -> np.ndarray:
        """OpenCV distortion vector ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    def distortion_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """For every pixel of the *distorted* image, the pinhole-image coordinate it shows.

        The simulator renders an ideal pinhole frame and resamples it through these maps, so the
        observation carries the lens distortion that :func:`cv2.undistort` with
        :meth:`camera_matrix` and :meth:`dist_coeffs` removes.

        Returns:
            ``(map_x, map_y)`` float32 arrays of shape (H, W).
        """
        import cv2

        k = self.camera_matrix()
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        # distorted pixel -> normalised undistorted ray -> pinhole pixel
        und = cv2.undistortPoints(pts, k, self.dist_coeffs(), P=k)
        und = und.reshape(self.height, self.width, 2).astype(np.float32)
        return und[..., 0], und[..., 1]
