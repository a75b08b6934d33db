"""A stand-in for a ROS 2 installation's Python side, for testing visnav's rclpy glue where ROS is not installed.

It mimics what the glue relies on, as rclpy and rosidl-generated messages define it:
``rclpy.init(context=, domain_id=)``, ``create_node``, ``Context``, ``SingleThreadedExecutor.spin_once(timeout_sec=)``,
publishers and subscriptions matched by topic (delivered in publishing order, one callback per ``spin_once``),
guard conditions, the ``rclpy.qos`` enums, and message classes whose ``uint8[]`` fields hold ``array.array('B')``,
fixed float arrays NumPy arrays, and nested messages their own classes. It is not ROS: it checks the glue against
these documented behaviours, not against a real RMW.
"""

from __future__ import annotations

import array
import collections
import dataclasses
import enum
import sys
import time
import types

import numpy as np

from visnav.ros2 import messages as M


def _message_class(struct: type) -> type:
    """A rosidl-like class of one of visnav's structs."""
    fields = {f.name: f for f in dataclasses.fields(struct)}
    sample = struct()

    def kind(name):
        value = getattr(sample, name)
        if name == "data" and struct is M.Image:
            return "sequence<uint8>"
        if isinstance(value, list) and len(value) == 36:
            return "double[36]"
        return type(value).__name__

    kinds = {name: kind(name) for name in fields}

    def __init__(self, **kwargs):
        for name in fields:
            default = getattr(sample, name)
            if dataclasses.is_dataclass(default):
                default = CLASSES[type(default)]()
            setattr(self, name, kwargs.get(name, default))

    def __setattr__(self, name, value):
        if name not in kinds:
            raise AttributeError(f"{type(self).__name__} has no field {name!r}")
        if kinds[name] == "sequence<uint8>":
            value = array.array("B", value)
        elif kinds[name] == "double[36]":
            value = np.asarray(value, dtype=np.float64)
            assert value.shape == (36,)
        elif dataclasses.is_dataclass(nested := getattr(sample, name)) and not isinstance(value, CLASSES[type(nested)]):
            raise TypeError(f"{name} must be a {CLASSES[type(nested)].__name__}")
        object.__setattr__(self, name, value)

    pkg, _, name = M.ros_type(struct).split("/")
    cls = type(name, (), {"__init__": __init__, "__setattr__": __setattr__,
                          "get_fields_and_field_types": classmethod(lambda c: dict(kinds))})
    cls.__module__ = f"{pkg}.msg._{name.lower()}"
    return cls


CLASSES: dict[type, type] = {}
for _struct in M.ALL_TYPES:
    CLASSES[_struct] = _message_class(_struct)


class HistoryPolicy(enum.Enum):
    KEEP_LAST = 1


class ReliabilityPolicy(enum.Enum):
    RELIABLE = 1
    BEST_EFFORT = 2


class DurabilityPolicy(enum.Enum):
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


@dataclasses.dataclass
class QoSProfile:
    history: HistoryPolicy
    depth: int
    reliability: ReliabilityPolicy
    durability: DurabilityPolicy


class Context:
    def __init__(self):
        self.ok, self.domain_id = False, None


class Bus:
    """Every publisher and subscription of the process, by topic (one domain per bus key)."""

    topics: dict = collections.defaultdict(list)


class Publisher:
    def __init__(self, node, msg_type, topic, qos):
        assert isinstance(qos, QoSProfile)
        self.node, self.msg_type, self.topic = node, msg_type, topic

    def publish(self, msg):
        assert type(msg) is self.msg_type, f"{type(msg)} published on a {self.msg_type} topic"
        for sub in Bus.topics[(self.node.context.domain_id, self.topic)]:
            sub.queue.append(msg)
            sub.node.executor_event()

    def get_subscription_count(self):
        return len(Bus.topics[(self.node.context.domain_id, self.topic)])


class Subscription:
    def __init__(self, node, msg_type, topic, callback, qos):
        assert isinstance(qos, QoSProfile)
        self.node, self.msg_type, self.callback, self.queue = node, msg_type, callback, collections.deque()
        Bus.topics[(node.context.domain_id, topic)].append(self)


class GuardCondition:
    def __init__(self, node, callback):
        self.node, self.callback, self.triggered = node, callback, False

    def trigger(self):
        self.triggered = True


class Node:
    def __init__(self, name, context):
        assert context.ok, "rclpy.init was not called for this context"
        self.name, self.context, self.subscriptions, self.guards = name, context, [], []
        self.destroyed = False

    def executor_event(self):
        pass

    def create_publisher(self, msg_type, topic, qos):
        return Publisher(self, msg_type, topic, qos)

    def create_subscription(self, msg_type, topic, callback, qos):
        sub = Subscription(self, msg_type, topic, callback, qos)
        self.subscriptions.append(sub)
        return sub

    def create_guard_condition(self, callback):
        guard = GuardCondition(self, callback)
        self.guards.append(guard)
        return guard

    def destroy_node(self):
        for subs in Bus.topics.values():
            subs[:] = [s for s in subs if s.node is not self]
        self.destroyed = True


class SingleThreadedExecutor:
    def __init__(self, context):
        self.context, self.nodes = context, []

    def add_node(self, node):
        self.nodes.append(node)

    def spin_once(self, timeout_sec=None):
        end = time.monotonic() + (timeout_sec or 0.0)
        while True:
            for node in self.nodes:
                for guard in node.guards:
                    if guard.triggered:
                        guard.triggered = False
                        guard.callback()
                        return
                for sub in node.subscriptions:
                    if sub.queue:
                        sub.callback(sub.queue.popleft())
                        return
            if time.monotonic() >= end:
                return
            time.sleep(0.001)

    def shutdown(self):
        self.nodes = []


def install(monkeypatch) -> None:
    """Puts the stand-in's ``rclpy`` and message packages on ``sys.modules`` for one test."""
    rclpy = types.ModuleType("rclpy")

    def init(context=None, domain_id=None):
        context.ok, context.domain_id = True, domain_id

    def shutdown(context=None):
        context.ok = False

    rclpy.init, rclpy.shutdown = init, shutdown
    rclpy.create_node = lambda name, context=None: Node(name, context)
    modules = {"rclpy": rclpy}
    for sub, names in (("context", {"Context": Context}),
                       ("executors", {"SingleThreadedExecutor": SingleThreadedExecutor}),
                       ("qos", {"QoSProfile": QoSProfile, "HistoryPolicy": HistoryPolicy,
                                "ReliabilityPolicy": ReliabilityPolicy, "DurabilityPolicy": DurabilityPolicy})):
        module = types.ModuleType(f"rclpy.{sub}")
        for key, value in names.items():
            setattr(module, key, value)
        modules[f"rclpy.{sub}"] = module
        setattr(rclpy, sub, module)
    for struct, cls in CLASSES.items():
        pkg = M.ros_type(struct).split("/")[0]
        for name in (pkg, f"{pkg}.msg"):
            modules.setdefault(name, types.ModuleType(name))
        setattr(modules[f"{pkg}.msg"], cls.__name__, cls)
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    Bus.topics.clear()
