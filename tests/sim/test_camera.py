"""Pixel rays of the pinhole camera model (visnav.sim.camera)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from visnav.sim.camera import CameraConfig


@given(width=st.integers(16, 256), height=st.integers(16, 256), hfov=st.floats(30.0, 140.0))
def test_image_edges_lie_at_half_the_field_of_view_and_the_centre_on_the_axis(width, height, hfov):
    cam = CameraConfig(width=width, height=height, hfov_deg=hfov)
    x, y = cam.pixel_rays(np.array([-0.5, width / 2 - 0.5, width - 0.5]), np.array([height / 2 - 0.5]))
    half = math.tan(math.radians(hfov) / 2)
    np.testing.assert_allclose(x, [-half, 0.0, half], atol=1e-9)
    np.testing.assert_allclose(y, [0.0], atol=1e-9)


def test_rays_project_back_to_their_pixel_through_the_opencv_camera_matrix():
    cam = CameraConfig(width=64, height=48, hfov_deg=90.0)
    v, u = np.mgrid[0:48, 0:64]
    x, y = cam.pixel_rays(u, v)
    k = cam.camera_matrix()
    np.testing.assert_allclose(k[0, 0] * x + k[0, 2], u, atol=1e-9)
    np.testing.assert_allclose(k[1, 1] * y + k[1, 2], v, atol=1e-9)
