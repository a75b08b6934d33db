"""Gymnasium/SB3 API conformance, determinism and property tests of every registered ID."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import visnav  # noqa: F401
from visnav.config import ConfigError
from visnav.envs.registration import ENV_IDS


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_checkers_pass_without_warnings(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(gym.make(env_id), warn=True)
    messages = [str(w.message) for w in caught]
    assert messages == []


@pytest.mark.parametrize("mode", ["continuous", "interpolation"])
def test_box_action_modes_pass_checkers(mode):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("VisNav-Straight-v0", action_mode=mode)
        gym_check_env(env.unwrapped)
        sb3_check_env(gym.make("VisNav-Straight-v0", action_mode=mode), warn=True)
    assert [str(w.message) for w in caught] == []
    assert isinstance(env.action_space, gym.spaces.Box)


def _rollout(env_id: str, seed: int, steps: int = 200, **kwargs) -> list[bytes]:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs["rgb"].tobytes() + obs["depth"].tobytes() + obs["state"].tobytes()]
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(int(rng.integers(0, 3)))
        out.append(obs["rgb"].tobytes() + obs["depth"].tobytes() + obs["state"].tobytes())
        if term or trunc:
            obs, _ = env.reset()
    return out


@pytest.mark.parametrize("env_id", ["VisNav-Dense-v0", "VisNav-Urban-v0"])
def test_same_seed_same_bytes_other_seed_other_scene(env_id):
    a = _rollout(env_id, seed=7)
    b = _rollout(env_id, seed=7)
    assert a == b
    c = _rollout(env_id, seed=8, steps=0)
    assert c[0] != a[0]


def test_determinism_holds_with_noise():
    kw = {"noise": {"rgb_snr_db": 20.0, "salt_pepper_density": 0.03, "depth_sigma_at_range": 0.3}}
    assert _rollout("VisNav-Straight-v0", 3, 60, **kw) == _rollout("VisNav-Straight-v0", 3, 60, **kw)


_PROPERTY_ENVS: dict[str, gym.Env] = {}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env_id=st.sampled_from(sorted(ENV_IDS)), seed=st.integers(0, 10_000),
       actions=st.lists(st.integers(0, 5), min_size=1, max_size=80))
def test_random_action_sequences_stay_in_space(env_id, seed, actions):
    env = _PROPERTY_ENVS.setdefault(env_id, gym.make(env_id))
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, reward, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert isinstance(reward, float) and np.isfinite(reward)
        assert type(term) is bool and type(trunc) is bool
        assert 0.0 <= info["route_completion"] <= 1.0
        if term or trunc:
            break


@pytest.mark.parametrize(("width", "height"), [(64, 64), (160, 120), (128, 128)])
def test_resolutions(width, height):
    env = gym.make("VisNav-Curve-v0", width=width, height=height)
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (3, height, width)
    assert obs["depth"].shape == (1, height, width)
    # the sky is at/beyond range, the floor right in front of the camera is near
    assert obs["depth"][0, 0].min() == 255
    assert obs["depth"][0, -1].max() < 20


def test_depth_encodes_true_camera_distance():
    env = gym.make("VisNav-Straight-v0", width=64, height=64)
    obs, _ = env.reset(seed=0)
    sim = env.unwrapped.sim
    # floor pixel at the bottom centre: camera height / tan(angle below the horizon), Euclidean
    expected = sim.floor_dist[-1, 32]
    assert obs["depth"][0, -1, 32] == round(255 * expected / 20.0)
    assert expected == pytest.approx(0.5 * np.sqrt(1 + (0.5 / 32) ** 2 + (31.5 / 32) ** 2) / (31.5 / 32), rel=1e-9)


def test_radial_distortion_changes_image_and_keeps_space():
    env = gym.make("VisNav-Straight-v0", k1=-0.25)
    plain = gym.make("VisNav-Straight-v0")
    obs, _ = env.reset(seed=4)
    ref, _ = plain.reset(seed=4)
    assert env.observation_space.contains(obs)
    assert not np.array_equal(obs["rgb"], ref["rgb"])


def test_render_shows_camera_beside_map():
    env = gym.make("VisNav-Urban-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (256, 512, 3)
    # left half is the (upscaled) camera frame, as the policy sees it
    cam = env.unwrapped.camera_image()
    assert np.array_equal(frame[::4, :256:4], cam)
    assert np.array_equal(cam, obs["rgb"].transpose(1, 2, 0))


def test_vector_env_renders_instance_0_as_the_single_env_does():
    kw = {"render_mode": "rgb_array", "weather": "rain"}
    env = gym.make("VisNav-Urban-v0", **kw)
    vec = gym.make_vec("VisNav-Urban-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    env.reset(seed=4)
    vec.reset(seed=4)
    for _ in range(10):  # the map's trail grows the same way
        env.step(0)
        vec.step(np.array([0, 2]))
    np.testing.assert_array_equal(env.render(), vec.render())


def test_unknown_kwarg_is_rejected_by_name():
    with pytest.raises(ConfigError, match=r"'widht' \(did you mean 'width'\?\)"):
        gym.make("VisNav-Straight-v0", widht=64)
    with pytest.raises(ConfigError, match=r"'observation_kyes' \(did you mean 'observation_keys'\?\)"):
        gym.make("VisNav-Straight-v0", observation_kyes=["rgb"])
    with pytest.raises(ConfigError, match="reward.goal_bonus"):
        gym.make("VisNav-Straight-v0", reward={"goal_bonus": 1.0})


def test_observation_keys_select_parts():
    env = gym.make("VisNav-Straight-v0", observation_keys=["rgb", "state"])
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"rgb", "state"}


def test_vector_env_matches_single_envs():
    vec = gym.make_vec("VisNav-Dense-v0", num_envs=3, vectorization_mode="vector_entry_point")
    singles = [gym.make("VisNav-Dense-v0") for _ in range(3)]
    vobs, _ = vec.reset(seed=11)
    for i, env in enumerate(singles):
        env.reset(seed=11 + i)
    rng = np.random.default_rng(0)
    for _ in range(40):
        acts = rng.integers(0, 6, size=3)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(acts)
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(int(acts[i]))
            assert r == vrew[i]
            assert term == vterm[i] and trunc == vtrunc[i]
            if term or trunc:
                np.testing.assert_array_equal(vinfo["final_obs"][i]["rgb"], o["rgb"])
                o, _ = env.reset()
            np.testing.assert_array_equal(vobs["rgb"][i], o["rgb"])
            np.testing.assert_array_equal(vobs["depth"][i], o["depth"])
            np.testing.assert_allclose(vobs["state"][i], o["state"])


@pytest.mark.parametrize("vectorised", [False, True])
def test_rain_reaches_the_sensors(vectorised):
    """Rain adds bright streaks to RGB and drops depth returns (0 = invalid), in both envs."""
    if vectorised:
        env = gym.make_vec("VisNav-Straight-v0", num_envs=2, vectorization_mode="vector_entry_point", weather="rain")
        obs, _ = env.reset(seed=1)
        rgb, depth = obs["rgb"][0], obs["depth"][0]
        clean_rgb, clean_depth = env.unwrapped.sim.rgb[0], env.unwrapped.sim.depth[0]
    else:
        env = gym.make("VisNav-Straight-v0", weather="rain")
        obs, _ = env.reset(seed=1)
        rgb, depth = obs["rgb"], obs["depth"]
        clean_rgb, clean_depth = env.unwrapped.sim.rgb[0], env.unwrapped.sim.depth[0]
    brighter = (rgb.astype(int) - clean_rgb.astype(int)).min(axis=0) > 0
    assert brighter.mean() > 0.005  # streak pixels
    assert ((depth == 0) & (clean_depth > 0)).mean() > 0.001  # dropout
    assert (depth < clean_depth).mean() < 0.5


def test_twist_action_mode_drives_the_wheels_of_a_cmd_vel():
    """``twist``: (v, ω) → left = v − ω·track/2, right = v + ω·track/2, clipped to ±v_max and ±2·v_max/track."""
    from visnav.envs.action import ActionConfig, TwistActions
    from visnav.sim.robot import RobotConfig

    part = TwistActions(ActionConfig(mode="twist"), RobotConfig(), 3)
    wheels = part.wheels(np.array([[1.75, 1.25], [0.0, -2.5], [9.0, 0.0]]))
    np.testing.assert_array_equal(wheels, [[1.5, 2.0], [0.5, -0.5], [4.0, 4.0]])
    assert part.space.high.tolist() == [4.0, 20.0]
    with pytest.raises(ValueError, match="NaN"):
        part.wheels(np.array([[np.nan, 0.0], [0.0, 0.0], [0.0, 0.0]]))
    env = gym.make("VisNav-Straight-v0", action_mode="twist")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    # physical units, not the normalised [-1, 1] Gymnasium recommends for learning: a mode for robots, not training
    assert [str(w.message) for w in caught if "normalized" not in str(w.message)] == []
    env.reset(seed=0)
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(np.array([2.0, 0.0]))
    assert info["speed"] == pytest.approx(2.0, abs=0.05) and abs(info["yaw_rate"]) < 1e-9
