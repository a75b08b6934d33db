"""Sensor-noise models for the simulated RGB-D camera (Gaussian, salt-and-pepper, depth).

Three independently switchable models, all off by default (:class:`NoiseConfig`):

* **RGB Gaussian noise at an SNR in dB** — :func:`add_gaussian_snr`. Per frame,
  ``σ² = mean(x²) / 10^(SNR/10)`` with ``x`` the clean image in the 0..255 scale over all pixels
  and channels; ``y = clip(round(x + σ·n), 0, 255)``, ``n ~ N(0, 1)``.
* **Salt-and-pepper noise with density d** — :func:`add_salt_pepper`. MATLAB ``imnoise``
  convention: every pixel is hit independently with probability ``d`` (about ``d·pixels`` hits),
  half of the hits pepper (0), half salt (255). A hit pixel is set in all channels at once.
* **Depth noise** — :func:`add_depth_noise` (float metres) and :func:`add_depth_noise_u8`
  (the uint8 observation encoding ``round(255·min(d, range)/range)``). Gaussian with
  ``σ(z) = σ_range · z / z_max`` (``σ_range`` = 0.3 m by default); pixels with no return
  (at/beyond range) stay at range.

:func:`apply_noise` is the single entry point the environment calls once per camera frame.

Speed and randomness
--------------------
These run inside a simulator stepping at ≥ 10,000 frames/s, where NumPy's own normal sampler
(about 9 ns per value here, ~110 µs for one 64×64 RGB frame) is far too slow. Each call therefore
draws **one** 64-bit key from the caller's :class:`numpy.random.Generator` and expands it inside a
Numba kernel with SplitMix64 (a counter-based generator that passes BigCrush). Gaussian values
come from inverting the normal CDF through a 2^16-entry quantile table (four values per 64-bit
draw), rescaled to unit variance; the table covers ±4.3σ, so values beyond that (probability
1.5·10⁻⁵) are folded onto its ends. Uniform values for salt-and-pepper use 32 bits each.
Consequences: same generator state → the same output bytes (on any little-endian machine); each call
advances the generator by exactly one 64-bit draw.

The envs give every scenario instance its own generator, :func:`sensor_rng` of the instance's seed, and
draw its rain and sensor noise from it alone, so an instance's frames do not depend on the other
instances it is batched with.

All functions work on channel-first arrays — RGB ``(3, H, W)`` uint8, depth ``(1, H, W)`` uint8,
metric depth ``(H, W)`` float — and on batches of them with any number of leading dimensions.
They return new arrays (or write to ``out=``) and never modify their input.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from visnav.config import from_dict

__all__ = [
    "DEFAULT_DEPTH_SIGMA_AT_RANGE",
    "NoiseConfig",
    "add_depth_noise",
    "add_depth_noise_u8",
    "add_gaussian_snr",
    "add_salt_pepper",
    "apply_noise",
    "as_noise_config",
    "decode_depth_u8",
    "encode_depth_u8",
    "sensor_rng",
]

DEFAULT_DEPTH_SIGMA_AT_RANGE = 0.3
"""Standard value of the depth-noise σ at the camera range, in metres: ``σ(z) = 0.3 m · z / z_max``."""

_QUANTILE_BITS = 16
_UINT64_MASK = (1 << 64) - 1


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------


def _check_optional_number(name: str, value: Any, low: float, high: float, *, low_open: bool) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"NoiseConfig.{name} must be a number or None, got {value!r}")
    number = float(value)
    below = number <= low if low_open else number < low
    if not math.isfinite(number) or below or number > high:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"NoiseConfig.{name}={value!r} is outside {interval}")


@dataclass(frozen=True)
class NoiseConfig:
    """Which sensor noises are on, and how strong. Every noise is off (``None``) by default.

    Build it directly, from a dict with :func:`as_noise_config` (unknown keys are rejected), or
    pass either to the environment as ``noise=...``.

    Attributes:
        rgb_snr_db: Gaussian RGB noise at this signal-to-noise ratio in dB
            (``σ² = mean(x²) / 10^(SNR/10)`` per frame); ``None`` = off. The paper uses 20 and 30.
        salt_pepper_density: fraction ``d`` of RGB pixels replaced by salt (255) or pepper (0),
            in [0, 1]; ``None`` = off. The paper uses 0.01 and 0.03.
        salt_vs_pepper: share of the hit pixels that become salt (the rest pepper), in [0, 1];
            0.5 is MATLAB's ``imnoise`` convention.
        depth_sigma_at_range: depth-noise standard deviation in metres at the camera range
            ``z_max``; σ grows linearly from 0 at the camera, ``σ(z) = depth_sigma_at_range·z/z_max``.
            ``None`` = off; the standard value is :data:`DEFAULT_DEPTH_SIGMA_AT_RANGE` (0.3 m).

    Raises:
        ValueError: a field is not a number or outside its range; the message names the field.
    """

    rgb_snr_db: float | None = None
    salt_pepper_density: float | None = None
    salt_vs_pepper: float = 0.5
    depth_sigma_at_range: float | None = None

    def __post_init__(self) -> None:
        _check_optional_number("rgb_snr_db", self.rgb_snr_db, -60.0, 200.0, low_open=False)
        _check_optional_number("salt_pepper_density", self.salt_pepper_density, 0.0, 1.0, low_open=False)
        if self.salt_vs_pepper is None:
            raise ValueError("NoiseConfig.salt_vs_pepper must be a number in [0, 1], got None")
        _check_optional_number("salt_vs_pepper", self.salt_vs_pepper, 0.0, 1.0, low_open=False)
        _check_optional_number("depth_sigma_at_range", self.depth_sigma_at_range, 0.0, math.inf, low_open=False)

    @property
    def enabled(self) -> bool:
        """True when at least one noise is switched on (the env may skip :func:`apply_noise` otherwise)."""
        return (
            self.rgb_snr_db is not None or self.salt_pepper_density is not None or self.depth_sigma_at_range is not None
        )


def as_noise_config(noise: NoiseConfig | Mapping[str, Any] | None) -> NoiseConfig:
    """Normalise the env's ``noise=`` argument to a :class:`NoiseConfig`.

    Args:
        noise: a :class:`NoiseConfig`, a mapping of its fields (e.g. from YAML or
            ``gymnasium.make(..., noise={"rgb_snr_db": 20})``), or ``None`` for all noise off.

    Returns:
        The validated configuration.

    Raises:
        ValueError: (a :class:`visnav.config.ConfigError`) for an unknown key or invalid value,
            naming it.
        TypeError: ``noise`` is none of the accepted types.
    """
    if noise is None:
        return NoiseConfig()
    if isinstance(noise, NoiseConfig):
        return noise
    if isinstance(noise, Mapping):
        return from_dict(NoiseConfig, noise, prefix="noise")
    raise TypeError(f"noise must be a NoiseConfig, a mapping of its fields or None, got {type(noise).__name__}")


# --------------------------------------------------------------------------------------------
# Random bits: SplitMix64 keyed from the caller's Generator, and a normal quantile table
# --------------------------------------------------------------------------------------------


@functools.cache
def _normal_quantile_table() -> np.ndarray:
    """``Φ⁻¹((k + ½) / 2¹⁶)`` for k = 0..2¹⁶−1, rescaled to exactly zero mean and unit variance."""
    # lazy: scipy.special takes about a second to import, and only a noisy env ever needs the table
    from scipy.special import ndtri

    n = 1 << _QUANTILE_BITS
    table = ndtri((np.arange(n, dtype=np.float64) + 0.5) / n)
    table -= table.mean()
    table /= np.sqrt(np.mean(table**2))
    table = table.astype(np.float32)
    table.setflags(write=False)
    return table


def sensor_rng(seed: int) -> np.random.Generator:
    """The sensor-randomness generator (rain and sensor noise) of a scenario instance seeded ``seed``.

    It is child 0 of the seed's :class:`numpy.random.SeedSequence`
    (``SeedSequence(seed, spawn_key=(0,))``, PCG64), a stream independent of ``default_rng(seed)``, which
    the envs use for the instance's scenario draws.

    Args:
        seed: the instance's seed (a non-negative integer).
    """
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(0,))))


def _draw_key(rng: np.random.Generator) -> np.uint64:
    """One 64-bit key from ``rng`` (advances it by exactly one raw draw)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return np.uint64(rng.bit_generator.random_raw() & _UINT64_MASK)


