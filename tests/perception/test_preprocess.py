"""Preprocessing: each step does measurably what it is for."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from visnav.perception import PreprocessConfig, Preprocessor
from visnav.perception.image_ops import clahe_lightness, fill_invalid_nearest, median_denoise
from visnav.sim.camera import CameraConfig


def smooth_frame(height: int = 64, width: int = 64, seed: int = 0) -> np.ndarray:
    """A smooth synthetic RGB scene (HWC uint8): gradients plus a few blobs."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    img = np.stack([u / width, v / height, 0.5 + 0.3 * np.sin(u / 6) * np.cos(v / 7)], axis=-1) * 200 + 20
    for _ in range(4):
        cx, cy, r = rng.uniform(8, width - 8), rng.uniform(8, height - 8), rng.uniform(4, 9)
        img[(u - cx) ** 2 + (v - cy) ** 2 < r * r] = rng.uniform(30, 230, size=3)
    return img.clip(0, 255).astype(np.uint8)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 10 * np.log10(255.0**2 / mse)


def salt_and_pepper(img: np.ndarray, density: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noisy = img.copy()
    hit = rng.random(img.shape[:2]) < density
    salt = rng.random(img.shape[:2]) < 0.5
    noisy[hit & salt] = 255
    noisy[hit & ~salt] = 0
    return noisy


def raw_obs(rgb_hwc: np.ndarray, depth_hw: np.ndarray | None = None) -> dict[str, np.ndarray]:
    h, w = rgb_hwc.shape[:2]
    depth = depth_hw if depth_hw is not None else np.full((h, w), 128, np.uint8)
    return {
        "rgb": np.ascontiguousarray(rgb_hwc.transpose(2, 0, 1)),
        "depth": depth[None].copy(),
        "state": np.arange(8, dtype=np.float32),
    }


def test_median_denoising_raises_psnr_on_salt_and_pepper():
    clean = smooth_frame()
    noisy = salt_and_pepper(clean, 0.05)
    before, after = psnr(noisy, clean), psnr(median_denoise(noisy, 3), clean)
    assert before < 20.0  # the noise really is destructive
    assert after > before + 8.0, (before, after)


def test_clahe_raises_contrast_of_a_dark_frame():
    dark = (smooth_frame().astype(np.float32) * 0.15).astype(np.uint8)  # a night frame
    pre = Preprocessor(PreprocessConfig(median_denoise=False))  # default CLAHE settings
    enhanced = pre.enhance_rgb(np.ascontiguousarray(dark.transpose(2, 0, 1)))
    lum_before = cv2.cvtColor(dark, cv2.COLOR_RGB2LAB)[..., 0].std()
    lum_after = cv2.cvtColor(enhanced, cv2.COLOR_RGB2LAB)[..., 0].std()
    assert lum_after > 1.5 * lum_before, (lum_before, lum_after)


def test_clahe_keeps_chroma():
    frame = (smooth_frame().astype(np.float32) * 0.3).astype(np.uint8)
    clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(4, 4))
    ab_before = cv2.cvtColor(frame, cv2.COLOR_RGB2LAB)[..., 1:].astype(np.float32)
    ab_after = cv2.cvtColor(clahe_lightness(frame, clahe), cv2.COLOR_RGB2LAB)[..., 1:].astype(np.float32)
    assert np.abs(ab_after - ab_before).mean() < 3.0


def test_preprocessor_output_format_and_state_passthrough():
    pre = Preprocessor(PreprocessConfig(), CameraConfig(k1=-0.2))
    out = pre(raw_obs(smooth_frame()))
    assert out["rgb"].dtype == np.float32 and out["rgb"].shape == (3, 64, 64)
    assert out["depth"].dtype == np.float32 and out["depth"].shape == (1, 64, 64)
    assert 0.0 <= out["rgb"].min() and out["rgb"].max() <= 1.0
    np.testing.assert_array_equal(out["state"], np.arange(8, dtype=np.float32))


def test_all_steps_off_is_plain_scaling():
    cfg = PreprocessConfig(undistort=False, median_denoise=False, clahe=False, depth_fill=False, depth_filter="none")
    frame = smooth_frame()
    depth = np.random.default_rng(0).integers(0, 256, (64, 64), dtype=np.uint8)
    out = Preprocessor(cfg)(raw_obs(frame, depth))
    np.testing.assert_allclose(out["rgb"], frame.transpose(2, 0, 1) / 255.0, atol=1e-6)
    np.testing.assert_allclose(out["depth"][0], depth / 255.0, atol=1e-6)


