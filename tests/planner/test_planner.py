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
)
from visnav.planner.maps import build_planning_map, descend, sample_grid
from visnav.planner.search import _shift_plan, action_costs_of, candidate_sequences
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


def test_works_from_a_simulator_and_index_and_drives_a_vector_env():
    venv = gym.make_vec("VisNav-Curve-v0", num_envs=3, vectorization_mode="vector_entry_point", width=32, height=32)
    venv.reset(seed=5)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    batch = BatchPlanner()
    for _ in range(30):
        actions = batch.actions(sim)
        assert actions.shape == (3,) and actions.min() >= 0 and actions.max() <= 5
        venv.step(actions)
    single = ClassicalPlanner()
    single.reset(sim, 1)
    assert 0 <= single.act() <= 5
    assert single.planning_time > 0.0
    assert single.global_path().shape[1] == 2
    venv.close()


def test_planner_without_hysteresis_decides_from_the_state_alone():
    # Drive with random actions; at every state a planner that has decided along the whole trajectory and a
    # fresh one give the same action and per-action costs without switch cost and warm start, and (at some
    # states) not when the planner keeps its hysteresis.
    venv = gym.make_vec("VisNav-Curve-v0", num_envs=1, vectorization_mode="vector_entry_point", width=32, height=32)
    venv.reset(seed=4)
    sim = venv.unwrapped.sim if hasattr(venv, "unwrapped") else venv.sim
    config = PlannerConfig(local=LocalPlannerConfig(switch_cost=0.0, warm_start=False))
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
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(0.0, 1200.0)), min_size=1, max_size=60))
def test_action_costs_are_the_cheapest_candidate_of_each_first_action(rows):
    first = np.array([a for a, _ in rows])
    total = np.array([c for _, c in rows])
    costs = action_costs_of(first, total)
    for action in range(6):
        starting = total[first == action]
        assert costs[action] == (starting.min() if starting.size else np.inf)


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
        outcomes[seed] = bool(info["success"])
    env.close()
    failed = [seed for seed, success in outcomes.items() if not success]
    rate = 1.0 - len(failed) / len(outcomes)
    assert rate >= SUCCESS_BAR, f"{env_id}: success {rate:.0%} < {SUCCESS_BAR:.0%}, timed out: seeds {failed}"


@pytest.mark.slow
def test_nsr_on_the_sim_test_split():
    """The planner's bar: ≥ 95 % NSR on all 200 out-of-distribution test instances of ``sim``, no
    collision (≈ 2 min on 2 cores)."""
    traces = evaluate(lambda env: PlannerAgent(env), "sim", "test", algo="planner",
                      env_kwargs={"width": 32, "height": 32}, progress=False)
    assert len(traces) == 200
    collisions = [t.scenario_id for t in traces if t.extra["end"] == "collision"]
    assert not collisions, f"collisions: {collisions}"
    nsr = aggregate_metrics(traces)["nsr"]
    failed = [(t.scenario_id, t.extra["end"]) for t in traces if not t.success]
    assert nsr >= 100.0 * SUCCESS_BAR, f"sim/test NSR {nsr:.1f} % < {SUCCESS_BAR:.0%}, failed {failed}"
