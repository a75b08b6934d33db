"""Planar geometry primitives, compiled with Numba (used inside the step and render kernels).

Conventions: world frame x east, y north, yaw counter-clockwise from +x. A point *left* of a
directed path has positive cross-track error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SHAPE_CIRCLE = 0
SHAPE_BOX = 1


@njit(cache=True, inline="always")
def point_box_distance(px: float, py: float, cx: float, cy: float, yaw: float, hl: float, hw: float) -> float:
    """Signed distance from a point to an oriented box (negative inside)."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    dx = px - cx
    dy = py - cy
    lx = abs(c * dx + s * dy) - hl
    ly = abs(-s * dx + c * dy) - hw
    ox = max(lx, 0.0)
    oy = max(ly, 0.0)
    outside = math.sqrt(ox * ox + oy * oy)
    inside = min(max(lx, ly), 0.0)
    return outside + inside


@njit(cache=True, inline="always")
def point_obstacle_distance(px: float, py: float, obs: np.ndarray) -> float:
    """Signed centre-to-surface distance from a point to one obstacle row (see ``world.OBS_*``)."""
    if obs[0] == SHAPE_CIRCLE:
        return math.hypot(px - obs[1], py - obs[2]) - obs[4]
    return point_box_distance(px, py, obs[1], obs[2], obs[3], obs[4], obs[5])


@njit(cache=True, inline="always")
def ray_circle(ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, r: float) -> float:
    """Smallest positive ``t`` with ``|o + t·d − c| = r``; ``inf`` when missed or when o is inside."""
    fx = ox - cx
    fy = oy - cy
    a = dx * dx + dy * dy
    b = 2.0 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return np.inf
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return np.inf
    t = (-b - math.sqrt(disc)) / (2.0 * a)
    return t if t > 0.0 else np.inf


@njit(cache=True, inline="always")
def ray_box(
    ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, yaw: float, hl: float, hw: float
) -> tuple[float, int, float]:
    """Slab test of a ray against an oriented box.

    Returns:
        ``(t, face_axis, face_u)``: entry parameter (``inf`` when missed or when the origin is
        inside), the hit face's axis (0 = the ±length face, 1 = the ±width face, sign in the
        value: ±1 / ±2) and the coordinate along the hit face in metres from its left end.
    """
    c = math.cos(yaw)
    s = math.sin(yaw)
    rx = ox - cx
    ry = oy - cy
    lox = c * rx + s * ry
    loy = -s * rx + c * ry
    ldx = c * dx + s * dy
    ldy = -s * dx + c * dy
    tmin = -np.inf
    tmax = np.inf
    axis = 0
    if abs(ldx) < 1e-12:
        if abs(lox) > hl:
            return np.inf, 0, 0.0
    else:
        t1 = (-hl - lox) / ldx
        t2 = (hl - lox) / ldx
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > tmin:
            tmin = t1
            axis = 1 if ldx < 0 else -1
        tmax = min(tmax, t2)
    if abs(ldy) < 1e-12:
        if abs(loy) > hw:
            return np.inf, 0, 0.0
    else:
        t1 = (-hw - loy) / ldy
        t2 = (hw - loy) / ldy
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > tmin:
            tmin = t1
            axis = 2 if ldy < 0 else -2
        tmax = min(tmax, t2)
    if tmin > tmax or tmin <= 0.0:
        return np.inf, 0, 0.0
    hx = lox + tmin * ldx
    hy = loy + tmin * ldy
    u = hy + hw if abs(axis) == 1 else hx + hl
    return tmin, axis, u


