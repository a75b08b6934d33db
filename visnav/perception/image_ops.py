"""Single-frame OpenCV operations used by the preprocessing pipeline.

All functions work on HWC (or HW) numpy arrays, the layout OpenCV expects; the channel-first
conversion happens once in :mod:`visnav.perception.preprocess`.
"""

from __future__ import annotations

import cv2
import numpy as np

from visnav.sim.camera import CameraConfig


class Undistorter:
    """Removes the camera's radial distortion with remap tables computed once.

    ``cv2.undistort`` recomputes its maps on every call; caching them makes undistortion a single
    ``cv2.remap`` (a few microseconds at 64×64). The output keeps the camera's own intrinsics, so
    the undistorted image is the ideal pinhole view the simulator rendered before distorting.
    """

    def __init__(self, camera: CameraConfig) -> None:
        """Builds the remap tables for ``camera``.

        Args:
            camera: the camera whose ``camera_matrix()`` and ``dist_coeffs()`` describe the lens.
        """
        self.camera = camera
        k = camera.camera_matrix()
        self.map_x, self.map_y = cv2.initUndistortRectifyMap(
            k, camera.dist_coeffs(), None, k, (camera.width, camera.height), cv2.CV_32FC1
        )

    def rgb(self, image: np.ndarray) -> np.ndarray:
        """Undistorts an RGB (or grey) uint8 image with bilinear interpolation.

        Pixels that fall outside the distorted frame (corners of a barrel lens) replicate the
        border instead of turning black, so CLAHE and the encoder see no artificial edges.
        """
        return cv2.remap(image, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def depth(self, depth: np.ndarray, invalid_value: int) -> np.ndarray:
        """Undistorts a uint8 depth image with nearest-neighbour sampling.

        Bilinear interpolation would invent depths between a foreground edge and the background;
        nearest keeps every value a real measurement. Outside pixels become ``invalid_value`` so
        the filling step treats them like any other missing return.
        """
        return cv2.remap(
            depth,
            self.map_x,
            self.map_y,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=int(invalid_value),
        )


def median_denoise(image: np.ndarray, ksize: int = 3) -> np.ndarray:
    """Median filter: replaces salt-and-pepper impulses by the local median."""
    return cv2.medianBlur(np.ascontiguousarray(image), ksize)


def clahe_tile_grid(width: int, height: int, tile_px: int) -> tuple[int, int]:
    """CLAHE tile grid ``(cols, rows)`` giving tiles of about ``tile_px`` pixels."""
    return max(1, round(width / tile_px)), max(1, round(height / tile_px))


def clahe_lightness(image_rgb: np.ndarray, clahe: cv2.CLAHE) -> np.ndarray:
    """Equalises the lightness of an RGB uint8 image, leaving its chroma untouched.

    Working on L of CIE-Lab (rather than on each RGB channel) brightens a night or tunnel frame
    without shifting the colours of lane markings and cones.
    """
    lab = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2LAB)
    lab[..., 0] = clahe.apply(np.ascontiguousarray(lab[..., 0]))
    return cv2.cvtColor(lab, cv2.COLOR_LAB2RGB)


def fill_invalid_nearest(depth: np.ndarray, invalid_value: int) -> np.ndarray:
    """Replaces every invalid pixel of a uint8 depth map by the value of its nearest valid pixel.

    Uses the label output of OpenCV's distance transform: with ``DIST_LABEL_PIXEL`` each valid
    pixel gets its own label (in raster order) and every pixel receives the label of the nearest
    valid one, so the fill is a single table look-up.
    """
    invalid = depth == invalid_value
    if not invalid.any():
        return depth
    if invalid.all():
        return depth.copy()
    _, labels = cv2.distanceTransformWithLabels(
        invalid.astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    valid_values = depth[~invalid]
    return valid_values[labels - 1].astype(depth.dtype)


def fill_invalid_inpaint(depth: np.ndarray, invalid_value: int, radius: float = 3.0) -> np.ndarray:
    """Fills invalid uint8 depth pixels with OpenCV's Telea inpainting (smooth fill)."""
    mask = (depth == invalid_value).astype(np.uint8)
    if not mask.any() or mask.all():
        return depth
    return cv2.inpaint(depth, mask, radius, cv2.INPAINT_TELEA)


def filter_depth(
    depth: np.ndarray, method: str, median_ksize: int, sigma_color: float, sigma_space: float
) -> np.ndarray:
    """Noise filtering of a filled uint8 depth map.

    Args:
        depth: (H, W) uint8 depth codes.
        method: ``"median"``, ``"bilateral"`` or ``"none"``.
        median_ksize: median aperture.
        sigma_color: bilateral range sigma (depth codes).
        sigma_space: bilateral spatial sigma (pixels).

    Returns:
        The filtered (H, W) uint8 depth map.
    """
    if method == "median":
        return cv2.medianBlur(depth, median_ksize)
    if method == "bilateral":
        return cv2.bilateralFilter(depth, -1, sigma_color, sigma_space)
    return depth
