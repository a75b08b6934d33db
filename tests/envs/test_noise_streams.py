"""Per-instance sensor streams: an instance's rain and noise depend on its own seed, not on its batch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import visnav  # noqa: F401
from visnav.envs.suite_source import suite_env_kwargs
from visnav.envs.vector import VisNavVectorEnv

NOISE = {"rgb_snr_db": 20.0, "salt_pepper_density": 0.01, "depth_sigma_at_range": 0.3}
#: a short rainy straight road that driving straight ends within the test, so autoresets happen
SHORT_RAIN = {"width": 32, "height": 32, "weather": "rain", "noise": NOISE, "route_length": 10.0, "n_dynamic": 0}
STEPS = 150


def _single_run(layout: str, kwargs: dict, seed: int, actions: np.ndarray) -> tuple[list[dict], int]:
    """Observations of a single env from ``reset(seed)`` on, resetting (unseeded) after each episode."""
    env = gym.make(f"VisNav-{layout}-v0", **kwargs)
    obs, _ = env.reset(seed=seed)
    frames, episodes = [obs], 0
    for a in actions:
        obs, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
        frames.append(obs)
    return frames, episodes


def _vector_run(layout: str, kwargs: dict, seeds: list[int], actions: np.ndarray) -> list[dict]:
    env = gym.make_vec(f"VisNav-{layout}-v0", num_envs=len(seeds), vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = env.reset(seed=seeds)
    frames = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        frames.append(obs)
    return frames


def _assert_same(single: list[dict], batched: list[dict], k: int) -> None:
    for t, (one, batch) in enumerate(zip(single, batched, strict=True)):
        for key in one:
            np.testing.assert_array_equal(one[key], batch[key][k], err_msg=f"step {t}, key {key}")


@pytest.mark.parametrize(("layout", "kwargs"), [
    ("Straight", SHORT_RAIN),
    ("Suite", {**suite_env_kwargs("sim-0289"), "width": 32, "height": 32, "noise": NOISE}),
])
def test_an_instance_sees_the_same_frames_alone_and_in_any_batch(layout, kwargs):
    seed, k = 40, 2
    rng = np.random.default_rng(0)
    mine = np.where(rng.random(STEPS) < 0.8, 0, rng.integers(0, 6, STEPS))  # mostly straight: episodes end
    alone, episodes = _single_run(layout, kwargs, seed, mine)
    assert episodes >= 1 or layout == "Suite"  # the short road's autoresets continue the stream
    for others in ([3, 11, 7], [90, 91, 92]):  # the other instances: other seeds and other actions
        actions = rng.integers(0, 6, size=(STEPS, 4))
        actions[:, k] = mine
        seeds = [*others[:k], seed, *others[k:]]
        _assert_same(alone, _vector_run(layout, kwargs, seeds, actions), k)


def test_vector_reset_seed_gives_instance_i_the_seed_plus_i():
    actions = np.zeros((60, 3), dtype=np.int64)
    batched = _vector_run("Straight", SHORT_RAIN, [5, 6, 7], actions)
    plain = gym.make_vec("VisNav-Straight-v0", num_envs=3, vectorization_mode="vector_entry_point", **SHORT_RAIN)
    obs, _ = plain.reset(seed=5)
    for key in obs:
        np.testing.assert_array_equal(obs[key], batched[0][key])
    alone, _ = _single_run("Straight", SHORT_RAIN, 6, actions[:, 1])
    _assert_same(alone, batched, 1)


def test_the_streams_are_noise_and_differ_between_seeds():
    """The frames carry rain and noise (not the clean render), and two seeds on one world differ only in it."""
    env = VisNavVectorEnv(2, layout="suite", suite="sim-0289", width=32, height=32, noise=NOISE)
    obs, _ = env.reset(seed=[1, 2])
    clean = env.sim.rgb
    assert (obs["rgb"] != clean).mean() > 0.5
    np.testing.assert_array_equal(clean[0], clean[1])  # the same scenario, rendered the same
    assert (obs["rgb"][0] != obs["rgb"][1]).mean() > 0.5
    np.testing.assert_array_equal(obs["state"][0], obs["state"][1])
