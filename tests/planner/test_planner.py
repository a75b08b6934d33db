"""Classical planner: maps agree with the simulator's rules, API, and its success rate per layout."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visnav  # noqa: F401
from tests.conftest import obstacle_row, straight_world
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.runner import evaluate
from visnav.planner import (
    BatchPlanner,
    ClassicalPlanner,
    LocalPlannerConfig,
    PlannerAgent,
    PlannerConfig,
    is_deadlocked,
)
from visnav.planner.agent import run_planner
from visnav.planner.maps import build_planning_map, descend, sample_grid
from visnav.planner.search import _shift_plan, action_costs_of, candidate_sequences, expert_action
from visnav.sim import kernels as K
from visnav.sim import world as W
from visnav.sim.scenarios import ScenarioSpec, generate

# Fixed seeds per layout (episode k uses env.reset(seed=k)); SUCCESS_BAR is the quality bar.
# Every failure counts: agents that wait for the robot sidestep it after a while, so no
# instance can trap a robot that stands still.
SUCCESS_BAR = 0.95
LAYOUT_CASES = [
    ("VisNav-Straight-v0", {"n_dynamic": 3}, range(0, 20)),
    ("VisNav-Curve-v0", {}, range(0, 20)),
    ("VisNav-Dense-v0", {}, range(0, 20)),
    ("VisNav-Urban-v0", {}, range(0, 20)),
]


@pytest.mark.parametrize("kind", ["urban", "dense"])
def test_clearance_grids_match_the_simulator_rules(kind):
    world = generate(ScenarioSpec(layout_kind=kind, seed=3, obstacle_type="mixed"))
    pmap = build_planning_map(world)
    wb = W.WorldBatch(1)
    wb.load(0, world)
    static = (wb.dynamics_init[0, : wb.obs_n[0], W.DYN_MODE] == W.MODE_STATIC)
    obstacles = np.ascontiguousarray(wb.obstacles_init[0, : wb.obs_n[0]][static])
    rng = np.random.default_rng(0)
    points = world.path[rng.integers(0, len(world.path), 800), :2] + rng.normal(0.0, 0.5, (800, 2))
    for x, y in points:
        kerb = K.kerb_clearance(wb.roads[0], wb.road_n[0], wb.road_hw[0], x, y)
        if kerb > -0.2:
            assert abs(sample_grid(pmap.kerb_clearance, *pmap.origin, pmap.cell, x, y) - kerb) < 0.05
        if len(obstacles):
            clear, _ = K.obstacle_clearance(obstacles, len(obstacles), x, y)
            if clear < 2.5:
                assert abs(sample_grid(pmap.static_clearance, *pmap.origin, pmap.cell, x, y) - clear) < 0.04


def test_global_path_goes_around_a_blocking_box_and_reaches_the_goal():
    world = straight_world(20.0, [obstacle_row(1, 8.0, 0.0, 0.4, 0.4)])
    pmap = build_planning_map(world)
    route = descend(pmap, *world.start[:2])
    assert np.hypot(*(route[-1] - np.asarray(world.goal))) < 0.15
    near_box = route[np.abs(route[:, 0] - 8.0) < 0.3]
    assert np.all(np.abs(near_box[:, 1]) > 0.4 + 0.5)  # passes with the proximity rule's clearance


def test_candidates_cover_the_horizon():
    codes, steps = candidate_sequences(40, 2, (4, 10), creep=True)
    assert codes.shape == steps.shape and codes.shape[1] == 3
    assert np.all(steps.sum(axis=1) == 40)
    assert set(np.unique(codes[:, 0])) == set(range(6))


def test_shifted_plan_keeps_the_horizon():
    codes, steps = _shift_plan((np.array([3, 5, 6]), np.array([2, 10, 28])))
    assert codes.tolist() == [3, 5, 6] and steps.tolist() == [1, 10, 29]
    codes, steps = _shift_plan((codes, steps))
    assert codes.tolist() == [5, 6, 6] and steps.tolist() == [10, 30, 0]


def test_a_stop_facing_the_kerb_steeply_is_a_trap(make_world_env):
    # the robot cannot turn in place: standing 0.7 m from the kerb (y = 0.12) at −60°, no forward
    # turn clears it (sim-0944 stood there for ever); a robot in its lane (kerb 0.57 m away at
    # y = 0) can still turn back from −15°, from −30° only with 0.3 m more room
    env = make_world_env(straight_world(20.0), width=32, height=32)
    env.reset(seed=0)
    planner = ClassicalPlanner()
    planner.reset(env)
    assert not planner.is_trap(5.0, 0.0, 0.0)
    assert not planner.is_trap(5.0, 0.0, np.radians(-15.0))
    assert not planner.is_trap(5.0, 0.3, np.radians(-30.0))
    assert planner.is_trap(5.0, 0.0, np.radians(-30.0))
    assert planner.is_trap(5.0, 0.12, np.radians(-60.0))
    assert planner.is_trap(5.0, 0.0, np.radians(-90.0))


def test_planner_avoids_a_box_on_an_empty_road(make_world_env):
    env = make_world_env(straight_world(20.0, [obstacle_row(1, 8.0, 0.0, 0.3, 0.3)]), width=32, height=32)
    env.reset(seed=0)
    agent = PlannerAgent(env)
    agent.reset()
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(agent.act(None))
        steps += 1
        if terminated or truncated:
            break
    assert info["success"] and not info["collision"]
    assert len(agent.planner.planning_times) == steps
    assert agent.planner.planning_time_stats()["planning_time_ms_median"] < 10.0


def test_works_from_a_simulator_and_index_and_labels_a_vector_env():
    venv = gym.make_vec("VisNav-Curve-v0", num_envs=3, vectorization_mode="vector_entry_point", width=32, height=32)
    venv.reset(seed=5)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    expert = BatchPlanner()
    for _ in range(30):
        actions = expert.actions(sim)
        assert actions.shape == (3,) and actions.min() >= 0 and actions.max() <= 5
        venv.step(actions)
    single = ClassicalPlanner()
    single.reset(sim, 1)
    assert 0 <= single.act() <= 5
    assert single.planning_time > 0.0
    assert single.global_path().shape[1] == 2
    venv.close()


def test_memoryless_planner_decides_from_the_state_alone():
    # Drive with random actions; at every state a planner that has labelled the whole trajectory and a
    # fresh one give the same action and per-action costs when memoryless, and (at some states) not when
    # the planner keeps its hysteresis.
    venv = gym.make_vec("VisNav-Curve-v0", num_envs=1, vectorization_mode="vector_entry_point", width=32, height=32)
    venv.reset(seed=4)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    config = PlannerConfig().memoryless()
    assert config.local.switch_cost == 0.0 and not config.local.warm_start
    running, running_hyst = ClassicalPlanner(config), ClassicalPlanner()
    running.reset(sim, 0)
    running_hyst.reset(sim, 0)
    rng = np.random.default_rng(0)
    differs = 0
    for _ in range(40):
        fresh, fresh_hyst = ClassicalPlanner(config), ClassicalPlanner()
        fresh.reset(sim, 0)
        fresh_hyst.reset(sim, 0)
        assert running.act(sim, 0) == fresh.act(sim, 0)
        np.testing.assert_allclose(running.last_action_costs, fresh.last_action_costs)
        running_hyst.act(sim, 0)
        fresh_hyst.act(sim, 0)
        differs += not np.allclose(running_hyst.last_action_costs, fresh_hyst.last_action_costs)
        assert np.isfinite(fresh.last_action_costs).all()
        venv.step(rng.integers(0, 3, size=1))
    assert differs > 0
    venv.close()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(0.0, 1200.0)), min_size=1, max_size=60),
       st.floats(0.01, 5.0))
def test_soft_action_costs_lie_between_the_cheapest_and_the_mean(rows, temperature):
    first = np.array([a for a, _ in rows])
    total = np.array([c for _, c in rows])
    cheapest = action_costs_of(first, total)
    soft = action_costs_of(first, total, temperature)
    for action in range(6):
        costs = total[first == action]
        if costs.size == 0:
            assert cheapest[action] == np.inf and soft[action] == np.inf
            continue
        assert cheapest[action] == costs.min()
        assert costs.min() - 1e-9 <= soft[action] <= costs.mean() + 1e-6
        # the soft minimum exceeds the cheapest by at most T·log(n): one cheap continuation among n
        assert soft[action] <= costs.min() + temperature * np.log(costs.size) + 1e-6


def test_soft_action_costs_price_a_first_action_by_how_many_continuations_keep_it_safe():
    # straight (2): one safe continuation of three; the slight turn (1): three of three, 0.05 dearer each.
    first = np.array([2, 2, 2, 1, 1, 1])
    total = np.array([0.0, 1000.0, 1000.0, 0.05, 0.05, 0.05])
    cheapest = action_costs_of(first, total)
    assert cheapest[2] < cheapest[1]
    soft = action_costs_of(first, total, 0.3)
    np.testing.assert_allclose(soft[2], 0.3 * np.log(3.0), rtol=1e-9)
    np.testing.assert_allclose(soft[1], 0.05, rtol=1e-9)
    assert soft[1] < soft[2]
    assert np.all(np.isinf(soft[[0, 3, 4, 5]]))


def test_continuation_temperature_changes_the_labels_not_the_driving():
    venv = gym.make_vec("VisNav-Curve-v0", num_envs=1, vectorization_mode="vector_entry_point", width=32, height=32)
    venv.reset(seed=4)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    soft_config = PlannerConfig(local=LocalPlannerConfig(continuation_temperature=0.3))
    usual, soft = ClassicalPlanner(), ClassicalPlanner(soft_config)
    usual.reset(sim, 0)
    soft.reset(sim, 0)
    raised = 0
    for _ in range(40):
        action = usual.act(sim, 0)
        assert soft.act(sim, 0) == action
        assert np.isfinite(soft.last_action_costs).all()
        assert np.all(soft.last_action_costs >= usual.last_action_costs - 1e-9)
        raised += np.ptp(soft.last_action_costs - usual.last_action_costs) > 1e-3
        venv.step(np.array([action]))
    assert raised > 10
    venv.close()
    with pytest.raises(ValueError, match="continuation_temperature"):
        LocalPlannerConfig(continuation_temperature=-0.1)


def test_expert_action_convenience_is_deterministic():
    env = gym.make("VisNav-Dense-v0", width=32, height=32)
    env.reset(seed=3)
    first = [expert_action(env.unwrapped)]
    for _ in range(20):
        env.step(first[-1])
        first.append(expert_action(env.unwrapped))
    env.reset(seed=3)
    again = [expert_action(env.unwrapped)]
    for _ in range(20):
        env.step(again[-1])
        again.append(expert_action(env.unwrapped))
    assert first == again
    env.close()


def test_run_planner_writes_a_run_dir(tmp_path):
    result = run_planner("VisNav-Straight-v0", 2, 0, tmp_path / "run")
    assert result["episodes"] == 2 and 0.0 <= result["success_rate"] <= 1.0
    assert {"planning_time_ms_median", "planning_time_ms_p95", "collision_rate"} <= set(result)
    for name in ("episodes.csv", "summary.json", "config.json"):
        assert (tmp_path / "run" / name).exists()


@pytest.mark.parametrize("env_id,kwargs,seeds", LAYOUT_CASES, ids=[c[0] for c in LAYOUT_CASES])
def test_success_rate_per_layout(env_id, kwargs, seeds):
    env = gym.make(env_id, width=32, height=32, **kwargs)
    agent = PlannerAgent(env)
    outcomes = {}
    for seed in seeds:
        env.reset(seed=seed)
        agent.reset()
        while True:
            _, _, terminated, truncated, info = env.step(agent.act(None))
            if terminated or truncated:
                break
        assert not info["collision"], f"{env_id} seed {seed}: collision with {info['collision_kind']}"
        outcomes[seed] = "success" if info["success"] else "deadlock" if is_deadlocked(env) else "timeout"
    env.close()
    failures = {s: o for s, o in outcomes.items() if o != "success"}
    rate = 1.0 - len(failures) / len(outcomes)
    assert rate >= SUCCESS_BAR, f"{env_id}: success {rate:.0%} < {SUCCESS_BAR:.0%}, failed seeds {failures}"


@pytest.mark.slow
def test_nsr_on_the_sim_test_split():
    """Issue 5's bar: ≥ 95 % NSR on all 200 out-of-distribution test instances of ``sim``, no
    collision (≈ 2 min on 2 cores)."""
    traces = evaluate(lambda env: PlannerAgent(env), "sim", "test", algo="planner",
                      env_kwargs={"width": 32, "height": 32}, progress=False)
    assert len(traces) == 200
    collisions = [t.scenario_id for t in traces if t.extra["end"] == "collision"]
    assert not collisions, f"collisions: {collisions}"
    nsr = aggregate_metrics(traces)["nsr"]
    failed = [(t.scenario_id, t.extra["end"]) for t in traces if not t.success]
    assert nsr >= 100.0 * SUCCESS_BAR, f"sim/test NSR {nsr:.1f} % < {SUCCESS_BAR:.0%}, failed {failed}"


def test_train_cli_runs_the_planner(tmp_path):
    """``visnav train --algo planner`` learns nothing: it drives held-out episodes into a run dir."""
    import json

    from visnav.cli import main

    out = tmp_path / "planner"
    assert main(["train", "--algo", "planner", "--env", "VisNav-Curve-v0", "--out", str(out), "--set",
                 "eval_episodes=3", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 3 and summary["success_rate"] == 1.0
    assert (out / "episodes.csv").read_text().count("\n") == 4


def test_agent_fov_keeps_only_the_agents_the_camera_could_see():
    """With ``agent_fov_deg`` the planner ignores moving agents wholly outside that angle of its heading."""
    venv = gym.make_vec("VisNav-Straight-v0", num_envs=1, vectorization_mode="vector_entry_point", width=32,
                        height=32, n_dynamic=3)
    venv.reset(seed=2)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    wb = sim.worlds
    n = int(wb.obs_n[0])
    moving = np.flatnonzero((wb.dynamics[0, :n, W.DYN_MODE] != W.MODE_STATIC) & (wb.obstacles[0, :n, W.OBS_ACTIVE] != 0)
                            & (wb.obstacles[0, :n, W.OBS_COLLIDES] != 0))
    assert len(moving) >= 3
    x, y, yaw = sim.robot[0, K.R_X], sim.robot[0, K.R_Y], sim.robot[0, K.R_YAW]
    radius = np.hypot(wb.obstacles[0, moving, W.OBS_HL], wb.obstacles[0, moving, W.OBS_HW])
    distance = 4.0
    # bearings of each agent's centre: ahead; just inside the 45° edge by its angular half-extent; beyond it
    edge = np.degrees(np.arcsin(radius[1] / distance))
    bearings = np.radians([0.0, 45.0 + edge - 1.0, 45.0 + np.degrees(np.arcsin(radius[2] / distance)) + 1.0])
    for agent, bearing in zip(moving[:3], bearings, strict=True):
        wb.obstacles[0, agent, W.OBS_X] = x + distance * np.cos(yaw + bearing)
        wb.obstacles[0, agent, W.OBS_Y] = y + distance * np.sin(yaw + bearing)
    for agent in moving[3:]:  # others far away
        wb.obstacles[0, agent, W.OBS_X] = x + 500.0

    def seen(fov: float) -> set[tuple[float, float]]:
        planner = ClassicalPlanner(PlannerConfig(local=LocalPlannerConfig(agent_fov_deg=fov)))
        planner.reset(sim, 0)
        agents, _ = planner._nearby_agents(x, y)
        return {(round(a[W.OBS_X], 6), round(a[W.OBS_Y], 6)) for a in agents}

    position = {int(a): (round(wb.obstacles[0, a, W.OBS_X], 6), round(wb.obstacles[0, a, W.OBS_Y], 6))
                for a in moving[:3]}
    assert seen(360.0) == set(position.values())
    assert seen(90.0) == {position[int(moving[0])], position[int(moving[1])]}
    assert seen(30.0) == {position[int(moving[0])]}
    venv.close()
    with pytest.raises(ValueError, match="agent_fov_deg"):
        LocalPlannerConfig(agent_fov_deg=0.0)


def test_agents_predicted_standing_without_agent_motion():
    """``agent_motion=False`` hands the rollout the agents with speed 0 and leaves the simulator's agents alone."""
    venv = gym.make_vec("VisNav-Straight-v0", num_envs=1, vectorization_mode="vector_entry_point", width=32,
                        height=32, n_dynamic=3)
    venv.reset(seed=2)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    x, y = sim.robot[0, K.R_X], sim.robot[0, K.R_Y]
    moving, standing = ClassicalPlanner(), ClassicalPlanner(PlannerConfig(local=LocalPlannerConfig(agent_motion=False)))
    moving.reset(sim, 0)
    standing.reset(sim, 0)
    agents, dyn = moving._nearby_agents(x, y)
    same_agents, still = standing._nearby_agents(x, y)
    assert len(agents) >= 1 and np.any(dyn[:, W.DYN_SPEED] > 0.0)
    np.testing.assert_array_equal(agents, same_agents)
    np.testing.assert_array_equal(still[:, W.DYN_SPEED], 0.0)
    np.testing.assert_array_equal(np.delete(still, W.DYN_SPEED, axis=1), np.delete(dyn, W.DYN_SPEED, axis=1))
    assert np.any(sim.worlds.dynamics[0, : sim.worlds.obs_n[0], W.DYN_SPEED] > 0.0)
    venv.close()
