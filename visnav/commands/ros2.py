"""``visnav ros2 drive`` (a policy as a ROS 2 node) and ``visnav ros2 sim`` (the simulator as a ROS 2 peer)."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from visnav.commands import (
    CLIError,
    add_policy_source,
    count,
    int_range,
    load_agent_arg,
    print_metrics,
    seed,
    writing_to,
)


def require_ros2_tools(what: str) -> None:
    """A one-line error unless the ``ros2`` extra is installed: Cyclone DDS (visnav's message types are its
    structs, over either transport), rosbags and mcap."""
    try:
        import cyclonedds  # noqa: F401
        import mcap  # noqa: F401
        import rosbags  # noqa: F401
    except ImportError as exc:
        raise CLIError(f"{what} needs Cyclone DDS and the ROS 2 message tools: pip install 'visnav[ros2]' "
                       f"({exc.name} is not installed)") from exc


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return value


def _rate(text: str) -> float:
    value = float(text) if text.replace(".", "", 1).isdigit() else -1.0
    if not 0 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"{text!r}: a rate in Hz in 0..1000 (0: every new input)")
    return value


def _node(args: argparse.Namespace, name: str) -> Any:
    """The node of ``--transport`` (rclpy where importable, else Cyclone DDS), ``--domain-id`` and ``--loopback``
    (set before the DDS library loads)."""
    require_ros2_tools("visnav ros2")
    from visnav.ros2.dds import use_loopback

    if args.loopback:
        use_loopback()
        # a ROS installation's own switch to this machine (Humble's, and Jazzy's successor)
        os.environ.setdefault("ROS_LOCALHOST_ONLY", "1")
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.transport != "cyclonedds":
        try:
            import rclpy  # noqa: F401
        except ImportError:
            if args.transport == "rclpy":
                raise CLIError("--transport rclpy: rclpy is not importable (source a ROS 2 installation)") from None
        else:
            from visnav.ros2.rclpy_node import RclpyNode

            try:
                return RclpyNode(args.domain_id, name)
            except Exception as exc:  # rclpy's own errors (RCLError, InvalidHandle ...) have no common base
                raise CLIError(f"rclpy did not start a node: {type(exc).__name__}: {exc}") from exc
    from cyclonedds.core import DDSException

    from visnav.ros2.dds import DdsNode

    try:
        return DdsNode(args.domain_id)
    except DDSException as exc:
        uri = os.environ.get("CYCLONEDDS_URI", "")
        raise CLIError(f"Cyclone DDS did not start ({exc}); its configuration: CYCLONEDDS_URI={uri!r}") from exc


@contextlib.contextmanager
def _stop_on_signals(node: Any) -> Iterator[threading.Event]:
    """An event set by SIGINT / SIGTERM (which also wake the node's wait), for the node to stop cleanly, publishing
    a stop; the previous handlers come back afterwards."""
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()
        node.wake()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _log(line: str) -> None:
    print(f"[visnav ros2] {line}", file=sys.stderr, flush=True)


def _drive(args: argparse.Namespace) -> None:
    import time

    import torch

    from visnav.envs.config import env_config_from_kwargs
    from visnav.ros2.drive import DriveConfig, DriveCore, run_drive

    torch.set_num_threads(args.threads)
    agent = load_agent_arg(args)
    trained = dict((agent.meta.get("config") or {}).get("env_kwargs") or {})
    kwargs = dict(agent.env_kwargs)
    if "robot" in trained:
        kwargs["robot"] = trained["robot"]
    env = env_config_from_kwargs("suite", kwargs)
    topics = _topics(args)
    config = DriveConfig(rate_hz=args.rate, stale_after_s=args.stale_after, supervisor=not args.no_supervisor,
                         topics=topics)
    core = DriveCore(agent, env, config, _log)
    with writing_to("--stats", args.stats):
        if args.stats:
            Path(args.stats).parent.mkdir(parents=True, exist_ok=True)
        from visnav.ros2.dds import dds_topic

        for name in topics.names():
            dds_topic(name)  # a bad topic name: one line before anything is on the wire
        node = _node(args, "visnav_drive")
        until = time.monotonic() + args.duration if args.duration else float("inf")
        cam = env.camera
        _log(f"driving {agent.meta.get('algo', 'a policy')} ({cam.width}x{cam.height} camera, keys "
             f"{','.join(env.observation_keys)}): {topics.rgb} + {topics.depth} + {topics.odom} + {topics.route} -> "
             f"{topics.cmd_vel}")
        try:
            with _stop_on_signals(node) as stop:
                stats = run_drive(node, core, lambda: stop.is_set() or time.monotonic() >= until)
        finally:
            node.close()
        summary = stats.summary()
        _log(f"stopped after {summary['decisions']} decisions")
        if args.stats:
            Path(args.stats).write_text(json.dumps({**summary, "latency_ms_all": stats.latency_ms}) + "\n")


def _sim(args: argparse.Namespace) -> None:
    from visnav.cluster import raise_interrupt  # the Ray session's handler: a kill ends the run as Ctrl-C
    from visnav.eval.metrics import aggregate_metrics
    from visnav.eval.records import append_jsonl
    from visnav.eval.runner import EVAL_SEED, evaluate
    from visnav.ros2.dds import dds_topic
    from visnav.ros2.episode import McapLog
    from visnav.ros2.sim_peer import NoController, RemoteController, SimLink, SimOptions
    from visnav.sim.suite import SUITE_NAMES, get_suite

    if args.suite.partition("/")[0] not in SUITE_NAMES:
        raise CLIError(f"unknown suite '{args.suite}' (known: {', '.join(SUITE_NAMES)})")
    try:
        get_suite(args.suite, args.split)
    except KeyError as exc:
        raise CLIError(exc.args[0]) from exc
    if args.lockstep and not args.stamped_topic:
        raise CLIError("--lockstep needs a --stamped-topic to wait on")
    topics = _topics(args)
    for name in topics.names():
        dds_topic(name)
    options = SimOptions(topics=topics, lockstep=args.lockstep, stale_after_s=args.stale_after,
                         give_up_s=args.give_up, depth_encoding=args.depth_encoding)
    records = Path(args.records) if args.records else None
    with writing_to("--records", records), writing_to("--mcap", args.mcap):
        if records is not None:
            records.parent.mkdir(parents=True, exist_ok=True)
            records.write_text("")
        node = _node(args, "visnav_sim")
        mcap = McapLog(args.mcap) if args.mcap else None
        link = SimLink(node, options, mcap)

        def factory(env: Any) -> RemoteController:
            return RemoteController(env, link)

        def finished(trace: Any) -> None:
            link.outcome(trace)
            if records is not None:
                append_jsonl(records, trace)

        mode = "lockstep on " + args.stamped_topic if args.lockstep else "real time"
        _log(f"simulating {args.suite}/{args.split} ({mode}): {topics.rgb} + {topics.depth} + {topics.odom} + "
             f"{topics.route} -> {topics.cmd_vel}")
        previous = signal.signal(signal.SIGTERM, raise_interrupt)  # as Ctrl-C: the MCAP file is finished, exit 130
        try:
            traces = evaluate(factory, args.suite, args.split, episodes=args.episodes,
                              seed=EVAL_SEED if args.seed is None else args.seed, algo="ros2",
                              env_kwargs={"width": args.width, "height": args.height, "action_mode": "twist"},
                              progress=not (args.json or args.no_progress), on_episode=finished)
        except NoController as exc:
            raise CLIError(str(exc)) from exc
        finally:
            signal.signal(signal.SIGTERM, previous)
            if mcap is not None:
                mcap.close()
            node.close()
    metrics = aggregate_metrics(traces)
    summary = {"suite": args.suite, "split": args.split, **metrics, "episodes": int(metrics["episodes"])}
    print_metrics(summary, args.json)


def _topics(args: argparse.Namespace) -> Any:
    """The :class:`~visnav.ros2.topics.Topics` of the ``--*-topic`` options."""
    from visnav.ros2.topics import Topics

    return Topics(rgb=args.rgb_topic, depth=args.depth_topic, odom=args.odom_topic, route=args.route_topic,
                  battery=args.battery_topic, cmd_vel=args.cmd_vel_topic, cmd_vel_stamped=args.stamped_topic)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--transport", choices=["auto", "rclpy", "cyclonedds"], default="auto",
                   help="auto (default): rclpy where a ROS 2 installation is sourced (a node of its ROS graph, on its "
                        "RMW), else Eclipse Cyclone DDS speaking ROS 2's wire conventions; or either one by name")
    p.add_argument("--domain-id", type=int_range(0, 232), default=None,
                   help="DDS domain (default: ROS_DOMAIN_ID, else 0), as ROS 2 nodes use")
    p.add_argument("--loopback", action="store_true",
                   help="keep DDS on this machine: the loopback interface, multicast off, the peer 127.0.0.1 (visnav's "
                        "Cyclone DDS file, unless CYCLONEDDS_URI names one); without it Cyclone's default or "
                        "CYCLONEDDS_URI picks the network interface")
    p.add_argument("--rgb-topic", default="/camera/color/image_raw", help="colour image (sensor_msgs/Image)")
    p.add_argument("--depth-topic", default="/camera/depth/image_raw",
                   help="depth image aligned with the colour one (sensor_msgs/Image)")
    p.add_argument("--odom-topic", default="/odom", help="odometry (nav_msgs/Odometry)")
    p.add_argument("--route-topic", default="/plan",
                   help="the route to follow (nav_msgs/Path; its last pose is the goal)")
    p.add_argument("--battery-topic", default="/battery_state", help="battery (sensor_msgs/BatteryState)")
    p.add_argument("--cmd-vel-topic", default="/cmd_vel", help="the command (geometry_msgs/Twist)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ros2", help="the policy as a ROS 2 node; the simulator as a ROS 2 peer",
                       description="ROS 2 without a ROS installation: Eclipse Cyclone DDS speaking ROS 2's wire "
                                   "conventions (rt/ topics, ROS message types), seen by ROS 2 nodes on "
                                   "rmw_cyclonedds_cpp. See docs/ros2.md.")
    verbs = p.add_subparsers(dest="ros2_verb", required=True, parser_class=type(p))

    d = verbs.add_parser("drive", help="run a trained policy as a ROS 2 node publishing cmd_vel",
                         description="Subscribe to the colour and depth images, odometry, the route and the battery; "
                                     "run the policy (with the safety supervisor) on each new set of inputs, at most "
                                     "--rate times per second; publish geometry_msgs/Twist on the cmd_vel topic. A "
                                     "zero Twist goes out at start-up, while an input is older than --stale-after, "
                                     "and at shutdown (Ctrl-C / SIGTERM). Bad messages are logged once and dropped.")
    add_policy_source(d, "checkpoint file or run folder of a visnav train run")
    _common(d)
    d.add_argument("--stamped-topic", default="",
                   help="also publish each command as geometry_msgs/TwistStamped here, stamped with its colour frame's "
                        "stamp (what `visnav ros2 sim --lockstep` waits for); default: not published")
    d.add_argument("--rate", type=_rate, default=15.0,
                   help="most decisions per second of frame time (default 15, the paper's decision rate; 0: every new "
                        "set of inputs)")
    d.add_argument("--stale-after", type=_positive, default=0.2,
                   help="stop the robot (zero Twist) while an input is older than this many seconds (default 0.2)")
    d.add_argument("--no-supervisor", action="store_true",
                   help="drive by the policy alone (the supervisor is on by default; continuous-action policies "
                        "need this)")
    d.add_argument("--duration", type=_positive, default=None, help="stop after this many seconds (default: run "
                                                                      "until Ctrl-C or SIGTERM)")
    d.add_argument("--stats", help="write the run's decision count and latencies (JSON) to this file at exit")
    d.add_argument("--threads", type=count, default=1, help="torch threads for the policy (default 1)")
    d.set_defaults(func=_drive)

    s = verbs.add_parser("sim", help="the simulator as a ROS 2 peer, driven by cmd_vel",
                         description="Play the scenarios of a suite as `visnav evaluate` does (same scenarios, seeds "
                                     "and metrics), publishing the camera, depth, odometry, TF, battery and route of "
                                     "each frame and driving the robot by the Twist that comes back on cmd_vel; "
                                     "each episode's outcome goes out on /visnav/outcome (std_msgs/String, JSON). "
                                     "Prints the metrics at the end.")
    s.add_argument("--suite", default="sim", help="sim, extreme, robustness or urban, or SUITE/GROUP (default sim)")
    s.add_argument("--split", default="test", choices=["train", "test"], help="which split of the suite")
    s.add_argument("--episodes", type=count, default=None, help="play only the first N scenarios")
    s.add_argument("--seed", type=seed, default=None, help="reset seed of the first scenario (as visnav evaluate)")
    s.add_argument("--width", type=int_range(16, 1024), default=64, help="camera width in pixels (default 64)")
    s.add_argument("--height", type=int_range(16, 1024), default=64, help="camera height in pixels (default 64)")
    s.add_argument("--depth-encoding", choices=["32FC1", "16UC1"], default="32FC1",
                   help="depth image encoding: metres as float32, or millimetres as uint16 (default 32FC1)")
    _common(s)
    s.add_argument("--lockstep", action="store_true",
                   help="wait for each frame's own command on --stamped-topic (stamps: simulated time, also on "
                        "/clock); default: real time at 15 Hz with the latest cmd_vel")
    s.add_argument("--stamped-topic", default="/cmd_vel_stamped",
                   help="with --lockstep: the geometry_msgs/TwistStamped topic of the commands "
                        "(default /cmd_vel_stamped)")
    s.add_argument("--stale-after", type=_positive, default=0.5,
                   help="real time: a cmd_vel older than this many seconds counts as a stop (default 0.5)")
    s.add_argument("--give-up", type=_positive, default=60.0,
                   help="with --lockstep: end with an error after this many seconds without a command (default 60)")
    s.add_argument("--records", help="write one JSON line per episode (EpisodeTrace, as visnav evaluate) here")
    s.add_argument("--mcap", help="write every message sent and received to this MCAP file (ROS 2 schemas)")
    s.add_argument("--json", action="store_true", help="print one JSON object of the metrics")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=_sim)
