"""The optional ``scan`` observation: a virtual laser scan of the depth image."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.envs.depth_scan import DepthScan
from visnav.sim.camera import CameraConfig

KEYS = ("rgb", "depth", "state", "scan")


def synthetic_frame(cam: CameraConfig, wall_forward: float, wall_cols: tuple[int, int], wall_top: float,
                    wall_base: float = 0.0, ceiling: float | None = None) -> np.ndarray:
    """(1, 1, H, W) uint8 depth of a flat floor (and optional ceiling) with a wall facing the camera at forward
    distance ``wall_forward`` over image columns ``wall_cols`` (from ``wall_base`` to ``wall_top`` metres high)."""
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    x = (u + 0.5 - cam.width / 2) / cam.focal
    y = (v + 0.5 - cam.height / 2) / cam.focal
    norm = np.sqrt(1 + x**2 + y**2)
    with np.errstate(divide="ignore"):
        forward = np.where(y > 0, cam.mount_height / y, np.inf)  # the floor
        if ceiling is not None:
            forward = np.where(y < 0, (ceiling - cam.mount_height) / -y, forward)
    height_at_wall = cam.mount_height - y * wall_forward
    on_wall = ((u >= wall_cols[0]) & (u < wall_cols[1]) & (height_at_wall >= wall_base)
               & (height_at_wall <= wall_top) & (wall_forward < forward))
    forward = np.where(on_wall, wall_forward, forward)
    code = np.round(255 * np.minimum(forward * norm, cam.depth_range) / cam.depth_range)
    return code.astype(np.uint8)[None, None]


@settings(max_examples=40, deadline=None)
@given(forward=st.floats(0.5, 12.0), c0=st.integers(0, 60), span=st.integers(1, 20), top=st.floats(1.0, 3.0),
       tunnel=st.booleans())
def test_scan_is_the_ground_range_of_the_wall_and_ignores_floor_and_ceiling(forward, c0, span, top, tunnel):
    cam = CameraConfig()
    cols = (c0, min(64, c0 + span))
    # (a wall at least 1 m high: a lower one far away can fall between two pixel rows of the 0.1–1.5 m band)
    frame = synthetic_frame(cam, forward, cols, top, ceiling=2.4 if tunnel else None)
    scan = DepthScan(cam)(frame)[0]
    x = (np.arange(64) + 0.5 - 32) / cam.focal
    expected = forward * np.sqrt(1 + x**2) / cam.depth_range
    in_wall = np.zeros(64, bool)
    in_wall[cols[0]:cols[1]] = True
    # one depth code (range/255) of quantisation, stretched by the pixel's slant
    tol = np.sqrt(1 + x**2 + 0.25) / 255 + 1e-6
    np.testing.assert_array_less(np.abs(scan[in_wall] - np.minimum(expected[in_wall], 1.0)), tol[in_wall])
    assert (scan[~in_wall] == 1.0).all()  # the floor, the ceiling and the sky are not obstacles


def test_an_overhead_lintel_is_not_an_obstacle_but_a_low_box_is():
    cam = CameraConfig()
    lintel = synthetic_frame(cam, 3.0, (20, 40), wall_top=3.0, wall_base=2.0)
    assert (DepthScan(cam)(lintel) == 1.0).all()
    box = synthetic_frame(cam, 3.0, (20, 40), wall_top=0.3)
    assert np.allclose(DepthScan(cam)(box)[0, 25:35], 3.0 * np.sqrt(1 + ((np.arange(25, 35) + 0.5 - 32) / 32) ** 2)
                       / 20, atol=0.01)


def test_distorted_camera_measures_the_wall_ahead_at_its_distance():
    cam = CameraConfig(k1=-0.2)
    # a full-width wall 4 m ahead, rendered through the lens: pixel (u, v) shows the pinhole point maps give
    pinhole = synthetic_frame(CameraConfig(), 4.0, (0, 64), wall_top=3.0)[0, 0]
    mx, my = cam.distortion_maps()
    ix = np.clip(np.round(mx).astype(int), 0, 63)
    iy = np.clip(np.round(my).astype(int), 0, 63)
    frame = pinhole[iy, ix][None, None]
    scan = DepthScan(cam)(frame)[0]
    centre = scan[30:34] * 20
    assert np.allclose(centre, 4.0, atol=0.15), centre


def test_single_and_vector_env_agree_and_scan_sees_the_obstacle_it_hits():
    kw = {"observation_keys": KEYS, "n_dynamic": 0}
    env = gym.make("VisNav-Dense-v0", **kw)
    vec = make_vector_env("VisNav-Dense-v0", 1, kw)
    obs, _ = env.reset(seed=0)  # driving straight ends on a wall after ~6 s
    vobs, _ = vec.reset(seed=0)
    assert env.observation_space["scan"].contains(obs["scan"])
    scan = DepthScan(env.unwrapped.cfg.camera)
    seen_near = []
    for _ in range(400):
        np.testing.assert_array_equal(obs["scan"], vobs["scan"][0])
        np.testing.assert_array_equal(obs["scan"], scan(obs["depth"][None])[0])
        obs, _, term, trunc, info = env.step(0)
        vobs, *_ = vec.step(np.array([0]))
        if info["obstacle_clearance"] < 1.5:
            # nothing in view is nearer than the nearest obstacle surface (less the robot's footprint ...)
            assert obs["scan"].min() * 20 > info["obstacle_clearance"] - 0.05
            seen_near.append(obs["scan"][24:40].min() * 20 - info["obstacle_clearance"])
        if term or trunc:
            break
    assert info["collision_kind"] == "wall"
    # ... and driving straight into it, the scan ahead reads its distance (the camera sits at the robot's
    # centre; one depth code is 0.08 m)
    assert len(seen_near) > 5 and max(abs(d) for d in seen_near[-5:]) < 0.1, seen_near[-5:]


def test_wrong_frame_shape_is_rejected():
    with pytest.raises(ValueError, match="depth frames must be"):
        DepthScan(CameraConfig())(np.zeros((1, 1, 32, 32), dtype=np.uint8))
