"""Privileged maps of one world for the classical planner.

* **Clearance grids** on the world's ground-raster lattice: the distance from a robot-centre
  position to the nearest kerb (the simulator's per-road rule) and to the nearest
  static collidable obstacle (exact signed distances to the obstacle prisms, capped).
* **Cost-to-go field**: Dijkstra from the goal over a 0.1 m grid of robot-centre positions with
  a clearance-aware cost (keep off kerbs and obstacles, prefer the reference lane). It is the
  global path from *every* pose at once, so it never needs recomputing for a static map; the
  path from the robot's pose is its steepest descent (:func:`descend`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from visnav.sim import world as W
from visnav.sim.geometry import point_obstacle_distance

UNREACHABLE = 1e6  # cost-to-go of cells that cannot be reached (or are in contact)


@dataclass(frozen=True)
class MapConfig:
    """Cost model of the global cost-to-go field.

    Attributes:
        grid_cell: resolution of the cost-to-go grid in metres.
        clearance_cap: static-obstacle clearance grid values are capped here (metres).
        contact_clearance: positions closer than this to a kerb or static obstacle are blocked.
        free_obstacle_clearance: positions closer than this to a static obstacle count as tight
            (the sustained-proximity rule's 0.5 m plus a margin).
        free_kerb_clearance: positions closer than this to a kerb count as tight.
        tight_cost: extra cost per metre through tight cells (still passable, for recovery).
        lane_weight: cost per metre of ``min(d, lane_cap)²`` at lateral distance ``d`` from the
            reference path (its lane): keeps the route in the robot's lane when it is free.
        lane_cap: lateral distance at which the lane cost saturates.
        clearance_weight: cost per metre of being near static obstacles.
        preferred_clearance: static clearance from which on no clearance cost applies.
        kerb_weight: cost per metre of being near a kerb.
        preferred_kerb_clearance: kerb clearance from which on no kerb cost applies.
        lookahead: pure-pursuit look-ahead distance along the global path, metres.
    """

    grid_cell: float = 0.1
    clearance_cap: float = 3.0
    contact_clearance: float = 0.28
    free_obstacle_clearance: float = 0.58
    free_kerb_clearance: float = 0.33
    tight_cost: float = 12.0
    lane_weight: float = 1.0
    lane_cap: float = 1.2
    clearance_weight: float = 2.0
    preferred_clearance: float = 1.1
    kerb_weight: float = 1.5
    preferred_kerb_clearance: float = 0.5
    lookahead: float = 1.2


@dataclass
class PlanningMap:
    """Grids of one world (rows = y, columns = x; values at cell centres).

    Attributes:
        origin: world (x, y) of the fine grids' cell (0, 0) corner.
        cell: fine-grid cell size (the ground raster's).
        kerb_clearance: (H, W) float64 distance to the nearest kerb (≤ 0 off the road).
        static_clearance: (H, W) float64 distance to the nearest static obstacle, capped.
        cost_origin: world (x, y) of the cost grid's cell (0, 0) corner.
        cost_cell: cost-grid cell size.
        cost_to_go: (h, w) float64 cost-to-go to the goal (``UNREACHABLE`` where blocked).
        goal: goal position.
        lookahead: (h, w, 2) float64 point reached by descending the cost-to-go from each cell
            for ``MapConfig.lookahead`` metres (the pure-pursuit target; NaN where unreachable).
    """

    origin: tuple[float, float]
    cell: float
    kerb_clearance: np.ndarray
    static_clearance: np.ndarray
    cost_origin: tuple[float, float]
    cost_cell: float
    cost_to_go: np.ndarray
    goal: tuple[float, float]
    lookahead: np.ndarray

    def cost_at(self, x: float, y: float) -> float:
        """Cost-to-go at a world position (bilinear)."""
        return float(sample_cost(self.cost_to_go, self.cost_origin[0], self.cost_origin[1], self.cost_cell, x, y))


def static_obstacles(world: W.World) -> np.ndarray:
    """Rows of ``world.obstacles`` that are collidable and never move."""
    obs, dyn = world.obstacles, world.dynamics
    if len(obs) == 0:
        return np.zeros((0, W.OBS_COLS))
    keep = (obs[:, W.OBS_COLLIDES] != 0) & (dyn[:, W.DYN_MODE] == W.MODE_STATIC)
    return np.ascontiguousarray(obs[keep])


def build_planning_map(world: W.World, cfg: MapConfig | None = None) -> PlanningMap:
    """Clearance grids and the cost-to-go field of ``world`` (tens of milliseconds)."""
    cfg = cfg or MapConfig()
    h, w = world.raster.shape
    x0, y0 = world.raster_origin
    kerb = kerb_clearance_grid(world)
    static = np.full((h, w), cfg.clearance_cap)
    _static_clearance_into(static, static_obstacles(world), x0, y0, world.cell, cfg.clearance_cap)
    coarse = _coarse_lattice(world, cfg.grid_cell)
    kerb_c = resample(kerb, x0, y0, world.cell, *coarse)
    static_c = resample(static, x0, y0, world.cell, *coarse)
    lane_c = polyline_distance_grid(world.path, *coarse)
    costs = cell_costs(kerb_c, static_c, lane_c, cfg)
    cx0, cy0, cc, ch, cw = coarse
    gx = int((world.goal[0] - cx0) / cc)
    gy = int((world.goal[1] - cy0) / cc)
    ctg = dijkstra(costs, gx, gy, cc)
    target = lookahead_field(ctg, cx0, cy0, cc, cfg.lookahead)
    return PlanningMap((x0, y0), world.cell, kerb, static, (cx0, cy0), cc, ctg, world.goal, target)


def kerb_clearance_grid(world: W.World) -> np.ndarray:
    """Kerb clearance at each raster cell centre, metres, by the simulator's rule: the best road's
    half-width minus the distance to its centreline (conservative at junction corners, exactly
    like :func:`visnav.sim.kernels.kerb_clearance`). Centreline distances come from a distance
    transform of the rasterised centreline (error ≲ 0.7 cell)."""
    h, w = world.raster.shape
    x0, y0 = world.raster_origin
    best = np.full((h, w), -1e3)
    for road, half_width in zip(world.roads, world.road_half_widths, strict=True):
        best = np.maximum(best, half_width - polyline_distance_grid(road, x0, y0, world.cell, h, w))
    return best


@njit(cache=True)
def _static_clearance_into(grid, obstacles, x0, y0, cell, cap):
    """Minimum exact centre-to-surface distance to ``obstacles`` at each cell centre (≤ cap)."""
    h, w = grid.shape
    for j in range(obstacles.shape[0]):
        o = obstacles[j]
        reach = math.hypot(o[W.OBS_HL], o[W.OBS_HW]) + cap
        c0 = max(0, int((o[W.OBS_X] - reach - x0) / cell))
        c1 = min(w - 1, int((o[W.OBS_X] + reach - x0) / cell) + 1)
        r0 = max(0, int((o[W.OBS_Y] - reach - y0) / cell))
        r1 = min(h - 1, int((o[W.OBS_Y] + reach - y0) / cell) + 1)
        for r in range(r0, r1 + 1):
            py = y0 + (r + 0.5) * cell
            for c in range(c0, c1 + 1):
                d = point_obstacle_distance(x0 + (c + 0.5) * cell, py, o)
                if d < grid[r, c]:
                    grid[r, c] = d


def _coarse_lattice(world: W.World, cell: float) -> tuple[float, float, float, int, int]:
    h, w = world.raster.shape
    x0, y0 = world.raster_origin
    return x0, y0, cell, int(math.ceil(h * world.cell / cell)), int(math.ceil(w * world.cell / cell))


@njit(cache=True)
def sample_grid(grid, x0, y0, cell, x, y):
    """Bilinear value of a cell-centred grid at world (x, y); edge values outside."""
    h, w = grid.shape
    fx = (x - x0) / cell - 0.5
    fy = (y - y0) / cell - 0.5
    fx = min(max(fx, 0.0), w - 1.000001)
    fy = min(max(fy, 0.0), h - 1.000001)
    c = int(fx)
    r = int(fy)
    ax = fx - c
    ay = fy - r
    top = grid[r, c] * (1.0 - ax) + grid[r, c + 1] * ax
    bot = grid[r + 1, c] * (1.0 - ax) + grid[r + 1, c + 1] * ax
    return top * (1.0 - ay) + bot * ay


@njit(cache=True)
def sample_cost(grid, x0, y0, cell, x, y):
    """Bilinear cost-to-go that ignores unreachable corners (their value would swamp the
    blend); ``UNREACHABLE`` when all four corners are."""
    h, w = grid.shape
    fx = min(max((x - x0) / cell - 0.5, 0.0), w - 1.000001)
    fy = min(max((y - y0) / cell - 0.5, 0.0), h - 1.000001)
    c = int(fx)
    r = int(fy)
    ax = fx - c
    ay = fy - r
    total = 0.0
    weight = 0.0
    for dr in range(2):
        for dc in range(2):
            v = grid[r + dr, c + dc]
            if v >= UNREACHABLE:
                continue
            wgt = (ax if dc else 1.0 - ax) * (ay if dr else 1.0 - ay) + 1e-9
            total += wgt * v
            weight += wgt
    if weight == 0.0:
        return UNREACHABLE
    return total / weight


@njit(cache=True)
def resample(grid, x0, y0, cell, cx0, cy0, ccell, ch, cw):
    """Values of a fine cell-centred grid at the centres of a coarse lattice."""
    out = np.empty((ch, cw))
    for r in range(ch):
        y = cy0 + (r + 0.5) * ccell
        for c in range(cw):
            out[r, c] = sample_grid(grid, x0, y0, cell, cx0 + (c + 0.5) * ccell, y)
    return out


def polyline_distance_grid(path: np.ndarray, x0: float, y0: float, cell: float, h: int, w: int) -> np.ndarray:
    """Distance from each cell centre to a polyline (e.g. the reference path), metres (≲ 0.7 cell)."""
    mask = np.full((h, w), 255, dtype=np.uint8)
    shift = 3
    pts = np.round((path[:, :2] - np.array([x0, y0])) / cell * (1 << shift) - 0.5 * (1 << shift)).astype(np.int32)
    cv2.polylines(mask, [pts.reshape(-1, 1, 2)], False, 0, 1, lineType=cv2.LINE_8, shift=shift)
    return cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64) * cell


def cell_costs(kerb: np.ndarray, static: np.ndarray, lane: np.ndarray, cfg: MapConfig) -> np.ndarray:
    """Traversal cost per metre of each cell (``inf`` where the robot would touch something)."""
    cost = 1.0 + cfg.lane_weight * np.minimum(lane, cfg.lane_cap) ** 2
    near_obstacle = np.clip(1.0 - (static - cfg.contact_clearance) / (cfg.preferred_clearance - cfg.contact_clearance),
                            0.0, 1.0)
    cost += cfg.clearance_weight * near_obstacle**2
    near_kerb = np.clip(1.0 - (kerb - cfg.contact_clearance) / (cfg.preferred_kerb_clearance - cfg.contact_clearance),
                        0.0, 1.0)
    cost += cfg.kerb_weight * near_kerb**2
    tight = (static < cfg.free_obstacle_clearance) | (kerb < cfg.free_kerb_clearance)
    cost += np.where(tight, cfg.tight_cost, 0.0)
    blocked = (static <= cfg.contact_clearance) | (kerb <= cfg.contact_clearance)
    return np.where(blocked, np.inf, cost)


@njit(cache=True)
def _heap_push(keys, vals, size, key, val):
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        vals[parent], vals[i] = vals[i], vals[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _heap_pop(keys, vals, size):
    key = keys[0]
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        vals[child], vals[i] = vals[i], vals[child]
        i = child
    return key, val, size


@njit(cache=True)
def dijkstra(costs, goal_c, goal_r, cell):
    """8-connected Dijkstra from the goal cell; edge cost = length × mean of the two cell costs."""
    h, w = costs.shape
    dist = np.full((h, w), UNREACHABLE)
    if not (0 <= goal_r < h and 0 <= goal_c < w):
        return dist
    n_open = 0
    for r in range(h):
        for c in range(w):
            if math.isfinite(costs[r, c]):
                n_open += 1
    keys = np.empty(8 * n_open + 16)
    vals = np.empty(keys.shape[0], dtype=np.int64)
    size = 0
    dist[goal_r, goal_c] = 0.0
    size = _heap_push(keys, vals, size, 0.0, goal_r * w + goal_c)
    done = np.zeros((h, w), dtype=np.bool_)
    diag = math.sqrt(2.0)
    while size > 0:
        d, idx, size = _heap_pop(keys, vals, size)
        r = idx // w
        c = idx - r * w
        if done[r, c]:
            continue
        done[r, c] = True
        ca = costs[r, c]
        if not math.isfinite(ca) and d > 0.0:
            continue
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr = r + dr
                cc = c + dc
                if rr < 0 or cc < 0 or rr >= h or cc >= w or done[rr, cc]:
                    continue
                cb = costs[rr, cc]
                if not math.isfinite(cb):
                    continue
                length = diag if dr != 0 and dc != 0 else 1.0
                nd = d + length * cell * 0.5 * (min(ca, 1e3) + cb)
                if nd < dist[rr, cc] and size < keys.shape[0]:
                    dist[rr, cc] = nd
                    size = _heap_push(keys, vals, size, nd, rr * w + cc)
    return dist


def descend(pmap: PlanningMap, x: float, y: float, max_points: int = 4000) -> np.ndarray:
    """The global path from (x, y): steepest descent of the cost-to-go over grid neighbours.

    Returns:
        (K, 2) world positions from the start cell to the goal cell (just the start when the
        start is unreachable).
    """
    ctg = pmap.cost_to_go
    h, w = ctg.shape
    x0, y0 = pmap.cost_origin
    cell = pmap.cost_cell
    c = min(max(int((x - x0) / cell), 0), w - 1)
    r = min(max(int((y - y0) / cell), 0), h - 1)
    points = [(x, y)]
    for _ in range(max_points):
        best = (ctg[r, c], r, c)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and ctg[rr, cc] < best[0]:
                    best = (ctg[rr, cc], rr, cc)
        if best[1] == r and best[2] == c:
            break
        r, c = best[1], best[2]
        points.append((x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell))
    return np.asarray(points)


@njit(cache=True)
def _steepest_neighbour(ctg, r, c):
    h, w = ctg.shape
    best = ctg[r, c]
    br, bc = r, c
    for dr in range(-1, 2):
        for dc in range(-1, 2):
            rr = r + dr
            cc = c + dc
            if 0 <= rr < h and 0 <= cc < w and ctg[rr, cc] < best:
                best = ctg[rr, cc]
                br, bc = rr, cc
    return br, bc


@njit(cache=True)
def lookahead_field(ctg, x0, y0, cell, distance):
    """For every reachable cell, the point ``distance`` metres down the steepest descent of the
    cost-to-go (or the descent's end, the goal, when it is closer)."""
    h, w = ctg.shape
    out = np.full((h, w, 2), np.nan)
    for r0 in range(h):
        for c0 in range(w):
            if ctg[r0, c0] >= UNREACHABLE:
                continue
            r, c = r0, c0
            travelled = 0.0
            while travelled < distance:
                rr, cc = _steepest_neighbour(ctg, r, c)
                if rr == r and cc == c:
                    break
                travelled += cell * (1.4142135623730951 if (rr != r and cc != c) else 1.0)
                r, c = rr, cc
            out[r0, c0, 0] = x0 + (c + 0.5) * cell
            out[r0, c0, 1] = y0 + (r + 0.5) * cell
    return out
