"""DDS stays on this machine (the loopback configuration is in force) and speaks ROS 2's names."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from visnav.config import ConfigError
from visnav.ros2 import messages as M
from visnav.ros2.dds import LOOPBACK_CONFIG, PROFILES, DdsNode, dds_topic, ros_domain

PROBE = """
import os
tracing = "<Tracing><Category>config,discovery</Category><OutputFile>{log}</OutputFile></Tracing>"
os.environ["CYCLONEDDS_URI"] += "," + tracing
from visnav.ros2.dds import DdsNode
from visnav.ros2 import messages as M
node = DdsNode({domain})
node.publisher("/cmd_vel", M.Twist, "command")
"""


def test_every_test_runs_dds_on_the_loopback_file() -> None:
    assert os.environ["CYCLONEDDS_URI"] == f"file://{Path(str(LOOPBACK_CONFIG)).resolve()}"
    text = Path(str(LOOPBACK_CONFIG)).read_text()
    for setting in ('<NetworkInterface name="lo"/>', "<AllowMulticast>false</AllowMulticast>",
                    '<Peer address="127.0.0.1"/>'):
        assert setting in text


def test_the_loopback_configuration_is_in_force(tmp_path: Path, dds_domain: int) -> None:
    """Cyclone's own log of a participant made as the tests make them: interface lo, multicast off, peer 127.0.0.1."""
    log = tmp_path / "dds.log"
    subprocess.run([sys.executable, "-c", PROBE.format(log=log, domain=dds_domain)], check=True, timeout=60,
                   env=dict(os.environ))
    text = log.read_text()
    assert "selected interfaces: lo " in text
    assert "ownip: udp/127.0.0.1" in text
    assert "Domain/General/AllowMulticast/#text: false {1}" in text  # {1}: set by the file, not a default
    assert "Domain/Discovery/Peers/Peer[@Address]: 127.0.0.1 {1}" in text
    assert "eth0" not in text.split("selected interfaces:", 1)[1].splitlines()[0]


def test_ros2_names_and_domains(monkeypatch: pytest.MonkeyPatch) -> None:
    assert dds_topic("/cmd_vel") == "rt/cmd_vel"
    assert dds_topic("robot1/camera/color/image_raw") == "rt/robot1/camera/color/image_raw"
    for bad in ("", "/", "/cmd vel", "/9lives", "//x"):
        with pytest.raises(ConfigError, match="is not a ROS 2 topic name"):
            dds_topic(bad)
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert ros_domain() == 42 and ros_domain(7) == 7
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        ros_domain()
    with pytest.raises(ConfigError, match="outside 0-232"):
        ros_domain(300)


def test_messages_cross_between_nodes(dds_domain: int) -> None:
    a, b = DdsNode(dds_domain), DdsNode(dds_domain)
    got = []
    b.subscribe("/cmd_vel", M.Twist, "command", lambda msg, received: got.append(msg))
    pub = a.publisher("/cmd_vel", M.Twist, "command")
    deadline = time.monotonic() + 10
    while pub.subscribers() == 0:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    pub.publish(M.Twist(linear=M.Vector3(x=1.25)))
    while not got and time.monotonic() < deadline:
        b.spin_once(0.05)
    assert got[0].linear.x == 1.25
    assert got[0].sample_info.source_timestamp > 0
    assert PROFILES["sensor"].reliable is False and PROFILES["latched"].transient_local


def test_a_message_that_breaks_its_callback_is_dropped_and_the_node_goes_on(dds_domain: int) -> None:
    a, errors, got = None, [], []
    b = DdsNode(dds_domain, on_error=lambda topic, exc: errors.append((topic, type(exc).__name__)))

    def handle(msg, received):
        if msg.linear.x < 0:
            raise ValueError("negative")
        got.append(msg.linear.x)

    b.subscribe("/cmd_vel", M.Twist, "command", handle)
    a = DdsNode(dds_domain)
    pub = a.publisher("/cmd_vel", M.Twist, "command")
    deadline = time.monotonic() + 10
    while pub.subscribers() == 0:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    for x in (1.0, -1.0, 2.0):
        pub.publish(M.Twist(linear=M.Vector3(x=x)))
    pub.flush(2.0)
    while len(got) < 2 and time.monotonic() < deadline:
        b.spin_once(0.05)
    assert got == [1.0, 2.0] and errors == [("/cmd_vel", "ValueError")]
