"""``visnav evaluate``: a trained checkpoint or the classical planner over a suite."""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path

from visnav.commands import (
    CLIError,
    add_policy_source,
    count,
    load_agent_arg,
    parse_assignments,
    print_metrics,
    seed,
    writing_to,
)
from visnav.util import errors_name


def _run(args: argparse.Namespace) -> None:
    import torch

    from visnav.eval.metrics import aggregate_metrics
    from visnav.eval.records import append_jsonl
    from visnav.eval.runner import EVAL_SEED, evaluate
    from visnav.sim.suite import SUITE_NAMES, get_suite

    torch.set_num_threads(args.threads)
    suite = args.suite.partition("/")[0]
    if suite not in SUITE_NAMES:
        raise CLIError(f"unknown suite '{suite}' (known: {', '.join(SUITE_NAMES)})")
    try:  # a SUITE/GROUP selection: the suite's own check names the known groups
        get_suite(args.suite, args.split)
    except KeyError as exc:
        raise CLIError(exc.args[0]) from exc
    planner = _planner_factory(args)
    if args.planner:
        factory, algo, env_kwargs = planner, "planner", {"width": 32, "height": 32}
    else:
        agent = load_agent_arg(args, _decision(args))
        algo = agent.meta.get("algo", "agent") if isinstance(agent.meta.get("algo"), str) else "agent"
        factory, env_kwargs = (lambda env: agent), agent.env_kwargs
    expert = planner if args.expert else None
    records = Path(args.records) if args.records else None
    if args.planner and (args.supervisor or args.mcap):
        flag = "--supervisor" if args.supervisor else "--mcap"
        raise CLIError(f"{flag}: drives a policy (--checkpoint / --pretrained), not --planner")
    if args.supervisor:
        factory = _supervised(factory, agent)
    finish_mcap = None
    if args.mcap:
        factory, finish_mcap = _recorded(factory, Path(args.mcap))

    def record(trace) -> None:
        if finish_mcap is not None:
            with writing_to("--mcap", args.mcap):
                finish_mcap(trace)
        if records is not None:
            with errors_name(records):  # a full disk's error names no file
                append_jsonl(records, trace)

    # a folder, a read-only place, a full disk: the user's file name, not a bug
    with writing_to("--records", records):
        if records is not None:  # emptied now: a path that cannot be written fails before the evaluation
            records.parent.mkdir(parents=True, exist_ok=True)
            records.write_text("")
        traces = evaluate(factory, args.suite, args.split, episodes=args.episodes,
                          seed=EVAL_SEED if args.seed is None else args.seed, algo=algo, expert_factory=expert,
                          env_kwargs=env_kwargs, progress=not args.json,
                          on_episode=record if records is not None or finish_mcap is not None else None)
    metrics = aggregate_metrics(traces)
    summary = {"suite": args.suite, "split": args.split, "algo": algo, **metrics}
    summary["episodes"] = int(metrics["episodes"])
    print_metrics(summary, args.json)
    if args.json:
        return
    if records is not None:
        print(f"per-episode records: {records.resolve()}")
    if args.mcap:
        print(f"per-episode MCAP files: {Path(args.mcap).resolve()}")


def _supervised(factory, agent):
    """``factory`` with every agent under the safety supervisor (defaults for the env's camera)."""
    from visnav.deploy.supervisor import SafetySupervisor, SupervisorConfig

    if getattr(agent, "continuous", False):
        raise CLIError("--supervisor: the supervisor overrides discrete actions; this policy's are continuous")

    def build(env):
        return SafetySupervisor(factory(env), SupervisorConfig.for_camera(env.cfg.camera, env.cfg.robot.decision_hz))

    return build


def _recorded(factory, directory: Path):
    """``factory`` with every agent writing its episodes to MCAP files in ``directory``, and the callback that
    ends an episode's file with its outcome."""
    from visnav.commands.ros2 import require_ros2_tools

    require_ros2_tools("--mcap")
    from visnav.ros2.episode import McapRecorder

    with writing_to("--mcap", directory):
        directory.mkdir(parents=True, exist_ok=True)
    made: list[McapRecorder] = []

    def build(env):
        made.append(McapRecorder(factory(env), env, directory))
        return made[-1]

    def finish(trace) -> None:
        made[-1].finish(trace)  # per-observation agents play one episode per env, in order

    return build, finish


