"""Optical flow (OpenCV DIS) between consecutive frames and the obstacle-motion features built on it.

The one implementation of the motion features: the env's ``flow`` observation key
(:mod:`visnav.envs.flow_features`) and the perception front-end (:mod:`visnav.perception`) both use
:class:`FlowFeatureExtractor`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np


@dataclass(frozen=True)
class FlowConfig:
    """Optical-flow motion features (OpenCV DIS) computed between consecutive frames.

    Attributes:
        grid_rows: rows of the region grid the features are pooled over.
        grid_cols: columns of the region grid (3 = left / centre / right).
        fps: frame rate of the stream; converts per-frame quantities to per-second ones.
        preset: DIS preset, ``"ultrafast"``, ``"fast"`` or ``"medium"``.
        finest_scale: finest pyramid level DIS refines to (0 = full resolution, 1 = half, ...).
            ``None`` = automatic: the level about 32 px wide (64 px → 1, 128/160 px → 2). OpenCV
            itself drops the presets' finest scale to 0 on small frames, which made 64×64 flow
            4× slower than 128×128 for no accuracy that the region features need.
        clip: features are clipped to ``[-clip, clip]`` so that a flow failure (e.g. a sudden
            tunnel brightness change) cannot produce unbounded inputs.
    """

    grid_rows: int = 3
    grid_cols: int = 3
    fps: float = 15.0
    preset: Literal["ultrafast", "fast", "medium"] = "fast"
    finest_scale: int | None = None
    clip: float = 10.0

    #: features per region: mean flow x, mean flow y, divergence, inverse time-to-contact.
    FEATURES_PER_REGION = 4

    def __post_init__(self) -> None:
        if self.grid_rows < 1 or self.grid_cols < 1:
            raise ValueError("grid_rows and grid_cols must be >= 1")
        if self.preset not in ("ultrafast", "fast", "medium"):
            raise ValueError(f"unknown DIS preset {self.preset!r}")
        if self.fps <= 0 or self.clip <= 0:
            raise ValueError("fps and clip must be positive")

    @property
    def feature_dim(self) -> int:
        """Length of the flow feature vector."""
        return self.grid_rows * self.grid_cols * self.FEATURES_PER_REGION


_DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


def to_gray(image: np.ndarray) -> np.ndarray:
    """An RGB frame (HWC uint8, CHW uint8 or CHW float in [0, 1]) as HW uint8 grey."""
    if image.ndim == 3 and image.shape[0] == 3 and image.shape[-1] != 3:
        image = np.transpose(image, (1, 2, 0))
    if image.dtype != np.uint8:
        image = np.clip(image * 255.0 + 0.5, 0, 255).astype(np.uint8)
    image = np.ascontiguousarray(image)
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


def auto_finest_scale(width: int, target_px: int = 32) -> int:
    """The pyramid level whose width is closest to ``target_px`` (never below full resolution)."""
    return max(0, round(math.log2(max(width, 1) / target_px)))


class DenseFlow:
    """Dense optical flow with OpenCV's DIS (Dense Inverse Search) method."""

    def __init__(self, preset: str = "fast", finest_scale: int | None = None) -> None:
        """Args:
        preset: ``"ultrafast"``, ``"fast"`` or ``"medium"`` (accuracy/speed trade-off).
        finest_scale: override of the finest pyramid level (0 = full resolution).
        """
        self._dis = cv2.DISOpticalFlow.create(_DIS_PRESETS[preset])
        if finest_scale is not None:
            self._dis.setFinestScale(finest_scale)

    def __call__(self, prev_gray: np.ndarray, next_gray: np.ndarray) -> np.ndarray:
        """Flow from ``prev_gray`` to ``next_gray``.

        Returns:
            (H, W, 2) float32 displacement in pixels per frame: ``next(p + flow(p)) ≈ prev(p)``.
        """
        return self._dis.calc(prev_gray, next_gray, None)


