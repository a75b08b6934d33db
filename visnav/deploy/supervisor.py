"""Runtime safety supervisor (fault handling): wraps any agent with ``act(obs, deterministic)``.

Every decision it inspects the raw observation the agent gets:

* **Degraded vision** — over-exposure, under-exposure and low contrast from the RGB frame's
  luminance statistics (mean, spread, share of clipped pixels).
* **Imminent collision** — from depth: pixels that are closer than the floor would be at that
  pixel (the floor's depth is known from the camera geometry), i.e. obstacle points above the
  ground, inside the robot's corridor ahead; their nearest forward distance and its rate of
  change (time to contact). When the observation carries the optical-flow features of
  :mod:`visnav.envs.optical_flow`, their inverse time-to-contact of the central regions
  corroborates it.

Reactions: an imminent collision brakes for a hold time; a near obstacle ("caution") slows the
robot (brakes while it is faster than a crawl) for a hold time; while vision is degraded the
agent's steering is checked against depth and replaced by the most open depth sector when its
own direction is blocked (a depth-only fallback that restores obstacle awareness without RGB).
Every fault is logged as a :class:`FaultEvent` with simulated start time and duration.

The supervisor is off by default: nothing in visnav wraps an agent unless asked
(:func:`supervise` with a config).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from visnav.sim.camera import CameraConfig
from visnav.sim.robot import BRAKE_ACTION

# Steering sectors of the depth fallback, left to right, and their discrete actions.
SECTOR_ACTIONS = (3, 1, 0, 2, 4)
FAULT_KINDS = ("overexposed", "underexposed", "low_contrast", "imminent_collision", "caution")


class Agent(Protocol):
    def reset(self) -> None: ...

    def act(self, obs: Any, deterministic: bool = True) -> Any: ...


@dataclass(frozen=True)
class SupervisorConfig:
    """Thresholds and reactions of the safety supervisor.

    Attributes:
        enabled: when false the supervisor passes the agent's actions through untouched.
        width, height: camera resolution (taken from the observation when it differs).
        hfov_deg: camera horizontal field of view.
        mount_height: camera height above the ground, metres.
        depth_range: metres encoded by depth value 255.
        decision_hz: decision rate; the supervisor's clock when no ``info["sim_time"]`` comes.
        overexposed_mean: mean luminance (0–255) above which the frame is over-exposed.
        underexposed_mean: mean luminance below which the frame is under-exposed.
        clipped_fraction: share of pixels at ≥ 250 (or ≤ 5) that also counts as over-
            (under-) exposure.
        low_contrast_std: luminance standard deviation below which contrast is too low.
        floor_margin: a pixel is an obstacle point when its depth is this much (metres, or
            ``floor_margin_relative`` of the floor depth if larger) short of the floor's.
        floor_margin_relative: relative floor margin (depth quantisation and noise grow with
            distance).
        min_height, max_height: obstacle points must lie between these heights (metres): above
            the ground, below overhead structures such as tunnel portals.
        corridor_half_width: lateral half-width of the robot's corridor ahead, metres.
        min_pixels: obstacle points needed before an obstacle counts (noise rejection).
        stop_distance: obstacle closer than this ahead → imminent collision, brake.
        caution_distance: obstacle closer than this ahead → caution, slow down.
        ttc_brake: time to contact (from the depth distance's rate of change, or from flow
            while an obstacle is within ``caution_distance``) below which to brake, seconds.
        hold_time: seconds a brake or slow-down is held after the trigger clears.
        crawl_speed: in caution the robot brakes while it is faster than this (m/s).
        open_distance: a depth sector is open when its free distance exceeds this.
        fallback: ``True`` = while vision is degraded, replace blocked steering by the most
            open depth sector.
    """

    enabled: bool = True
    width: int = 64
    height: int = 64
    hfov_deg: float = 90.0
    mount_height: float = 0.5
    depth_range: float = 20.0
    decision_hz: float = 15.0
    overexposed_mean: float = 225.0
    underexposed_mean: float = 18.0
    clipped_fraction: float = 0.6
    low_contrast_std: float = 6.0
    floor_margin: float = 0.25
    floor_margin_relative: float = 0.08
    min_height: float = 0.08
    max_height: float = 1.2
    corridor_half_width: float = 0.45
    min_pixels: int = 3
    stop_distance: float = 1.3
    caution_distance: float = 2.5
    ttc_brake: float = 0.9
    hold_time: float = 0.5
    crawl_speed: float = 0.6
    open_distance: float = 3.0
    fallback: bool = True

    @classmethod
    def for_camera(cls, camera: CameraConfig, decision_hz: float = 15.0) -> SupervisorConfig:
        """The default thresholds for ``camera`` (its resolution, field of view, height and depth range)."""
        return cls(width=camera.width, height=camera.height, hfov_deg=camera.hfov_deg,
                   mount_height=camera.mount_height, depth_range=camera.depth_range, decision_hz=decision_hz)


@dataclass
class FaultEvent:
    """One fault episode: from its first detection to the first decision without it.

    Attributes:
        kind: one of ``FAULT_KINDS``.
        start_time: simulated seconds at detection.
        end_time: simulated seconds when it cleared (``None`` while active).
        start_step, end_step: decision indices.
        detail: measurements at detection (e.g. luminance, obstacle distance, TTC).
        reaction: what the supervisor did (``brake``, ``slow``, ``depth_fallback``, ``none``).
    """

    kind: str
    start_time: float
    start_step: int
    detail: dict[str, float] = field(default_factory=dict)
    reaction: str = "none"
    end_time: float | None = None
    end_step: int | None = None

    @property
    def duration(self) -> float | None:
        """Seconds from detection to clearing (``None`` while active)."""
        return None if self.end_time is None else self.end_time - self.start_time


@dataclass(frozen=True)
class VisionStatus:
    """Frame statistics and the faults they show."""

    mean: float
    std: float
    bright_fraction: float
    dark_fraction: float
    faults: tuple[str, ...]


@dataclass(frozen=True)
class DepthStatus:
    """What depth says about the corridor ahead.

    Attributes:
        distance: nearest forward distance of an obstacle in the corridor (``inf`` if none).
        sector_free: (5,) free forward distance per steering sector, left to right.
    """

    distance: float
    sector_free: np.ndarray


def luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W) float32 Rec. 601 luma of a CHW or HWC uint8 RGB frame."""
    img = np.asarray(rgb, dtype=np.float32)
    if img.ndim == 3 and img.shape[0] == 3 and img.shape[-1] != 3:
        r, g, b = img[0], img[1], img[2]
    else:
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return 0.299 * r + 0.587 * g + 0.114 * b


