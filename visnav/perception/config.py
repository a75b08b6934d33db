"""Typed configuration of the perception front-end's preprocessing (the optical flow's is
:class:`visnav.envs.optical_flow.FlowConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class PreprocessConfig:
    """Switches and parameters of :class:`visnav.perception.Preprocessor`.

    Every step can be turned off on its own so that ablations (and policies trained without a step)
    stay reproducible; the same config object is used in training and at deployment.

    Attributes:
        undistort: remove the camera's radial lens distortion (no-op for a pinhole camera).
        median_denoise: median-filter the RGB frame (removes salt-and-pepper impulses).
        median_ksize: aperture of the RGB median filter (odd, 3 or 5).
        clahe: contrast-limited adaptive histogram equalisation on the L channel of CIE-Lab.
        clahe_clip_limit: CLAHE clip limit (higher = stronger enhancement, more noise).
        clahe_tile_px: approximate CLAHE tile size in pixels; the tile grid is derived from the
            resolution so that 64×64 and 160×120 frames get comparable local contrast.
        depth_fill: replace invalid depth pixels (value ``depth_invalid_value``) from valid
            neighbours.
        depth_fill_method: ``"inpaint"`` (OpenCV Telea inpainting) or ``"nearest"`` (value of the
            nearest valid pixel, exact, via a distance transform).
        depth_invalid_value: the uint8 depth code that means "no return"; 0 encodes 0 m, which a
            forward camera cannot observe, so the simulator's dropouts use it.
        depth_filter: ``"median"`` (robust to speckle), ``"bilateral"`` (edge-preserving, for the
            distance-proportional Gaussian noise) or ``"none"``.
        depth_median_ksize: aperture of the depth median filter.
        bilateral_sigma_color: bilateral range sigma in uint8 depth codes.
        bilateral_sigma_space: bilateral spatial sigma in pixels.
    """

    undistort: bool = True
    median_denoise: bool = True
    median_ksize: int = 3
    clahe: bool = True
    clahe_clip_limit: float = 3.0
    clahe_tile_px: int = 16
    depth_fill: bool = True
    depth_fill_method: Literal["inpaint", "nearest"] = "nearest"
    depth_invalid_value: int = 0
    depth_filter: Literal["median", "bilateral", "none"] = "median"
    depth_median_ksize: int = 3
    bilateral_sigma_color: float = 12.0
    bilateral_sigma_space: float = 2.0

    def __post_init__(self) -> None:
        for name in ("median_ksize", "depth_median_ksize"):
            k = getattr(self, name)
            if k < 3 or k % 2 == 0:
                raise ValueError(f"{name}={k} must be an odd integer >= 3")
        if self.depth_fill_method not in ("inpaint", "nearest"):
            raise ValueError(f"unknown depth_fill_method {self.depth_fill_method!r}")
        if self.depth_filter not in ("median", "bilateral", "none"):
            raise ValueError(f"unknown depth_filter {self.depth_filter!r}")
        if self.clahe_clip_limit <= 0 or self.clahe_tile_px < 4:
            raise ValueError("clahe_clip_limit must be > 0 and clahe_tile_px >= 4")
