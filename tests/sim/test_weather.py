"""Rain effects: streaks on RGB, dropout and noise on depth (visnav.sim.weather)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visnav.sim.conditions import WEATHER_PRESETS
from visnav.sim.weather import DROPOUT_FAR, DROPOUT_NEAR, apply_rain, apply_weather


def _frame(h: int = 64, w: int = 64, grey: int = 90, code: int = 128) -> tuple[np.ndarray, np.ndarray]:
    return np.full((3, h, w), grey, np.uint8), np.full((1, h, w), code, np.uint8)


def _streak_mask(clean: np.ndarray, rainy: np.ndarray) -> np.ndarray:
    return (rainy != clean).any(axis=0)


def test_streaks_are_brighter_and_grow_with_precipitation():
    rgb, depth = _frame()
    counts = []
    for p in (0.0, 25.0, 50.0, 100.0):
        total = 0
        for seed in range(20):
            out, _ = apply_rain(rgb, depth, p, np.random.default_rng(seed))
            mask = _streak_mask(rgb, out)
            assert np.all(out[:, mask] > rgb[:, mask])  # streak pixels only ever get brighter
            assert np.all(out[:, ~mask] == rgb[:, ~mask])
            total += int(mask.sum())
        counts.append(total / 20)
    assert counts[0] == 0
    assert counts[1] < counts[2] < counts[3]
    assert 0.42 < counts[2] / counts[3] < 0.62  # density ∝ precipitation (sampling noise, overlap)
    assert 0.02 < counts[3] / rgb[0].size < 0.1  # visible but not a curtain


def test_streaks_are_slanted_lines():
    rgb, depth = _frame(120, 160)
    out, _ = apply_rain(rgb, depth, 100.0, np.random.default_rng(3))
    mask = _streak_mask(rgb, out)
    # every streak pixel has a vertical (or diagonal) neighbour that is also a streak pixel
    rows, cols = np.nonzero(mask[1:-1, 1:-1])
    rows, cols = rows + 1, cols + 1
    below = mask[rows + 1, cols - 1] | mask[rows + 1, cols] | mask[rows + 1, cols + 1]
    above = mask[rows - 1, cols - 1] | mask[rows - 1, cols] | mask[rows - 1, cols + 1]
    assert np.mean(below | above) > 0.95


def test_night_streaks_are_dimmer():
    day, depth = _frame(grey=110)
    night, _ = _frame(grey=12)
    d_out, _ = apply_rain(day, depth, 100.0, np.random.default_rng(1))
    n_out, _ = apply_rain(night, depth, 100.0, np.random.default_rng(1))
    m = _streak_mask(day, d_out)
    assert np.array_equal(m, _streak_mask(night, n_out))  # same key → same streak geometry
    day_gain = (d_out[:, m].astype(float) - 110) / (255 - 110)
    night_gain = (n_out[:, m].astype(float) - 12) / (255 - 12)
    assert night_gain.mean() < 0.7 * day_gain.mean()


def test_depth_dropout_grows_with_precipitation_and_distance():
    h = w = 64
    rgb = np.zeros((3, h, w), np.uint8)
    near = np.full((1, h, w), 20, np.uint8)
    far = np.full((1, h, w), 250, np.uint8)
    fractions = {}
    for p in (0.0, 50.0, 100.0):
        for name, depth in (("near", near), ("far", far)):
            drops = [np.mean(apply_rain(rgb, depth, p, np.random.default_rng(s))[1] == 0) for s in range(10)]
            fractions[name, p] = float(np.mean(drops))
    assert fractions["near", 0.0] == 0.0 and fractions["far", 0.0] == 0.0
    assert fractions["far", 50.0] < fractions["far", 100.0]
    assert fractions["near", 100.0] < fractions["far", 100.0]
    expected_far = DROPOUT_NEAR + (DROPOUT_FAR - DROPOUT_NEAR) * 250 / 255
    assert fractions["far", 100.0] == pytest.approx(expected_far, rel=0.05)
    assert fractions["far", 50.0] == pytest.approx(expected_far / 2, rel=0.08)
    assert fractions["near", 100.0] == pytest.approx(DROPOUT_NEAR + (DROPOUT_FAR - DROPOUT_NEAR) * 20 / 255,
                                                     rel=0.15)


def test_depth_noise_and_no_return_pixels():
    rgb = np.zeros((3, 64, 64), np.uint8)
    depth = np.full((1, 64, 64), 200, np.uint8)
    depth[0, :8] = 255  # no return
    _, out = apply_rain(rgb, depth, 100.0, np.random.default_rng(0), depth_range=20.0)
    assert np.all(out[0, :8] == 255)  # no return stays no return
    kept = out[0, 8:][out[0, 8:] > 0].astype(float)
    assert kept.max() < 255
    # σ(z) = 0.3 m · z / z_max at precipitation 100 → in codes: 0.3 / 20 · 200 = 3.0
    assert np.std(kept) == pytest.approx(3.0, rel=0.1)
    assert np.mean(kept) == pytest.approx(200.0, abs=0.3)


def test_zero_precipitation_is_identity_and_inputs_untouched():
    rgb = np.random.default_rng(0).integers(0, 256, (3, 32, 48), dtype=np.uint8)
    depth = np.random.default_rng(1).integers(0, 256, (1, 32, 48), dtype=np.uint8)
    rgb0, depth0 = rgb.copy(), depth.copy()
    out_rgb, out_depth = apply_rain(rgb, depth, 0.0, np.random.default_rng(2))
    assert np.array_equal(out_rgb, rgb) and np.array_equal(out_depth, depth)
    apply_rain(rgb, depth, 100.0, np.random.default_rng(2))
    assert np.array_equal(rgb, rgb0) and np.array_equal(depth, depth0)


def test_deterministic_and_one_draw_per_call():
    rgb, depth = _frame()
    a = apply_rain(rgb, depth, 80.0, np.random.default_rng(7))
    b = apply_rain(rgb, depth, 80.0, np.random.default_rng(7))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    rng, ref = np.random.default_rng(9), np.random.default_rng(9)
    apply_rain(rgb, depth, 80.0, rng)
    ref.bit_generator.random_raw()
    assert rng.bit_generator.random_raw() == ref.bit_generator.random_raw()
    c = apply_rain(rgb, depth, 80.0, np.random.default_rng(8))
    assert not np.array_equal(a[0], c[0])


def test_in_place_outputs():
    rgb, depth = _frame()
    ref = apply_rain(rgb, depth, 100.0, np.random.default_rng(4))
    r2, d2 = rgb.copy(), depth.copy()
    out = apply_rain(r2, d2, 100.0, np.random.default_rng(4), out_rgb=r2, out_depth=d2)
    assert out[0] is r2 and out[1] is d2
    assert np.array_equal(r2, ref[0]) and np.array_equal(d2, ref[1])


def test_batch_frames_differ_and_match_shape():
    rgb = np.full((2, 3, 3, 40, 40), 80, np.uint8)
    depth = np.full((2, 3, 1, 40, 40), 100, np.uint8)
    out_rgb, out_depth = apply_rain(rgb, depth, 100.0, np.random.default_rng(0))
    assert out_rgb.shape == rgb.shape and out_depth.shape == depth.shape
    assert not np.array_equal(out_rgb[0, 0], out_rgb[0, 1])


def test_apply_weather_hook():
    rgb, depth = _frame()
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    r, d = apply_weather(rgb, depth, WEATHER_PRESETS["sunny"], rng)
    assert r is rgb and d is depth and rng.bit_generator.state == state
    r, d = apply_weather(rgb, depth, WEATHER_PRESETS["rain"], rng)
    ref = apply_rain(rgb, depth, WEATHER_PRESETS["rain"].precipitation, np.random.default_rng(0))
    assert np.array_equal(r, ref[0]) and np.array_equal(d, ref[1])


def test_bad_inputs():
    rgb, depth = _frame()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        apply_rain(rgb, depth, 120.0, rng)
    with pytest.raises(TypeError):
        apply_rain(rgb.astype(np.float32), depth, 10.0, rng)
    with pytest.raises(ValueError):
        apply_rain(rgb, depth[:, :10], 10.0, rng)
    with pytest.raises(TypeError):
        apply_rain(rgb, depth, 10.0, 123)  # type: ignore[arg-type]


@settings(max_examples=40, deadline=None)
@given(
    lead=st.lists(st.integers(1, 3), max_size=2),
    h=st.integers(1, 40),
    w=st.integers(1, 40),
    channels=st.sampled_from([1, 3]),
    precipitation=st.floats(0.0, 100.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_shapes_dtypes_and_ranges(lead, h, w, channels, precipitation, seed):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (*lead, channels, h, w), dtype=np.uint8)
    depth = rng.integers(0, 256, (*lead, 1, h, w), dtype=np.uint8)
    out_rgb, out_depth = apply_rain(rgb, depth, precipitation, rng)
    assert out_rgb.shape == rgb.shape and out_rgb.dtype == np.uint8
    assert out_depth.shape == depth.shape and out_depth.dtype == np.uint8
    assert np.all(out_rgb >= rgb)  # streaks only brighten
    assert np.array_equal(out_depth == 255, depth == 255)  # no-return pixels kept, none created