def assess_vision(rgb: np.ndarray, cfg: SupervisorConfig) -> VisionStatus:
    """Over/under-exposure and low contrast from the frame's luminance statistics."""
    luma = luminance(rgb)
    mean, std = float(luma.mean()), float(luma.std())
    bright, dark = float((luma >= 250).mean()), float((luma <= 5).mean())
    faults = []
    if mean > cfg.overexposed_mean or bright > cfg.clipped_fraction:
        faults.append("overexposed")
    elif mean < cfg.underexposed_mean or dark > cfg.clipped_fraction:
        faults.append("underexposed")
    if std < cfg.low_contrast_std and not faults:
        faults.append("low_contrast")
    return VisionStatus(mean, std, bright, dark, tuple(faults))


class DepthGeometry:
    """Per-pixel camera geometry: the floor's depth, forward/lateral/height of depth points.

    Args:
        width, height: resolution.
        hfov_deg: horizontal field of view.
        mount_height: camera height in metres.
    """

    def __init__(self, width: int, height: int, hfov_deg: float, mount_height: float) -> None:
        self.shape = (height, width)
        u, v = CameraConfig(width, height, hfov_deg, mount_height).pixel_rays(np.arange(width), np.arange(height))
        self.u, self.v = u[None, :], v[:, None]
        self.norm = np.sqrt(1.0 + self.u**2 + self.v**2)
        self.mount_height = mount_height
        with np.errstate(divide="ignore"):
            self.floor_depth = np.where(self.v > 1e-9, mount_height * self.norm / np.maximum(self.v, 1e-12), np.inf)
        self.sector_of_column = np.minimum((np.arange(width) * len(SECTOR_ACTIONS)) // width, len(SECTOR_ACTIONS) - 1)

    def obstacle_threshold(self, margin: float, relative: float) -> np.ndarray:
        """Depth below which a pixel's point is off the floor: the floor's depth less a margin
        (``inf`` above the horizon, where any return is an obstacle or the ceiling)."""
        key = (margin, relative)
        if getattr(self, "_threshold_key", None) != key:
            finite = np.isfinite(self.floor_depth)
            floor = np.where(finite, self.floor_depth, 0.0)
            self._threshold = np.where(finite, floor - np.maximum(margin, relative * floor), np.inf)
            self._threshold_key = key
        return self._threshold

    def points(self, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward distance, lateral offset (positive right) and height of every pixel's point."""
        forward = depth_m / self.norm
        return forward, forward * self.u, self.mount_height - forward * self.v


def assess_depth(depth: np.ndarray, geometry: DepthGeometry, cfg: SupervisorConfig) -> DepthStatus:
    """Nearest obstacle in the corridor ahead and the free distance of each steering sector."""
    d = np.asarray(depth, dtype=np.float32).reshape(geometry.shape)
    valid = d < 255
    depth_m = d * (cfg.depth_range / 255.0)
    closer_than_floor = depth_m < geometry.obstacle_threshold(cfg.floor_margin, cfg.floor_margin_relative)
    forward, lateral, height = geometry.points(depth_m)
    obstacle = valid & closer_than_floor & (height > cfg.min_height) & (height < cfg.max_height) & (forward > 0)
    in_corridor = obstacle & (np.abs(lateral) < cfg.corridor_half_width)
    distance = _robust_min(forward[in_corridor], cfg.min_pixels)
    sector_free = np.full(len(SECTOR_ACTIONS), cfg.depth_range)
    for s in range(len(SECTOR_ACTIONS)):
        cols = geometry.sector_of_column == s
        sector_free[s] = min(cfg.depth_range, _robust_min(depth_m[:, cols][obstacle[:, cols]], cfg.min_pixels))
    return DepthStatus(distance, sector_free)


def _robust_min(values: np.ndarray, min_count: int) -> float:
    """The ``min_count``-th smallest value (``inf`` when there are fewer)."""
    if values.size < min_count:
        return math.inf
    return float(np.partition(values.ravel(), min_count - 1)[min_count - 1])


def flow_inverse_ttc(flow: np.ndarray | None, grid_rows: int = 3, grid_cols: int = 3) -> float:
    """Largest inverse time-to-contact (1/s) of the central column's middle and lower regions
    of :class:`~visnav.envs.optical_flow.FlowFeatureExtractor` features (0 without features)."""
    if flow is None:
        return 0.0
    feats = np.asarray(flow, dtype=np.float32).reshape(-1)
    if feats.size != grid_rows * grid_cols * 4:
        return 0.0
    grid = feats.reshape(grid_rows, grid_cols, 4)
    return max(0.0, float(grid[grid_rows // 2 :, grid_cols // 2, 3].max()))


class SafetySupervisor:
    """Wraps an agent and overrides its action when vision degrades or a collision is imminent.

    Args:
        agent: any object with ``act(obs, deterministic)`` (and optionally ``reset()``).
        config: thresholds and reactions.

    Attributes:
        events: every fault event so far (closed ones have ``end_time``).
        last_reason: why the last action was overridden (``None`` if it was not).
    """

    def __init__(self, agent: Any, config: SupervisorConfig | None = None) -> None:
        self.agent = agent
        self.config = config or SupervisorConfig()
        self.events: list[FaultEvent] = []
        self.last_reason: str | None = None
        self._geometry: DepthGeometry | None = None
        self.reset_clock()

    def reset_clock(self) -> None:
        """Forget per-episode state (active faults, holds, the depth history)."""
        self._active: dict[str, FaultEvent] = {}
        self._step = 0
        self._brake_until = -math.inf
        self._slow_until = -math.inf
        self._prev_distance = math.inf
        self._prev_time: float | None = None

    def reset(self) -> None:
        """Call at episode start: closes open events and resets the wrapped agent."""
        self._close_all(self._now(None))
        self.reset_clock()
        if hasattr(self.agent, "reset"):
            self.agent.reset()

    def _now(self, info: dict[str, Any] | None) -> float:
        if info is not None and "sim_time" in info:
            return float(info["sim_time"])
        return self._step / self.config.decision_hz

    def act(self, obs: Any, deterministic: bool = True, info: dict[str, Any] | None = None) -> int:
        """The agent's action, or the supervisor's override.

        Args:
            obs: the raw observation (a dict with ``rgb``, ``depth``, optionally ``state`` and
                ``flow``).
            deterministic: passed to the agent.
            info: the env's last ``info`` (its ``sim_time`` timestamps the events).
        """
        action = self.agent.act(obs, deterministic)
        cfg = self.config
        self.last_reason = None
        if not cfg.enabled or not isinstance(obs, dict):
            self._step += 1
            return action
        now = self._now(info)
        faults, detail = self._detect(obs, now)
        action = self._react(int(np.asarray(action).reshape(-1)[0]), faults, detail, obs, now)
        self._log(faults, detail, now)
        self._step += 1
        return action

    def _detect(self, obs: dict[str, Any], now: float) -> tuple[set[str], dict[str, Any]]:
        cfg = self.config
        faults: set[str] = set()
        detail: dict[str, Any] = {}
        if "rgb" in obs:
            vision = assess_vision(obs["rgb"], cfg)
            faults.update(vision.faults)
            detail.update(luma_mean=vision.mean, luma_std=vision.std)
        if "depth" in obs:
            depth = assess_depth(obs["depth"], self._geometry_for(obs["depth"]), cfg)
            ttc = self._depth_ttc(depth.distance, now)
            inv_ttc_flow = flow_inverse_ttc(obs.get("flow"))
            detail.update(distance=depth.distance, ttc=ttc, flow_inverse_ttc=inv_ttc_flow,
                          sector_free=depth.sector_free)
            flow_alarm = inv_ttc_flow > 1.0 / cfg.ttc_brake and depth.distance < cfg.caution_distance
            if depth.distance < cfg.stop_distance or ttc < cfg.ttc_brake or flow_alarm:
                faults.add("imminent_collision")
            elif depth.distance < cfg.caution_distance:
                faults.add("caution")
        return faults, detail

    def _geometry_for(self, depth: np.ndarray) -> DepthGeometry:
        h, w = np.asarray(depth).shape[-2:]
        if self._geometry is None or self._geometry.shape != (h, w):
            cfg = self.config
            self._geometry = DepthGeometry(w, h, cfg.hfov_deg, cfg.mount_height)
        return self._geometry

    def _depth_ttc(self, distance: float, now: float) -> float:
        """Time to contact from the change of the nearest corridor distance since last step."""
        ttc = math.inf
        if self._prev_time is not None and math.isfinite(distance) and math.isfinite(self._prev_distance):
            dt = max(now - self._prev_time, 1e-3)
            closing = (self._prev_distance - distance) / dt
            if closing > 0.2:
                ttc = distance / closing
        self._prev_distance, self._prev_time = distance, now
        return ttc

    def _react(self, action: int, faults: set[str], detail: dict[str, Any], obs: dict[str, Any], now: float) -> int:
        cfg = self.config
        if "imminent_collision" in faults:
            self._brake_until = now + cfg.hold_time
        elif "caution" in faults:
            self._slow_until = now + cfg.hold_time
        if now <= self._brake_until:
            self.last_reason = "brake"
            return BRAKE_ACTION
        if now <= self._slow_until and _speed(obs) > cfg.crawl_speed:
            self.last_reason = "slow"
            return BRAKE_ACTION
        degraded = faults & {"overexposed", "underexposed", "low_contrast"}
        if degraded and cfg.fallback and "sector_free" in detail:
            fallback = depth_fallback_action(action, detail["sector_free"], cfg)
            if fallback != action:
                self.last_reason = "depth_fallback"
            return fallback
        return action

    def _log(self, faults: set[str], detail: dict[str, Any], now: float) -> None:
        for kind in list(self._active):
            if kind not in faults:
                event = self._active.pop(kind)
                event.end_time, event.end_step = now, self._step
        for kind in sorted(faults):
            if kind in self._active:
                continue
            scalars = {k: float(v) for k, v in detail.items() if np.isscalar(v)}
            event = FaultEvent(kind, now, self._step, scalars, self._reaction_of(kind))
            self._active[kind] = event
            self.events.append(event)

    def _reaction_of(self, kind: str) -> str:
        if kind == "imminent_collision":
            return "brake"
        if kind == "caution":
            return "slow"
        return "depth_fallback" if self.config.fallback else "none"

    def _close_all(self, now: float) -> None:
        for event in self._active.values():
            event.end_time, event.end_step = now, self._step
        self._active.clear()

    @property
    def active_faults(self) -> tuple[str, ...]:
        """Kinds of the faults active at the last decision."""
        return tuple(sorted(self._active))


def _speed(obs: dict[str, Any]) -> float:
    """Robot speed in m/s from the standardised state vector (``state[2] = speed / 2``)."""
    state = obs.get("state")
    if state is None:
        return math.inf
    return 2.0 * float(np.asarray(state).reshape(-1)[2])


def depth_fallback_action(action: int, sector_free: np.ndarray, cfg: SupervisorConfig) -> int:
    """Keep ``action`` if its steering sector is open; else steer into the most open sector
    nearest to it; brake when no sector is open."""
    if action == BRAKE_ACTION:
        return action
    own = SECTOR_ACTIONS.index(action)
    if sector_free[own] >= cfg.open_distance:
        return action
    open_sectors = [s for s in range(len(SECTOR_ACTIONS)) if sector_free[s] >= cfg.open_distance]
    if not open_sectors:
        return BRAKE_ACTION
    best = min(open_sectors, key=lambda s: (abs(s - own), -sector_free[s]))
    return SECTOR_ACTIONS[best]


def supervise(agent: Any, config: SupervisorConfig | None = None) -> Any:
    """``agent`` wrapped in a :class:`SafetySupervisor` when a config is given, else unchanged
    (the supervisor is off by default)."""
    if config is None or not config.enabled:
        return agent
    return SafetySupervisor(agent, config)
