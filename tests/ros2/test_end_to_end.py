"""`visnav ros2 sim` and `visnav ros2 drive --pretrained` as two processes over loopback DDS drive the robot as
the in-process evaluation does; their MCAP file reads back with every topic."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from tests.ros2.conftest import TOPICS, read_mcap
from visnav.agents import load_agent
from visnav.deploy.supervisor import SafetySupervisor, SupervisorConfig
from visnav.eval.runner import evaluate

VISNAV = [sys.executable, "-m", "visnav.cli"]
EPISODES = 10


def _in_process() -> list:
    agent = load_agent("pretrained")
    factory = lambda env: SafetySupervisor(agent, SupervisorConfig.for_camera(env.cfg.camera))  # noqa: E731
    return evaluate(factory, "sim", "test", episodes=EPISODES, env_kwargs=agent.env_kwargs, progress=False)


@pytest.mark.timeout(900)
def test_sim_and_drive_reach_the_goals_the_evaluation_reaches(tmp_path: Path, dds_domain: int) -> None:
    domain = ["--domain-id", str(dds_domain)]
    drive = subprocess.Popen([*VISNAV, "ros2", "drive", "--pretrained", "--stamped-topic", "/cmd_vel_stamped",
                              "--stats", str(tmp_path / "stats.json"), *domain],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        sim = subprocess.run([*VISNAV, "ros2", "sim", "--suite", "sim", "--split", "test", "--episodes", str(EPISODES),
                              "--lockstep", "--give-up", "300", "--records", str(tmp_path / "records.jsonl"),
                              "--mcap", str(tmp_path / "run.mcap"), "--json", *domain],
                             capture_output=True, text=True, timeout=800, env=dict(os.environ))
    finally:
        drive.send_signal(signal.SIGTERM)
        drive_out, drive_err = drive.communicate(timeout=60)
    assert sim.returncode == 0, sim.stderr[-2000:]
    assert drive.returncode == 0, drive_err[-2000:]
    assert "stopped after" in drive_err

    remote = [json.loads(line) for line in (tmp_path / "records.jsonl").read_text().splitlines()]
    local = _in_process()
    assert [r["scenario_id"] for r in remote] == [t.scenario_id for t in local]
    same = sum(r["extra"]["end"] == t.extra["end"] for r, t in zip(remote, local, strict=True))
    assert same >= 9, [(r["extra"]["end"], t.extra["end"]) for r, t in zip(remote, local, strict=True)]
    assert any(r["success"] for r in remote)
    assert json.loads(sim.stdout)["episodes"] == EPISODES

    stats = json.loads((tmp_path / "stats.json").read_text())
    decisions = sum(len(r["time"]) for r in remote)
    assert stats["decisions"] == decisions  # one decision per frame, none twice
    assert stats["dropped"] == {}

    counts: Counter = Counter()
    outcomes = []
    for _, channel, _, msg in read_mcap(tmp_path / "run.mcap"):
        counts[channel.topic] += 1
        if channel.topic == "/visnav/outcome":
            outcomes.append(json.loads(msg.data))
    for topic in TOPICS:
        assert counts[topic] == decisions, topic
    assert counts["/plan"] == EPISODES and counts["/visnav/outcome"] == EPISODES
    assert [o["end"] for o in outcomes] == [r["extra"]["end"] for r in remote]


@pytest.mark.timeout(600)
def test_real_time_sim_is_driven_by_the_latest_twist(tmp_path: Path, dds_domain: int) -> None:
    """Without lockstep the simulator runs at 15 Hz on the latest cmd_vel, as a robot base does: the node keeps up
    (a decision for nearly every frame) and the robot drives the episode to an end."""
    domain = ["--domain-id", str(dds_domain)]
    drive = subprocess.Popen([*VISNAV, "ros2", "drive", "--pretrained", "--stats", str(tmp_path / "stats.json"),
                              *domain], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                             env=dict(os.environ))
    try:
        while "driving" not in (line := drive.stderr.readline()):  # the node is up (policy loaded)
            assert line, "the drive node ended before it started driving"
        sim = subprocess.run([*VISNAV, "ros2", "sim", "--episodes", "1", "--records", str(tmp_path / "records.jsonl"),
                              "--json", *domain], capture_output=True, text=True, timeout=500, env=dict(os.environ))
    finally:
        drive.send_signal(signal.SIGTERM)
        drive.communicate(timeout=60)
    assert sim.returncode == 0, sim.stderr[-2000:]
    (record,) = [json.loads(line) for line in (tmp_path / "records.jsonl").read_text().splitlines()]
    frames = len(record["time"])
    assert record["extra"]["end"] in ("goal", "collision", "timeout")
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["decisions"] >= 0.8 * frames  # it kept up with 15 Hz
    assert record["route_progress"][-1] > 5.0  # it drove
