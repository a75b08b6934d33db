"""``visnav ros2 drive``: a trained policy as a ROS 2 node, from camera, depth, odometry and route to ``cmd_vel``.

:class:`DriveCore` is the node without a transport: the subscriptions hand it messages, and it answers
with the ``Twist`` to publish. :func:`run_drive` is the loop on a :class:`~visnav.ros2.dds.DdsNode`.

Decisions. A decision is taken once a colour frame, a depth frame and an odometry message have each
arrived since the previous one and a route is known, and at most ``rate_hz`` times per second of the
frames' stamps (a 30 Hz camera drives a 15 Hz policy on every other frame). The observation is the
env's: the frames decoded and resized to the policy's camera, the 8-d ``state`` (and ``route``) from the
odometry, the battery and the route exactly as the simulator computes them (:class:`RouteTracker`), the
optical-flow features if the policy reads them. The safety supervisor (:mod:`visnav.deploy.supervisor`)
may override the action; the command is turned into wheel speeds by the policy's own action mode and
published as the differential drive's ``Twist``. A frame with the stamp of the last decision (a peer
re-sending it) gets the last command again instead of a second decision. A new route (one that differs
from the current one) starts a new episode: the policy, the supervisor and the flow start afresh.

Watchdog. While an input is older than ``stale_after_s`` (by the time it arrived), or before the first
decision, the node publishes a zero ``Twist`` at the decision rate; and once more at shutdown.

Bad messages (an unknown encoding, a size that does not add up, a NaN pose) are dropped: the first of
each kind per topic is logged with its reason, and the node goes on.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visnav.deploy.supervisor import SafetySupervisor, SupervisorConfig
from visnav.envs.config import EnvConfig
from visnav.envs.flow_features import FLOW_KEY, FlowFeatures
from visnav.ros2 import messages as M
from visnav.ros2.convert import (
    CommandTwist,
    DepthCoding,
    MessageError,
    RouteTracker,
    battery_fraction,
    decode_rgb,
    odometry_state,
    path_array,
    seconds,
    to_time,
    twist,
)
from visnav.ros2.topics import Topics

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


@dataclass(frozen=True)
class DriveConfig:
    """Options of the drive node.

    Attributes:
        rate_hz: most decisions per second of frame time; 0 = one per new set of inputs.
        stale_after_s: an input older than this (seconds since it arrived) stops the robot.
        supervisor: run the safety supervisor over the policy (discrete-action policies).
        topics: the topic names.
    """

    rate_hz: float = 15.0
    stale_after_s: float = 0.2
    supervisor: bool = True
    topics: Topics = field(default_factory=Topics)


@dataclass
class _Input:
    """The latest usable message of one topic."""

    value: Any = None
    stamp: float = -math.inf
    header_stamp: M.Time | None = None
    received: float = -math.inf
    source_ns: int = 0
    fresh: bool = False


class DriveCore:
    """The drive node's logic (see the module docstring), fed by any transport.

    Args:
        agent: a loaded agent (:func:`visnav.agents.load_agent`) with ``act(obs, deterministic)``.
        env: the env config the policy was trained with (camera, robot, action mode, observation keys).
        config: the node's options.
        log: where the node's lines go (one per event, no newline).

    Raises:
        visnav.config.ConfigError: the policy reads an observation a robot cannot give (``objects``), or the
            supervisor is asked for over a continuous-action policy.
    """

    def __init__(self, agent: Any, env: EnvConfig, config: DriveConfig, log: Callable[[str], None] = print) -> None:
        from visnav.config import ConfigError

        self.env, self.config, self.log = env, config, log
        self.keys = tuple(env.observation_keys)
        if "objects" in self.keys:
            raise ConfigError("the policy observes 'objects' (the simulator's ground truth of nearby obstacles), "
                              "which no robot sensor gives")
        continuous = getattr(agent, "continuous", False)
        if config.supervisor and continuous:
            raise ConfigError("the safety supervisor overrides discrete actions; this policy's are continuous "
                              "(drive it without the supervisor)")
        cam = env.camera
        supervisor = SupervisorConfig.for_camera(cam, config.rate_hz or env.robot.decision_hz)
        self.agent = SafetySupervisor(agent, supervisor) if config.supervisor else agent
        self.depth_coding = DepthCoding(cam)
        self.command_twist = CommandTwist(env)
        self.flow = FlowFeatures.for_config(env, 1)
        self.rgb, self.depth, self.odom = _Input(), _Input(), _Input()
        self.battery: float | None = None
        self.tracker: RouteTracker | None = None
        self.last_stamp = -math.inf
        self.last_header_stamp = M.Time()
        self.last_twist: M.Twist = twist(0.0, 0.0)
        self.decisions = 0
        self.episode_decisions = 0
        self.dropped: dict[str, int] = {}
        self._warned: set[tuple[str, str]] = set()

    # ------------------------------------------------------------------ inputs

    def drop(self, topic: str, exc: Exception) -> None:
        """Counts a message dropped on ``topic`` and logs the first of its kind (the reason without its numbers)."""
        reason = str(exc) if isinstance(exc, MessageError) else f"{type(exc).__name__}: {exc}"
        self.dropped[topic] = self.dropped.get(topic, 0) + 1
        kind = _NUMBER.sub("#", reason)  # one line per kind of fault, not per differing number in it
        if (topic, kind) not in self._warned:
            self._warned.add((topic, kind))
            self.log(f"dropping a message on {topic}: {reason}")

    def _take(self, slot: _Input, topic: str, msg: Any, received: float, decode: Callable[[Any], Any]) -> None:
        try:
            value = decode(msg)
            stamp = seconds(msg.header.stamp)
        except MessageError as exc:
            self.drop(topic, exc)
            return
        info = getattr(msg, "sample_info", None)
        slot.value, slot.stamp, slot.received, slot.fresh = value, stamp, received, True
        slot.header_stamp = msg.header.stamp
        slot.source_ns = int(getattr(info, "source_timestamp", 0) or 0)

    def on_rgb(self, msg: M.Image, received: float) -> None:
        cam = self.env.camera
        self._take(self.rgb, self.config.topics.rgb, msg, received, lambda m: decode_rgb(m, cam.width, cam.height))

    def on_depth(self, msg: M.Image, received: float) -> None:
        self._take(self.depth, self.config.topics.depth, msg, received, self.depth_coding.decode)

    def on_odom(self, msg: M.Odometry, received: float) -> None:
        self._take(self.odom, self.config.topics.odom, msg, received, odometry_state)

    def on_battery(self, msg: M.BatteryState, received: float) -> None:
        try:
            self.battery = battery_fraction(msg)
        except MessageError as exc:
            self.drop(self.config.topics.battery, exc)

    def on_route(self, msg: M.Path, received: float) -> None:
        try:
            path = path_array(msg)
        except MessageError as exc:
            self.drop(self.config.topics.route, exc)
            return
        if self.tracker is not None and self.tracker.path.shape == path.shape and np.array_equal(self.tracker.path,
                                                                                                 path):
            return  # the same route again (a peer re-publishing it)
        self.tracker = RouteTracker(path)
        self.agent.reset()
        self.command_twist.reset()  # as the env restarts its action mode (the interpolation's smoothing)
        self.episode_decisions = 0
        self.last_stamp, self.last_twist = -math.inf, twist(0.0, 0.0)  # a new task may restart the clock
        self.log(f"new route: {len(path)} poses, {path[-1, 3]:.1f} m")

    # ------------------------------------------------------------------ decisions

    def ready(self) -> bool:
        """A new colour frame, depth frame and odometry have arrived since the last decision, and a route is known."""
        return self.tracker is not None and self.rgb.fresh and self.depth.fresh and self.odom.fresh

    def stale(self, now: float) -> bool:
        """Whether the robot must stand: no decision yet, or an input older than ``stale_after_s`` at ``now``."""
        if self.decisions == 0:
            return True
        oldest = min(self.rgb.received, self.depth.received, self.odom.received)
        return now - oldest > self.config.stale_after_s

    def decide(self) -> tuple[M.Twist, M.Time]:
        """The command for the inputs of :meth:`ready`, and the colour frame's stamp it answers.

        A frame with the last decision's stamp (a re-send), or one that comes sooner than the rate allows, gets
        the last command again (held, as a robot base would hold it). A stamp older than the last decision's
        (a clock that went back: a restarted simulation, a replayed log) starts the decisions afresh.
        """
        stamp, header = self.rgb.stamp, self.rgb.header_stamp
        self.rgb.fresh = self.depth.fresh = self.odom.fresh = False
        if stamp == self.last_stamp:
            return self.last_twist, header
        if stamp < self.last_stamp:
            self.log(f"frame stamps went back from {self.last_stamp:.3f} s to {stamp:.3f} s: deciding afresh")
            self.last_stamp = -math.inf
        elif self.config.rate_hz > 0 and stamp - self.last_stamp < 0.75 / self.config.rate_hz:
            return self.last_twist, header
        x, y, yaw, v, omega = self.odom.value
        obs = {"rgb": self.rgb.value, "depth": self.depth.value}
        obs.update(self.tracker.observe(x, y, yaw, v, omega, 1.0 if self.battery is None else self.battery,
                                        self.keys))
        if self.flow is not None:
            rgb = self.rgb.value[None]
            features = self.flow.start(np.array([0]), rgb) if self.episode_decisions == 0 else self.flow.push(rgb)
            obs[FLOW_KEY] = features[0]
        self.last_twist = self.command_twist(self.agent.act({k: obs[k] for k in self.keys}, deterministic=True))
        self.last_stamp, self.last_header_stamp = stamp, self.rgb.header_stamp
        self.decisions += 1
        self.episode_decisions += 1
        return self.last_twist, self.last_header_stamp

    def newest_input_ns(self) -> int:
        """The source timestamp (ns, the sender's clock) of the newest input of the last set."""
        return max(self.rgb.source_ns, self.depth.source_ns, self.odom.source_ns)


# --------------------------------------------------------------------------- the loop


@dataclass
class DriveStats:
    """What a drive run measured.

    Attributes:
        decisions: decisions taken.
        latency_ms: per decision, from the newest input message's source timestamp to the ``Twist`` written
            (both on this machine's clock, so only meaningful when the sender runs here too).
        processing_ms: per decision, from taking the last input off the wire to the ``Twist`` written.
        zero_twists: watchdog stops published.
        dropped: bad messages dropped, per topic.
    """

    decisions: int = 0
    latency_ms: list[float] = field(default_factory=list)
    processing_ms: list[float] = field(default_factory=list)
    zero_twists: int = 0
    dropped: dict[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Counts and the median / p95 of the latencies (JSON-ready)."""
        out: dict[str, Any] = {"decisions": self.decisions, "zero_twists": self.zero_twists, "dropped": self.dropped}
        for name in ("latency_ms", "processing_ms"):
            values = np.asarray(getattr(self, name))
            out[name] = ({"median": float(np.median(values)), "p95": float(np.percentile(values, 95)),
                          "count": int(values.size)} if values.size else None)
        return out


def run_drive(node: Any, core: DriveCore, should_stop: Callable[[], bool]) -> DriveStats:
    """Serves ``core`` on ``node`` (a :class:`~visnav.ros2.dds.DdsNode`) until ``should_stop()``.

    Publishes a zero ``Twist`` first, then decisions and watchdog stops (see the module docstring), and a zero
    ``Twist`` last.
    """
    topics = core.config.topics
    node.on_error = core.drop  # a sample the transport cannot decode is a dropped message like any other
    cmd = node.publisher(topics.cmd_vel, M.Twist, "command")
    stamped = node.publisher(topics.cmd_vel_stamped, M.TwistStamped, "command") if topics.cmd_vel_stamped else None
    for name, cls, profile, callback in (
            (topics.route, M.Path, "events", core.on_route),
            (topics.battery, M.BatteryState, "sensor", core.on_battery),
            (topics.odom, M.Odometry, "sensor", core.on_odom),
            (topics.depth, M.Image, "sensor", core.on_depth),
            (topics.rgb, M.Image, "sensor", core.on_rgb)):
        node.subscribe(name, cls, profile, callback)
    stats = DriveStats()
    period = 1.0 / (core.config.rate_hz or core.env.robot.decision_hz)
    zero = twist(0.0, 0.0)

    def stop() -> None:
        cmd.publish(zero)
        if stamped is not None:
            stamped.publish(M.TwistStamped(header=M.Header(stamp=to_time(time.time()), frame_id="base_link"),
                                           twist=zero))
        stats.zero_twists += 1

    stop()
    next_stop = time.monotonic() + period
    try:
        while not should_stop():
            node.spin_once(min(period / 2, 0.05))
            if core.ready():
                taken = max(core.rgb.received, core.depth.received, core.odom.received)
                before = core.decisions
                command, stamp = core.decide()
                cmd.publish(command)
                if stamped is not None:
                    stamped.publish(M.TwistStamped(header=M.Header(stamp=stamp, frame_id="base_link"), twist=command))
                if core.decisions > before:  # not the last command held or sent again
                    stats.processing_ms.append(1e3 * (time.monotonic() - taken))
                    source = core.newest_input_ns()
                    if source:
                        stats.latency_ms.append(1e-6 * (time.time_ns() - source))
            now = time.monotonic()
            if core.stale(now) and now >= next_stop:
                stop()
                next_stop = now + period
    finally:
        stop()  # also when the loop ends in an error: the robot is left standing
        cmd.flush(0.5)
    stats.decisions, stats.dropped = core.decisions, dict(core.dropped)
    return stats
