"""Rain effects on the rendered RGB-D frame: streaks on the image, dropout and noise on depth.

Fog (Koschmieder), rain darkening, wet-road reflectance and the lighting model live in the
renderer (:mod:`visnav.sim.kernels`, :mod:`visnav.sim.conditions`); this module adds what a
per-pixel renderer does not: rain streaks in front of the camera and the degradation of the depth
channel by rain (weather degrades depth too, not only colour). See ``docs/weather.md``.

With ``r = precipitation / 100`` (CARLA's 0–100 scale):

* **Streaks** — about ``STREAK_DENSITY · r · H · W`` short slanted lines per frame (length
  6–14 % of the image height, one wind slant per frame, 0.15–0.45 px sideways per row), each
  blended toward white with opacity ``α ∈ [0.2, 0.5]`` scaled by the frame's brightness
  (``0.2 + 0.8 · min(1, mean/110)``: dim at night): ``v ← v + α · (255 − v)``, so a streak pixel
  is never darker than the clean one.
* **Depth dropout** — every valid depth pixel (code < 255) is set to 0 (*invalid return*) with
  probability ``r · (DROPOUT_NEAR + (DROPOUT_FAR − DROPOUT_NEAR) · z / z_max)``: 2 % near the
  camera to 25 % at the range in the heaviest rain, 0 without rain. Code 255 (no return) stays.
* **Depth noise** — the surviving pixels get extra Gaussian noise ``σ(z) = r · RAIN_DEPTH_SIGMA ·
  z / z_max`` (0.3 m at the range in the heaviest rain), on top of any sensor noise.

Randomness follows :mod:`visnav.sim.noise`: each call draws **one** 64-bit key from the caller's
generator and expands it with SplitMix64 inside the kernel, so the same generator state gives the
same bytes. Normal values are Irwin–Hall sums of four 12-bit uniforms, rescaled to unit variance
(bounded at ±3.46 σ).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from visnav.sim.conditions import WeatherParameters

__all__ = [
    "DROPOUT_FAR",
    "DROPOUT_NEAR",
    "RAIN_DEPTH_SIGMA",
    "STREAK_DENSITY",
    "apply_rain",
    "apply_weather",
]

STREAK_DENSITY = 0.007
"""Streaks per pixel at precipitation 100 (about 29 streaks on a 64×64 frame, 134 at 160×120)."""
DROPOUT_NEAR = 0.02
"""Depth dropout probability next to the camera at precipitation 100."""
DROPOUT_FAR = 0.25
"""Depth dropout probability at the camera range at precipitation 100."""
RAIN_DEPTH_SIGMA = 0.3
"""Extra depth noise σ in metres at the camera range at precipitation 100."""

_KERNEL = {"cache": True, "nogil": True, "error_model": "numpy"}
_GOLDEN_GAMMA = 0x9E3779B97F4A7C15
_UINT64_MASK = (1 << 64) - 1


@njit(**_KERNEL)
def _mix(key: np.uint64, counter: np.uint64) -> np.uint64:
    """SplitMix64 output number ``counter`` of the stream keyed by ``key``."""
    z = key + (counter + np.uint64(1)) * np.uint64(_GOLDEN_GAMMA)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(**_KERNEL)
def _u16(word: np.uint64, k: int) -> float:
    """The ``k``-th 16-bit field of ``word`` as a uniform in [0, 1)."""
    return float((word >> np.uint64(16 * k)) & np.uint64(0xFFFF)) * (1.0 / 65536.0)


@njit(**_KERNEL)
def _rain_kernel(rgb, depth, out_rgb, out_depth, n_ch, h, w, rain, key, streak_density, drop_near, drop_far,
                 rel_sigma):
    """``rgb`` (N, C·H·W), ``depth`` (N, H·W) uint8 → ``out_*`` (may alias the inputs)."""
    n = rgb.shape[0]
    hw = h * w
    sqrt3 = np.float32(1.7320508075688772)
    inv4096 = np.float32(1.0 / 4096.0)
    # dropout when a 16-bit uniform < 65536·p(code), p linear in the code (code 255 = no return: kept)
    drop_a = np.float32(rain * drop_near * 65536.0)
    drop_b = np.float32(rain * (drop_far - drop_near) / 255.0 * 65536.0)
    words = np.empty(hw, dtype=np.uint64)
    rel = np.float32(rel_sigma)
    for f in range(n):
        fkey = _mix(key, np.uint64(f))
        src = rgb[f]
        dst = out_rgb[f]
        total = np.int64(0)
        for i in range(src.shape[0]):
            v = src[i]
            dst[i] = v
            total += np.int64(v)
        mean = total / max(1, src.shape[0])
        light = 0.2 + 0.8 * min(1.0, mean / 110.0)
        # --- streaks ---
        word = _mix(fkey, np.uint64(0))
        n_streaks = int(streak_density * rain * hw + _u16(word, 0))  # stochastic rounding
        slope = 0.15 + 0.3 * _u16(word, 1)
        if _u16(word, 2) < 0.5:
            slope = -slope
        base_len = max(2.0, h * 0.06)
        for s in range(n_streaks):
            word = _mix(fkey, np.uint64(s + 1))
            length = int(base_len * (1.0 + 1.33 * _u16(word, 0)))
            x0 = -abs(slope) * length + (w + 2.0 * abs(slope) * length) * _u16(word, 1)
            y0 = int(-length + (h + length) * _u16(word, 2))
            alpha = (0.2 + 0.3 * _u16(word, 3)) * light
            for k in range(length):
                y = y0 + k
                if y < 0 or y >= h:
                    continue
                x = int(np.floor(x0 + slope * k + 0.5))
                if x < 0 or x >= w:
                    continue
                for c in range(n_ch):
                    i = c * hw + y * w + x
                    v = float(dst[i])
                    dst[i] = np.uint8(min(255.0, v + alpha * (255.0 - v) + 0.5))
        # --- depth dropout and noise (branch-free per pixel) ---
        dkey = _mix(fkey, np.uint64(0xD))
        for i in range(hw):
            words[i] = _mix(dkey, np.uint64(i))
        dsrc = depth[f]
        ddst = out_depth[f]
        for i in range(hw):
            code = dsrc[i]
            wd = words[i]
            s12 = np.float32(((wd >> np.uint64(16)) & np.uint64(0xFFF)) + ((wd >> np.uint64(28)) & np.uint64(0xFFF))
                             + ((wd >> np.uint64(40)) & np.uint64(0xFFF)) + ((wd >> np.uint64(52)) & np.uint64(0xFFF)))
            normal = (s12 * inv4096 - np.float32(2.0)) * sqrt3
            cf = np.float32(code)
            v = min(max(cf + rel * cf * normal, np.float32(0.0)), np.float32(254.0))
            noisy = np.int32(v + np.float32(0.5))
            dropped = np.float32(wd & np.uint64(0xFFFF)) < drop_a + drop_b * cf
            kept = np.int32(0) if dropped else noisy
            ddst[i] = np.uint8(255 if code == 255 else kept)


def _draw_key(rng: np.random.Generator) -> np.uint64:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return np.uint64(rng.bit_generator.random_raw() & _UINT64_MASK)


def apply_rain(
    rgb: np.ndarray,
    depth: np.ndarray,
    precipitation: float,
    rng: np.random.Generator,
    depth_range: float = 20.0,
    out_rgb: np.ndarray | None = None,
    out_depth: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Rain streaks on ``rgb`` and rain dropout + noise on ``depth`` (see the module docstring).

    Args:
        rgb: uint8 ``(3, H, W)`` or a batch ``(..., 3, H, W)`` (any channel count works).
        depth: uint8 ``(1, H, W)`` or ``(..., 1, H, W)``, same leading and spatial shape,
            encoded ``round(255·min(d, range)/range)``; 255 = no return.
        precipitation: CARLA ``precipitation`` 0–100; 0 leaves both unchanged.
        rng: the source of randomness; advanced by exactly one 64-bit draw per call.
        depth_range: camera range ``z_max`` in metres (sets the depth-noise scale).
        out_rgb: optional C-contiguous uint8 destination of ``rgb``'s shape (may be ``rgb``).
        out_depth: optional C-contiguous uint8 destination of ``depth``'s shape (may be ``depth``).

    Returns:
        ``(rgb, depth)``: new arrays (or ``out_rgb``/``out_depth``); the inputs are untouched
        unless passed as outputs. Dropped depth pixels are 0 (invalid return).

    Raises:
        TypeError: non-uint8 arrays or ``rng`` not a ``numpy.random.Generator``.
        ValueError: bad shapes or ``precipitation`` outside 0..100.
    """
    if not 0.0 <= precipitation <= 100.0:
        raise ValueError(f"precipitation={precipitation!r} outside 0..100")
    if not depth_range > 0.0:
        raise ValueError(f"depth_range={depth_range!r} must be positive")
    for name, a in (("rgb", rgb), ("depth", depth)):
        if not isinstance(a, np.ndarray) or a.dtype != np.uint8:
            raise TypeError(f"{name} must be a uint8 numpy array")
        if a.ndim < 3:
            raise ValueError(f"{name} must have shape (..., C, H, W), got {a.shape}")
    if depth.shape[-3] != 1 or depth.shape[:-3] != rgb.shape[:-3] or depth.shape[-2:] != rgb.shape[-2:]:
        raise ValueError(f"depth shape {depth.shape} does not match rgb shape {rgb.shape} (expected (..., 1, H, W))")
    key = _draw_key(rng)
    src_rgb = np.ascontiguousarray(rgb)
    src_depth = np.ascontiguousarray(depth)
    dst_rgb = _destination(out_rgb, src_rgb, "out_rgb")
    dst_depth = _destination(out_depth, src_depth, "out_depth")
    n = math.prod(rgb.shape[:-3])
    n_ch, h, w = rgb.shape[-3:]
    if n * h * w * n_ch:
        _rain_kernel(
            src_rgb.reshape(n, -1), src_depth.reshape(n, -1), dst_rgb.reshape(n, -1), dst_depth.reshape(n, -1),
            n_ch, h, w, float(precipitation) / 100.0, key, STREAK_DENSITY, DROPOUT_NEAR, DROPOUT_FAR,
            float(precipitation) / 100.0 * RAIN_DEPTH_SIGMA / float(depth_range),
        )
    return dst_rgb, dst_depth


def _destination(out: np.ndarray | None, like: np.ndarray, name: str) -> np.ndarray:
    if out is None:
        return np.empty_like(like)
    if out.shape != like.shape or out.dtype != np.uint8 or not out.flags.c_contiguous:
        raise ValueError(f"{name} must be a C-contiguous uint8 array of shape {like.shape}")
    return out


def apply_weather(
    rgb: np.ndarray,
    depth: np.ndarray,
    weather: WeatherParameters,
    rng: np.random.Generator,
    depth_range: float = 20.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The env's per-frame weather hook: :func:`apply_rain` with ``weather.precipitation`` when it
    is positive; otherwise the inputs themselves are returned (no copy, ``rng`` not advanced)."""
    if weather.precipitation <= 0.0:
        return rgb, depth
    return apply_rain(rgb, depth, weather.precipitation, rng, depth_range)
