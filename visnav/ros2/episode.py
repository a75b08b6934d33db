"""An episode of visnav's simulator as ROS 2 messages, and as an MCAP file (``--mcap``).

:func:`frame_messages` turns one decision of a native vector env's instance into the messages a robot
would publish at that moment; ``visnav ros2 sim`` sends them, and :class:`McapLog` writes them (with the
commands and the outcome) to an MCAP file with ROS 2 schemas, which Foxglove opens and
``mcap-ros2-support`` or ``rosbags`` read.

Topics (:class:`~visnav.ros2.topics.Topics`' defaults; ``visnav ros2 sim`` can rename them):

=========================== ============================ ==================================================
topic                       type                         what
=========================== ============================ ==================================================
``/camera/color/image_raw`` ``sensor_msgs/Image``        colour frame, ``rgb8``, frame ``camera_link``
``/camera/depth/image_raw`` ``sensor_msgs/Image``        z-depth, ``32FC1`` metres (NaN: no return)
``/odom``                   ``nav_msgs/Odometry``        pose in ``odom`` and body velocity of ``base_link``
``/tf``                     ``tf2_msgs/TFMessage``       ``odom → base_link`` and ``base_link → camera_link``
``/battery_state``          ``sensor_msgs/BatteryState`` charge as ``percentage`` (0–1)
``/plan``                   ``nav_msgs/Path``            the route (lane centreline to the goal)
``/cmd_vel``                ``geometry_msgs/Twist``      the command the robot executed at that frame
``/visnav/outcome``         ``std_msgs/String``          JSON of the episode's end (goal, collision, ...)
=========================== ============================ ==================================================

All stamps are simulated time: seconds since the first episode's start, continuing across episodes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from visnav.ros2 import messages as M
from visnav.ros2.convert import (
    CommandTwist,
    DepthCoding,
    battery_message,
    odometry_message,
    path_message,
    rgb_message,
    to_time,
    transform_message,
)
from visnav.ros2.topics import Topics
from visnav.sim import kernels as K


class FrameSource:
    """Messages of instance 0 of a native visnav vector env (one per episode: the env of a per-observation agent).

    Args:
        env: the :class:`~visnav.envs.vector.VisNavVectorEnv`.
        topics: topic names.
        depth_encoding: ``32FC1`` or ``16UC1``.
    """

    def __init__(self, env: Any, topics: Topics | None = None, depth_encoding: str = "32FC1") -> None:
        self.env, self.topics, self.depth_encoding = env, topics or Topics(), depth_encoding
        self.coding = DepthCoding(env.cfg.camera)

    @property
    def sim_time(self) -> float:
        """Simulated seconds since the episode began."""
        return float(self.env.sim.robot[0, K.R_T])

    def route(self, stamp: float) -> list[tuple[str, Any]]:
        """The route of the current episode."""
        worlds = self.env.sim.worlds
        return [(self.topics.route, path_message(worlds.path[0, : int(worlds.path_n[0])], to_time(stamp)))]

    def frame(self, obs: dict[str, np.ndarray], stamp: float) -> list[tuple[str, Any]]:
        """The messages of one decision, sensors last (colour last of all): ``obs`` is the env's observation of
        the instance (its ``rgb`` and ``depth``), the rest is read from the simulator."""
        r, t, topics = self.env.sim.robot[0], to_time(stamp), self.topics
        x, y, yaw = float(r[K.R_X]), float(r[K.R_Y]), float(r[K.R_YAW])
        cam = self.env.cfg.camera
        tf = M.TFMessage(transforms=[transform_message(x, y, yaw, t),
                                     transform_message(0.0, 0.0, 0.0, t, "base_link", "camera_link", cam.mount_height)])
        return [
            (topics.tf, tf),
            (topics.battery, battery_message(float(r[K.R_BATT]), t)),
            (topics.odom, odometry_message(x, y, yaw, float(r[K.R_SPEED]), float(r[K.R_OMEGA]), t)),
            (topics.depth, self.coding.message(obs["depth"], t, encoding=self.depth_encoding)),
            (topics.rgb, rgb_message(obs["rgb"], t)),
        ]


def outcome_message(trace: Any) -> M.String:
    """``std_msgs/String`` holding the JSON of an episode's end (an :class:`~visnav.eval.records.EpisodeTrace`)."""
    extra = trace.extra or {}
    return M.String(data=json.dumps({
        "scenario_id": trace.scenario_id, "suite": trace.suite, "split": trace.split, "end": extra.get("end"),
        "success": bool(trace.success), "collision": bool(trace.collision), "collision_kind": trace.collision_kind,
        "decisions": len(trace.time),
        "route_completion": extra.get("route_completion"), "env_seed": extra.get("env_seed")}))


