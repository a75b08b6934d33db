"""The rclpy transport, against a stand-in of rclpy and rosidl messages (no ROS installation here)."""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
import pytest

from tests.ros2 import fake_rclpy
from tests.ros2.test_messages import _samples
from visnav.commands import CLIError
from visnav.ros2 import messages as M
from visnav.ros2.convert import path_message, to_time


@pytest.fixture
def rclpy(monkeypatch):
    fake_rclpy.install(monkeypatch)
    from visnav.ros2 import rclpy_node

    return rclpy_node


def test_every_message_crosses_into_ros_classes_and_back(rclpy) -> None:
    for msg in _samples():
        ros = rclpy.to_ros(msg)
        assert type(ros).__name__ == M.ros_type(type(msg)).split("/")[-1]
        back = rclpy.from_ros(ros)
        assert back == msg, type(msg).__name__
        assert back.serialize() == msg.serialize()
    image = rclpy.to_ros(M.Image(data=b"\x01\x02"))
    assert image.data.typecode == "B"  # rosidl's uint8[] holds an array('B')
    odom = rclpy.to_ros(M.Odometry())
    assert isinstance(odom.pose.covariance, np.ndarray) and odom.pose.covariance.shape == (36,)


def test_nodes_talk_through_rclpy_with_the_profiles_qos(rclpy, dds_domain: int) -> None:
    a, b = rclpy.RclpyNode(dds_domain, "a"), rclpy.RclpyNode(dds_domain, "b")
    got = []
    b.subscribe("/plan", M.Path, "events", lambda msg, received: got.append(msg))
    pub = a.publisher("/plan", M.Path, "latched")
    assert pub.subscribers() == 1
    route = path_message(np.column_stack([np.arange(3.0), np.zeros(3), np.zeros(3), np.arange(3.0)]), to_time(2))
    pub.publish(route)
    assert b.spin_once(0.5) == 1 and got == [route]
    qos = rclpy._qos("sensor")
    assert (qos.depth, qos.reliability.name, qos.durability.name) == (5, "BEST_EFFORT", "VOLATILE")
    waker = threading.Timer(0.05, b.wake)
    waker.start()
    started = time.monotonic()
    assert b.spin_once(5.0) == 0 and time.monotonic() - started < 2.0  # woken, not timed out
    a.close()
    b.close()


def test_drive_node_runs_on_rclpy(rclpy, dds_domain: int) -> None:
    from tests.ros2.test_drive import DEPTH, ENV, PATH, RGB, Recorder
    from visnav.ros2.convert import DepthCoding, odometry_message, rgb_message
    from visnav.ros2.drive import DriveConfig, DriveCore, run_drive
    from visnav.ros2.topics import Topics

    agent = Recorder()
    core = DriveCore(agent, ENV, DriveConfig(rate_hz=0, supervisor=False), lambda line: None)
    node, peer = rclpy.RclpyNode(dds_domain, "drive"), rclpy.RclpyNode(dds_domain, "peer")
    commands = []
    peer.subscribe("/cmd_vel", M.Twist, "command", lambda msg, received: commands.append(msg.linear.x))
    topics = Topics()
    done = threading.Event()
    thread = threading.Thread(target=run_drive, args=(node, core, done.is_set))
    thread.start()
    try:
        time.sleep(0.2)  # the node's subscriptions exist
        pubs = {n: peer.publisher(n, cls, "sensor") for n, cls in ((topics.route, M.Path), (topics.odom, M.Odometry),
                                                                   (topics.depth, M.Image), (topics.rgb, M.Image))}
        for k in range(3):
            stamp = to_time(k + 1.0)
            pubs[topics.route].publish(path_message(PATH, stamp))
            pubs[topics.odom].publish(odometry_message(1.0, 0.0, 0.0, 1.0, 0.0, stamp))
            pubs[topics.depth].publish(DepthCoding(ENV.camera).message(DEPTH, stamp))
            pubs[topics.rgb].publish(rgb_message(RGB, stamp))
            deadline = time.monotonic() + 5
            while len(agent.seen) < k + 1 and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        done.set()
        node.wake()
        thread.join(10)
    while peer.spin_once(0.01):
        pass
    assert len(agent.seen) == 3 and np.array_equal(agent.seen[0]["rgb"], RGB)
    assert 1.75 in commands and commands[-1] == 0.0  # decisions, then the shutdown stop


def test_transport_choice(rclpy, monkeypatch) -> None:
    from visnav.commands.ros2 import _node
    from visnav.ros2.dds import DdsNode

    args = argparse.Namespace(transport="auto", domain_id=None, loopback=False)
    assert isinstance(_node(args, "n"), rclpy.RclpyNode)  # rclpy importable: a node of the ROS graph
    args.transport = "cyclonedds"
    assert isinstance(_node(args, "n"), DdsNode)
    monkeypatch.setitem(__import__("sys").modules, "rclpy", None)  # not importable
    args.transport = "auto"
    assert isinstance(_node(args, "n"), DdsNode)
    args.transport = "rclpy"
    with pytest.raises(CLIError, match="rclpy is not importable"):
        _node(args, "n")
