"""The one step of the visnav envs: a batch of scenario instances in one compiled simulator.

The single env (:class:`~visnav.envs.nav_env.VisNavEnv`, a batch of one) and the native vector env
(:class:`~visnav.envs.vector.VisNavVectorEnv`) both drive a :class:`NavCore`, which holds everything a
step is made of: the simulator, the action part, the scenario source, termination and truncation, the
rewards, the ``info`` fields, the sensor pipeline (rain, then sensor noise) and the observation assembly.
The envs add only their API: the single env unbatches, the vector env resets finished instances on the
same step.

Randomness, per instance: its scenarios are drawn from the generator its env passes to :meth:`NavCore.start`,
and its rain and sensor noise come from its own generator, :func:`visnav.sim.noise.sensor_rng` of the
instance's seed (:meth:`NavCore.seed_sensors`), which its later episodes continue. An instance's frames
therefore depend on its own seed and actions only, not on the instances it is batched with.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np

from visnav.envs.action import ACTION_PARTS
from visnav.envs.config import EnvConfig
from visnav.envs.observations import ObservationAssembler
from visnav.envs.scenario_source import Instance, LayoutSource, ScenarioSource
from visnav.envs.suite_source import SuiteSource
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.noise import apply_noise, sensor_rng
from visnav.sim.simulator import BatchSimulator
from visnav.sim.topdown import top_down
from visnav.sim.weather import apply_rain

COLLISION_KINDS = (*W.KIND_NAMES, "kerb")

#: the per-step ``info`` arrays of the vector env (name → quantity column)
BATCH_INFO = {
    "cte": K.Q_CTE,
    "speed": K.Q_SPEED,
    "clearance": K.Q_CLEARANCE,
    "route_completion": K.Q_PROGRESS,
}


def make_source(cfg: EnvConfig) -> ScenarioSource:
    """The scenario source of a config: the suite's instances or procedural ones of its layout."""
    return SuiteSource(cfg) if cfg.layout == "suite" else LayoutSource(cfg)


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
        "reward_terms": dict(zip(K.TERM_NAMES, terms.tolist(), strict=True)),
    }