@njit(cache=True)
def project_on_path(
    path: np.ndarray, n: int, px: float, py: float, hint: int, window: int
) -> tuple[int, float, float]:
    """Project a point on a uniformly resampled polyline, searching near a previous index.

    Args:
        path: (P, 4) rows ``x, y, heading, s``.
        n: number of valid rows.
        px, py: the point.
        hint: segment index found last time (the search is local, so it follows the robot
            along self-approaching curves such as hairpins instead of jumping across).
        window: how many segments either side of ``hint`` to search; ``n`` searches all.

    Returns:
        ``(segment, s, cte)``: segment index, arc length of the foot point, signed lateral
        offset (positive = left of the path direction).
    """
    lo = max(0, hint - window)
    hi = min(n - 1, hint + window + 1)
    best = 1e18
    best_i = lo
    best_t = 0.0
    for i in range(lo, hi):
        ax = path[i, 0]
        ay = path[i, 1]
        ex = path[i + 1, 0] - ax
        ey = path[i + 1, 1] - ay
        ll = ex * ex + ey * ey
        t = ((px - ax) * ex + (py - ay) * ey) / ll if ll > 0 else 0.0
        if t < 0.0:
            t = 0.0 if i > 0 else t
        if t > 1.0:
            t = 1.0 if i < n - 2 else t
        qx = ax + t * ex
        qy = ay + t * ey
        d = (px - qx) ** 2 + (py - qy) ** 2
        if d < best:
            best = d
            best_i = i
            best_t = t
    i = best_i
    ax = path[i, 0]
    ay = path[i, 1]
    ex = path[i + 1, 0] - ax
    ey = path[i + 1, 1] - ay
    seg_len = math.sqrt(ex * ex + ey * ey)
    s = path[i, 3] + best_t * seg_len
    cross = (ex * (py - ay) - ey * (px - ax)) / max(seg_len, 1e-12)
    return i, s, cross


def resample_polyline(points: np.ndarray, ds: float) -> np.ndarray:
    """Resample a polyline at uniform arc-length spacing ``ds``.

    Args:
        points: (K, 2) vertices.
        ds: spacing in metres.

    Returns:
        (P, 4) array of ``x, y, heading, s``; the last row is the polyline's end.
    """
    pts = np.asarray(points, dtype=np.float64)
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = np.concatenate([[True], seg_len > 1e-9])
    pts = pts[keep]
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = cum[-1]
    n = max(2, int(math.floor(total / ds)) + 1)
    s = np.arange(n) * ds
    if total - s[-1] > 1e-6:
        s = np.append(s, total)
    out = np.empty((len(s), 4))
    x = np.interp(s, cum, pts[:, 0])
    y = np.interp(s, cum, pts[:, 1])
    out[:, 0] = x
    out[:, 1] = y
    out[:, 3] = s
    polyline_headings(x, y, out[:, 2])
    return out


def polyline_headings(x: np.ndarray, y: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The heading (rad) at each vertex of a polyline of ≥ 2 points: the direction of the central differences,
    one-sided at the ends (the values of ``np.gradient`` without its generic-axis overhead: scenario
    generation resamples every road several times)."""
    dx = np.empty_like(x)
    dy = np.empty_like(y)
    dx[1:-1] = (x[2:] - x[:-2]) / 2.0
    dy[1:-1] = (y[2:] - y[:-2]) / 2.0
    dx[0], dy[0] = x[1] - x[0], y[1] - y[0]
    dx[-1], dy[-1] = x[-1] - x[-2], y[-1] - y[-2]
    return np.arctan2(dy, dx, out=out)


def offset_polyline(path: np.ndarray, offset: float) -> np.ndarray:
    """Shift a resampled path sideways by ``offset`` metres (positive = left), (K, 2) output."""
    nx = -np.sin(path[:, 2])
    ny = np.cos(path[:, 2])
    return np.stack([path[:, 0] + offset * nx, path[:, 1] + offset * ny], axis=1)


def to_frame(x: np.ndarray, y: np.ndarray, ox: float | np.ndarray, oy: float | np.ndarray,
             yaw: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points ``(x, y)`` as (forward, left) offsets in the frame at ``(ox, oy)`` heading ``yaw``
    (NumPy, broadcasting; e.g. points in the robot frame, or the robot in an obstacle's frame)."""
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = x - ox, y - oy
    return c * dx + s * dy, -s * dx + c * dy


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle to [−π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@njit(cache=True)
def lateral_to_polyline(path: np.ndarray, n: int, px: float, py: float) -> float:
    """Unsigned distance from a point to a resampled polyline, by a coarse pass over every
    10th vertex and a fine pass around the best one (a polyline never comes back within a
    metre of itself here: roads are wider than that)."""
    stride = 10
    best = 1e18
    best_i = 0
    for i in range(0, n, stride):
        d = (path[i, 0] - px) ** 2 + (path[i, 1] - py) ** 2
        if d < best:
            best = d
            best_i = i
    hint = min(max(best_i, 0), n - 2)
    _, _, lat = project_on_path(path, n, px, py, hint, stride + 2)
    return abs(lat)
