"""Tests for the sensor-noise models and the per-instance sensor streams."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from visnav.sim.noise import (
    DEFAULT_DEPTH_SIGMA_AT_RANGE,
    NoiseConfig,
    add_depth_noise,
    add_depth_noise_u8,
    add_gaussian_snr,
    add_salt_pepper,
    apply_noise,
    as_noise_config,
    decode_depth_u8,
    encode_depth_u8,
    sensor_rng,
)

DEPTH_RANGE = 20.0


def textured_mid_grey(n_frames: int = 16, height: int = 64, width: int = 64) -> np.ndarray:
    """Mid-grey image with a ±40 texture, far enough from 0/255 that clipping does not bias the SNR."""
    v, u = np.mgrid[0:height, 0:width]
    base = 128 + 25 * np.sin(u / 3.0) + 15 * np.cos(v / 5.0)
    frames = np.stack([base + 5 * c for c in range(3)])[None].repeat(n_frames, axis=0)
    return np.clip(np.rint(frames), 1, 254).astype(np.uint8)


def measured_snr_db(clean: np.ndarray, noisy: np.ndarray) -> float:
    x = clean.astype(np.float64)
    return float(10 * np.log10(np.mean(x**2) / np.mean((noisy.astype(np.float64) - x) ** 2)))


# ------------------------------------------------------------------------------------ RGB Gaussian


@pytest.mark.parametrize("snr_db", [10.0, 20.0, 30.0])
def test_gaussian_noise_hits_requested_snr(snr_db: float) -> None:
    clean = textured_mid_grey()
    noisy = add_gaussian_snr(clean, snr_db, np.random.default_rng(1))
    assert abs(measured_snr_db(clean, noisy) - snr_db) <= 0.5


def test_gaussian_noise_sigma_is_per_frame() -> None:
    bright = np.full((3, 32, 32), 200, np.uint8)
    dark = np.full((3, 32, 32), 20, np.uint8)
    noisy = add_gaussian_snr(np.stack([bright, dark]), 20.0, np.random.default_rng(2))
    sigma_bright = np.std(noisy[0].astype(float) - 200)
    sigma_dark = np.std(noisy[1].astype(float) - 20)
    assert sigma_bright == pytest.approx(20.0, rel=0.1)  # sqrt(200² / 100)
    assert sigma_dark == pytest.approx(2.0, rel=0.1)


def test_gaussian_noise_is_unbiased_and_normal() -> None:
    clean = np.full((8, 3, 64, 64), 128, np.uint8)
    noise = add_gaussian_snr(clean, 20.0, np.random.default_rng(3)).astype(float) - 128
    assert abs(noise.mean()) < 0.1
    sigma = 12.8
    # rounding to integers is a small (1/12) variance; the shape is Gaussian
    assert stats.kurtosis(noise.ravel()) == pytest.approx(0.0, abs=0.05)
    assert np.mean(np.abs(noise) > 2 * sigma) == pytest.approx(2 * stats.norm.sf(2), rel=0.1)


def test_black_frame_gets_no_gaussian_noise() -> None:
    black = np.zeros((3, 16, 16), np.uint8)
    assert np.array_equal(add_gaussian_snr(black, 10.0, np.random.default_rng(0)), black)


# ---------------------------------------------------------------------------------- salt & pepper


@pytest.mark.parametrize("density", [0.01, 0.03, 0.1])
def test_salt_pepper_fraction_and_split(density: float) -> None:
    clean = textured_mid_grey()  # values in 1..254, so every 0/255 pixel was hit
    noisy = add_salt_pepper(clean, density, np.random.default_rng(4))
    salt = np.all(noisy == 255, axis=-3)
    pepper = np.all(noisy == 0, axis=-3)
    changed = np.any(noisy != clean, axis=-3)
    assert np.array_equal(changed, salt | pepper)  # a hit pixel is hit in all channels
    hit_fraction = changed.mean()
    assert abs(hit_fraction - density) <= 0.2 * density
    assert salt.sum() / changed.sum() == pytest.approx(0.5, abs=0.06)


def test_salt_vs_pepper_share() -> None:
    clean = textured_mid_grey(n_frames=4)
    noisy = add_salt_pepper(clean, 0.2, np.random.default_rng(5), salt_vs_pepper=0.8)
    salt = np.all(noisy == 255, axis=-3).sum()
    pepper = np.all(noisy == 0, axis=-3).sum()
    assert salt / (salt + pepper) == pytest.approx(0.8, abs=0.03)
    only_salt = add_salt_pepper(clean, 0.2, np.random.default_rng(5), salt_vs_pepper=1.0)
    assert not np.any(only_salt == 0)
    everything = add_salt_pepper(clean, 1.0, np.random.default_rng(5))
    assert np.all((everything == 0) | (everything == 255))


# ------------------------------------------------------------------------------------------ depth


def test_depth_noise_sigma_grows_linearly_with_distance() -> None:
    distances = np.arange(2.0, 19.0, 2.0)
    rng = np.random.default_rng(6)
    sigmas = []
    for z in distances:
        noisy = add_depth_noise(np.full((256, 256), z, np.float32), rng, DEFAULT_DEPTH_SIGMA_AT_RANGE)
        sigmas.append(np.std(noisy.astype(np.float64) - z))
    slope, intercept = np.polyfit(distances, sigmas, 1)
    expected = DEFAULT_DEPTH_SIGMA_AT_RANGE / DEPTH_RANGE
    assert abs(slope - expected) <= 0.1 * expected
    assert abs(intercept) < 0.01


def test_depth_noise_residuals_are_gaussian() -> None:
    z = 10.0
    noisy = add_depth_noise(np.full(200_000, z, np.float64), np.random.default_rng(7), 0.3)
    standardised = (noisy - z) / (0.3 * z / DEPTH_RANGE)
    assert stats.kstest(standardised, "norm").pvalue > 1e-3


def test_depth_noise_u8_sigma_grows_linearly_with_distance() -> None:
    codes = np.arange(100, 250, 25)
    rng = np.random.default_rng(8)
    distances, sigmas = [], []
    for code in codes:
        noisy = add_depth_noise_u8(np.full((1, 256, 256), code, np.uint8), rng, 0.3, DEPTH_RANGE)
        variance_codes = np.var(noisy.astype(np.float64) - code) - 1.0 / 12.0  # minus rounding
        sigmas.append(np.sqrt(variance_codes) * DEPTH_RANGE / 255.0)
        distances.append(code * DEPTH_RANGE / 255.0)
    slope = np.polyfit(distances, sigmas, 1)[0]
    assert abs(slope - 0.3 / DEPTH_RANGE) <= 0.1 * 0.3 / DEPTH_RANGE


def test_no_return_pixels_stay_at_range() -> None:
    depth = np.array([[20.0, 25.0, np.inf, np.nan, 19.9, 0.0]], np.float32)
    noisy = add_depth_noise(depth, np.random.default_rng(9), sigma_at_range=3.0)
    assert np.all(noisy[0, :4] == np.float32(DEPTH_RANGE))
    assert noisy[0, 5] == 0.0  # σ(0) = 0
    assert np.all((noisy >= 0) & (noisy <= DEPTH_RANGE))
    codes = np.full((1, 8, 8), 255, np.uint8)
    assert np.all(add_depth_noise_u8(codes, np.random.default_rng(9), sigma_at_range=3.0) == 255)


def test_depth_encoding_round_trip() -> None:
    depth = np.array([0.0, 1.0, 10.0, 19.99, 20.0, 35.0, np.inf, np.nan])
    codes = encode_depth_u8(depth, DEPTH_RANGE)
    assert codes.dtype == np.uint8
    assert list(codes) == [0, 13, 128, 255, 255, 255, 255, 255]
    assert np.allclose(decode_depth_u8(codes, DEPTH_RANGE)[:3], [0.0, 1.0196, 10.039], atol=1e-3)


# ---------------------------------------------------------------------------- determinism, API


def _all_noises(seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    rgb = textured_mid_grey(n_frames=2, height=24, width=20)
    depth_u8 = np.arange(2 * 24 * 20, dtype=np.int64).reshape(2, 1, 24, 20).astype(np.uint8)
    depth_m = np.linspace(0.0, 25.0, 480, dtype=np.float32).reshape(24, 20)
    cfg = NoiseConfig(rgb_snr_db=15.0, salt_pepper_density=0.05, depth_sigma_at_range=0.3)
    return [
        add_gaussian_snr(rgb, 20.0, rng),
        add_salt_pepper(rgb, 0.05, rng),
        add_depth_noise(depth_m, rng),
        add_depth_noise_u8(depth_u8, rng),
        *apply_noise(rgb, depth_u8, cfg, rng),
    ]


def test_same_seed_same_bytes_other_seed_differs() -> None:
    first, again, other = _all_noises(123), _all_noises(123), _all_noises(124)
    for a, b, c in zip(first, again, other, strict=True):
        assert a.tobytes() == b.tobytes()
        assert a.tobytes() != c.tobytes()


def test_each_call_advances_the_generator_by_one_draw() -> None:
    rng, reference = np.random.default_rng(5), np.random.default_rng(5)
    add_gaussian_snr(np.full((3, 8, 8), 100, np.uint8), 20.0, rng)
    reference.bit_generator.random_raw()
    assert rng.bit_generator.state == reference.bit_generator.state


def test_sensor_rng_is_the_seeds_first_child_stream_apart_from_its_scenario_stream() -> None:
    draws = sensor_rng(7).bit_generator.random_raw(4)
    np.testing.assert_array_equal(draws, sensor_rng(7).bit_generator.random_raw(4))
    child = np.random.default_rng(np.random.SeedSequence(7).spawn(1)[0])
    np.testing.assert_array_equal(draws, child.bit_generator.random_raw(4))
    assert not np.array_equal(draws, np.random.default_rng(7).bit_generator.random_raw(4))
    assert not np.array_equal(draws, sensor_rng(8).bit_generator.random_raw(4))


def test_apply_noise_leaves_inputs_untouched_and_returns_new_arrays() -> None:
    rgb = textured_mid_grey(n_frames=1)[0]
    depth = np.full((1, 64, 64), 100, np.uint8)
    rgb_before, depth_before = rgb.copy(), depth.copy()
    cfg = NoiseConfig(rgb_snr_db=20.0, salt_pepper_density=0.03, depth_sigma_at_range=0.3)
    rgb_out, depth_out = apply_noise(rgb, depth, cfg, np.random.default_rng(0))
    assert np.array_equal(rgb, rgb_before) and np.array_equal(depth, depth_before)
    assert not np.array_equal(rgb_out, rgb) and not np.array_equal(depth_out, depth)
    off_rgb, off_depth = apply_noise(rgb, depth, None, np.random.default_rng(0))
    assert np.array_equal(off_rgb, rgb) and off_rgb is not rgb and off_depth is not depth


def test_apply_noise_accepts_a_dict_and_matches_the_dataclass() -> None:
    rgb = textured_mid_grey(n_frames=1)[0]
    depth = np.full((1, 64, 64), 100, np.uint8)
    fields = {"rgb_snr_db": 20, "salt_pepper_density": 0.01, "depth_sigma_at_range": 0.3}
    from_dict = apply_noise(rgb, depth, fields, np.random.default_rng(0))
    from_cfg = apply_noise(rgb, depth, NoiseConfig(**fields), np.random.default_rng(0))
    assert all(np.array_equal(a, b) for a, b in zip(from_dict, from_cfg, strict=True))


def test_out_argument_in_place_matches_new_array() -> None:
    rgb = textured_mid_grey(n_frames=1)[0]
    expected = add_gaussian_snr(rgb, 20.0, np.random.default_rng(0))
    in_place = rgb.copy()
    result = add_gaussian_snr(in_place, 20.0, np.random.default_rng(0), out=in_place)
    assert result is in_place and np.array_equal(in_place, expected)
    with pytest.raises(ValueError, match="out"):
        add_gaussian_snr(rgb, 20.0, np.random.default_rng(0), out=np.empty((3, 64, 63), np.uint8))


def test_non_contiguous_input_is_handled() -> None:
    rgb = textured_mid_grey(n_frames=1, height=32, width=64)[0][:, :, ::2]
    noisy = add_salt_pepper(rgb, 0.5, np.random.default_rng(0))
    assert noisy.shape == rgb.shape and noisy.flags.c_contiguous


def test_wrong_dtype_or_generator_is_rejected() -> None:
    with pytest.raises(TypeError, match="uint8"):
        add_gaussian_snr(np.zeros((3, 4, 4), np.float32), 20.0, np.random.default_rng(0))
    with pytest.raises(TypeError, match="Generator"):
        add_salt_pepper(np.zeros((3, 4, 4), np.uint8), 0.1, np.random.RandomState(0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dimensions"):
        add_gaussian_snr(np.zeros((4, 4), np.uint8), 20.0, np.random.default_rng(0))


# -------------------------------------------------------------------------------------- config


def test_config_defaults_are_all_off() -> None:
    cfg = NoiseConfig()
    assert not cfg.enabled
    assert cfg.rgb_snr_db is None and cfg.salt_pepper_density is None and cfg.depth_sigma_at_range is None
    assert NoiseConfig(depth_sigma_at_range=DEFAULT_DEPTH_SIGMA_AT_RANGE).enabled


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rgb_snr_db", float("nan")),
        ("rgb_snr_db", float("inf")),
        ("rgb_snr_db", "20"),
        ("rgb_snr_db", True),
        ("salt_pepper_density", -0.01),
        ("salt_pepper_density", 1.5),
        ("salt_vs_pepper", 1.1),
        ("salt_vs_pepper", None),
        ("depth_sigma_at_range", -0.3),
        ("depth_sigma_at_range", float("nan")),
    ],
)
def test_invalid_config_raises_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        NoiseConfig(**{field: value})
    with pytest.raises(ValueError, match=field):
        as_noise_config({field: value})


def test_as_noise_config() -> None:
    assert as_noise_config(None) == NoiseConfig()
    cfg = NoiseConfig(rgb_snr_db=30.0)
    assert as_noise_config(cfg) is cfg
    assert as_noise_config({"salt_pepper_density": 0.03}) == NoiseConfig(salt_pepper_density=0.03)
    with pytest.raises(ValueError, match="snr"):
        as_noise_config({"snr": 20})
    with pytest.raises(TypeError):
        as_noise_config(20.0)  # type: ignore[arg-type]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.rgb_snr_db = 10.0  # type: ignore[misc]


# ---------------------------------------------------------------------------------- properties

leading_dims = st.lists(st.integers(1, 3), min_size=0, max_size=2)
sides = st.integers(1, 24)


@settings(max_examples=60, deadline=None)
@given(
    lead=leading_dims,
    channels=st.integers(1, 4),
    height=sides,
    width=sides,
    snr_db=st.floats(-10.0, 60.0),
    density=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_rgb_noises_keep_dtype_shape_and_range(lead, channels, height, width, snr_db, density, seed) -> None:
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (*lead, channels, height, width), dtype=np.uint8)
    before = image.copy()
    for noisy in (add_gaussian_snr(image, snr_db, rng), add_salt_pepper(image, density, rng)):
        assert noisy.dtype == np.uint8 and noisy.shape == image.shape
    assert np.array_equal(image, before)


@settings(max_examples=60, deadline=None)
@given(
    lead=leading_dims,
    height=sides,
    width=sides,
    sigma=st.floats(0.0, 5.0),
    depth_range=st.floats(0.5, 100.0),
    dtype=st.sampled_from([np.float32, np.float64]),
    seed=st.integers(0, 2**32 - 1),
)
def test_depth_noises_keep_dtype_shape_and_range(lead, height, width, sigma, depth_range, dtype, seed) -> None:
    rng = np.random.default_rng(seed)
    depth_m = rng.uniform(0.0, 1.5 * depth_range, (*lead, height, width)).astype(dtype)
    depth_m.flat[0] = np.inf
    noisy_m = add_depth_noise(depth_m, rng, sigma, depth_range)
    assert noisy_m.dtype == dtype and noisy_m.shape == depth_m.shape
    assert not np.any(np.isnan(noisy_m))
    assert np.all((noisy_m >= 0) & (noisy_m <= dtype(depth_range)))
    codes = encode_depth_u8(depth_m, depth_range)[..., None, :, :]
    noisy_codes = add_depth_noise_u8(codes, rng, sigma, depth_range)
    assert noisy_codes.dtype == np.uint8 and noisy_codes.shape == codes.shape
    assert np.all(noisy_codes[codes == 255] == 255)


@settings(max_examples=40, deadline=None)
@given(
    lead=leading_dims,
    height=sides,
    width=sides,
    snr_db=st.one_of(st.none(), st.floats(0.0, 40.0)),
    density=st.one_of(st.none(), st.floats(0.0, 0.5)),
    depth_sigma=st.one_of(st.none(), st.floats(0.0, 2.0)),
    seed=st.integers(0, 2**32 - 1),
)
def test_apply_noise_properties(lead, height, width, snr_db, density, depth_sigma, seed) -> None:
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (*lead, 3, height, width), dtype=np.uint8)
    depth = rng.integers(0, 256, (*lead, 1, height, width), dtype=np.uint8)
    cfg = NoiseConfig(rgb_snr_db=snr_db, salt_pepper_density=density, depth_sigma_at_range=depth_sigma)
    rgb_out, depth_out = apply_noise(rgb, depth, cfg, rng)
    assert rgb_out.shape == rgb.shape and rgb_out.dtype == np.uint8
    assert depth_out.shape == depth.shape and depth_out.dtype == np.uint8
    if not cfg.enabled:
        assert np.array_equal(rgb_out, rgb) and np.array_equal(depth_out, depth)
