"""The 2.5-D world as flat NumPy arrays, so the compiled kernels can step and render it.

A :class:`World` is one scenario instance: roads (centrelines resampled every ``PATH_DS``
metres), the robot's reference path, a ground-material raster, vertical obstacles (static and
moving) and the tracks the moving ones follow. A :class:`WorldBatch` stacks N worlds into
fixed-capacity arrays with a leading batch axis; the single environment is a batch of one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PATH_DS = 0.1  # metres between resampled polyline points
MAX_PATH = 1600  # points per path/road/track (160 m)
MAX_ROADS = 4
MAX_OBSTACLES = 96
MAX_TRACKS = 12
RASTER_CAPACITY = 1_600_000  # ground cells per instance (cell size adapts to the world's extent)
MIN_CELL = 0.05  # metres; fine enough for 0.1 m lane markings

# Obstacle table columns.
OBS_SHAPE, OBS_X, OBS_Y, OBS_YAW, OBS_HL, OBS_HW, OBS_ZBASE, OBS_HEIGHT = range(8)
OBS_KIND, OBS_R, OBS_G, OBS_B, OBS_COLLIDES, OBS_ACTIVE = range(8, 14)
OBS_COLS = 14

# Obstacle kinds (OBS_KIND); the collision kind reported in ``info`` follows these.
KIND_BOX, KIND_CONE, KIND_BARRIER, KIND_WALL, KIND_PARKED, KIND_PEDESTRIAN, KIND_VEHICLE, KIND_TUNNEL = range(8)
KIND_NAMES = ("box", "cone", "barrier", "wall", "parked_vehicle", "pedestrian", "vehicle", "tunnel")
STATIC_KINDS = ("box", "cone", "barrier", "wall", "parked_vehicle")

# Moving-agent table columns (one row per obstacle row; mode 0 = static).
DYN_MODE, DYN_TRACK, DYN_S, DYN_SPEED, DYN_DIR, DYN_LAT_FROM, DYN_LAT_TO = range(7)
DYN_CHANGE_T0, DYN_CHANGE_DUR, DYN_START_T, DYN_LAT = range(7, 11)
# agent state: moving time (lane-change schedule clock), waiting time, sidestep offset; and the
# hold time of a swerve (< 0: the lane change is permanent)
DYN_CLOCK, DYN_WAIT, DYN_BYPASS, DYN_HOLD = range(11, 15)
DYN_COLS = 15
MODE_STATIC, MODE_PEDESTRIAN, MODE_VEHICLE = 0, 1, 2

# Ground materials (raster low bits); ROOF_BIT marks cells under a tunnel roof.
MAT_GRASS, MAT_ASPHALT, MAT_CENTRE_LINE, MAT_EDGE_LINE, MAT_KERB, MAT_SIDEWALK = range(6)
MAT_GOAL_A, MAT_GOAL_B, MAT_CROSSWALK, MAT_PARKING_LINE, MAT_START = range(6, 11)
N_MATERIALS = 11
ROOF_BIT = 0x80
MAT_MASK = 0x1F

# Raster meta columns.
RMETA_X0, RMETA_Y0, RMETA_CELL, RMETA_W, RMETA_H = range(5)


@dataclass
class World:
    """One scenario instance.

    Attributes:
        path: (P, 4) reference path ``x, y, heading, s`` (lane centreline, start → goal).
        roads: list of (K, 4) road centrelines.
        road_half_widths: kerb-to-centre distance of each road.
        obstacles: (M, OBS_COLS) vertical obstacles.
        dynamics: (M, DYN_COLS) motion parameters, aligned with ``obstacles``.
        tracks: list of (K, 4) polylines that moving agents follow.
        raster: (H, W) uint8 ground materials.
        raster_origin: world (x, y) of the raster's cell (0, 0) corner.
        cell: raster cell size in metres.
        start: robot start pose ``(x, y, yaw)``.
        goal: goal position ``(x, y)``.
        tunnels: list of ``(s0, s1)`` arc-length spans of the reference path under a roof.
        meta: free-form description (layout kind, seed, ...).
    """

    path: np.ndarray
    roads: list[np.ndarray]
    road_half_widths: list[float]
    obstacles: np.ndarray
    dynamics: np.ndarray
    tracks: list[np.ndarray]
    raster: np.ndarray
    raster_origin: tuple[float, float]
    cell: float
    start: tuple[float, float, float]
    goal: tuple[float, float]
    tunnels: list[tuple[float, float]] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def route_length(self) -> float:
        return float(self.path[-1, 3])

    @property
    def nbytes(self) -> int:
        """Bytes held by the world's arrays (the ground raster dominates), those cached in ``meta`` included."""
        arrays = [self.path, self.obstacles, self.dynamics, self.raster, *self.roads, *self.tracks]
        arrays += [v for v in self.meta.values() if isinstance(v, np.ndarray)]
        return sum(a.nbytes for a in arrays)