def _planner_factory(args: argparse.Namespace):
    """The agent factory of ``--planner`` / ``--expert``: the planner with the ``--planner-set`` settings."""
    from visnav.config import from_dict
    from visnav.planner import BatchPlannerAgent, LocalPlannerConfig, PlannerConfig

    if args.planner_set and not (args.planner or args.expert):
        raise CLIError("--planner-set: needs --planner or --expert")
    local = from_dict(LocalPlannerConfig, parse_assignments(args.planner_set or [], "--planner-set"),
                      prefix="--planner-set")
    return partial(BatchPlannerAgent, config=PlannerConfig(local=local))


def _decision(args: argparse.Namespace):
    """The ``--decision`` / ``--smoothing`` override, or ``None`` (the checkpoint's own rule)."""
    from visnav.envs.decision import DecisionRule

    if args.smoothing is not None and args.decision != "interpolation":
        raise CLIError("--smoothing needs --decision interpolation")
    if args.decision is None:
        return None
    try:
        return DecisionRule(args.decision, args.smoothing or 0.0)
    except ValueError as exc:
        raise CLIError(str(exc)) from exc


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="evaluate a checkpoint or the planner on a suite",
                       description="Run a trained checkpoint (deterministic, by its decision rule) or the classical "
                                   "planner over the instances of a named suite and print its metrics.")
    add_policy_source(p, "checkpoint file or run folder of any visnav train algorithm", planner=True)
    p.add_argument("--suite", required=True,
                   help="sim, extreme, robustness or urban, or one group of it as SUITE/GROUP (e.g. "
                        "robustness/speed_2-4; episode k of the selection uses noise seed --seed + k)")
    p.add_argument("--split", default="test", choices=["train", "test"], help="which split of the suite")
    p.add_argument("--episodes", type=count, default=None, help="evaluate only the first N instances (N >= 1)")
    p.add_argument("--seed", type=seed, default=None,
                   help="reset seed of the first scenario (scenario k gets --seed + k: its sensor noise); default "
                        "1000000, the seed of the training-time evaluation, so both give a checkpoint one figure")
    p.add_argument("--expert", action="store_true",
                   help="label every step with the planner's action (decision accuracy / recall)")
    p.add_argument("--planner-set", action="append", metavar="KEY=VALUE",
                   help="a local-planner setting of --planner / --expert (a field of "
                        "visnav.planner.LocalPlannerConfig, e.g. soft_dynamic=1.6); repeatable")
    p.add_argument("--records", help="write one JSON line per episode (EpisodeTrace) to this file")
    p.add_argument("--mcap", metavar="DIR",
                   help="write each episode to DIR/<scenario>.mcap with ROS 2 schemas (camera, depth, odometry, TF, "
                        "battery, route, cmd_vel, outcome; opens in Foxglove; see docs/ros2.md)")
    p.add_argument("--supervisor", action="store_true",
                   help="drive under the safety supervisor (as visnav ros2 drive does by default): it brakes for an "
                        "imminent collision and steers by depth when vision degrades")
    p.add_argument("--json", action="store_true", help="print one JSON object (nsr in percent, episodes, metrics)")
    p.add_argument("--decision", choices=["argmax", "interpolation"], default=None,
                   help="how a policy's action distribution becomes the command (improved-reinforce / reinforce "
                        "checkpoints): argmax = the most probable action; interpolation = the paper's action "
                        "interpolation (probability-weighted mean of the actions' wheel commands, smoothed). "
                        "Default: the rule the checkpoint's run was configured with (decision_rule)")
    p.add_argument("--smoothing", type=float, default=None,
                   help="with --decision interpolation: weight of the previous wheel command in [0, 1) (default 0)")
    p.add_argument("--threads", type=count, default=1,
                   help="torch threads for the policy (default 1: a batch-1 forward pass gains little from more, "
                        "and with another busy process on the machine 2 threads run up to ~30x slower)")
    p.set_defaults(func=_run)
