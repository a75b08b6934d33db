"""`visnav ros2 ...` and the ROS 2 options of `visnav evaluate`: bad input is one line and exit 2."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from visnav.cli import main


@pytest.mark.parametrize("argv, message", [
    (["ros2", "sim", "--suite", "nope"], "unknown suite 'nope'"),
    (["ros2", "sim", "--suite", "sim/nogroup"], "nogroup"),
    (["ros2", "sim", "--rgb-topic", "/camera image"], "'/camera image' is not a ROS 2 topic name"),
    (["ros2", "drive", "--pretrained", "--cmd-vel-topic", "9x"], "'9x' is not a ROS 2 topic name"),
    (["ros2", "drive", "--checkpoint", "/nonexistent/run"], "/nonexistent/run"),
    (["ros2", "drive", "--pretrained", "--rate", "-3"], "--rate"),
    (["ros2", "drive", "--pretrained", "--stale-after", "0"], "--stale-after"),
    (["ros2", "sim", "--domain-id", "999"], "--domain-id"),
    (["ros2", "sim", "--lockstep", "--stamped-topic", ""], "--lockstep needs a --stamped-topic"),
    (["evaluate", "--planner", "--suite", "sim", "--mcap", "x"], "--mcap: drives a policy"),
    (["evaluate", "--planner", "--suite", "sim", "--supervisor"], "--supervisor: drives a policy"),
])
def test_bad_input_is_one_line(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]


def test_lockstep_without_a_controller_gives_up_with_one_line(dds_domain: int, capsys) -> None:
    assert main(["ros2", "sim", "--episodes", "1", "--lockstep", "--give-up", "1", "--no-progress",
                 "--domain-id", str(dds_domain)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: no command on /cmd_vel_stamped for 1 s")


def test_drive_for_a_duration_stops_the_robot_and_reports(tmp_path: Path, dds_domain: int) -> None:
    stats = tmp_path / "stats.json"
    before = signal.getsignal(signal.SIGTERM)
    assert main(["ros2", "drive", "--pretrained", "--duration", "0.5", "--stats", str(stats),
                 "--domain-id", str(dds_domain)]) == 0
    assert signal.getsignal(signal.SIGTERM) is before  # the node's handlers are gone again
    report = json.loads(stats.read_text())
    assert report["decisions"] == 0 and report["zero_twists"] >= 3  # start-up, watchdog, shutdown
    assert report["latency_ms"] is None


def test_sim_interrupted_by_sigterm_leaves_a_finished_mcap(tmp_path: Path, dds_domain: int) -> None:
    sim = subprocess.Popen([sys.executable, "-m", "visnav.cli", "ros2", "sim", "--episodes", "1", "--mcap",
                            str(tmp_path / "run.mcap"), "--no-progress", "--domain-id", str(dds_domain)],
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while "simulating" not in (line := sim.stderr.readline()):
        assert line and time.monotonic() < deadline, "the sim never started"
    time.sleep(1.0)  # real time, no controller: it plays frames with zero commands
    sim.send_signal(signal.SIGTERM)
    _, err = sim.communicate(timeout=60)
    assert sim.returncode == 130, err
    from tests.ros2.conftest import read_mcap

    topics = {channel.topic for _, channel, _, _ in read_mcap(tmp_path / "run.mcap")}
    assert {"/plan", "/camera/color/image_raw", "/cmd_vel"} <= topics
    assert not list(tmp_path.glob(".*"))


@pytest.mark.parametrize("module", ["cyclonedds", "mcap", "rosbags"])
def test_without_the_ros2_extra_mcap_and_ros2_say_what_to_install(module: str, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # not importable
    assert main(["evaluate", "--pretrained", "--suite", "sim", "--episodes", "1", "--mcap", "x"]) == 2
    assert main(["ros2", "sim", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: --mcap needs Cyclone DDS and the ROS 2 message tools: pip install 'visnav[ros2]' "
                   f"({module} is not installed)",
                   f"error: visnav ros2 needs Cyclone DDS and the ROS 2 message tools: pip install 'visnav[ros2]' "
                   f"({module} is not installed)"]
