"""Safety supervisor: degraded-vision and imminent-collision detection, reactions, timed events."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import obstacle_row, straight_world
from visnav.deploy.supervisor import (
    DepthGeometry,
    SafetySupervisor,
    SupervisorConfig,
    assess_depth,
    assess_vision,
    depth_fallback_action,
    supervise,
)
from visnav.sim.robot import BRAKE_ACTION

H = W = 64
CFG = SupervisorConfig(width=W, height=H)


class ConstantAgent:
    """Always the same action (0 = straight)."""

    def __init__(self, action: int = 0) -> None:
        self.action = action
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs, deterministic: bool = True) -> int:
        return self.action


def floor_depth_u8(cfg: SupervisorConfig = CFG) -> np.ndarray:
    """The depth image of an empty flat floor (sky at range), as the simulator encodes it."""
    geo = DepthGeometry(cfg.width, cfg.height, cfg.hfov_deg, cfg.mount_height)
    depth = np.minimum(geo.floor_depth, cfg.depth_range)
    return np.round(255.0 * depth / cfg.depth_range).astype(np.uint8)[None]


def textured_rgb(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(40, 200, size=(3, H, W), dtype=np.uint8)


def wall_depth(distance: float, cfg: SupervisorConfig = CFG) -> np.ndarray:
    """Floor with a wall across the whole view at ``distance`` metres forward."""
    geo = DepthGeometry(cfg.width, cfg.height, cfg.hfov_deg, cfg.mount_height)
    wall = distance * geo.norm  # Euclidean distance of a fronto-parallel plane
    floor = np.minimum(geo.floor_depth, cfg.depth_range)
    depth = np.minimum(np.broadcast_to(wall, floor.shape), floor)
    return np.round(255.0 * np.minimum(depth, cfg.depth_range) / cfg.depth_range).astype(np.uint8)[None]


def obs_of(rgb, depth, speed: float = 2.0) -> dict:
    state = np.zeros(8, dtype=np.float32)
    state[2] = speed / 2.0
    return {"rgb": rgb, "depth": depth, "state": state}


def test_overexposed_and_dark_and_flat_frames_are_degraded():
    assert "overexposed" in assess_vision(np.full((3, H, W), 252, np.uint8), CFG).faults
    assert "underexposed" in assess_vision(np.full((3, H, W), 3, np.uint8), CFG).faults
    assert "low_contrast" in assess_vision(np.full((3, H, W), 120, np.uint8), CFG).faults
    assert assess_vision(textured_rgb(), CFG).faults == ()


def test_floor_is_not_an_obstacle_and_a_near_wall_is():
    geo = DepthGeometry(W, H, CFG.hfov_deg, CFG.mount_height)
    assert assess_depth(floor_depth_u8(), geo, CFG).distance == float("inf")
    near = assess_depth(wall_depth(1.0), geo, CFG)
    assert near.distance == pytest.approx(1.0, abs=0.1)
    assert np.all(near.sector_free < 2.0)


def test_clean_frame_does_not_trigger():
    sup = SafetySupervisor(ConstantAgent(0), CFG)
    for step in range(10):
        assert sup.act(obs_of(textured_rgb(step), floor_depth_u8()), info={"sim_time": step / 15}) == 0
    assert sup.events == []


def test_near_wall_triggers_braking_for_the_hold_time_and_the_event_is_timed():
    cfg = SupervisorConfig(width=W, height=H, hold_time=0.4)
    sup = SafetySupervisor(ConstantAgent(0), cfg)
    t = 0.0
    assert sup.act(obs_of(textured_rgb(), wall_depth(0.9)), info={"sim_time": t}) == BRAKE_ACTION
    assert sup.last_reason == "brake"
    actions = []
    for k in range(1, 12):
        t = k / 15
        actions.append(sup.act(obs_of(textured_rgb(k), floor_depth_u8(), speed=0.0), info={"sim_time": t}))
    held = [a for a in actions[:5] if a == BRAKE_ACTION]
    assert len(held) == 6 - 1  # brakes until 0.4 s after the trigger (t ≤ 0.4), then drives
    assert actions[-1] == 0
    event = [e for e in sup.events if e.kind == "imminent_collision"][0]
    assert event.start_time == 0.0 and event.end_time == pytest.approx(1 / 15)
    assert event.duration == pytest.approx(1 / 15) and event.reaction == "brake"
    assert event.detail["distance"] == pytest.approx(0.9, abs=0.1)


def test_approaching_obstacle_triggers_by_time_to_contact():
    sup = SafetySupervisor(ConstantAgent(0), SupervisorConfig(width=W, height=H, ttc_brake=1.5))
    actions = [sup.act(obs_of(textured_rgb(k), wall_depth(d)), info={"sim_time": k / 15})
               for k, d in enumerate([4.0, 3.0, 2.0])]
    assert actions[0] == 0  # far: nothing
    assert BRAKE_ACTION in actions[1:]  # 15 m/s closing: TTC < 1.5 s


def test_degraded_vision_is_logged_with_duration_and_falls_back_on_depth():
    sup = SafetySupervisor(ConstantAgent(0), CFG)
    bright = np.full((3, H, W), 253, np.uint8)
    # a wall only in the centre-left half: straight is blocked, the right is open
    depth = floor_depth_u8().copy()
    depth[0, :, : W // 2 + 8] = np.minimum(depth[0, :, : W // 2 + 8], wall_depth(2.0)[0, :, : W // 2 + 8])
    act = sup.act(obs_of(bright, depth, speed=0.5), info={"sim_time": 1.0})
    assert act in (2, 4) and sup.last_reason == "depth_fallback"
    sup.act(obs_of(bright, floor_depth_u8()), info={"sim_time": 1.0 + 1 / 15})
    sup.act(obs_of(textured_rgb(), floor_depth_u8()), info={"sim_time": 1.0 + 2 / 15})
    event = [e for e in sup.events if e.kind == "overexposed"][0]
    assert event.start_time == 1.0 and event.duration == pytest.approx(2 / 15)


def test_fallback_keeps_an_open_direction_and_brakes_when_nothing_is_open():
    assert depth_fallback_action(0, np.array([20, 20, 20, 20, 20.0]), CFG) == 0
    assert depth_fallback_action(0, np.array([1, 1, 1, 20, 20.0]), CFG) == 2
    assert depth_fallback_action(1, np.array([1, 1, 1, 1, 1.0]), CFG) == BRAKE_ACTION


def test_off_by_default_and_reset_passes_through():
    agent = ConstantAgent(0)
    assert supervise(agent) is agent
    sup = supervise(agent, CFG)
    assert isinstance(sup, SafetySupervisor)
    sup.reset()
    assert agent.resets == 1
    disabled = SafetySupervisor(agent, SupervisorConfig(enabled=False))
    assert disabled.act(obs_of(textured_rgb(), wall_depth(0.5))) == 0


def _drive(env, agent, max_steps: int = 600):
    obs, info = env.reset(seed=0)
    agent.reset()
    for _ in range(max_steps):
        action = agent.act(obs, True, info) if isinstance(agent, SafetySupervisor) else agent.act(obs, True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info


def test_supervisor_prevents_a_head_on_collision_with_a_box(make_world_env):
    world = straight_world(30.0, [obstacle_row(1, 10.0, 0.0, 0.3, 0.3, height=0.5)])
    env = make_world_env(world)
    unsupervised = _drive(env, ConstantAgent(0))
    assert unsupervised["collision"]
    sup = SafetySupervisor(ConstantAgent(0), SupervisorConfig(width=64, height=64))
    supervised = _drive(env, sup, max_steps=200)
    assert not supervised["collision"]
    assert supervised["obstacle_clearance"] > 0.5
    kinds = {e.kind for e in sup.events}
    assert "imminent_collision" in kinds
    assert all(e.start_time >= 0.0 for e in sup.events)