# --------------------------------------------------------------------------- MCAP


def _schema_text(cls: type) -> str:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(M.ros_type(cls), ros_version=2)[0]


class McapLog:
    """An MCAP file of ROS 2 messages (profile ``ros2``, schemas ``ros2msg``, messages CDR).

    Args:
        path: the file (its folder is created); written atomically: it appears complete at :meth:`close`.
    """

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp")
        self._file = self._tmp.open("wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="ros2", library="visnav")
        self._schemas: dict[type, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.counts: dict[str, int] = {}

    def write(self, topic: str, msg: Any, stamp: float) -> None:
        """Appends ``msg`` on ``topic`` at ``stamp`` seconds (its log and publish time)."""
        cls = type(msg)
        if cls not in self._schemas:
            self._schemas[cls] = self._writer.register_schema(M.ros_type(cls), "ros2msg", _schema_text(cls).encode())
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, "cdr", self._schemas[cls])
        ns = max(0, int(round(stamp * 1e9)))
        self._sequence += 1
        self._writer.add_message(self._channels[topic], log_time=ns, data=msg.serialize(), publish_time=ns,
                                 sequence=self._sequence)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write_all(self, messages: Iterable[tuple[str, Any]], stamp: float) -> None:
        for topic, msg in messages:
            self.write(topic, msg, stamp)

    def close(self) -> None:
        """Finishes the file (summary and index) and moves it into place."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
        self._tmp.replace(self.path)


class McapRecorder:
    """A per-observation agent that drives by ``agent`` and writes each episode to ``DIR/<k>-<scenario>.mcap``
    (``visnav evaluate --mcap DIR``): the frames the agent saw, its commands as ``Twist`` and the outcome.

    Args:
        agent: the agent (``act(obs, deterministic)``).
        env: the native vector env of one instance it drives (the evaluation's per-scenario env).
        directory: where the files go.
    """

    def __init__(self, agent: Any, env: Any, directory: Path) -> None:
        self.agent, self.env, self.directory = agent, env, directory
        self.continuous = getattr(agent, "continuous", False)
        self.meta = getattr(agent, "meta", None)
        self.source = FrameSource(env)
        self.command = CommandTwist(env.cfg)
        self.log: McapLog | None = None

    def reset(self) -> None:
        """A new episode: a new file, beginning with the route."""
        self.agent.reset()
        self.command.reset()
        inst = self.env.instances[0]
        name = f"{inst.instance_id or 'episode'}.mcap".replace("/", "_")
        self.log = McapLog(self.directory / name)
        self.log.write_all(self.source.route(0.0), 0.0)

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> Any:
        command = self.agent.act(obs, deterministic)
        stamp = self.source.sim_time
        self.log.write_all(self.source.frame(obs, stamp), stamp)
        self.log.write(self.source.topics.cmd_vel, self.command(command), stamp)
        return command

    def discrete_action(self, command: Any) -> int:
        return self.agent.discrete_action(command)

    def value(self, obs: dict[str, np.ndarray]) -> float:
        """The agent's critic value (NaN if it has none)."""
        value = getattr(self.agent, "value", None)
        return float(value(obs)) if callable(value) else math.nan

    def finish(self, trace: Any) -> None:
        """Ends the episode's file with its outcome."""
        if self.log is not None:
            stamp = float(trace.time[-1]) if len(trace.time) else 0.0  # the env already reset for its next episode
            self.log.write(self.source.topics.outcome, outcome_message(trace), stamp)
            self.log.close()
            self.log = None
