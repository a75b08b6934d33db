"""Procedural scenario layouts: straight roads, curves and S-bends, dense obstacles, urban.

Every instance is fully determined by its :class:`ScenarioSpec` (layout kind + seed + a few
parameters); :func:`generate` builds the :class:`~visnav.sim.world.World`, checks that a
collision-free route exists with the robot's clearance, and deterministically re-draws the
random parts under a derived seed when it does not.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np

from visnav.config import ConfigError
from visnav.sim import world as W
from visnav.sim.geometry import offset_polyline, resample_polyline

LayoutKind = Literal["straight", "curve", "dense", "urban"]
ObstacleType = Literal["none", "box", "cone", "barrier", "wall", "parked_vehicle", "mixed"]
LAYOUT_KINDS: tuple[str, ...] = ("straight", "curve", "dense", "urban")

LANE_WIDTH = 1.2  # metres; lanes sized for small robots (footprint radius 0.25 m)
KERB_WIDTH = 0.15
SIDEWALK_WIDTH = 1.6
LINE_WIDTH = 0.08
TUNNEL_WALL_GAP = 0.35  # wall face distance outside the kerb
CEILING_HEIGHT = 2.4
MIN_GAP = 1.2  # passable gap (m) every dense scene keeps


@dataclass(frozen=True)
class ScenarioSpec:
    """Parameters that fully determine one scenario instance.

    Attributes:
        layout_kind: ``straight | curve | dense | urban``.
        seed: seed of everything random in the instance.
        route_length: start-to-goal length along the reference path in metres (20–60);
            ``None`` draws it from the seed.
        curve_radius: radius of the reference path in bends (2–10 m); ``None`` draws it.
        s_bend: curves only: a second bend the other way.
        obstacle_type: static obstacle type; ``none`` for an empty road.
        n_static: number of static obstacle clusters (dense) or single obstacles; ``None`` draws.
        n_dynamic: number of moving agents (0–5 outside urban scenes).
        tunnel: put a tunnel (roof, walls) over part of the route.
        lane_width: lane width in metres.
        meta: free-form labels carried into ``World.meta`` (e.g. lighting, weather).
    """

    layout_kind: LayoutKind = "straight"
    seed: int = 0
    route_length: float | None = None
    curve_radius: float | None = None
    s_bend: bool = False
    obstacle_type: ObstacleType = "none"
    n_static: int | None = None
    n_dynamic: int = 0
    tunnel: bool = False
    lane_width: float = LANE_WIDTH
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.layout_kind not in LAYOUT_KINDS:
            raise ConfigError(f"layout_kind must be one of {LAYOUT_KINDS}, got {self.layout_kind!r}")
        if self.route_length is not None and not 10.0 <= self.route_length <= 120.0:
            raise ConfigError(f"route_length={self.route_length} outside 10..120 m")
        if self.curve_radius is not None and not 2.0 <= self.curve_radius <= 30.0:
            raise ConfigError(f"curve_radius={self.curve_radius} outside 2..30 m")
        if not 0 <= self.n_dynamic <= 12:
            raise ConfigError(f"n_dynamic={self.n_dynamic} outside 0..12")
        if not 0.8 <= self.lane_width <= 3.0:
            raise ConfigError(f"lane_width={self.lane_width} outside 0.8..3.0 m")


# Obstacle footprints: (shape, half_length, half_width, height, rgb)
_STATIC_PROTOTYPES = {
    "box": (1, 0.25, 0.25, 0.5, (0.62, 0.44, 0.26)),
    "cone": (0, 0.16, 0.16, 0.5, (0.98, 0.45, 0.08)),
    "barrier": (1, 0.45, 0.1, 0.8, (0.85, 0.1, 0.1)),
    "wall": (1, 0.5, 0.12, 1.2, (0.6, 0.6, 0.62)),
    "parked_vehicle": (1, 0.8, 0.42, 1.1, (0.2, 0.35, 0.7)),
}
_KIND_OF = {"box": W.KIND_BOX, "cone": W.KIND_CONE, "barrier": W.KIND_BARRIER, "wall": W.KIND_WALL,
            "parked_vehicle": W.KIND_PARKED}
PEDESTRIAN_RADIUS = 0.25
PEDESTRIAN_HEIGHT = 1.7
VEHICLE_HALF_LENGTH = 0.8
VEHICLE_HALF_WIDTH = 0.42
VEHICLE_HEIGHT = 1.1
_VEHICLE_COLOURS = ((0.75, 0.1, 0.1), (0.9, 0.9, 0.92), (0.1, 0.5, 0.25), (0.95, 0.75, 0.1), (0.3, 0.3, 0.35))
_SHIRT_COLOURS = ((0.8, 0.2, 0.2), (0.2, 0.5, 0.8), (0.9, 0.8, 0.2), (0.3, 0.7, 0.3), (0.6, 0.3, 0.7))


class UnsolvableScenario(RuntimeError):
    """No collision-free route exists in a generated instance."""


@dataclass
class _Builder:
    """Accumulates the parts of a world while a layout is generated."""

    spec: ScenarioSpec
    rng: np.random.Generator
    roads: list[np.ndarray] = field(default_factory=list)
    obstacles: list[list[float]] = field(default_factory=list)
    dynamics: list[list[float]] = field(default_factory=list)
    tracks: list[np.ndarray] = field(default_factory=list)
    crosswalks: list[tuple[int, float]] = field(default_factory=list)
    tunnels: list[tuple[float, float]] = field(default_factory=list)
    path: np.ndarray | None = None
    path_road_s0: float = 0.0
    intersection: tuple[float, float] | None = None

    @property
    def hw(self) -> float:
        return self.spec.lane_width

    def add_obstacle(self, shape, x, y, yaw, hl, hw, height, kind, rgb, zbase=0.0, collides=True):
        row = [0.0] * W.OBS_COLS
        row[W.OBS_SHAPE] = shape
        row[W.OBS_X], row[W.OBS_Y], row[W.OBS_YAW] = x, y, yaw
        row[W.OBS_HL], row[W.OBS_HW] = hl, hw
        row[W.OBS_ZBASE], row[W.OBS_HEIGHT] = zbase, height
        row[W.OBS_KIND] = kind
        row[W.OBS_R], row[W.OBS_G], row[W.OBS_B] = rgb
        row[W.OBS_COLLIDES] = 1.0 if collides else 0.0
        row[W.OBS_ACTIVE] = 1.0
        self.obstacles.append(row)
        self.dynamics.append([0.0] * W.DYN_COLS)
        return len(self.obstacles) - 1

    def add_static(self, type_name: str, x: float, y: float, yaw: float) -> None:
        shape, hl, hw, h, rgb = _STATIC_PROTOTYPES[type_name]
        jitter = 0.9 + 0.2 * self.rng.random()
        rgb = tuple(min(1.0, c * jitter) for c in rgb)
        self.add_obstacle(shape, x, y, yaw, hl, hw, h, _KIND_OF[type_name], rgb)

    def add_pedestrian(self, track: np.ndarray, speed: float, start_t: float, s0: float) -> None:
        k = len(self.tracks)
        self.tracks.append(track)
        x, y = track[0, 0], track[0, 1]
        rgb = _SHIRT_COLOURS[int(self.rng.integers(len(_SHIRT_COLOURS)))]
        j = self.add_obstacle(0, x, y, track[0, 2], PEDESTRIAN_RADIUS, PEDESTRIAN_RADIUS, PEDESTRIAN_HEIGHT,
                              W.KIND_PEDESTRIAN, rgb)
        d = self.dynamics[j]
        d[W.DYN_MODE] = W.MODE_PEDESTRIAN
        d[W.DYN_TRACK] = k
        d[W.DYN_S] = s0
        d[W.DYN_SPEED] = speed
        d[W.DYN_DIR] = 1.0
        d[W.DYN_START_T] = start_t
        d[W.DYN_HOLD] = -1.0
        self._place(j)

    def add_vehicle(self, track: np.ndarray, speed: float, s0: float, lat_from: float, lat_to: float,
                    change_t0: float, change_dur: float, hold: float = -1.0) -> None:
        """A vehicle on ``track``; ``hold`` ≥ 0 makes its lane change a swerve that returns after
        ``hold`` seconds (oncoming vehicles swerve, they do not stay in the robot's lane)."""
        k = len(self.tracks)
        self.tracks.append(track)
        rgb = _VEHICLE_COLOURS[int(self.rng.integers(len(_VEHICLE_COLOURS)))]
        j = self.add_obstacle(1, 0.0, 0.0, 0.0, VEHICLE_HALF_LENGTH, VEHICLE_HALF_WIDTH, VEHICLE_HEIGHT,
                              W.KIND_VEHICLE, rgb)
        d = self.dynamics[j]
        d[W.DYN_MODE] = W.MODE_VEHICLE
        d[W.DYN_TRACK] = k
        d[W.DYN_S] = s0
        d[W.DYN_SPEED] = speed
        d[W.DYN_DIR] = 1.0
        d[W.DYN_LAT_FROM] = lat_from
        d[W.DYN_LAT_TO] = lat_to
        d[W.DYN_CHANGE_T0] = change_t0
        d[W.DYN_CHANGE_DUR] = change_dur
        d[W.DYN_LAT] = lat_from
        d[W.DYN_HOLD] = hold
        self._place(j)

    def _place(self, j: int) -> None:
        """Initial pose of a moving agent from its track state."""
        d = self.dynamics[j]
        o = self.obstacles[j]
        tr = self.tracks[int(d[W.DYN_TRACK])]
        s = min(max(d[W.DYN_S], 0.0), tr[-1, 3])
        i = min(int(s / W.PATH_DS), len(tr) - 1)
        h = tr[i, 2]
        lat = d[W.DYN_LAT_FROM]
        o[W.OBS_X] = tr[i, 0] - math.sin(h) * lat
        o[W.OBS_Y] = tr[i, 1] + math.cos(h) * lat
        o[W.OBS_YAW] = h


def _arc(x, y, heading, radius, angle, step=0.1):
    """Points of an arc starting at (x, y) with ``heading``; positive angle turns left."""
    n = max(2, int(abs(angle) * radius / step) + 1)
    sign = 1.0 if angle > 0 else -1.0
    cx = x - sign * radius * math.sin(heading)
    cy = y + sign * radius * math.cos(heading)
    pts = []
    for k in range(1, n + 1):
        a = heading + angle * k / n
        pts.append((cx + sign * radius * math.sin(a), cy - sign * radius * math.cos(a)))
    return pts, heading + angle


def _road_from_path_points(points: list[tuple[float, float]], lane_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Road centreline from the robot's lane centreline (right-hand traffic: the road centre is
    half a lane to the robot's left)."""
    lane = resample_polyline(np.asarray(points), W.PATH_DS)
    road = resample_polyline(offset_polyline(lane, lane_width / 2.0), W.PATH_DS)
    return lane, road


def _centreline_points(spec: ScenarioSpec, rng: np.random.Generator, length: float) -> list[tuple[float, float]]:
    """Robot-lane centreline from 6 m behind the start to 8 m past the goal (start at origin)."""
    lead_in = 6.0
    pts: list[tuple[float, float]] = [(-lead_in, 0.0), (0.0, 0.0)]
    if spec.layout_kind != "curve":
        pts.append((length + 8.0, 0.0))
        return pts
    radius = spec.curve_radius if spec.curve_radius is not None else float(rng.uniform(2.0, 10.0))
    x, y, h = 0.0, 0.0, 0.0
    straight1 = float(rng.uniform(3.0, 8.0))
    x += straight1
    pts.append((x, y))
    turn_left = bool(rng.random() < 0.5)
    angle = float(rng.uniform(math.radians(60), math.radians(150)))
    if spec.s_bend:
        angle = min(angle, math.radians(100))
    arc_pts, h = _arc(x, y, h, radius, angle if turn_left else -angle)
    pts.extend(arc_pts)
    x, y = pts[-1]
    used = straight1 + radius * angle
    if spec.s_bend:
        mid = float(rng.uniform(1.0, 4.0))
        x += mid * math.cos(h)
        y += mid * math.sin(h)
        pts.append((x, y))
        arc_pts, h = _arc(x, y, h, radius, -angle if turn_left else angle)
        pts.extend(arc_pts)
        x, y = pts[-1]
        used += mid + radius * angle
    rest = max(length - used, 4.0) + 8.0
    pts.append((x + rest * math.cos(h), y + rest * math.sin(h)))
    return pts


def _draw_route_length(spec: ScenarioSpec, rng: np.random.Generator) -> float:
    if spec.route_length is not None:
        return float(spec.route_length)
    return float(rng.uniform(20.0, 60.0))


def _place_dense(b: _Builder, road: np.ndarray, start_s: float, end_s: float) -> None:
    """Clusters of closely spaced static obstacles (centre spacing ≤ 1 m) alternating between
    the two sides of the road; each covers ``block`` metres from its kerb and so leaves a gap
    of at least ``MIN_GAP`` to the opposite kerb."""
    spec = b.spec
    names = list(_STATIC_PROTOTYPES) if spec.obstacle_type in ("mixed", "none") else [spec.obstacle_type]
    s = start_s + float(b.rng.uniform(0.0, 3.0))
    side = 1.0 if b.rng.random() < 0.5 else -1.0
    limit = spec.n_static if spec.n_static is not None else 99
    count = 0
    while s < end_s and count < limit:
        name = names[int(b.rng.integers(len(names)))]
        block = 2.0 * b.hw - MIN_GAP - float(b.rng.uniform(0.05, 0.3))
        i = min(int(s / W.PATH_DS), len(road) - 1)
        h = road[i, 2]

        def at(lat: float, along: float, x=road[i, 0], y=road[i, 1], h=h) -> tuple[float, float]:
            """World point ``lat`` metres left of the road centre and ``along`` metres ahead."""
            return x - math.sin(h) * lat + math.cos(h) * along, y + math.cos(h) * lat + math.sin(h) * along

        rows = 1 + int(b.rng.random() < 0.5)
        shape, hl, hw, height, rgb = _STATIC_PROTOTYPES[name]
        for row in range(rows):
            along = 0.8 * row
            if name in ("barrier", "wall"):
                # long obstacles stand across the lane, their length cut to the block
                cx, cy = at(side * (b.hw - block / 2.0), along)
                b.add_obstacle(shape, cx, cy, h + math.pi / 2, block / 2.0, hw, height, _KIND_OF[name], rgb)
            elif name == "parked_vehicle":
                cx, cy = at(side * (b.hw - block + hw), along * 2.5)
                b.add_static(name, cx, cy, h)
                break
            else:
                k = 0
                while True:
                    lat_from_kerb = hw + 0.05 + 0.8 * k
                    if lat_from_kerb + hw > block:
                        break
                    cx, cy = at(side * (b.hw - lat_from_kerb), along)
                    b.add_static(name, cx, cy, h)
                    k += 1
        count += 1
        side = -side
        s += float(b.rng.uniform(4.5, 8.0))


def _place_moving(b: _Builder, lane: np.ndarray, road: np.ndarray, route_len: float, n: int) -> None:
    """Pedestrians crossing the road and oncoming or same-direction vehicles (with lane changes)."""
    for k in range(n):
        if b.rng.random() < 0.55:
            s_cross = float(b.rng.uniform(8.0, max(9.0, route_len - 3.0)))
            i = min(int(s_cross / W.PATH_DS), len(road) - 1)
            x, y, h = road[i, 0], road[i, 1], road[i, 2]
            half = b.hw + KERB_WIDTH + 0.8
            sgn = 1.0 if b.rng.random() < 0.5 else -1.0
            nx, ny = -math.sin(h) * sgn, math.cos(h) * sgn
            pts = np.array([(x - nx * half, y - ny * half), (x + nx * half, y + ny * half)])
            track = resample_polyline(pts, W.PATH_DS)
            speed = float(b.rng.uniform(0.8, 1.4))
            b.add_pedestrian(track, speed, start_t=float(b.rng.uniform(0.0, 6.0)),
                             s0=float(b.rng.uniform(0.0, track[-1, 3])))
            b.crosswalks.append((0, s_cross + b.path_road_s0))
        else:
            oncoming = b.rng.random() < 0.6
            speed = float(b.rng.uniform(1.0, 2.2))
            if oncoming:
                # drive the road backwards in the left lane
                track = resample_polyline(road[::-1, :2], W.PATH_DS)
                s0 = float(b.rng.uniform(0.2, 0.7)) * track[-1, 3]
                lat = -b.hw / 2.0
            else:
                track = road
                s0 = float(b.rng.uniform(12.0, max(13.0, route_len * 0.6))) + b.path_road_s0
                lat = -b.hw / 2.0
            change = b.rng.random() < 0.5
            lat_to = -lat if change else lat
            change_dur = float(b.rng.uniform(1.5, 3.0)) if change else 0.0
            # oncoming swerves hold as long as the change took (no extra draw: worlds stay as before)
            b.add_vehicle(track, speed, s0, lat, lat_to, change_t0=float(b.rng.uniform(1.0, 8.0)),
                          change_dur=change_dur, hold=change_dur if oncoming else -1.0)
        del k


def _place_tunnel(b: _Builder, road: np.ndarray, s0: float, s1: float) -> None:
    """Walls along both sides and portal headers at both ends of road span [s0, s1]."""
    off = b.hw + KERB_WIDTH + TUNNEL_WALL_GAP
    seg = 1.0
    s = s0
    wall_rgb = (0.55, 0.55, 0.55)
    while s < s1 - 1e-6:
        sm = min(s + seg, s1)
        i = min(int(0.5 * (s + sm) / W.PATH_DS), len(road) - 1)
        x, y, h = road[i, 0], road[i, 1], road[i, 2]
        for side in (-1.0, 1.0):
            b.add_obstacle(1, x - math.sin(h) * side * (off + 0.15), y + math.cos(h) * side * (off + 0.15), h,
                           0.5 * (sm - s) + 0.02, 0.15, CEILING_HEIGHT + 0.3, W.KIND_TUNNEL, wall_rgb)
        s = sm
    for sp in (s0, s1):
        i = min(int(sp / W.PATH_DS), len(road) - 1)
        x, y, h = road[i, 0], road[i, 1], road[i, 2]
        b.add_obstacle(1, x, y, h, 0.15, off + 0.3, 0.5, W.KIND_TUNNEL, (0.5, 0.5, 0.52), zbase=CEILING_HEIGHT,
                       collides=False)
    b.tunnels.append((s0 - b.path_road_s0, s1 - b.path_road_s0))


def _urban(b: _Builder, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Main road with an intersection at mid-route, cross traffic, crossing pedestrians and
    lane-changing vehicles."""
    lane, road = _road_from_path_points([(-6.0, 0.0), (0.0, 0.0), (length + 8.0, 0.0)], b.hw)
    b.roads.append(road)
    xi = float(b.rng.uniform(0.35, 0.6)) * length
    yc = b.hw / 2.0  # main road centre line y
    cross_len = 40.0
    cross = resample_polyline(np.array([(xi, yc - cross_len / 2), (xi, yc + cross_len / 2)]), W.PATH_DS)
    b.roads.append(cross)
    b.intersection = (xi, yc)
    n_cross = 1 + int(b.rng.integers(0, 3))
    for _ in range(n_cross):
        northbound = b.rng.random() < 0.5
        track = cross if northbound else resample_polyline(cross[::-1, :2], W.PATH_DS)
        b.add_vehicle(track, float(b.rng.uniform(1.2, 2.2)), float(b.rng.uniform(0.0, 12.0)),
                      -b.hw / 2.0, -b.hw / 2.0, 0.0, 0.0)
    n_ped = 1 + int(b.rng.integers(0, 3))
    for _ in range(n_ped):
        s_cross = float(b.rng.choice([xi - b.hw - 1.5, xi + b.hw + 1.5, float(b.rng.uniform(6.0, length - 3.0))]))
        s_cross = min(max(s_cross, 6.0), length - 2.0)
        half = b.hw + KERB_WIDTH + 0.8
        sgn = 1.0 if b.rng.random() < 0.5 else -1.0
        pts = np.array([(s_cross, yc - sgn * half), (s_cross, yc + sgn * half)])
        track = resample_polyline(pts, W.PATH_DS)
        b.add_pedestrian(track, float(b.rng.uniform(0.8, 1.4)), float(b.rng.uniform(0.0, 8.0)),
                         float(b.rng.uniform(0.0, track[-1, 3])))
        b.crosswalks.append((0, s_cross + 6.0))
    n_lane = int(b.rng.integers(1, 3))
    for _ in range(n_lane):
        oncoming = b.rng.random() < 0.5
        if oncoming:
            track = resample_polyline(road[::-1, :2], W.PATH_DS)
            s0 = float(b.rng.uniform(0.3, 0.8)) * track[-1, 3]
        else:
            track = road
            s0 = float(b.rng.uniform(14.0, max(15.0, length * 0.7)))
        speed = float(b.rng.uniform(1.0, 2.2))
        t0 = float(b.rng.uniform(1.0, 8.0))
        dur = float(b.rng.uniform(1.5, 3.0))
        b.add_vehicle(track, speed, s0, -b.hw / 2.0, b.hw / 2.0, t0, dur, hold=dur if oncoming else -1.0)
    return lane, road


def _build(spec: ScenarioSpec, rng: np.random.Generator) -> W.World:
    b = _Builder(spec, rng)
    length = _draw_route_length(spec, rng)
    b.path_road_s0 = 6.0
    if spec.layout_kind == "urban":
        lane, road = _urban(b, length)
    else:
        lane, road = _road_from_path_points(_centreline_points(spec, rng, length), spec.lane_width)
        b.roads.append(road)
    # reference path: the robot's lane from the start (s = 6 m on the lane polyline) to the goal
    s_start = 6.0
    s_goal = min(s_start + length, lane[-1, 3] - 6.0)
    i0 = int(round(s_start / W.PATH_DS))
    i1 = int(round(s_goal / W.PATH_DS))
    path = resample_polyline(lane[i0 : i1 + 1, :2], W.PATH_DS)
    b.path = path
    route_len = path[-1, 3]
    if spec.layout_kind == "dense":
        _place_dense(b, road, s_start + 5.0, s_start + route_len - 2.5)
    elif spec.obstacle_type != "none":
        n = spec.n_static if spec.n_static is not None else int(rng.integers(1, 4))
        saved = spec.n_static
        b.spec = replace(spec, n_static=n)
        _place_dense(b, road, s_start + 8.0, s_start + route_len - 3.0)
        b.spec = replace(b.spec, n_static=saved)
    if spec.tunnel:
        t0 = s_start + float(rng.uniform(0.25, 0.45)) * route_len
        t1 = min(t0 + float(rng.uniform(10.0, 18.0)), s_start + route_len + 4.0)
        _place_tunnel(b, road, t0, t1)
    if spec.layout_kind != "urban" and spec.n_dynamic > 0:
        _place_moving(b, lane, road, route_len, spec.n_dynamic)
    elif spec.layout_kind == "urban" and spec.n_dynamic > 0:
        _place_moving(b, lane, road, route_len, max(0, spec.n_dynamic - len(b.tracks)))
    raster, origin, cell = _rasterise(b, path)
    start = (float(path[0, 0]), float(path[0, 1]), float(path[0, 2]))
    goal = (float(path[-1, 0]), float(path[-1, 1]))
    obstacles = np.array(b.obstacles, dtype=np.float64).reshape(-1, W.OBS_COLS)
    dynamics = np.array(b.dynamics, dtype=np.float64).reshape(-1, W.DYN_COLS)
    meta = dict(spec.meta)
    meta.update(layout_kind=spec.layout_kind, seed=spec.seed, route_length=float(route_len))
    return W.World(
        path=path, roads=b.roads, road_half_widths=[spec.lane_width] * len(b.roads), obstacles=obstacles,
        dynamics=dynamics, tracks=b.tracks, raster=raster, raster_origin=origin, cell=cell, start=start,
        goal=goal, tunnels=b.tunnels, meta=meta,
    )


def _to_px(points: np.ndarray, origin: tuple[float, float], cell: float, shift: int = 3) -> np.ndarray:
    scale = float(1 << shift) / cell
    px = np.round((points[:, :2] - np.asarray(origin)) * scale).astype(np.int32)
    return px.reshape(-1, 1, 2)


def _rasterise(b: _Builder, path: np.ndarray) -> tuple[np.ndarray, tuple[float, float], float]:
    """Paint the ground-material raster: grass, sidewalks, kerbs, asphalt, lines, goal, roofs."""
    hw = b.hw
    margin = hw + KERB_WIDTH + SIDEWALK_WIDTH + 1.0
    allpts = np.concatenate([r[:, :2] for r in b.roads])
    lo = allpts.min(axis=0) - margin
    hi = allpts.max(axis=0) + margin
    extent = hi - lo
    cell = max(W.MIN_CELL, math.sqrt(extent[0] * extent[1] / W.RASTER_CAPACITY) * 1.001)
    w = int(math.ceil(extent[0] / cell))
    h = int(math.ceil(extent[1] / cell))
    origin = (float(lo[0]), float(lo[1]))
    img = np.zeros((h, w), dtype=np.uint8)
    shift = 3

    def thick(metres: float) -> int:
        return max(1, int(round(metres / cell)))

    def poly(points: np.ndarray, value: int, width_m: float) -> None:
        # thick lines put a round cap on every vertex: simplify first (1 cm tolerance)
        simple = cv2.approxPolyDP(np.ascontiguousarray(points[:, :2], dtype=np.float32), 0.01, False)
        cv2.polylines(img, [_to_px(simple.reshape(-1, 2), origin, cell, shift)], False, int(value),
                      thick(width_m), lineType=cv2.LINE_8, shift=shift)

    for road in b.roads:
        poly(road, W.MAT_SIDEWALK, 2 * (hw + KERB_WIDTH + SIDEWALK_WIDTH))
    for road in b.roads:
        poly(road, W.MAT_KERB, 2 * (hw + KERB_WIDTH))
    for road in b.roads:
        poly(road, W.MAT_ASPHALT, 2 * hw)
    for road in b.roads:
        for side in (-1.0, 1.0):
            poly(offset_polyline(road, side * (hw - 0.1)), W.MAT_EDGE_LINE, LINE_WIDTH)
        # dashed centre line: 1 m on, 1 m off, drawn in one call
        step = int(round(1.0 / W.PATH_DS))
        starts = np.arange(0, len(road) - step, 2 * step)
        if len(starts):
            # each dash: its start, middle and end point (the road converted to pixels once)
            road_px = _to_px(road, origin, cell, shift)
            dashes = list(road_px[starts[:, None] + np.arange(0, step + 1, step // 2)])
            cv2.polylines(img, dashes, False, int(W.MAT_CENTRE_LINE), thick(LINE_WIDTH * 1.2),
                          lineType=cv2.LINE_8, shift=shift)
    if b.intersection is not None:
        # clear the lines inside the junction box
        x, y = b.intersection
        half = hw
        box = np.array([(x - half, y - half), (x + half, y - half), (x + half, y + half), (x - half, y + half)])
        cv2.fillConvexPoly(img, _to_px(box, origin, cell, shift), int(W.MAT_ASPHALT), shift=shift)
    # zebra crossings where pedestrians cross
    for road_idx, s_cross in b.crosswalks:
        road = b.roads[road_idx]
        i = min(int(s_cross / W.PATH_DS), len(road) - 1)
        x, y, hd = road[i, 0], road[i, 1], road[i, 2]
        tx, ty, nx, ny = math.cos(hd), math.sin(hd), -math.sin(hd), math.cos(hd)
        stripe = 0.25
        lat = -hw + 0.15
        while lat < hw - 0.15:
            quad = np.array([
                (x + nx * lat - tx * 0.4, y + ny * lat - ty * 0.4),
                (x + nx * (lat + stripe) - tx * 0.4, y + ny * (lat + stripe) - ty * 0.4),
                (x + nx * (lat + stripe) + tx * 0.4, y + ny * (lat + stripe) + ty * 0.4),
                (x + nx * lat + tx * 0.4, y + ny * lat + ty * 0.4),
            ])
            cv2.fillConvexPoly(img, _to_px(quad, origin, cell, shift), int(W.MAT_CROSSWALK), shift=shift)
            lat += 2 * stripe
    # chequered goal band across the robot's lane and a start line
    gx, gy, gh = path[-1, 0], path[-1, 1], path[-1, 2]
    _chequer(img, origin, cell, gx, gy, gh, hw, shift)
    sx, sy, sh = path[0, 0], path[0, 1], path[0, 2]
    tx, ty, nx, ny = math.cos(sh), math.sin(sh), -math.sin(sh), math.cos(sh)
    line = np.array([(sx - nx * hw / 2, sy - ny * hw / 2), (sx + nx * hw / 2, sy + ny * hw / 2)])
    poly(line, W.MAT_START, 0.12)
    # tunnel roofs
    if b.tunnels:
        roof = np.zeros_like(img)
        road = b.roads[0]
        for s0, s1 in b.tunnels:
            i0 = int((s0 + b.path_road_s0) / W.PATH_DS)
            i1 = int((s1 + b.path_road_s0) / W.PATH_DS)
            seg = road[max(0, i0) : min(len(road), i1 + 1)]
            if len(seg) >= 2:
                # a filled band (thick polylines would add round caps beyond the portals)
                half = hw + KERB_WIDTH + TUNNEL_WALL_GAP + 0.3
                band = np.concatenate([offset_polyline(seg, half), offset_polyline(seg, -half)[::-1]])
                cv2.fillPoly(roof, [_to_px(band, origin, cell, shift)], 1, lineType=cv2.LINE_8, shift=shift)
        img[roof > 0] |= W.ROOF_BIT
    return img, origin, cell


def _chequer(img, origin, cell, gx, gy, gh, hw, shift) -> None:
    tx, ty, nx, ny = math.cos(gh), math.sin(gh), -math.sin(gh), math.cos(gh)
    sq = 0.2
    n_lat = int(round(hw / sq))
    # all squares' corners at once (two rows along the heading, n_lat across), then converted to
    # pixels in one call; the fills stay one convex polygon each
    a, k = np.meshgrid(np.arange(-1, 1), np.arange(n_lat), indexing="ij")
    a, k = a.ravel(), k.ravel()
    lat = -hw / 2 + k * sq
    along = a * sq
    corners = np.stack([
        np.stack([gx + tx * along + nx * lat, gy + ty * along + ny * lat], axis=1),
        np.stack([gx + tx * (along + sq) + nx * lat, gy + ty * (along + sq) + ny * lat], axis=1),
        np.stack([gx + tx * (along + sq) + nx * (lat + sq), gy + ty * (along + sq) + ny * (lat + sq)], axis=1),
        np.stack([gx + tx * along + nx * (lat + sq), gy + ty * along + ny * (lat + sq)], axis=1),
    ], axis=1)
    quads = _to_px(corners.reshape(-1, 2), origin, cell, shift).reshape(len(a), 4, 1, 2)
    for quad, parity in zip(quads, (k + a) % 2, strict=True):
        cv2.fillConvexPoly(img, quad, int(W.MAT_GOAL_A if parity == 0 else W.MAT_GOAL_B), shift=shift)


DRIVABLE_MATERIALS = (W.MAT_ASPHALT, W.MAT_CENTRE_LINE, W.MAT_EDGE_LINE, W.MAT_GOAL_A, W.MAT_GOAL_B,
                      W.MAT_CROSSWALK, W.MAT_PARKING_LINE, W.MAT_START)
_DRIVABLE_LUT = np.isin(np.arange(256) & W.MAT_MASK, DRIVABLE_MATERIALS).astype(np.uint8)


@functools.lru_cache(maxsize=16)
def _clearance_kernel(clearance: float, cell: float) -> np.ndarray:
    """Structuring element of the grid offsets within ``clearance`` metres of a pixel.

    Distance is the 5×5 chamfer metric of ``cv2.distanceTransform(DIST_L2, 5)``: the kernel is that
    transform of one zero pixel, thresholded as :func:`free_space` thresholds distances. Eroding a mask
    by it clears exactly the pixels whose distance transform is not above ``clearance`` (the chamfer
    distance to a set is the least distance to its pixels), at a fraction of the cost.
    """
    r = int(math.ceil(clearance / cell)) + 2
    single = np.ones((2 * r + 1, 2 * r + 1), dtype=np.uint8)
    single[r, r] = 0
    dist = cv2.distanceTransform(single, cv2.DIST_L2, 5) * cell
    return (~(dist > clearance)).astype(np.uint8)


def _clear_of(mask: np.ndarray, clearance: float, cell: float) -> np.ndarray:
    """Pixels of ``mask`` (uint8, 0 = blocked) more than ``clearance`` metres from every blocked pixel
    (beyond the grid counts as open, as in ``cv2.distanceTransform``)."""
    return cv2.erode(mask, _clearance_kernel(clearance, cell), borderType=cv2.BORDER_CONSTANT, borderValue=1)


def _free_mask(world: W.World, robot_radius: float, obstacle_clearance: float, cell: float) -> np.ndarray:
    """:func:`free_space`'s grid as uint8 (1 = free)."""
    scale = world.cell / cell
    h = max(1, int(round(world.raster.shape[0] * scale)))
    w = max(1, int(round(world.raster.shape[1] * scale)))
    drivable = cv2.LUT(cv2.resize(world.raster, (w, h), interpolation=cv2.INTER_NEAREST), _DRIVABLE_LUT)
    free = _clear_of(drivable, robot_radius + 0.5 * cell, cell)
    blocked = np.zeros((h, w), dtype=np.uint8)  # 1 = covered by a static obstacle
    shift = 3
    for o, motion in zip(world.obstacles, world.dynamics, strict=True):
        if o[W.OBS_COLLIDES] == 0 or motion[W.DYN_MODE] != W.MODE_STATIC:
            continue
        if o[W.OBS_SHAPE] == 0:
            centre = _to_px(np.array([[o[W.OBS_X], o[W.OBS_Y]]]), world.raster_origin, cell, shift)[0, 0]
            cv2.circle(blocked, (int(centre[0]), int(centre[1])), int(round(o[W.OBS_HL] / cell * 8)), 1, -1,
                       shift=shift)
        else:
            c, s = math.cos(o[W.OBS_YAW]), math.sin(o[W.OBS_YAW])
            hl, hw = o[W.OBS_HL], o[W.OBS_HW]
            corners = np.array([(o[W.OBS_X] + c * a * hl - s * bb * hw, o[W.OBS_Y] + s * a * hl + c * bb * hw)
                                for a, bb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            cv2.fillConvexPoly(blocked, _to_px(corners, world.raster_origin, cell, shift), 1, shift=shift)
    x, y, bw, bh = cv2.boundingRect(blocked)
    if bw > 0:
        # only pixels within the kernel's reach of the obstacles' bounding box can lose clearance,
        # and every blocked pixel that reaches them lies inside it: erode just that window
        kernel = _clearance_kernel(obstacle_clearance + 0.5 * cell, cell)
        r = kernel.shape[0] // 2
        y0, y1, x0, x1 = max(0, y - r), min(h, y + bh + r), max(0, x - r), min(w, x + bw + r)
        window = _clear_of(1 - blocked[y0:y1, x0:x1], obstacle_clearance + 0.5 * cell, cell)
        free[y0:y1, x0:x1] &= window
    return free


def free_space(world: W.World, robot_radius: float = 0.25, obstacle_clearance: float = 0.52,
               cell: float = 0.1) -> tuple[np.ndarray, tuple[float, float], float]:
    """Occupancy of robot-centre positions that keep clear of kerbs and static obstacles.

    A position is free when its 5×5 chamfer distance (``cv2.distanceTransform(DIST_L2, 5)``) to
    the nearest non-drivable cell exceeds ``robot_radius`` and to the nearest static obstacle
    exceeds ``obstacle_clearance``, both plus half a cell.

    Args:
        world: the instance.
        robot_radius: kerb clearance needed (contact rule).
        obstacle_clearance: obstacle clearance needed (the sustained-proximity rule's 0.5 m plus
            a small margin, so a planned route never triggers it).
        cell: grid resolution in metres.

    Returns:
        ``(free, origin, cell)``: boolean grid (rows = y), its world origin and cell size.
    """
    return _free_mask(world, robot_radius, obstacle_clearance, cell).astype(bool), world.raster_origin, cell


def is_solvable(world: W.World, robot_radius: float = 0.25) -> bool:
    """True when start and goal are connected (8-connected) through :func:`free_space`."""
    cell = 0.1
    free = _free_mask(world, robot_radius, 0.52, cell)
    origin = world.raster_origin

    def pixel(x: float, y: float) -> tuple[int, int] | None:
        ix = int((x - origin[0]) / cell)
        iy = int((y - origin[1]) / cell)
        if not (0 <= iy < free.shape[0] and 0 <= ix < free.shape[1]) or not free[iy, ix]:
            return None
        return ix, iy

    a = pixel(world.start[0], world.start[1])
    b = pixel(world.goal[0], world.goal[1])
    if a is None or b is None:
        return False
    # fill the start's component only (cheaper than labelling every component of the grid)
    cv2.floodFill(free, None, a, 2, 0, 0, 8)
    return bool(free[b[1], b[0]] == 2)


MAX_ATTEMPTS = 20


def generate(spec: ScenarioSpec) -> W.World:
    """Build the instance of ``spec``; deterministic for a given spec.

    The random parts are drawn from ``numpy.random.default_rng(spec.seed)``; if the result is
    not solvable, they are drawn again from seeds derived from ``spec.seed`` (the attempt count
    is recorded in ``world.meta['attempt']``).

    Raises:
        UnsolvableScenario: if no attempt gives a solvable instance.
    """
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([spec.seed, attempt])
        world = _build(spec, rng)
        if is_solvable(world):
            world.meta["attempt"] = attempt
            return world
    raise UnsolvableScenario(f"no solvable instance for {spec} after {MAX_ATTEMPTS} attempts")
