"""ROS 2 on the wire without a ROS installation: Eclipse Cyclone DDS with ROS 2's conventions.

A ROS 2 topic ``/cmd_vel`` is the DDS topic ``rt/cmd_vel``, its type ``geometry_msgs::msg::dds_::Twist_``
(:mod:`visnav.ros2.messages`), serialised as plain CDR: what ``rmw_cyclonedds_cpp`` (and, by the DDS
standard, the other DDS RMWs) read and write, so ROS 2 nodes on the same domain see these topics.

The DDS configuration is Cyclone's own: ``CYCLONEDDS_URI`` (an XML file naming the network interface,
multicast and peers). :func:`use_loopback` points it at visnav's loopback-only file; the domain is
``ROS_DOMAIN_ID`` (0 without it) unless given.

Quality of service (:data:`PROFILES`), as ROS 2's own profiles: ``sensor`` (best effort, keep last 5,
volatile: a late or slow reader skips frames instead of stalling the camera), ``command`` (reliable,
keep last 10), ``latched`` (reliable, transient local, keep last 1: a late reader still gets the route)
and ``events`` (reliable, keep last 10).
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.resources import files
from typing import Any

from visnav.config import ConfigError

LOOPBACK_CONFIG = files("visnav") / "assets" / "cyclonedds-loopback.xml"
"""Cyclone DDS configuration for one machine: interface ``lo``, multicast off, the peer 127.0.0.1."""

_NAME = re.compile(r"^/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def use_loopback() -> None:
    """Run DDS on the loopback interface only (:data:`LOOPBACK_CONFIG`) unless ``CYCLONEDDS_URI`` names a
    configuration already; must come before the first participant of the process."""
    if not os.environ.get("CYCLONEDDS_URI"):
        os.environ["CYCLONEDDS_URI"] = f"file://{LOOPBACK_CONFIG}"


def ros_domain(domain: int | None = None) -> int:
    """The DDS domain: ``domain``, else ``ROS_DOMAIN_ID``, else 0 (ROS 2's rule)."""
    if domain is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not text:
            return 0
        if not text.isdigit():
            raise ConfigError(f"ROS_DOMAIN_ID={text!r} is not a domain number (0-232)")
        domain = int(text)
    if not 0 <= domain <= 232:
        raise ConfigError(f"DDS domain {domain} outside 0-232")
    return domain


def dds_topic(name: str) -> str:
    """The DDS topic of a ROS 2 topic name: ``/cmd_vel`` → ``rt/cmd_vel`` (a relative name is in the root
    namespace); :class:`~visnav.config.ConfigError` for a name ROS 2 would refuse."""
    if not _NAME.match(name):
        raise ConfigError(f"topic {name!r} is not a ROS 2 topic name (e.g. /camera/color/image_raw)")
    return "rt/" + name.lstrip("/")


@dataclass(frozen=True)
class Profile:
    """A QoS profile (see the module docstring)."""

    reliable: bool
    depth: int
    transient_local: bool = False

    def qos(self) -> Any:
        from cyclonedds.core import Policy
        from cyclonedds.qos import Qos
        from cyclonedds.util import duration

        reliability = (Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)) if self.reliable
                       else Policy.Reliability.BestEffort)
        durability = Policy.Durability.TransientLocal if self.transient_local else Policy.Durability.Volatile
        return Qos(reliability, Policy.History.KeepLast(self.depth), durability)


PROFILES = {
    "sensor": Profile(reliable=False, depth=5),
    "command": Profile(reliable=True, depth=10),
    "latched": Profile(reliable=True, depth=1, transient_local=True),
    "events": Profile(reliable=True, depth=10),
}


def first_of_each_kind() -> Callable[[str, Exception], None]:
    """An ``on_error`` that writes one stderr line for the first error of each type per topic."""
    seen: set[tuple[str, str]] = set()

    def report(topic: str, exc: Exception) -> None:
        if (topic, type(exc).__name__) not in seen:
            seen.add((topic, type(exc).__name__))
            print(f"[visnav ros2] dropping a message on {topic}: {type(exc).__name__}: {exc}", file=sys.stderr,
                  flush=True)

    return report