def side_by_side(camera: np.ndarray, top: np.ndarray) -> np.ndarray:
    """Camera view scaled to the map's height (nearest neighbour) beside the map."""
    h = top.shape[0]
    scale = h / camera.shape[0]
    cam = cv2.resize(camera, (int(round(camera.shape[1] * scale)), h), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([cam, top], axis=1)


class StepResult(NamedTuple):
    """What one step did to every instance.

    Attributes:
        rewards: (n,) float64 sum of the reward terms.
        terminated: (n,) the episode ended at the goal, in a collision or with an empty battery.
        truncated: (n,) the episode ran out of time (its own limit of twice the route at ``v_ref``).
    """

    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray

    @property
    def done(self) -> np.ndarray:
        """(n,) the episode ended either way."""
        return self.terminated | self.truncated


class NavCore:
    """``n`` visnav instances stepped together: the state and the step that both envs share.

    Args:
        cfg: the environment config.
        n: number of instances.
        source: where instances come from; default: :func:`make_source` of ``cfg``.
        track: record instance 0's path for :meth:`map_image` (the envs turn it on with a render mode).

    Attributes:
        sim: the batched simulator.
        actions: the action part (turns actions into wheel commands).
        source: the scenario source.
        instances: the instance each slot is running (``None`` before its first episode).
        episode_returns: (n,) return of each running episode so far.
        episode_lengths: (n,) decisions of each running episode so far.
    """

    def __init__(self, cfg: EnvConfig, n: int, source: ScenarioSource | None = None, track: bool = False) -> None:
        self.cfg = cfg
        self.n = n
        self.sim = BatchSimulator(n, cfg.camera, cfg.robot, cfg.reward.vector())
        self.actions = ACTION_PARTS[cfg.action.mode](cfg.action, cfg.robot, n)
        self.source = source if source is not None else make_source(cfg)
        self.instances: list[Instance | None] = [None] * n
        self.episode_returns = np.zeros(n)
        self.episode_lengths = np.zeros(n, dtype=np.int64)
        self._assemble = ObservationAssembler(cfg, n)
        self._sensor_rngs = [sensor_rng(i) for i in range(n)]
        self._all_list = list(range(n))
        self._raining = [False] * n  # whether each instance's current weather has precipitation
        self._noise_on = cfg.noise.enabled
        self._track = track
        self._trail: list[tuple[float, float]] = []
        self._camera: np.ndarray | None = None  # instance 0's last sensed colour frame

    def seed_sensors(self, i: int, seed: int) -> None:
        """Restart instance ``i``'s rain and sensor-noise stream at :func:`~visnav.sim.noise.sensor_rng` (``seed``)."""
        self._sensor_rngs[i] = sensor_rng(seed)

    def start(self, i: int, instance: Instance) -> None:
        """Begin an episode of slot ``i`` on ``instance``: its world and conditions, the robot at the start."""
        self.instances[i] = instance
        self._raining[i] = instance.weather.precipitation > 0.0
        self.sim.set_conditions(i, instance.weather, instance.lighting)
        self.sim.load_world(i, instance.world)
        self.sim.reset_instance(i)
        self.actions.reset(i)
        self.episode_returns[i] = 0.0
        self.episode_lengths[i] = 0
        if i == 0:
            self._trail = [self._position0()]

    def step(self, actions: np.ndarray) -> StepResult:
        """Every instance takes its action (a batch of ``n``); returns rewards and episode ends."""
        self.sim.step(self.actions.wheels(np.asarray(actions)))
        q = self.sim.quant
        rewards = self.sim.terms.sum(axis=1)
        terminated = (q[:, K.Q_SUCCESS] + q[:, K.Q_COLLISION] + q[:, K.Q_BATTERY_OUT]) > 0
        truncated = q[:, K.Q_TIMEOUT] > 0
        self.episode_returns += rewards
        self.episode_lengths += 1
        if self._track:
            self._trail.append(self._position0())
        return StepResult(rewards, terminated, truncated)

    def info(self, i: int) -> dict[str, Any]:
        """The ``info`` dict of instance ``i`` (see :func:`step_info`)."""
        return step_info(self.sim.quant[i], self.sim.terms[i], self.sim.robot[i])

    def batch_info(self) -> dict[str, np.ndarray]:
        """The per-step ``info`` arrays of all instances: :data:`BATCH_INFO`, ``success`` and ``collision``."""
        q = self.sim.quant
        info = {name: q[:, col].copy() for name, col in BATCH_INFO.items()}
        info["success"] = q[:, K.Q_SUCCESS] > 0
        info["collision"] = q[:, K.Q_COLLISION] > 0
        return info

    def episode(self, i: int) -> dict[str, float | int]:
        """Return ``r`` and length ``l`` of instance ``i``'s episode so far (the ``info["episode"]`` entry)."""
        return {"r": float(self.episode_returns[i]), "l": int(self.episode_lengths[i])}

    def observe(self, sel: np.ndarray | None = None, start: bool = False) -> dict[str, np.ndarray]:
        """Observations of instances ``sel`` (all by default), batched.

        Args:
            sel: instance indices.
            start: their episodes just began; otherwise every instance has stepped and ``sel`` must be
                ``None``.
        """
        if sel is None:
            rgb = self.sim.rgb.copy()  # copies, which the sensors then change in place
            depth = self.sim.depth.copy()
        else:
            rgb = self.sim.rgb[sel]  # fancy indexing copies too
            depth = self.sim.depth[sel]
        for k, i in enumerate(self._all_list if sel is None else sel.tolist()):
            if self._noise_on or self._raining[i]:
                self._sense(i, rgb[k], depth[k])
            if i == 0:
                self._camera = rgb[k]
        return self._assemble(self.sim, sel, rgb, depth, start)

    def _sense(self, i: int, rgb: np.ndarray, depth: np.ndarray) -> None:
        """What instance ``i``'s sensors make of its rendered frame, in place: rain streaks and depth
        dropout (none under a roof), then sensor noise, all from the instance's own stream."""
        rng = self._sensor_rngs[i]
        depth_range = self.cfg.camera.depth_range
        precipitation = self.instances[i].weather.precipitation
        if self._raining[i] and not self.sim.under_roof(i):
            apply_rain(rgb, depth, precipitation, rng, depth_range, out_rgb=rgb, out_depth=depth)
        if self._noise_on:
            rgb[...], depth[...] = apply_noise(rgb, depth, self.cfg.noise, rng, depth_range)

    def scenario_info(self, i: int) -> dict[str, Any]:
        """Description of instance ``i``'s current scenario (id, layout, seed, route length, time limit)."""
        inst = self.instances[i]
        if inst is None:
            return {}
        return {
            "id": inst.instance_id,
            "layout_kind": inst.spec.layout_kind,
            "seed": inst.spec.seed,
            "obstacle_type": inst.spec.obstacle_type,
            "n_dynamic": inst.spec.n_dynamic,
            "route_length": inst.world.route_length,
            "max_steps": int(self.sim.max_steps[i]),
        }

    def camera_image(self) -> np.ndarray:
        """Instance 0's current camera frame as its sensors deliver it (after rain and noise), (H, W, 3) uint8."""
        rgb = self._camera if self._camera is not None else self.sim.rgb[0]
        return np.ascontiguousarray(rgb.transpose(1, 2, 0))

    def map_image(self, size: int = 256, window: float | None = 24.0) -> np.ndarray:
        """Top-down map around instance 0's robot (with its path so far when tracked), (size, size, 3) uint8."""
        r = self.sim.robot[0]
        trail = np.asarray(self._trail) if len(self._trail) > 1 else None
        return top_down(self.instances[0].world, self.sim.worlds.obstacles[0, : self.sim.worlds.obs_n[0]],
                        (r[K.R_X], r[K.R_Y], r[K.R_YAW]), size=size, window=window, trail=trail)

    def render(self) -> np.ndarray:
        """Instance 0's camera frame beside its map."""
        return side_by_side(self.camera_image(), self.map_image())

    def _position0(self) -> tuple[float, float]:
        return float(self.sim.robot[0, K.R_X]), float(self.sim.robot[0, K.R_Y])