class FlowFeatureExtractor:
    """Stateful per-stream extractor of obstacle-motion trend features.

    For each cell of a ``grid_rows × grid_cols`` grid it reports, all in per-second units so the
    numbers do not depend on the resolution:

    * mean flow x and y, in image widths per second (lateral drift of what is in the cell: a
      pedestrian crossing, a vehicle changing lanes);
    * divergence ``∂u/∂x + ∂v/∂y`` in 1/s (local expansion: something in the cell is getting
      closer, whatever its position);
    * inverse time-to-contact in 1/s, from the radial flow about the image centre (for a
      forward-moving camera the focus of expansion): flow = r / TTC for a surface approached at
      constant speed, so ``mean(r·f / |r|²)`` estimates 1/TTC. Positive = approaching.

    The vector is laid out region-major (row by row, left to right), features in the order above.
    The first frame after :meth:`reset` has no predecessor and yields zeros.
    """

    def __init__(self, config: FlowConfig | None = None) -> None:
        """Args:
        config: grid, frame rate and DIS preset.
        """
        self.config = config or FlowConfig()
        self._flows: dict[int, DenseFlow] = {}
        self._prev: np.ndarray | None = None
        self._geometry: tuple[int, int] | None = None
        self.last_flow: np.ndarray | None = None

    def _dense_flow_for(self, width: int) -> DenseFlow:
        scale = self.config.finest_scale
        if scale is None:
            scale = auto_finest_scale(width)
        if scale not in self._flows:
            self._flows[scale] = DenseFlow(self.config.preset, scale)
        return self._flows[scale]

    @property
    def feature_dim(self) -> int:
        """Length of the returned feature vector."""
        return self.config.feature_dim

    def reset(self) -> None:
        """Forgets the previous frame (call at episode start)."""
        self._prev = None
        self.last_flow = None

    def _prepare_geometry(self, height: int, width: int) -> None:
        if self._geometry == (height, width):
            return
        rows, cols = self.config.grid_rows, self.config.grid_cols
        self._row_edges = np.linspace(0, height, rows + 1).round().astype(int)
        self._col_edges = np.linspace(0, width, cols + 1).round().astype(int)
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        rx, ry = u - (width - 1) / 2.0, v - (height - 1) / 2.0
        r2 = rx * rx + ry * ry
        # The centre pixels carry no radial information (r ≈ 0) and would divide by ~0.
        self._radial_weight = np.where(r2 >= 1.0, 1.0 / np.maximum(r2, 1.0), 0.0).astype(np.float32)
        self._rx, self._ry = rx, ry
        rows_px = np.diff(self._row_edges).astype(np.float32)
        cols_px = np.diff(self._col_edges).astype(np.float32)
        self._cell_counts = np.outer(rows_px, cols_px)
        has_radial = (self._radial_weight > 0).astype(np.float32)
        radial_counts = np.add.reduceat(np.add.reduceat(has_radial, self._row_edges[:-1], 0), self._col_edges[:-1], 1)
        # inverse TTC averages only over pixels that carry radial information
        self._radial_counts = np.maximum(radial_counts, 1.0)
        self._geometry = (height, width)

    def features_from_flow(self, flow: np.ndarray) -> np.ndarray:
        """Pools a dense flow field into the region features.

        Args:
            flow: (H, W, 2) flow in pixels per frame.

        Returns:
            (feature_dim,) float32 vector.
        """
        height, width = flow.shape[:2]
        self._prepare_geometry(height, width)
        fps = self.config.fps
        u, v = flow[..., 0], flow[..., 1]
        fields = np.empty((height, width, 4), dtype=np.float32)
        fields[..., 0] = u
        fields[..., 1] = v
        fields[..., 2] = np.gradient(u, axis=1) + np.gradient(v, axis=0)
        fields[..., 3] = (self._rx * u + self._ry * v) * self._radial_weight
        # Region sums of all four fields at once (reduceat over the grid edges), then means.
        sums = np.add.reduceat(np.add.reduceat(fields, self._row_edges[:-1], axis=0), self._col_edges[:-1], axis=1)
        out = sums / self._cell_counts[..., None]
        out[..., 0:2] *= fps / width
        out[..., 2] *= fps
        out[..., 3] *= fps * self._cell_counts / self._radial_counts
        clip = self.config.clip
        return np.clip(out.reshape(-1), -clip, clip).astype(np.float32)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """Consumes the next frame and returns the motion features since the previous one.

        Args:
            frame: RGB frame (HWC uint8, CHW uint8, or CHW float in [0, 1]) or a grey image.

        Returns:
            (feature_dim,) float32 features (zeros for the first frame of a stream).
        """
        gray = to_gray(frame)
        if self._prev is None or self._prev.shape != gray.shape:
            self._prev = gray
            self.last_flow = None
            return np.zeros(self.feature_dim, dtype=np.float32)
        flow = self._dense_flow_for(gray.shape[1])(self._prev, gray)
        self._prev = gray
        self.last_flow = flow
        return self.features_from_flow(flow)
