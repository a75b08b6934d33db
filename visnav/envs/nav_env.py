"""The visnav Gymnasium environment: first-person RGB-D navigation along a reference route."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from visnav.envs.action import ACTION_PARTS
from visnav.envs.config import EnvConfig, env_config_from_kwargs
from visnav.envs.observations import ObservationAssembler, observation_space
from visnav.envs.scenario_source import Instance, LayoutSource, ScenarioSource, report_outcome
from visnav.envs.stuck import StuckMonitor
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.conditions import WeatherParameters
from visnav.sim.kernels import TERM_NAMES
from visnav.sim.noise import apply_noise
from visnav.sim.simulator import BatchSimulator
from visnav.sim.topdown import top_down
from visnav.sim.weather import apply_weather

COLLISION_KINDS = (*W.KIND_NAMES, "kerb")


def make_source(cfg: EnvConfig) -> ScenarioSource:
    if cfg.layout == "suite":
        from visnav.envs.suite_source import SuiteSource

        return SuiteSource(cfg)
    return LayoutSource(cfg)


def step_info(quant: np.ndarray, terms: np.ndarray, robot: np.ndarray) -> dict[str, Any]:
    """The ``info`` dict of one instance after a step (Python scalars only)."""
    q = quant.tolist()  # one conversion instead of a NumPy scalar per field (hot path)
    rb = robot.tolist()
    kind = int(q[K.Q_COLLISION_KIND])
    success = q[K.Q_SUCCESS] > 0.0
    collision = q[K.Q_COLLISION] > 0.0
    return {
        "is_success": success,
        "success": success,
        "collision": collision,
        "collision_kind": COLLISION_KINDS[kind] if collision and kind >= 0 else None,
        "battery_out": q[K.Q_BATTERY_OUT] > 0.0,
        "timeout": q[K.Q_TIMEOUT] > 0.0,
        "cte": q[K.Q_CTE],
        "route_completion": min(1.0, max(0.0, q[K.Q_PROGRESS])),
        "route_progress": q[K.Q_S],
        "clearance": q[K.Q_CLEARANCE],
        "obstacle_clearance": q[K.Q_OBS_CLEARANCE],
        "speed": q[K.Q_SPEED],
        "yaw_rate": q[K.Q_YAW_RATE],
        "heading_error": q[K.Q_HEADING_ERR],
        "goal_distance": q[K.Q_GOAL_DIST],
        "battery": rb[K.R_BATT],
        "sim_time": rb[K.R_T],
        "pose": (rb[K.R_X], rb[K.R_Y], rb[K.R_YAW]),
        "reward_terms": dict(zip(TERM_NAMES, terms.tolist(), strict=True)),
    }


def sensor_frames(rgb: np.ndarray, depth: np.ndarray, weather: WeatherParameters, cfg: EnvConfig,
                  rng: np.random.Generator, sheltered: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """What the sensors deliver from a rendered frame: rain effects (streaks, depth dropout;
    none when ``sheltered`` under a roof), then sensor noise. Always new arrays; the
    simulator's buffers are left untouched."""
    rained = weather.precipitation > 0.0 and not sheltered
    if rained:
        rgb, depth = apply_weather(rgb, depth, weather, rng, cfg.camera.depth_range)
    if cfg.noise.enabled:
        return apply_noise(rgb, depth, cfg.noise, rng, cfg.camera.depth_range)
    return (rgb, depth) if rained else (rgb.copy(), depth.copy())