@pytest.mark.parametrize("method", ["nearest", "inpaint"])
def test_depth_dropouts_are_filled(method):
    v, u = np.mgrid[0:64, 0:64]
    depth = (40 + 2 * u).astype(np.uint8)  # a ramp, no zeros
    holed = depth.copy()
    rng = np.random.default_rng(3)
    holed[rng.random(depth.shape) < 0.1] = 0
    holed[20:24, 30:34] = 0
    cfg = PreprocessConfig(undistort=False, depth_fill_method=method, depth_filter="none")
    out = Preprocessor(cfg).process_depth(holed[None])[0] * 255.0
    assert out.min() > 30  # no hole left
    assert np.abs(out - depth).max() <= 8.0  # filled from neighbours of a smooth ramp


def test_nearest_fill_takes_the_nearest_valid_value():
    depth = np.zeros((5, 5), np.uint8)
    depth[0, 0], depth[4, 4] = 10, 200
    filled = fill_invalid_nearest(depth, 0)
    assert filled[1, 1] == 10 and filled[3, 3] == 200 and filled[0, 1] == 10 and filled[4, 3] == 200


def test_undistortion_maps_a_distorted_grid_back_within_half_a_pixel():
    cam = CameraConfig(width=128, height=128, k1=-0.25, k2=0.05)
    k, dist = cam.camera_matrix(), cam.dist_coeffs()
    # Grid points in the ideal pinhole image, distorted with the lens model.
    gu, gv = np.meshgrid(np.linspace(24, 104, 9), np.linspace(24, 104, 9))
    ideal = np.stack([gu.ravel(), gv.ravel()], axis=1)
    rays = np.concatenate([(ideal - k[:2, 2]) / k[0, 0], np.ones((len(ideal), 1))], axis=1)
    distorted, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, dist)
    distorted = distorted.reshape(-1, 2)
    assert np.abs(distorted - ideal).max() > 3.0  # the lens does move points
    # Render the distorted grid as Gaussian dots, undistort the image, and find the dots.
    v, u = np.mgrid[0:128, 0:128].astype(np.float32)
    image = np.zeros((128, 128), np.float32)
    for x, y in distorted:
        image += np.exp(-((u - x) ** 2 + (v - y) ** 2) / (2 * 1.2**2))
    image8 = (image / image.max() * 255).astype(np.uint8)
    pre = Preprocessor(PreprocessConfig(median_denoise=False, clahe=False), cam)
    undist = pre.enhance_rgb(np.repeat(image8[None], 3, axis=0))[..., 0].astype(np.float32)
    errors = []
    for x, y in ideal:
        x0, y0 = int(round(x)), int(round(y))
        win = undist[y0 - 3 : y0 + 4, x0 - 3 : x0 + 4]
        wy, wx = np.mgrid[y0 - 3 : y0 + 4, x0 - 3 : x0 + 4]
        cx, cy = (win * wx).sum() / win.sum(), (win * wy).sum() / win.sum()
        errors.append(np.hypot(cx - x, cy - y))
    assert max(errors) < 0.5, max(errors)


def test_undistortion_inverts_the_simulators_distortion_maps():
    cam = CameraConfig(width=64, height=64, k1=-0.3)
    ideal = smooth_frame(seed=5)
    map_x, map_y = cam.distortion_maps()
    distorted = cv2.remap(ideal, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    pre = Preprocessor(PreprocessConfig(median_denoise=False, clahe=False), cam)
    restored = pre.enhance_rgb(np.ascontiguousarray(distorted.transpose(2, 0, 1)))
    inner = (slice(12, 52), slice(12, 52))
    assert psnr(restored[inner], ideal[inner]) > psnr(distorted[inner], ideal[inner]) + 5.0


def test_resolution_mismatch_is_an_error():
    pre = Preprocessor(PreprocessConfig(), CameraConfig(width=64, height=64, k1=-0.2))
    with pytest.raises(ValueError, match="camera model"):
        pre(raw_obs(smooth_frame(120, 160)))


@pytest.mark.parametrize("hw", [(64, 64), (128, 128), (120, 160)])
def test_supported_resolutions(hw):
    cam = CameraConfig(width=hw[1], height=hw[0], k1=-0.1)
    out = Preprocessor(PreprocessConfig(), cam)(raw_obs(smooth_frame(*hw)))
    assert out["rgb"].shape == (3, *hw) and out["depth"].shape == (1, *hw)
