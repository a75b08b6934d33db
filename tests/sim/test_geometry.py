"""CTE, clearance and ray-casting primitives, with property tests against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from visnav.sim.geometry import (
    lateral_to_polyline,
    point_box_distance,
    project_on_path,
    ray_box,
    ray_circle,
    resample_polyline,
)

STRAIGHT = resample_polyline(np.array([(0.0, 0.0), (50.0, 0.0)]), 0.1)


def arc_path(radius: float, angle: float = math.pi) -> np.ndarray:
    """Counter-clockwise arc of ``radius`` around the origin, starting at (radius, 0)."""
    t = np.linspace(0.0, angle, 2000)
    return resample_polyline(np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1), 0.1)


@pytest.mark.parametrize(("y", "expected"), [(0.3, 0.3), (-0.4, -0.4), (0.0, 0.0), (2.5, 2.5)])
def test_cte_sign_and_size_on_straight_path(y, expected):
    _, s, cte = project_on_path(STRAIGHT, len(STRAIGHT), 12.34, y, 100, 500)
    assert cte == pytest.approx(expected, abs=1e-9)
    assert s == pytest.approx(12.34, abs=1e-9)


@pytest.mark.parametrize("radius", [2.0, 5.0, 10.0])
@pytest.mark.parametrize("offset", [-0.45, -0.1, 0.2, 0.5])
def test_cte_on_curved_path_is_radial_offset(radius, offset):
    path = arc_path(radius)
    phi = 1.0  # rad along the arc
    r = radius - offset  # left of a counter-clockwise arc is towards the centre
    _, s, cte = project_on_path(path, len(path), r * math.cos(phi), r * math.sin(phi), 0, len(path))
    # the polyline is a chord approximation of the arc: error below sagitta 0.1²/(8R)
    assert cte == pytest.approx(offset, abs=2e-3)
    # the foot point on a chord is off by at most half a chord × offset / radius
    assert s == pytest.approx(radius * phi, abs=0.05 * abs(offset) / radius + 1e-3)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(0.5, 49.5), y=st.floats(-3.0, 3.0))
def test_cte_equals_lateral_coordinate_property(x, y):
    _, s, cte = project_on_path(STRAIGHT, len(STRAIGHT), x, y, int(x / 0.1), 20)
    assert cte == pytest.approx(y, abs=1e-9)
    # at a vertex two segments tie to within rounding; the foot point is then off by ~1e-8
    assert s == pytest.approx(x, abs=1e-6)
    assert lateral_to_polyline(STRAIGHT, len(STRAIGHT), x, y) == pytest.approx(abs(y), abs=1e-9)


def test_point_box_distance_known_values():
    # box 2 × 1 (half 1 × 0.5) at origin, rotated 90°: spans x ∈ [-0.5, 0.5], y ∈ [-1, 1]
    yaw = math.pi / 2
    assert point_box_distance(2.0, 0.0, 0.0, 0.0, yaw, 1.0, 0.5) == pytest.approx(1.5)
    assert point_box_distance(0.0, 3.0, 0.0, 0.0, yaw, 1.0, 0.5) == pytest.approx(2.0)
    assert point_box_distance(1.5, 2.0, 0.0, 0.0, yaw, 1.0, 0.5) == pytest.approx(math.hypot(1.0, 1.0))
    assert point_box_distance(0.0, 0.0, 0.0, 0.0, yaw, 1.0, 0.5) == pytest.approx(-0.5)


def _box_boundary(cx, cy, yaw, hl, hw, n=400):
    t = np.linspace(-1, 1, n)
    edges = [np.stack([t * hl, np.full(n, s * hw)], 1) for s in (-1, 1)]
    edges += [np.stack([np.full(n, s * hl), t * hw], 1) for s in (-1, 1)]
    local = np.concatenate(edges)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]], 1)


@settings(max_examples=100, deadline=None)
@given(px=st.floats(-4, 4), py=st.floats(-4, 4), yaw=st.floats(-math.pi, math.pi),
       hl=st.floats(0.1, 1.5), hw=st.floats(0.1, 1.0))
def test_point_box_distance_matches_boundary_sampling(px, py, yaw, hl, hw):
    d = point_box_distance(px, py, 0.3, -0.2, yaw, hl, hw)
    if d > 0:
        pts = _box_boundary(0.3, -0.2, yaw, hl, hw)
        brute = np.min(np.hypot(pts[:, 0] - px, pts[:, 1] - py))
        assert d == pytest.approx(brute, abs=0.01)


@settings(max_examples=150, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), cx=st.floats(-5, 5), cy=st.floats(-5, 5), r=st.floats(0.1, 2.0))
def test_ray_circle_hit_lies_on_circle(angle, cx, cy, r):
    dx, dy = math.cos(angle), math.sin(angle)
    t = ray_circle(0.0, 0.0, dx, dy, cx, cy, r)
    # an origin on the circle itself (within rounding) may count as inside or as a hit at t ≈ 0
    assume(abs(math.hypot(cx, cy) - r) > 1e-9)
    inside = math.hypot(cx, cy) <= r
    if inside:
        assert t == math.inf
        return
    # closest approach of the ray's line to the centre decides a hit
    along = cx * dx + cy * dy
    miss = math.hypot(cx - along * dx, cy - along * dy)
    if along > 0 and miss < r * 0.999:
        assert math.isfinite(t)
        assert math.hypot(t * dx - cx, t * dy - cy) == pytest.approx(r, abs=1e-6)
    elif miss > r * 1.001 or along < -r:
        assert t == math.inf


@settings(max_examples=150, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), yaw=st.floats(-math.pi, math.pi), cx=st.floats(1.5, 6),
       cy=st.floats(-3, 3), hl=st.floats(0.1, 1.0), hw=st.floats(0.1, 1.0))
def test_ray_box_hit_is_on_surface_and_first(angle, yaw, cx, cy, hl, hw):
    dx, dy = math.cos(angle), math.sin(angle)
    t, axis, u = ray_box(0.0, 0.0, dx, dy, cx, cy, yaw, hl, hw)
    if math.isfinite(t):
        assert abs(point_box_distance(t * dx, t * dy, cx, cy, yaw, hl, hw)) < 1e-6
        # no sample of the ray before t is inside the box
        ts = np.linspace(0, t * 0.999, 200)
        assert all(point_box_distance(s * dx, s * dy, cx, cy, yaw, hl, hw) > -1e-9 for s in ts)
        assert abs(axis) in (1, 2)
        face = 2 * hw if abs(axis) == 1 else 2 * hl
        assert -1e-6 <= u <= face + 1e-6
    else:
        ts = np.linspace(0, 15, 3000)
        assert all(point_box_distance(s * dx, s * dy, cx, cy, yaw, hl, hw) > -1e-3 for s in ts)
