"""The composable preprocessing transform, identical in training and on the robot."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from visnav.perception.config import PreprocessConfig
from visnav.perception.image_ops import (
    Undistorter,
    clahe_lightness,
    clahe_tile_grid,
    fill_invalid_inpaint,
    fill_invalid_nearest,
    filter_depth,
    median_denoise,
)
from visnav.sim.camera import CameraConfig


class Preprocessor:
    """Turns one raw visnav observation into the network's float inputs.

    Order of the RGB steps, and why: median denoising first (impulses are a sensor effect on the
    distorted frame, and interpolation during undistortion would smear them into blobs), then
    undistortion, then CLAHE (equalising after the geometry is fixed), then scaling to [0, 1].
    Depth: undistortion (nearest) → invalid-value filling → noise filtering → [0, 1].

    Example:
        >>> pre = Preprocessor(PreprocessConfig(), CameraConfig(k1=-0.2))
        >>> out = pre(obs)  # obs["rgb"] uint8 (3,H,W) -> out["rgb"] float32 (3,H,W) in [0, 1]
    """

    def __init__(self, config: PreprocessConfig | None = None, camera: CameraConfig | None = None) -> None:
        """Creates the transform.

        Args:
            config: which steps run; defaults to all of them.
            camera: the camera model; needed only for undistortion. ``None`` (or a pinhole camera)
                disables undistortion.
        """
        self.config = config or PreprocessConfig()
        self.camera = camera
        use_undistort = self.config.undistort and camera is not None and camera.distorted
        self._undistorter = Undistorter(camera) if use_undistort else None
        self._clahe: cv2.CLAHE | None = None
        self._clahe_shape: tuple[int, int] | None = None

    def _clahe_for(self, width: int, height: int) -> cv2.CLAHE:
        # The CLAHE object is cached per resolution: creating it costs more than applying it.
        if self._clahe is None or self._clahe_shape != (width, height):
            grid = clahe_tile_grid(width, height, self.config.clahe_tile_px)
            self._clahe = cv2.createCLAHE(clipLimit=self.config.clahe_clip_limit, tileGridSize=grid)
            self._clahe_shape = (width, height)
        return self._clahe

    def _check_resolution(self, height: int, width: int) -> None:
        if self._undistorter is not None and (width, height) != (self.camera.width, self.camera.height):
            raise ValueError(
                f"frame is {width}x{height} but the camera model is {self.camera.width}x{self.camera.height}"
            )

    def enhance_rgb(self, rgb_chw: np.ndarray) -> np.ndarray:
        """Runs the RGB steps and returns the enhanced frame as HWC uint8.

        Args:
            rgb_chw: (3, H, W) uint8 frame as the environment emits it.

        Returns:
            (H, W, 3) uint8 frame (also the input of the optical-flow features).
        """
        cfg = self.config
        _, height, width = rgb_chw.shape
        self._check_resolution(height, width)
        image = np.ascontiguousarray(np.transpose(rgb_chw, (1, 2, 0)))
        if cfg.median_denoise:
            image = median_denoise(image, cfg.median_ksize)
        if self._undistorter is not None:
            image = self._undistorter.rgb(image)
        if cfg.clahe:
            image = clahe_lightness(image, self._clahe_for(width, height))
        return image

    def process_depth(self, depth_chw: np.ndarray) -> np.ndarray:
        """Runs the depth steps.

        Args:
            depth_chw: (1, H, W) uint8 depth codes.

        Returns:
            (1, H, W) float32 depth in [0, 1] (1 = at or beyond the camera range).
        """
        cfg = self.config
        depth = np.ascontiguousarray(depth_chw[0])
        self._check_resolution(*depth.shape)
        if self._undistorter is not None:
            depth = self._undistorter.depth(depth, cfg.depth_invalid_value)
        if cfg.depth_fill:
            if cfg.depth_fill_method == "nearest":
                depth = fill_invalid_nearest(depth, cfg.depth_invalid_value)
            else:
                depth = fill_invalid_inpaint(depth, cfg.depth_invalid_value)
        depth = filter_depth(
            depth,
            cfg.depth_filter,
            cfg.depth_median_ksize,
            cfg.bilateral_sigma_color,
            cfg.bilateral_sigma_space,
        )
        return (depth.astype(np.float32) * (1.0 / 255.0))[None]

    def __call__(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """Preprocesses one observation.

        Args:
            obs: a visnav observation with ``rgb`` uint8 (3,H,W), ``depth`` uint8 (1,H,W) and
                ``state`` float32 (8,); other keys pass through unchanged.

        Returns:
            A new dict with float32 ``rgb`` (3,H,W) and ``depth`` (1,H,W) in [0, 1].
        """
        out = dict(obs)
        out["rgb"] = rgb_to_unit_chw(self.enhance_rgb(obs["rgb"]))
        out["depth"] = self.process_depth(obs["depth"])
        return out

    def batch(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """Preprocesses a batched observation (leading batch dimension), frame by frame."""
        out = dict(obs)
        out["rgb"] = np.stack([rgb_to_unit_chw(self.enhance_rgb(f)) for f in obs["rgb"]])
        out["depth"] = np.stack([self.process_depth(f) for f in obs["depth"]])
        return out


def rgb_to_unit_chw(image_hwc: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 → (3, H, W) float32 in [0, 1]."""
    chw = np.ascontiguousarray(np.transpose(image_hwc, (2, 0, 1)), dtype=np.float32)
    return chw * np.float32(1.0 / 255.0)