class VisNavEnv(gym.Env):
    """First-person RGB-D navigation of a differential-drive robot (SPEC §2).

    Observations: ``Dict(rgb=uint8 (3,H,W), depth=uint8 (1,H,W), state=float32 (8,))``;
    depth is metres scaled to 0–255 over the camera range. Actions: ``Discrete(6)`` by default
    (``action_mode="continuous"`` or ``"interpolation"`` for Box actions). Each ``reset``
    draws a new scenario instance from the environment's seeded RNG.

    Args:
        layout: ``straight | curve | dense | urban | suite``.
        render_mode: ``None`` or ``"rgb_array"`` (camera view beside the top-down map).
        config: a ready :class:`EnvConfig` (then no other kwargs).
        source: where instances come from; default: procedural instances of ``layout`` (or
            the suite). Pass e.g. a :class:`~visnav.envs.scenario_source.FixedSource` to drive
            a world you built yourself.
        **kwargs: flat config fields, e.g. ``width=160, height=120, weather="fog"``; see
            :func:`visnav.envs.config.env_config_from_kwargs`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, layout: str = "straight", render_mode: str | None = None,
                 config: EnvConfig | None = None, source: ScenarioSource | None = None, **kwargs: Any) -> None:
        if config is not None and kwargs:
            raise ValueError("pass either config= or keyword options, not both")
        self.cfg = config if config is not None else env_config_from_kwargs(layout, kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} not in {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.sim = BatchSimulator(1, self.cfg.camera, self.cfg.robot, self.cfg.reward.vector())
        self._actions = ACTION_PARTS[self.cfg.action.mode](self.cfg.action, self.cfg.robot, 1)
        self.action_space = self._actions.space
        self.observation_space = observation_space(self.cfg)
        self._source = source if source is not None else make_source(self.cfg)
        self._assemble = ObservationAssembler(self.cfg, 1)
        self._stuck = StuckMonitor.for_config(self.cfg, 1)
        self.instance: Instance | None = None
        self._trail: list[tuple[float, float]] = []
        self._last_rgb: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.instance = self._source.draw(self.np_random)
        self.sim.set_conditions(0, self.instance.weather, self.instance.lighting)
        self.sim.load_world(0, self.instance.world)
        self.sim.reset_instance(0)
        self._actions.reset(0)
        if self._stuck is not None:
            self._stuck.start(np.zeros(1, dtype=np.int64))
        self._trail = [(float(self.sim.robot[0, K.R_X]), float(self.sim.robot[0, K.R_Y]))]
        info = step_info(self.sim.quant[0], self.sim.terms[0], self.sim.robot[0])
        info["scenario"] = self.scenario_info()
        return self._observation(start=True), info

    def step(self, action):
        if self.instance is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        self.sim.step(self._actions.wheels(np.asarray(action)[None]))
        info = step_info(self.sim.quant[0], self.sim.terms[0], self.sim.robot[0])
        reward = sum(info["reward_terms"].values())
        terminated = info["success"] or info["collision"] or info["battery_out"]
        if self._stuck is not None:
            info["stuck"] = bool(self._stuck.update(np.array([info["speed"]]))[0]) and not terminated
            info["timeout"] = info["timeout"] or info["stuck"]
        truncated = info["timeout"]
        if terminated or truncated:
            report_outcome(self._source, self.instance, bool(info["success"]))
        if self.render_mode is not None:
            self._trail.append(info["pose"][:2])
        return self._observation(), reward, terminated, truncated, info

    def _observation(self, start: bool = False) -> dict[str, np.ndarray]:
        rgb, depth = sensor_frames(self.sim.rgb[0], self.sim.depth[0], self.instance.weather, self.cfg,
                                   self.np_random, sheltered=self.sim.under_roof(0))
        self._last_rgb = rgb
        obs = self._assemble(self.sim, np.zeros(1, dtype=np.int64), rgb[None], depth[None], start)
        return {k: v[0] for k, v in obs.items()}

    def scenario_info(self) -> dict[str, Any]:
        """Description of the current instance (layout, seed, route length, conditions)."""
        inst = self.instance
        if inst is None:
            return {}
        return {
            "id": inst.instance_id,
            "layout_kind": inst.spec.layout_kind,
            "seed": inst.spec.seed,
            "obstacle_type": inst.spec.obstacle_type,
            "n_dynamic": inst.spec.n_dynamic,
            "route_length": inst.world.route_length,
            "max_steps": int(self.sim.max_steps[0]),
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.instance is None:
            return None
        return side_by_side(self.camera_image(), self.map_image())

    def camera_image(self) -> np.ndarray:
        """The current camera frame (after noise) as (H, W, 3) uint8."""
        rgb = self._last_rgb if self._last_rgb is not None else self.sim.rgb[0]
        return np.ascontiguousarray(rgb.transpose(1, 2, 0))

    def map_image(self, size: int = 256, window: float | None = 24.0) -> np.ndarray:
        r = self.sim.robot[0]
        trail = np.asarray(self._trail) if len(self._trail) > 1 else None
        return top_down(self.instance.world, self.sim.worlds.obstacles[0, : self.sim.worlds.obs_n[0]],
                        (r[K.R_X], r[K.R_Y], r[K.R_YAW]), size=size, window=window, trail=trail)


def side_by_side(camera: np.ndarray, top: np.ndarray) -> np.ndarray:
    """Camera view scaled to the map's height (nearest neighbour) beside the map."""
    import cv2

    h = top.shape[0]
    scale = h / camera.shape[0]
    cam = cv2.resize(camera, (int(round(camera.shape[1] * scale)), h), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([cam, top], axis=1)