_KERNEL = {"cache": True, "nogil": True, "error_model": "numpy"}
_GOLDEN_GAMMA = 0x9E3779B97F4A7C15


@njit(**_KERNEL)
def _fill_random_words(words: np.ndarray, key: np.uint64) -> None:
    """SplitMix64 stream keyed by ``key`` into the uint64 array ``words`` (vectorised)."""
    for i in range(words.shape[0]):
        z = key + np.uint64(i + 1) * np.uint64(_GOLDEN_GAMMA)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        words[i] = z ^ (z >> np.uint64(31))


@njit(**_KERNEL)
def _standard_normals(n: int, key: np.uint64, table: np.ndarray) -> np.ndarray:
    """``n`` float32 N(0, 1) values: 16-bit quantile-table indices, four per 64-bit word."""
    words = np.empty((n + 3) // 4, dtype=np.uint64)
    _fill_random_words(words, key)
    indices = words.view(np.uint16)
    normals = np.empty(n, dtype=np.float32)
    for i in range(n):
        normals[i] = table[np.uintp(indices[i])]
    return normals


@njit(**_KERNEL)
def _gaussian_snr_kernel(
    src: np.ndarray, dst: np.ndarray, inverse_snr: float, key: np.uint64, table: np.ndarray
) -> None:
    """``src``/``dst``: (frames, values) uint8; σ per frame from that frame's mean square."""
    n_frames, n_values = src.shape
    normals = _standard_normals(n_frames * n_values, key, table)
    for frame in range(n_frames):
        x = src[frame]
        y = dst[frame]
        noise = normals[frame * n_values : (frame + 1) * n_values]
        sum_sq = np.int64(0)
        for i in range(n_values):
            v = np.int64(x[i])
            sum_sq += v * v
        sigma = np.float32(np.sqrt(sum_sq / n_values * inverse_snr))
        for i in range(n_values):
            v = min(max(np.float32(x[i]) + sigma * noise[i], np.float32(0.0)), np.float32(255.0))
            y[i] = np.uint8(np.int32(v + np.float32(0.5)))


@njit(**_KERNEL)
def _salt_pepper_kernel(
    src: np.ndarray, dst: np.ndarray, pepper_below: np.uint64, hit_below: np.uint64, key: np.uint64
) -> None:
    """``src``/``dst``: (frames, channels, pixels) uint8. One 32-bit uniform ``u`` per pixel:
    ``u < pepper_below`` → 0, ``pepper_below ≤ u < hit_below`` → 255 in all channels, else copy."""
    n_frames, n_channels, n_pixels = src.shape
    words = np.empty((n_frames * n_pixels + 1) // 2, dtype=np.uint64)
    _fill_random_words(words, key)
    uniforms = words.view(np.uint32)
    for frame in range(n_frames):
        u = uniforms[frame * n_pixels : (frame + 1) * n_pixels]
        for c in range(n_channels):
            x = src[frame, c]
            y = dst[frame, c]
            for p in range(n_pixels):
                up = np.uint64(u[p])
                value = np.uint8(255) if up < hit_below else x[p]
                y[p] = np.uint8(0) if up < pepper_below else value


@njit(**_KERNEL)
def _depth_metres_kernel(
    src: np.ndarray,
    dst: np.ndarray,
    sigma_per_metre: float,
    depth_range: float,
    key: np.uint64,
    table: np.ndarray,
) -> None:
    """``src``/``dst``: flat float arrays of metres. No return (≥ range, NaN) → range."""
    n = src.shape[0]
    normals = _standard_normals(n, key, table)
    for i in range(n):
        z = src[i]
        valid = z < depth_range  # False for NaN
        z = max(z, 0.0) if valid else depth_range
        noisy = min(max(z + sigma_per_metre * z * normals[i], 0.0), depth_range)
        dst[i] = noisy if valid else depth_range


@njit(**_KERNEL)
def _depth_u8_kernel(
    src: np.ndarray, dst: np.ndarray, relative_sigma: float, key: np.uint64, table: np.ndarray
) -> None:
    """``src``/``dst``: flat uint8 depth codes; 255 (no return) stays 255.

    In code units ``z·255/range = code``, so ``σ(z)·255/range = (σ_range/range)·code``.
    """
    n = src.shape[0]
    normals = _standard_normals(n, key, table)
    rel = np.float32(relative_sigma)
    for i in range(n):
        c = np.float32(src[i])
        v = min(max(c + rel * c * normals[i], np.float32(0.0)), np.float32(255.0))
        noisy = np.uint8(np.int32(v + np.float32(0.5)))
        dst[i] = np.uint8(255) if src[i] == 255 else noisy


# --------------------------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------------------------


def _prepare(
    image: np.ndarray, dtypes: tuple[type, ...], min_ndim: int, out: np.ndarray | None, what: str
) -> tuple[np.ndarray, np.ndarray]:
    """Check ``image`` and ``out``; return (C-contiguous source, destination)."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{what} must be a numpy array, got {type(image).__name__}")
    if image.dtype.type not in dtypes:
        names = " or ".join(np.dtype(t).name for t in dtypes)
        raise TypeError(f"{what} must have dtype {names}, got {image.dtype}")
    if image.ndim < min_ndim:
        raise ValueError(f"{what} must have at least {min_ndim} dimensions, got shape {image.shape}")
    src = np.ascontiguousarray(image)
    if out is None:
        return src, np.empty_like(src)
    if out.shape != image.shape or out.dtype != image.dtype or not out.flags.c_contiguous:
        raise ValueError(
            f"out must be a C-contiguous {image.dtype} array of shape {image.shape}, got {out.dtype} {out.shape}"
        )
    return src, out


def add_gaussian_snr(
    rgb: np.ndarray, snr_db: float, rng: np.random.Generator, out: np.ndarray | None = None
) -> np.ndarray:
    """Add Gaussian noise at a signal-to-noise ratio of ``snr_db`` decibels.

    Per frame (the last three axes, channels × height × width), with ``x`` the clean image as
    float in 0..255: ``σ² = mean(x²) / 10^(snr_db/10)`` and ``y = clip(round(x + σ·n), 0, 255)``.
    An all-black frame has no signal power and gets no noise.

    Args:
        rgb: uint8 image(s), shape ``(..., C, H, W)``; typically ``(3, H, W)`` or ``(N, 3, H, W)``.
        snr_db: signal-to-noise ratio in dB.
        rng: the source of randomness; advanced by one 64-bit draw.
        out: optional preallocated result (same shape, uint8, C-contiguous); may be ``rgb`` itself.

    Returns:
        The noisy image(s), same shape and dtype.
    """
    src, dst = _prepare(rgb, (np.uint8,), 3, out, "rgb")
    frame_size = src.shape[-3] * src.shape[-2] * src.shape[-1]
    if src.size:
        _gaussian_snr_kernel(
            src.reshape(-1, frame_size),
            dst.reshape(-1, frame_size),
            10.0 ** (-float(snr_db) / 10.0),
            _draw_key(rng),
            _normal_quantile_table(),
        )
    return dst


def add_salt_pepper(
    image: np.ndarray,
    density: float,
    rng: np.random.Generator,
    salt_vs_pepper: float = 0.5,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Salt-and-pepper noise, MATLAB ``imnoise(I, 'salt & pepper', d)`` convention.

    Each pixel is hit independently with probability ``density``; of the hits, a share
    ``salt_vs_pepper`` becomes salt (255) and the rest pepper (0). A hit pixel takes that value in
    **all** channels (a dead/stuck pixel), unlike MATLAB, which draws each channel separately.

    Args:
        image: uint8 image(s), shape ``(..., C, H, W)``.
        density: probability ``d`` in [0, 1] that a pixel is hit.
        rng: the source of randomness; advanced by one 64-bit draw.
        salt_vs_pepper: fraction of hits that are salt, in [0, 1].
        out: optional preallocated result (same shape, uint8, C-contiguous); may be ``image`` itself.

    Returns:
        The noisy image(s), same shape and dtype.
    """
    if not (0.0 <= density <= 1.0) or not (0.0 <= salt_vs_pepper <= 1.0):
        raise ValueError(f"density={density!r} and salt_vs_pepper={salt_vs_pepper!r} must be in [0, 1]")
    src, dst = _prepare(image, (np.uint8,), 3, out, "image")
    n_pixels = src.shape[-2] * src.shape[-1]
    hit_below = round(density * 2.0**32)
    pepper_below = round(density * (1.0 - salt_vs_pepper) * 2.0**32)
    if src.size:
        _salt_pepper_kernel(
            src.reshape(-1, src.shape[-3], n_pixels),
            dst.reshape(-1, src.shape[-3], n_pixels),
            np.uint64(pepper_below),
            np.uint64(hit_below),
            _draw_key(rng),
        )
    return dst


def add_depth_noise(
    depth_m: np.ndarray,
    rng: np.random.Generator,
    sigma_at_range: float = DEFAULT_DEPTH_SIGMA_AT_RANGE,
    depth_range: float = 20.0,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Gaussian depth noise on metric depth, σ growing linearly with distance.

    ``y = clip(z + σ(z)·n, 0, depth_range)`` with ``σ(z) = sigma_at_range · z / depth_range``.
    Pixels with no return (``z ≥ depth_range``, ``inf`` or NaN) come out as exactly
    ``depth_range``. Apply it before quantising to the uint8 observation.

    Args:
        depth_m: float32 or float64 depth in metres, any shape (e.g. ``(H, W)`` or ``(N, H, W)``).
        rng: the source of randomness; advanced by one 64-bit draw.
        sigma_at_range: σ in metres at ``depth_range`` (standard: 0.3 m).
        depth_range: camera range ``z_max`` in metres.
        out: optional preallocated result (same shape and dtype, C-contiguous); may be ``depth_m``.

    Returns:
        The noisy depth, same shape and dtype.
    """
    if not (depth_range > 0.0) or not (sigma_at_range >= 0.0):
        raise ValueError(f"need depth_range > 0 and sigma_at_range >= 0, got {depth_range!r}, {sigma_at_range!r}")
    src, dst = _prepare(depth_m, (np.float32, np.float64), 1, out, "depth_m")
    if src.size:
        _depth_metres_kernel(
            src.reshape(-1),
            dst.reshape(-1),
            float(sigma_at_range) / float(depth_range),
            float(depth_range),
            _draw_key(rng),
            _normal_quantile_table(),
        )
    return dst


def add_depth_noise_u8(
    depth_u8: np.ndarray,
    rng: np.random.Generator,
    sigma_at_range: float = DEFAULT_DEPTH_SIGMA_AT_RANGE,
    depth_range: float = 20.0,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`add_depth_noise` on the uint8 depth encoding ``round(255·min(d, range)/range)``.

    Each code is decoded to metres (``z = code·range/255``), noised with
    ``σ(z) = sigma_at_range · z / depth_range`` and re-encoded, in one pass. Code 255 (no return,
    at/beyond range) stays 255. Since the true depth is only known to within half a code
    (±0.04 m at 20 m range), prefer :func:`add_depth_noise` on the renderer's metric depth when
    it is available.

    Args:
        depth_u8: uint8 depth codes, any shape (typically ``(1, H, W)`` or ``(N, 1, H, W)``).
        rng: the source of randomness; advanced by one 64-bit draw.
        sigma_at_range: σ in metres at ``depth_range`` (standard: 0.3 m).
        depth_range: camera range ``z_max`` in metres.
        out: optional preallocated result (same shape, uint8, C-contiguous); may be ``depth_u8``.

    Returns:
        The noisy depth codes, same shape and dtype.
    """
    if not (depth_range > 0.0) or not (sigma_at_range >= 0.0):
        raise ValueError(f"need depth_range > 0 and sigma_at_range >= 0, got {depth_range!r}, {sigma_at_range!r}")
    src, dst = _prepare(depth_u8, (np.uint8,), 1, out, "depth_u8")
    if src.size:
        _depth_u8_kernel(
            src.reshape(-1),
            dst.reshape(-1),
            float(sigma_at_range) / float(depth_range),
            _draw_key(rng),
            _normal_quantile_table(),
        )
    return dst


def encode_depth_u8(depth_m: np.ndarray, depth_range: float = 20.0) -> np.ndarray:
    """Metric depth → uint8 observation code ``round(255·min(d, range)/range)`` (NaN → 255)."""
    scaled = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=depth_range, posinf=depth_range)
    return np.rint(255.0 * np.clip(scaled, 0.0, depth_range) / depth_range).astype(np.uint8)


def decode_depth_u8(depth_u8: np.ndarray, depth_range: float = 20.0) -> np.ndarray:
    """uint8 observation code → metres (float32), ``code·range/255``; 255 means no return."""
    return depth_u8.astype(np.float32) * np.float32(depth_range / 255.0)


def apply_noise(
    rgb: np.ndarray,
    depth_u8: np.ndarray,
    cfg: NoiseConfig | Mapping[str, Any] | None,
    rng: np.random.Generator,
    depth_range: float = 20.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply every noise that ``cfg`` switches on to one camera frame (or a batch of frames).

    Order: RGB Gaussian, then salt-and-pepper on top (impulses are not blurred by the Gaussian),
    then depth. Each enabled noise advances ``rng`` by one 64-bit draw, in that order, so a run
    is reproducible from the generator's seed.

    Args:
        rgb: uint8 ``(..., 3, H, W)``.
        depth_u8: uint8 ``(..., 1, H, W)``, encoded ``round(255·min(d, range)/range)``.
        cfg: the noise configuration (a :class:`NoiseConfig`, a mapping of its fields, or None).
        rng: the source of randomness.
        depth_range: camera range in metres (``CameraConfig.depth_range``).

    Returns:
        ``(rgb, depth_u8)``: new arrays; the inputs are left untouched.
    """
    cfg = as_noise_config(cfg)
    if cfg.rgb_snr_db is not None:
        rgb_out = add_gaussian_snr(rgb, cfg.rgb_snr_db, rng)
    else:
        rgb_out = np.array(rgb, copy=True, order="C")
    if cfg.salt_pepper_density is not None:
        add_salt_pepper(rgb_out, cfg.salt_pepper_density, rng, cfg.salt_vs_pepper, out=rgb_out)
    if cfg.depth_sigma_at_range is not None:
        depth_out = add_depth_noise_u8(depth_u8, rng, cfg.depth_sigma_at_range, depth_range)
    else:
        depth_out = np.array(depth_u8, copy=True, order="C")
    return rgb_out, depth_out