class WorldBatch:
    """N worlds in fixed-capacity arrays with a leading batch axis.

    Args:
        n: number of instances.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.path = np.zeros((n, MAX_PATH, 4))
        self.path_n = np.zeros(n, dtype=np.int64)
        self.roads = np.zeros((n, MAX_ROADS, MAX_PATH, 4))
        self.road_n = np.zeros((n, MAX_ROADS), dtype=np.int64)
        self.road_hw = np.zeros((n, MAX_ROADS))
        self.obstacles = np.zeros((n, MAX_OBSTACLES, OBS_COLS))
        self.obstacles_init = np.zeros((n, MAX_OBSTACLES, OBS_COLS))
        self.obs_n = np.zeros(n, dtype=np.int64)
        self.dynamics = np.zeros((n, MAX_OBSTACLES, DYN_COLS))
        self.dynamics_init = np.zeros((n, MAX_OBSTACLES, DYN_COLS))
        self.tracks = np.zeros((n, MAX_TRACKS, MAX_PATH, 4))
        self.track_n = np.zeros((n, MAX_TRACKS), dtype=np.int64)
        self.raster = np.zeros((n, RASTER_CAPACITY), dtype=np.uint8)
        self.raster_meta = np.zeros((n, 5))
        self.goal = np.zeros((n, 2))
        self.start = np.zeros((n, 3))
        self.worlds: list[World | None] = [None] * n

    def load(self, i: int, world: World) -> None:
        """Copy ``world`` into slot ``i`` (raises if it exceeds the fixed capacities)."""
        p = world.path
        if len(p) > MAX_PATH:
            raise ValueError(f"reference path has {len(p)} points, capacity is {MAX_PATH}")
        if len(world.roads) > MAX_ROADS or len(world.tracks) > MAX_TRACKS:
            raise ValueError("too many roads or tracks for the batch capacity")
        m = len(world.obstacles)
        if m > MAX_OBSTACLES:
            raise ValueError(f"{m} obstacles, capacity is {MAX_OBSTACLES}")
        h, w = world.raster.shape
        if h * w > RASTER_CAPACITY:
            raise ValueError(f"ground raster {w}x{h} exceeds capacity {RASTER_CAPACITY}")
        self.path[i, : len(p)] = p
        self.path_n[i] = len(p)
        self.road_n[i] = 0
        for r, (road, hw) in enumerate(zip(world.roads, world.road_half_widths, strict=True)):
            if len(road) > MAX_PATH:
                raise ValueError(f"road {r} has {len(road)} points, capacity is {MAX_PATH}")
            self.roads[i, r, : len(road)] = road
            self.road_n[i, r] = len(road)
            self.road_hw[i, r] = hw
        self.obs_n[i] = m
        self.obstacles_init[i, :m] = world.obstacles
        self.dynamics_init[i, :m] = world.dynamics
        # clear only the points the slot's previous world used (the rest is still zero): a fresh
        # (MAX_TRACKS, MAX_PATH, 4) table per load would cost more than the copy itself
        for k in np.flatnonzero(self.track_n[i]):
            self.tracks[i, k, : self.track_n[i, k]] = 0.0
        self.track_n[i] = 0
        for k, track in enumerate(world.tracks):
            if len(track) > MAX_PATH:
                raise ValueError(f"track {k} has {len(track)} points, capacity is {MAX_PATH}")
            self.tracks[i, k, : len(track)] = track
            self.track_n[i, k] = len(track)
        self.raster[i, : h * w] = world.raster.ravel()
        self.raster_meta[i] = (world.raster_origin[0], world.raster_origin[1], world.cell, w, h)
        self.goal[i] = world.goal
        self.start[i] = world.start
        self.worlds[i] = world
        self.restore_obstacles(i)

    def restore_obstacles(self, i: int) -> None:
        """Put moving agents of slot ``i`` back to their start state."""
        self.obstacles[i] = self.obstacles_init[i]
        self.dynamics[i] = self.dynamics_init[i]
