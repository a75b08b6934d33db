"""Python front of the compiled kernels: N instances stepped and rendered in one call."""

from __future__ import annotations

import math

import numpy as np

from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.camera import CameraConfig
from visnav.sim.conditions import PALETTE, LightingParameters, WeatherParameters, condition_vector, sky_rows
from visnav.sim.robot import RobotConfig
from visnav.sim.scenarios import CEILING_HEIGHT

DRAW_FAR_FACTOR = 2.0  # obstacles are drawn out to twice the depth range
CONDITION_CACHE = 64  # weather/lighting pairs whose tables a simulator keeps (suite runs use a few dozen)


class BatchSimulator:
    """N simulator instances sharing one camera and robot model.

    Args:
        n: number of instances.
        camera: camera model (resolution, FOV, range, distortion).
        robot: robot model.
        reward_params: reward parameter vector (see :class:`visnav.envs.reward.RewardConfig`).
    """

    def __init__(self, n: int, camera: CameraConfig, robot: RobotConfig, reward_params: np.ndarray) -> None:
        self.n = n
        self.camera = camera
        self.robot_cfg = robot
        self.phys = robot.physics_vector()
        self.reward_params = np.asarray(reward_params, dtype=np.float64)
        self.worlds = W.WorldBatch(n)
        self.robot = np.zeros((n, K.ROBOT_COLS))
        self.max_steps = np.zeros(n)
        self.has_roof = np.zeros(n, dtype=np.bool_)
        h, w = camera.height, camera.width
        self.rgb = np.zeros((n, 3, h, w), dtype=np.uint8)
        self.depth = np.zeros((n, 1, h, w), dtype=np.uint8)
        self.state = np.zeros((n, 8), dtype=np.float32)
        self.quant = np.zeros((n, K.QUANT_COLS))
        self.terms = np.zeros((n, K.TERM_COLS))
        self.cond = np.zeros((n, K.COND_COLS))
        self.floor_fog = np.ones((n, h, w))
        self.floor_head = np.zeros((n, h, w))
        self.sky = np.zeros((n, h, 3))
        self._zbuf = np.zeros((h, w))
        self._scratch_rgb = np.zeros((3, h, w), dtype=np.uint8)
        self._scratch_depth = np.zeros((1, h, w), dtype=np.uint8)
        self._active = np.zeros(n, dtype=np.int64)
        self._wheel = np.zeros((n, 2))
        self._condition_tables: dict[tuple[WeatherParameters, LightingParameters], tuple] = {}
        self._setup_camera()

    def _setup_camera(self) -> None:
        cam = self.camera
        h, w = cam.height, cam.width
        self.col_u, self.row_v = cam.pixel_rays(np.arange(w), np.arange(h))
        with np.errstate(divide="ignore"):
            self.floor_dperp = np.where(self.row_v > 1e-9, cam.mount_height / np.maximum(self.row_v, 1e-12), np.inf)
        self.norm = np.sqrt(1.0 + self.col_u[None, :] ** 2 + self.row_v[:, None] ** 2)
        self.floor_dist = self.floor_dperp[:, None] * self.norm
        enc = np.round(255.0 * np.minimum(self.floor_dist, cam.depth_range) / cam.depth_range)
        self.floor_depth_u8 = enc.astype(np.uint8)
        self.cam_vec = np.array([cam.mount_height, cam.focal, cam.depth_range, cam.depth_range * DRAW_FAR_FACTOR])
        if cam.distorted:
            mx, my = cam.distortion_maps()
            ix = np.round(mx).astype(np.int64)
            iy = np.round(my).astype(np.int64)
            ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
            self.distort_idx = np.where(ok, iy * w + ix, -1).ravel()
        else:
            self.distort_idx = np.zeros(0, dtype=np.int64)

    def set_conditions(self, i: int, weather: WeatherParameters, lighting: LightingParameters) -> None:
        """Lighting/weather of instance ``i`` (its condition vector, per-pixel fog and headlight tables,
        sky rows; computed once per pair of conditions and then copied, since every procedural reset
        sets them again)."""
        key = (weather, lighting)
        tables = self._condition_tables.get(key)
        if tables is None:
            tables = self._conditions(weather, lighting)
            if len(self._condition_tables) >= CONDITION_CACHE:
                self._condition_tables.pop(next(iter(self._condition_tables)))
            self._condition_tables[key] = tables
        self.cond[i], self.floor_fog[i], self.floor_head[i], self.sky[i] = tables

    def _conditions(self, weather: WeatherParameters, lighting: LightingParameters
                    ) -> tuple[np.ndarray, np.ndarray | float, np.ndarray, np.ndarray]:
        cond = condition_vector(weather, lighting)
        beta = cond[K.C_FOG_BETA]
        dist = np.where(np.isfinite(self.floor_dist), self.floor_dist, 1e6)
        floor_fog = np.exp(-beta * dist) if beta > 0 else 1.0
        cosang = 1.0 / self.norm
        hc = cond[K.C_HEAD_COS]
        cone = np.clip((cosang - hc) / (1.0 - hc), 0.0, None)
        floor_head = cone / (1.0 + (dist / cond[K.C_HEAD_RANGE]) ** 2)
        return cond, floor_fog, floor_head, sky_rows(self.camera.height, weather, lighting)

    def load_world(self, i: int, world: W.World) -> None:
        self.worlds.load(i, world)
        self.has_roof[i] = bool(world.tunnels)
        self.max_steps[i] = math.ceil(2.0 * world.route_length / self.robot_cfg.v_ref * self.robot_cfg.decision_hz)

    def reset_instance(self, i: int, keep_pose: bool = False) -> None:
        """Robot back at the start at rest (or at rest where it is, with ``keep_pose``), agents at
        their start; renders the first frame."""
        self.worlds.restore_obstacles(i)
        r = self.robot[i]
        pose = r[[K.R_X, K.R_Y, K.R_YAW, K.R_SEG]].copy()
        r[:] = 0.0
        if keep_pose:
            r[K.R_X], r[K.R_Y], r[K.R_YAW], r[K.R_SEG] = pose
        else:
            r[K.R_X], r[K.R_Y], r[K.R_YAW] = self.worlds.start[i]
        r[K.R_BATT] = self.robot_cfg.battery_initial
        self._active[:] = 0
        self._active[i] = 2  # measure and render only
        self._call()
        r[K.R_SMAX] = r[K.R_S]

    def step(self, wheel_cmd: np.ndarray, mask: np.ndarray | None = None) -> None:
        """One decision step of every instance (or of those where ``mask`` is true)."""
        self._wheel[:] = wheel_cmd
        if mask is None:
            self._active[:] = 1
        else:
            self._active[:] = np.where(mask, 1, 0)
        self._call()

    def _call(self) -> None:
        wb = self.worlds
        K.step_batch(
            self._active, self._wheel, self.robot, self.phys, self.reward_params, self.max_steps,
            wb.path, wb.path_n, wb.goal, wb.roads, wb.road_n, wb.road_hw,
            wb.obstacles, wb.obs_n, wb.dynamics, wb.tracks, wb.track_n, wb.raster, wb.raster_meta,
            self.has_roof, CEILING_HEIGHT,
            self.cam_vec, self.col_u, self.row_v, self.floor_dperp, self.norm, self.floor_depth_u8,
            self.floor_fog, self.floor_head, self.sky, PALETTE, self.cond, self.distort_idx,
            self._scratch_rgb, self._scratch_depth,
            self.rgb, self.depth, self.state, self.quant, self.terms, self._zbuf,
        )

    def under_roof(self, i: int) -> bool:
        """Whether instance ``i``'s robot stands under a tunnel roof (no rain reaches the lens)."""
        if not self.has_roof[i]:
            return False
        x0, y0, cell, w, h = self.worlds.raster_meta[i]
        cx = int((self.robot[i, K.R_X] - x0) // cell)
        cy = int((self.robot[i, K.R_Y] - y0) // cell)
        if not (0 <= cx < w and 0 <= cy < h):
            return False
        return bool(self.worlds.raster[i, cy * int(w) + cx] & W.ROOF_BIT)

