"""DIS optical flow and the motion features built on it."""

from __future__ import annotations

import cv2
import numpy as np

from visnav.envs.optical_flow import DenseFlow, FlowConfig, FlowFeatureExtractor, auto_finest_scale


def textured(height: int = 96, width: int = 96, seed: int = 0) -> np.ndarray:
    """Smooth random texture (blurred noise), good for flow."""
    noise = np.random.default_rng(seed).random((height, width)).astype(np.float32)
    return cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2.0), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def shift(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The image content moved by (dx, dy) pixels (sub-pixel, bilinear)."""
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(image, m, image.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def test_dis_recovers_a_known_subpixel_shift():
    a = textured()
    b = shift(a, 1.5, -0.75)
    for dis in (DenseFlow("medium"), DenseFlow(FlowConfig().preset, auto_finest_scale(a.shape[1]))):
        inner = dis(a, b)[16:-16, 16:-16]
        assert abs(np.median(inner[..., 0]) - 1.5) < 0.2
        assert abs(np.median(inner[..., 1]) + 0.75) < 0.2


def test_lateral_motion_shows_in_mean_flow_and_not_in_divergence():
    ext = FlowFeatureExtractor()  # the default config, as deployed
    a = textured(64, 64)
    assert np.all(ext(a) == 0)  # first frame: no predecessor
    feats = ext(shift(a, 1.0, 0.0)).reshape(3, 3, 4)
    expected_dx = 1.0 * 15.0 / 64  # widths per second at 15 fps
    assert abs(np.median(feats[..., 0]) - expected_dx) < 0.05
    assert np.abs(feats[1, 1, 2]) < 0.5 * 15.0 * 0.05  # no expansion in the centre


def test_expansion_gives_positive_divergence_and_inverse_ttc():
    a = textured(64, 64, seed=2)
    scale = 1.04  # the scene grows 4 % per frame: TTC = 25 frames
    m = cv2.getRotationMatrix2D((31.5, 31.5), 0.0, scale)
    b = cv2.warpAffine(a, m, (64, 64), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    ext = FlowFeatureExtractor()
    ext(a)
    feats = ext(b).reshape(3, 3, 4)
    inv_ttc = (scale - 1.0) * 15.0  # 0.6 per second
    assert np.all(feats[..., 3] > 0)
    assert abs(np.median(feats[..., 3]) - inv_ttc) < 0.25
    assert abs(np.median(feats[..., 2]) - 2 * inv_ttc) < 0.6  # divergence = 2 / TTC


def test_reset_forgets_the_previous_frame():
    ext = FlowFeatureExtractor()
    ext(textured(64, 64))
    ext.reset()
    assert np.all(ext(textured(64, 64, seed=9)) == 0)
    assert ext.feature_dim == 36


def test_auto_finest_scale():
    assert [auto_finest_scale(w) for w in (32, 64, 128, 160)] == [0, 1, 2, 2]