class Publisher:
    """One topic's writer: :meth:`publish` sends a message."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer

    def publish(self, msg: Any) -> None:
        self.writer.write(msg)

    def subscribers(self) -> int:
        """How many readers are matched now."""
        return len(self.writer.get_matched_subscriptions())

    def flush(self, timeout_s: float) -> None:
        """Waits up to ``timeout_s`` until the matched reliable readers have every message written (before the
        node goes, so that its last stop arrives)."""
        from cyclonedds.util import duration

        self.writer.wait_for_acks(duration(seconds=timeout_s))


class DdsNode:
    """A DDS participant holding a node's publishers and subscriptions, and the loop that serves them.

    A sample that does not deserialise (a peer writing another layout under the same type name) or a callback
    that raises is dropped: :meth:`spin_once` goes on, and ``on_error(topic, error)`` hears of it.

    Args:
        domain: the DDS domain (:func:`ros_domain`).
        on_error: called with the topic and the exception of each dropped sample (default: one line on stderr
            for the first of each kind per topic).
    """

    def __init__(self, domain: int | None = None, on_error: Callable[[str, Exception], None] | None = None) -> None:
        from cyclonedds.core import GuardCondition, WaitSet
        from cyclonedds.domain import DomainParticipant

        self.participant = DomainParticipant(ros_domain(domain))
        self._waitset = WaitSet(self.participant)
        self._guard = GuardCondition(self.participant)
        self._waitset.attach(self._guard)
        self._topics: dict[str, Any] = {}
        self._readers: list[tuple[str, Any, Any, Callable[[Any, float], None]]] = []
        self.on_error = on_error or first_of_each_kind()

    def _topic(self, name: str, cls: type) -> Any:
        from cyclonedds.topic import Topic

        wire = dds_topic(name)
        if wire not in self._topics:
            self._topics[wire] = Topic(self.participant, wire, cls)
        return self._topics[wire]

    def publisher(self, name: str, cls: type, profile: str) -> Publisher:
        """A writer of ``cls`` messages on ROS 2 topic ``name`` with QoS ``profile`` (:data:`PROFILES`)."""
        from cyclonedds.pub import DataWriter

        return Publisher(DataWriter(self.participant, self._topic(name, cls), PROFILES[profile].qos()))

    def subscribe(self, name: str, cls: type, profile: str, callback: Callable[[Any, float], None]) -> None:
        """Calls ``callback(msg, received)`` for every message on ``name`` (``received``: ``time.monotonic()``
        when the loop took it). Subscriptions are served in the order they were made."""
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader

        reader = DataReader(self.participant, self._topic(name, cls), PROFILES[profile].qos())
        condition = ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self._waitset.attach(condition)
        self._readers.append((name, reader, condition, callback))

    def spin_once(self, timeout_s: float) -> int:
        """Waits up to ``timeout_s`` for messages (or :meth:`wake`) and hands each to its callback; returns how
        many it handled."""
        self._waitset.wait(max(0, int(timeout_s * 1e9)))
        self._guard.set(False)
        handled = 0
        for name, reader, condition, callback in self._readers:
            try:
                samples = reader.take(N=64, condition=condition)
            except Exception as exc:  # noqa: BLE001 - bytes from the wire that do not decode: dropped, not fatal
                self.on_error(name, exc)
                continue
            for msg in samples:
                if getattr(msg, "sample_info", None) is not None and not msg.sample_info.valid_data:
                    continue
                try:
                    callback(msg, time.monotonic())
                except Exception as exc:  # noqa: BLE001 - one bad message must not end a robot's node
                    self.on_error(name, exc)
                handled += 1
        return handled

    def wake(self) -> None:
        """Ends the current :meth:`spin_once` wait now (e.g. from a signal handler)."""
        self._guard.set(True)

    def close(self) -> None:
        """Drops the node's entities (Cyclone deletes them, and peers see the topics go, once unreferenced)."""
        self._readers.clear()
        self._topics.clear()
        self._waitset = self._guard = self.participant = None
