"""The drive node: decisions from each supported encoding, the watchdog, bad messages, re-sent frames, routes."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from visnav.envs.config import env_config_from_kwargs
from visnav.ros2 import messages as M
from visnav.ros2.convert import DepthCoding, odometry_message, path_message, rgb_message, to_time
from visnav.ros2.dds import DdsNode
from visnav.ros2.drive import DriveConfig, DriveCore, run_drive
from visnav.ros2.topics import Topics

ENV = env_config_from_kwargs("suite", {"width": 24, "height": 16, "observation_keys": ["rgb", "depth", "state"]})
PATH = np.column_stack([np.linspace(0, 20, 41), np.zeros(41), np.zeros(41), np.linspace(0, 20, 41)])


class Recorder:
    """A stand-in policy: action 1 (left 15°) always, remembering what it saw."""

    continuous = False

    def __init__(self) -> None:
        self.seen: list[dict] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs, deterministic=True) -> int:
        self.seen.append({k: np.array(v) for k, v in obs.items()})
        return 1


def _frame(core: DriveCore, t: float, rgb: np.ndarray, depth: np.ndarray, received: float = 0.0,
           rgb_encoding: str = "rgb8", depth_encoding: str = "32FC1") -> None:
    stamp = to_time(t)
    core.on_odom(odometry_message(1.0, 0.1, 0.05, 1.5, 0.2, stamp), received)
    core.on_depth(DepthCoding(ENV.camera).message(depth, stamp, encoding=depth_encoding), received)
    core.on_rgb(rgb_message(rgb, stamp, encoding=rgb_encoding), received)


def _core(**options) -> tuple[DriveCore, Recorder, list[str]]:
    agent, lines = Recorder(), []
    core = DriveCore(agent, ENV, DriveConfig(supervisor=False, **options), lines.append)
    core.on_route(path_message(PATH, to_time(0)), 0.0)
    return core, agent, lines


RGB = np.random.default_rng(0).integers(0, 256, size=(3, 16, 24), dtype=np.uint8)
DEPTH = np.random.default_rng(1).integers(1, 255, size=(1, 16, 24), dtype=np.uint8)


@pytest.mark.parametrize("rgb_encoding", ["rgb8", "bgr8"])
@pytest.mark.parametrize("depth_encoding", ["32FC1", "16UC1"])
def test_each_encoding_gives_the_policy_its_observation(rgb_encoding: str, depth_encoding: str) -> None:
    core, agent, _ = _core(rate_hz=0)
    assert not core.ready()
    _frame(core, 1.0, RGB, DEPTH, rgb_encoding=rgb_encoding, depth_encoding=depth_encoding)
    assert core.ready()
    command, stamp = core.decide()
    assert (stamp.sec, stamp.nanosec) == (1, 0)  # the colour frame's own stamp, as it came
    seen = agent.seen[0]
    assert np.array_equal(seen["rgb"], RGB)
    tolerance = 0 if depth_encoding == "32FC1" else 1  # millimetres round to within one depth code
    assert np.abs(seen["depth"].astype(int) - DEPTH).max() <= tolerance
    np.testing.assert_allclose(seen["state"][2:4], [1.5 / 2.0, 0.2 / 2.0], rtol=1e-6)  # speed, yaw rate scaled
    assert seen["state"][7] == 1.0  # no battery message yet: full
    assert (command.linear.x, command.angular.z) == (1.75, 1.25)  # left 15°: wheels 1.5 / 2.0 on a 0.4 m track


def test_bad_messages_are_dropped_and_logged_once() -> None:
    core, agent, lines = _core(rate_hz=0)
    bad = M.Image(height=16, width=24, encoding="mono16", step=48, data=bytes(768))
    for _ in range(3):
        core.on_rgb(bad, 0.0)
        core.on_depth(M.Image(height=16, width=24, encoding="32FC1", step=96, data=bytes(7)), 0.0)
        nan = odometry_message(float("nan"), 0.0, 0.0, 1.0, 0.0, to_time(1))
        core.on_odom(nan, 0.0)
        core.on_battery(M.BatteryState(percentage=2.0), 0.0)
        core.on_route(M.Path(poses=[M.PoseStamped()]), 0.0)
    assert not core.ready() and agent.seen == []
    assert len(lines) == 1 + 5  # the first route, then one line per kind of fault
    assert core.dropped == {"/camera/color/image_raw": 3, "/camera/depth/image_raw": 3, "/odom": 3,
                            "/battery_state": 3, "/plan": 3}
    _frame(core, 1.0, RGB, DEPTH)
    assert core.decide() is not None and len(agent.seen) == 1  # good messages still drive it


def test_a_resent_frame_gets_the_last_command_again() -> None:
    core, agent, _ = _core(rate_hz=0)
    _frame(core, 1.0, RGB, DEPTH)
    first = core.decide()
    _frame(core, 1.0, RGB, DEPTH)
    assert core.decide() == first and len(agent.seen) == 1 and core.decisions == 1


def test_rate_limit_by_frame_stamps_holds_the_last_command() -> None:
    core, agent, _ = _core(rate_hz=15.0)
    answers = []
    for k in range(12):  # a 30 Hz camera
        _frame(core, k / 30.0, RGB, DEPTH)
        answers.append(core.decide())
    assert core.decisions == 6 and len(agent.seen) == 6
    assert all(a[0].linear.x == 1.75 for a in answers)  # every frame is answered (a lockstep peer waits on it)
    assert [a[1].nanosec for a in answers[:3]] == [to_time(k / 30).nanosec for k in range(3)]


def test_stamps_that_go_back_start_the_decisions_afresh() -> None:
    """A restarted simulation or a replayed log: the node decides again instead of holding its last command."""
    core, agent, lines = _core(rate_hz=15.0)
    for t in (100.0, 100.1):
        _frame(core, t, RGB, DEPTH)
        core.decide()
    _frame(core, 0.0, RGB, DEPTH)
    core.decide()
    assert core.decisions == 3 and "went back" in lines[-1]
    core.on_route(path_message(PATH[:30], to_time(0)), 0.0)  # a new task: its first frame is decided, whatever
    _frame(core, 0.0, RGB, DEPTH)                              # the stamps before it
    core.decide()
    assert core.decisions == 4
    _frame(core, 0.0, RGB, DEPTH)  # and sent again: answered, not decided twice
    core.decide()
    assert core.decisions == 4 and len(agent.seen) == 4


def test_a_new_route_starts_a_new_episode_and_the_same_route_does_not() -> None:
    core, agent, lines = _core(rate_hz=0)
    resets = agent.resets
    core.on_route(path_message(PATH, to_time(5)), 0.0)
    assert agent.resets == resets
    core.on_route(path_message(PATH[:20], to_time(6)), 0.0)
    assert agent.resets == resets + 1 and lines[-1].startswith("new route: 20 poses")


def test_stale_before_the_first_decision_and_when_inputs_stop() -> None:
    core, _, _ = _core(rate_hz=0, stale_after_s=0.2)
    assert core.stale(0.0)
    _frame(core, 1.0, RGB, DEPTH, received=10.0)
    core.decide()
    assert not core.stale(10.1)
    assert core.stale(10.25)


def test_objects_observation_and_supervised_continuous_policies_are_refused() -> None:
    from visnav.config import ConfigError

    with pytest.raises(ConfigError, match="'objects'"):
        DriveCore(Recorder(), env_config_from_kwargs("suite", {"observation_keys": ["rgb", "objects"]}), DriveConfig())
    continuous = Recorder()
    continuous.continuous = True
    with pytest.raises(ConfigError, match="supervisor"):
        DriveCore(continuous, ENV, DriveConfig(supervisor=True))


def test_watchdog_over_dds_stops_the_robot_within_the_limit(dds_domain: int) -> None:
    """Inputs flow, the node drives; inputs stop, a zero Twist follows within the limit; at shutdown, one more."""
    agent = Recorder()
    core = DriveCore(agent, ENV, DriveConfig(rate_hz=15.0, stale_after_s=0.2, supervisor=False), lambda line: None)
    node, peer = DdsNode(dds_domain), DdsNode(dds_domain)
    got: list[tuple[float, float]] = []  # (time it came, linear.x)
    peer.subscribe("/cmd_vel", M.Twist, "command", lambda msg, received: got.append((received, msg.linear.x)))
    topics = Topics()
    pubs = {name: peer.publisher(name, cls, profile) for name, cls, profile in (
        (topics.route, M.Path, "events"), (topics.odom, M.Odometry, "sensor"), (topics.depth, M.Image, "sensor"),
        (topics.rgb, M.Image, "sensor"))}
    stop = threading.Event()
    stats = {}
    thread = threading.Thread(target=lambda: stats.update(s=run_drive(node, core, stop.is_set)))
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while pubs[topics.rgb].subscribers() == 0 or pubs[topics.route].subscribers() == 0:
            assert time.monotonic() < deadline, "the node's subscriptions never matched"
            time.sleep(0.01)
        coding = DepthCoding(ENV.camera)
        t = 0.0
        while len(agent.seen) < 10:
            assert time.monotonic() < deadline + 10, "the node took no decisions"
            stamp = to_time(t)
            pubs[topics.route].publish(path_message(PATH, stamp))
            pubs[topics.odom].publish(odometry_message(1.0, 0.0, 0.0, 1.0, 0.0, stamp))
            pubs[topics.depth].publish(coding.message(DEPTH, stamp))
            pubs[topics.rgb].publish(rgb_message(RGB, stamp))
            t += 1 / 15
            peer.spin_once(1 / 15)
        last_input = time.monotonic()
        while time.monotonic() < last_input + 1.5:  # well past the limit: a stop now is the watchdog's
            peer.spin_once(0.02)
    finally:
        stop.set()
        node.wake()
        thread.join(10)
    end = time.monotonic() + 1.0
    while time.monotonic() < end and got[-1][1] != 0.0:
        peer.spin_once(0.05)
    driving = [received for received, v in got if v == 1.75]
    assert len(driving) >= 10
    stops = [received for received, v in got if v == 0.0 and received > driving[-1]]
    assert stops, "no zero Twist after the inputs stopped"
    assert stops[0] - last_input <= 0.2 + 0.5  # the limit, one watchdog period and slack for a busy machine
    assert stats["s"].zero_twists >= 3  # start-up, watchdog, shutdown


def test_a_new_route_restarts_the_interpolation_smoothing() -> None:
    """As the env does at an episode's start: the first command of a new task is not blended with the last one's."""
    env = env_config_from_kwargs("suite", {"width": 24, "height": 16, "observation_keys": ["rgb", "depth", "state"],
                                           "action": {"mode": "interpolation", "interpolation_smoothing": 0.5}})
    left, straight = np.full(6, -1, np.float32), np.full(6, -1, np.float32)
    left[3], straight[0] = 1, 1
    scores = iter([left, straight, straight])
    agent = Recorder()
    agent.act = lambda obs, deterministic=True: next(scores)
    core = DriveCore(agent, env, DriveConfig(rate_hz=0, supervisor=False), lambda line: None)
    core.on_route(path_message(PATH, to_time(0)), 0.0)
    _frame(core, 1.0, RGB, DEPTH)
    core.decide()  # a left turn
    core.on_route(path_message(PATH[:20], to_time(2)), 0.0)
    _frame(core, 2.0, RGB, DEPTH)
    first_of_new_task, _ = core.decide()
    fresh = DriveCore(agent, env, DriveConfig(rate_hz=0, supervisor=False), lambda line: None)
    fresh.on_route(path_message(PATH[:20], to_time(2)), 0.0)
    _frame(fresh, 2.0, RGB, DEPTH)
    unblended, _ = fresh.decide()
    assert (first_of_new_task.linear.x, first_of_new_task.angular.z) == (unblended.linear.x, unblended.angular.z)


def test_samples_the_transport_cannot_decode_are_counted_as_dropped() -> None:
    class Node:  # the transport's side only: one undecodable sample on /odom, then nothing
        on_error = None

        def publisher(self, name, cls, profile):
            return type("P", (), {"publish": lambda self, msg: None, "flush": lambda self, t: None})()

        def subscribe(self, name, cls, profile, callback):
            pass

        def spin_once(self, timeout):
            self.on_error("/odom", ValueError("truncated CDR"))

    core, _, lines = _core(rate_hz=0)
    spins = iter(range(3))
    stats = run_drive(Node(), core, lambda: next(spins, None) is None)
    assert stats.dropped == {"/odom": 3}
    assert lines[-1] == "dropping a message on /odom: ValueError: truncated CDR"  # once, not three times
    assert sum("truncated" in line for line in lines) == 1
