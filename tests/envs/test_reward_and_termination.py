"""Reward terms, the collision rule (contact and sustained proximity), goal, battery, time limit."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import obstacle_row, straight_world
from visnav.envs.reward import RewardConfig
from visnav.sim import world as W

DT = 1.0 / 15.0
V_REF = 2.0


def expected_terms(cfg: RewardConfig, cte: float, speed: float, new_progress: float, step_time: float,
                   success: bool, collision: bool) -> dict[str, float]:
    """The reward spec written out independently of the kernel. ``step_time`` is the simulated
    duration of the step (3 or 4 physics ticks of 20 ms: 50 Hz physics under 15 Hz decisions)."""
    pf = min(1.0, new_progress / (V_REF * step_time)) if cfg.progress_scaled else 1.0
    terms = dict.fromkeys(("goal", "collision", "path_bonus", "path_penalty", "speed_bonus", "speed_penalty"), 0.0)
    if abs(cte) <= cfg.path_tight:
        terms["path_bonus"] = cfg.path_bonus * pf
    elif abs(cte) > cfg.path_loose:
        terms["path_penalty"] = -cfg.path_penalty
    if cfg.speed_low <= speed <= cfg.speed_high:
        terms["speed_bonus"] = cfg.speed_bonus * pf
    elif speed < cfg.speed_low:
        terms["speed_penalty"] = -cfg.speed_low_penalty
    else:
        terms["speed_penalty"] = -cfg.speed_high_penalty
    if success:
        terms["goal"] = cfg.goal
    if collision:
        terms["collision"] = -cfg.collision
    return terms


def run(env, policy, seed=0, max_steps=5000):
    obs, info = env.reset(seed=seed)
    infos = [info]
    rewards = []
    for _ in range(max_steps):
        obs, r, term, trunc, info = env.step(policy(info))
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            return rewards, infos, term, trunc
    raise AssertionError("episode did not end")


def test_always_straight_reaches_goal_and_return_matches_spec_term_by_term(make_world_env):
    env = make_world_env(straight_world(30.0))
    rewards, infos, term, trunc = run(env, lambda info: 0)
    assert term and not trunc and infos[-1]["success"]
    assert infos[-1]["goal_distance"] <= 0.3 < infos[-2]["goal_distance"]
    cfg = RewardConfig()
    furthest = infos[0]["route_progress"]
    total = 0.0
    for prev, info, r in zip(infos[:-1], infos[1:], rewards, strict=True):
        step_time = info["sim_time"] - prev["sim_time"]
        assert step_time == pytest.approx(0.06) or step_time == pytest.approx(0.08) or info["success"]
        assert step_time > 0
        new_progress = max(0.0, info["route_progress"] - furthest)
        furthest = max(furthest, info["route_progress"])
        exp = expected_terms(cfg, info["cte"], info["speed"], new_progress, step_time, info["success"],
                             info["collision"])
        assert info["reward_terms"] == pytest.approx(exp, abs=1e-9)
        assert r == pytest.approx(sum(exp.values()), abs=1e-9)
        total += sum(exp.values())
    assert sum(rewards) == pytest.approx(total, abs=1e-6)
    # on a straight road the robot stays on the centreline, so the path bonus sums to 2 per
    # v_ref-step of route progress: 2 · (30 m − 0.3 m goal radius) / (2 m/s · 1/15 s)
    bonus = sum(i["reward_terms"]["path_bonus"] for i in infos[1:])
    assert bonus == pytest.approx(2.0 * 29.7 / (V_REF * DT), rel=0.03)
    assert sum(rewards) > 100.0


def test_finishing_beats_loitering_short_of_the_goal(make_world_env):
    env = make_world_env(straight_world(30.0))
    finish, *_ = run(env, lambda info: 0)

    def loiter(info):
        return 5 if info["goal_distance"] < 1.5 else 0

    loitering, infos, term, trunc = run(env, loiter)
    assert trunc and not term and not infos[-1]["success"]
    assert sum(finish) > sum(loitering) + 100.0


def test_truncation_at_time_limit_of_twice_the_route(make_world_env):
    env = make_world_env(straight_world(24.0))
    rewards, infos, term, trunc = run(env, lambda info: 5)
    assert trunc and not term
    assert len(rewards) == int(np.ceil(2 * 24.0 / V_REF * 15))


def test_contact_collision_ends_with_penalty(make_world_env):
    box = obstacle_row(1, 8.0, 0.0, 0.25, 0.25)
    env = make_world_env(straight_world(30.0, [box]))
    rewards, infos, term, trunc = run(env, lambda info: 0)
    assert term and infos[-1]["collision"] and infos[-1]["collision_kind"] == "box"
    assert infos[-1]["reward_terms"]["collision"] == -50.0
    # contact: centre-to-surface clearance at most the robot radius (at 50 Hz, within one tick)
    assert infos[-1]["obstacle_clearance"] <= 0.25
    assert infos[-1]["obstacle_clearance"] > 0.25 - 2.0 * 0.02 - 1e-9


@pytest.mark.parametrize(("length", "collides"), [(2.0, True), (0.2, False)])
def test_sustained_proximity_rule(make_world_env, length, collides):
    """A wall 0.4 m from the robot's centreline: clearance 0.4 m < 0.5 m but no contact.
    The clearance is ≤ 0.5 m over the wall plus 0.3 m beyond each end, passed at 2 m/s:
    2.6 m (1.3 s) is a collision, 0.8 m (0.4 s) is not."""
    half = length / 2.0
    wall = obstacle_row(1, 10.0 + half, -0.4 - 0.05, half, 0.05, kind=W.KIND_WALL)
    env = make_world_env(straight_world(30.0, [wall]))
    rewards, infos, term, trunc = run(env, lambda info: 0)
    close = [i for i in infos if i["obstacle_clearance"] <= 0.5]
    if collides:
        assert term and infos[-1]["collision"] and infos[-1]["collision_kind"] == "wall"
        assert min(i["obstacle_clearance"] for i in infos) > 0.25  # never touched
        # the rule fires 0.5 s after the clearance first fell to 0.5 m (to a decision step)
        first_close = next(i["sim_time"] for i in infos if i["obstacle_clearance"] <= 0.5)
        assert infos[-1]["sim_time"] - first_close == pytest.approx(0.5, abs=DT + 0.02)
    else:
        assert close and infos[-1]["success"]


def test_kerb_contact_is_a_collision(make_world_env):
    env = make_world_env(straight_world(30.0))
    rewards, infos, term, trunc = run(env, lambda info: 4)  # hard right into the kerb
    assert term and infos[-1]["collision_kind"] == "kerb"
    assert infos[-1]["clearance"] <= 0.25


def test_battery_below_five_percent_terminates(make_world_env):
    env = make_world_env(straight_world(40.0), robot={"battery_initial": 0.06, "battery_drain_idle": 0.01})
    rewards, infos, term, trunc = run(env, lambda info: 5)
    assert term and infos[-1]["battery_out"] and not infos[-1]["success"]
    assert infos[-1]["battery"] < 0.05 <= infos[-2]["battery"]
    assert infos[-1]["sim_time"] == pytest.approx(1.0, abs=DT + 0.02)


def test_goal_radius(make_world_env):
    env = make_world_env(straight_world(20.0), robot={"goal_radius": 0.6})
    _, infos, term, _ = run(env, lambda info: 0)
    assert term and infos[-1]["success"]
    assert 0.56 < infos[-1]["goal_distance"] <= 0.6
