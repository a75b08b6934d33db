"""``visnav ros2 sim``: visnav's simulator as a ROS 2 peer that a ROS 2 controller drives by ``cmd_vel``.

The episodes are the evaluation's (:func:`visnav.eval.runner.evaluate`: the same scenarios, reset seeds
and records as ``visnav evaluate``); the agent is a :class:`RemoteController`, which publishes each
frame (:class:`~visnav.ros2.episode.FrameSource`: camera, depth, odometry, TF, battery; the route at each
episode start) and returns the command that comes back. The env runs the ``twist`` action mode, so the
command's forward speed and yaw rate are what the robot's wheels are asked for.

Two clocks:

* **real time** (default): a frame every ``1/decision_hz`` seconds of wall clock; the command is the
  latest ``Twist`` on ``cmd_vel``, or a stop when none came within ``stale_after_s``. Stamps are wall-clock
  time, as a robot's are, and the route goes out again every second for a controller that joined late.
  This is what a user's own controller sees.
* **lockstep**: the simulator waits for the ``TwistStamped`` whose stamp is the frame's (``visnav ros2 drive
  --stamped-topic``), so every frame gets its own decision however slow either side is; stamps are
  simulated time (also on ``/clock``). A frame that gets no answer within ``resend_after_s`` is sent again
  (with the route), for a controller that joined late; after ``give_up_s`` without any answer the run ends
  with :class:`NoController`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visnav.agents import nearest_discrete_action
from visnav.ros2 import messages as M
from visnav.ros2.convert import to_time, twist_to_wheels
from visnav.ros2.episode import FrameSource, McapLog, outcome_message
from visnav.ros2.topics import Topics

ROUTE_REPEAT_S = 1.0
"""Real time: the route goes out again this often (a controller's route subscription need not be latched)."""


class NoController(RuntimeError):
    """No command came from a controller for the lockstep give-up time."""


@dataclass(frozen=True)
class SimOptions:
    """Options of the simulator peer.

    Attributes:
        topics: topic names of what it publishes and of ``cmd_vel`` (and, lockstep, of the ``TwistStamped`` it
            waits on: ``topics.cmd_vel_stamped``).
        lockstep: wait for each frame's own command (see the module docstring); else real time.
        stale_after_s: real time: a ``Twist`` older than this counts as none (the robot stops).
        resend_after_s: lockstep: send a frame again after this long without its answer.
        give_up_s: lockstep: end the run after this long without any answer.
        depth_encoding: ``32FC1`` or ``16UC1``.
        decision_hz: real time: frames per second (the robot's decision rate).
    """

    topics: Topics = field(default_factory=lambda: Topics(cmd_vel_stamped="/cmd_vel_stamped"))
    lockstep: bool = False
    stale_after_s: float = 0.5
    resend_after_s: float = 1.0
    give_up_s: float = 60.0
    depth_encoding: str = "32FC1"
    decision_hz: float = 15.0


class SimLink:
    """The simulator's side of the wire: its publishers, the commands that come back, the optional MCAP log.

    Args:
        node: a :class:`~visnav.ros2.dds.DdsNode`.
        options: the peer's options.
        mcap: an open :class:`~visnav.ros2.episode.McapLog` that gets every message sent and received.
    """

    def __init__(self, node: Any, options: SimOptions, mcap: McapLog | None = None) -> None:
        self.node, self.options, self.mcap = node, options, mcap
        topics = options.topics
        self.publishers = {name: node.publisher(name, cls, profile) for name, cls, profile in (
            (topics.rgb, M.Image, "sensor"), (topics.depth, M.Image, "sensor"), (topics.odom, M.Odometry, "sensor"),
            (topics.tf, M.TFMessage, "sensor"), (topics.battery, M.BatteryState, "sensor"),
            (topics.route, M.Path, "latched"), (topics.outcome, M.String, "events"))}
        self.clock = node.publisher("/clock", M.Clock, "sensor") if options.lockstep else None
        self.latest: tuple[M.Twist, float] | None = None  # (Twist, time.monotonic() it came)
        self.expected: tuple[int, int] | None = None  # lockstep: the stamp of the frame waiting for its command
        self.answer: M.Twist | None = None
        node.subscribe(topics.cmd_vel, M.Twist, "command", self._on_twist)
        if options.lockstep:
            node.subscribe(topics.cmd_vel_stamped, M.TwistStamped, "command", self._on_stamped)
        self.offset = 0.0  # lockstep stamps: simulated seconds of the episodes before this one

    def _on_twist(self, msg: M.Twist, received: float) -> None:
        self.latest = (msg, received)

    def _on_stamped(self, msg: M.TwistStamped, received: float) -> None:
        stamp = msg.header.stamp
        if (stamp.sec, stamp.nanosec) == self.expected:  # others: a watchdog stop, an answer to an older frame
            self.answer = msg.twist

    def expect(self, stamp: float) -> None:
        """Lockstep: the frame about to go out has this stamp; only its command is taken."""
        t = to_time(stamp)
        self.expected, self.answer = (t.sec, t.nanosec), None

    def send(self, messages: list[tuple[str, Any]], stamp: float, log: bool = True) -> None:
        """Publishes ``messages`` (and, with ``log``, writes them to the MCAP file: not for a re-send)."""
        if self.clock is not None:
            self.clock.publish(M.Clock(clock=to_time(stamp)))
        for topic, msg in messages:
            self.publishers[topic].publish(msg)
        if log and self.mcap is not None:
            self.mcap.write_all(messages, stamp)

    def command(self, frame: list[tuple[str, Any]], route: list[tuple[str, Any]], stamp: float,
                due: float) -> M.Twist:
        """The controller's command for the frame just sent (see the module docstring)."""
        opts = self.options
        if not opts.lockstep:
            self.node.spin_once(max(0.0, due - time.monotonic()))  # at least once: a late frame still hears
            while (left := due - time.monotonic()) > 0:
                self.node.spin_once(left)
            if self.latest is None or time.monotonic() - self.latest[1] > opts.stale_after_s:
                return M.Twist()
            return self.latest[0]
        sent = started = time.monotonic()
        while self.answer is None:
            now = time.monotonic()
            if now - started > opts.give_up_s:
                raise NoController(f"no command on {opts.topics.cmd_vel_stamped} for {opts.give_up_s:g} s: is a "
                                   "controller running (visnav ros2 drive --stamped-topic ...) on the same DDS domain?")
            if now - sent > opts.resend_after_s:
                self.send(route + frame, stamp, log=False)
                sent = now
            self.node.spin_once(0.05)
        answer, self.answer, self.expected = self.answer, None, None
        return answer

    def outcome(self, trace: Any) -> None:
        msg = outcome_message(trace)
        stamp = self.offset + (float(trace.time[-1]) if len(trace.time) else 0.0)
        self.publishers[self.options.topics.outcome].publish(msg)
        if self.mcap is not None:
            self.mcap.write(self.options.topics.outcome, msg, stamp)
        self.offset = stamp + 1.0  # the next episode's stamps start after this one's


class RemoteController:
    """A per-observation agent (:mod:`visnav.eval.runner`) driven from ROS 2 through a :class:`SimLink`.

    Its command is the ``(v, ω)`` of the ``twist`` action mode; :meth:`discrete_action` records the nearest
    of the 6 discrete actions for the metrics.
    """

    continuous = True

    def __init__(self, env: Any, link: SimLink) -> None:
        self.env, self.link = env, link
        self.source = FrameSource(env, link.options.topics, link.options.depth_encoding)
        self._route: list[tuple[str, Any]] = []
        self._due = self._route_sent = 0.0
        robot = env.cfg.robot
        self.track, self.max_speed = robot.track_width, robot.v_max

    def _stamp(self) -> float:
        return self.link.offset + self.source.sim_time if self.link.options.lockstep else time.time()

    def reset(self) -> None:
        """A new episode: its route goes out."""
        stamp = self._stamp()
        self._route = self.source.route(stamp)
        self.link.send(self._route, stamp)
        self._due = self._route_sent = time.monotonic()

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        stamp = self._stamp()
        frame = self.source.frame(obs, stamp)
        if not self.link.options.lockstep and time.monotonic() - self._route_sent > ROUTE_REPEAT_S:
            self.link.send(self._route, stamp, log=False)  # for a controller that joined since
            self._route_sent = time.monotonic()
        if self.link.options.lockstep:
            self.link.expect(stamp)
        self.link.send(frame, stamp)
        # real time: the next frame is due one period on, or now if this one is already late (no backlog)
        self._due = max(self._due + 1.0 / self.link.options.decision_hz, time.monotonic())
        command = self.link.command(frame, self._route, stamp, self._due)
        if self.link.mcap is not None:
            self.link.mcap.write(self.link.options.topics.cmd_vel, command, stamp)
        return np.array([command.linear.x, command.angular.z])

    def discrete_action(self, command: np.ndarray) -> int:
        """The discrete action nearest to a ``(v, ω)`` command (its steering angle and speed)."""
        left, right = twist_to_wheels(float(command[0]), float(command[1]), self.track)
        fast, slow = max(left, right), min(left, right)
        steer = 60.0 * (1.0 - slow / fast) if fast > 1e-9 else 0.0  # inner wheel = speed·(1 − |δ|/60°)
        steer = steer if right >= left else -steer
        speed = fast
        return nearest_discrete_action(np.array([np.clip(steer / 30.0, -1, 1), 2.0 * speed / self.max_speed - 1.0]),
                                       self.max_speed)

