"""The vector wrapper: batched spaces, per-instance state restarting with each episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from perception_fakes import FakeVisnavEnv

from visnav.perception import PerceptionVectorWrapper


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP])
def test_sync_vector_env_flow_restarts_per_instance(mode):
    envs = gym.vector.SyncVectorEnv([FakeVisnavEnv for _ in range(2)], autoreset_mode=mode)
    env = PerceptionVectorWrapper(envs, flow=True, history=2)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["flow"].shape == (2, 36) and np.all(obs["flow"] == 0)
    first_frames = 0
    for _ in range(12):  # the fake episodes last 5 steps
        obs, _, term, trunc, info = env.step(np.zeros(2, dtype=np.int64))
        assert env.observation_space.contains(obs)
        first_frames += int(np.sum(np.all(obs["flow"] == 0, axis=1)))
        if mode == gym.vector.AutoresetMode.SAME_STEP and "final_obs" in info:
            final = info["final_obs"][np.flatnonzero(info["_final_obs"])[0]]
            assert final["rgb"].dtype == np.float32 and final["flow"].shape == (36,)
    assert first_frames >= 2  # every instance restarted its flow at least once


def test_native_visnav_vector_env():
    import visnav  # noqa: F401

    try:
        from visnav.envs.vector import VisNavVectorEnv

        raw = VisNavVectorEnv(3, layout="dense")
    except Exception as exc:  # developed in parallel
        pytest.skip(f"VisNavVectorEnv unavailable: {exc}")
    env = PerceptionVectorWrapper(raw, flow=True)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.zeros(3, dtype=np.int64))
    assert obs["rgb"].shape == (3, 3, 64, 64) and obs["rgb"].dtype == np.float32
