"""The node interface of :class:`visnav.ros2.dds.DdsNode` on ``rclpy``, a ROS 2 installation's own client library.

Where ROS 2 is installed (``rclpy`` importable), visnav's nodes join the ROS graph as real ROS 2 nodes
(``ros2 node list`` shows them) on whatever RMW the installation runs. Messages stay visnav's structs
(:mod:`visnav.ros2.messages`) inside; at the boundary they are copied field by field into the ROS
message classes of the same name (``sensor_msgs.msg.Image`` ...) and back.
"""

from __future__ import annotations

import array
import dataclasses
import importlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from visnav.ros2 import messages as M
from visnav.ros2.dds import PROFILES, first_of_each_kind, ros_domain

_OURS = {M.ros_type(cls): cls for cls in M.ALL_TYPES}


def ros_class(cls: type) -> type:
    """The ROS message class of one of visnav's structs (``M.Image`` → ``sensor_msgs.msg.Image``)."""
    pkg, kind, name = M.ros_type(cls).split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def to_ros(msg: Any) -> Any:
    """A ROS message (of the installation's classes) with the fields of visnav's struct ``msg``."""
    out = ros_class(type(msg))()
    for f in dataclasses.fields(msg):
        setattr(out, f.name, _to_ros_value(getattr(msg, f.name)))
    return out


def _to_ros_value(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return to_ros(value)
    if isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
        return [to_ros(v) for v in value]
    if isinstance(value, bytes | bytearray | memoryview):
        return array.array("B", bytes(value))  # what rosidl's uint8[] fields hold
    return value


def from_ros(msg: Any) -> Any:
    """visnav's struct of a ROS message (``sensor_msgs.msg.Image`` → :class:`visnav.ros2.messages.Image`)."""
    pkg = type(msg).__module__.split(".")[0]
    cls = _OURS[f"{pkg}/msg/{type(msg).__name__}"]
    values = {}
    for f in dataclasses.fields(cls):
        value = getattr(msg, f.name)
        if hasattr(value, "get_fields_and_field_types"):
            value = from_ros(value)
        elif isinstance(value, list | tuple) and value and hasattr(value[0], "get_fields_and_field_types"):
            value = [from_ros(v) for v in value]
        elif isinstance(value, array.array) and value.typecode == "B":
            value = value.tobytes()
        elif isinstance(value, bytes | bytearray):
            value = bytes(value)
        elif isinstance(value, np.ndarray | array.array):
            value = [float(v) for v in value] if np.asarray(value).dtype.kind == "f" else list(value)
        values[f.name] = value
    return cls(**values)


def _qos(profile: str) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    p = PROFILES[profile]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p.depth,
                      reliability=ReliabilityPolicy.RELIABLE if p.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if p.transient_local else DurabilityPolicy.VOLATILE)


class _Publisher:
    def __init__(self, publisher: Any) -> None:
        self._publisher = publisher

    def publish(self, msg: Any) -> None:
        self._publisher.publish(to_ros(msg))

    def subscribers(self) -> int:
        return int(self._publisher.get_subscription_count())

    def flush(self, timeout_s: float) -> None:
        """Waits up to ``timeout_s`` for the reliable subscribers' acknowledgements (rclpy ≥ Humble)."""
        wait = getattr(self._publisher, "wait_for_all_acked", None)
        if wait is not None:
            from rclpy.duration import Duration

            wait(Duration(seconds=timeout_s))


class RclpyNode:
    """A ROS 2 node named ``name`` in its own rclpy context, with :class:`~visnav.ros2.dds.DdsNode`'s methods.

    Args:
        domain: the ROS domain (:func:`~visnav.ros2.dds.ros_domain`).
        name: the node's name in the ROS graph.
    """

    def __init__(self, domain: int | None = None, name: str = "visnav",
                 on_error: Callable[[str, Exception], None] | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self._context = Context()
        rclpy.init(context=self._context, domain_id=ros_domain(domain))
        self.node = rclpy.create_node(name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._guard = self.node.create_guard_condition(lambda: None)
        self._handled = 0
        self.on_error = on_error or first_of_each_kind()

    def publisher(self, name: str, cls: type, profile: str) -> _Publisher:
        """A publisher of ``cls`` messages on ``name`` with the QoS ``profile``."""
        return _Publisher(self.node.create_publisher(ros_class(cls), name, _qos(profile)))

    def subscribe(self, name: str, cls: type, profile: str, callback: Callable[[Any, float], None]) -> None:
        """Calls ``callback(msg, received)`` with visnav's struct of every message on ``name``."""

        def handle(msg: Any) -> None:
            self._handled += 1
            try:
                callback(from_ros(msg), time.monotonic())
            except Exception as exc:  # noqa: BLE001 - one bad message must not end a robot's node
                self.on_error(name, exc)

        self.node.create_subscription(ros_class(cls), name, handle, _qos(profile))

    def spin_once(self, timeout_s: float) -> int:
        """Waits up to ``timeout_s`` for one message (or :meth:`wake`) and handles it; returns how many it handled."""
        before = self._handled
        self._executor.spin_once(timeout_sec=max(0.0, timeout_s))
        return self._handled - before

    def wake(self) -> None:
        """Ends the current :meth:`spin_once` wait now."""
        self._guard.trigger()

    def close(self) -> None:
        """Leaves the ROS graph."""
        import rclpy

        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self._context)
