"""SB3 adapter: our encoders inside PPO/DQN, images scaled exactly once."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from visnav.algos.sb3_base import silent_logger
from visnav.models import visnav_observation_space
from visnav.models.sb3 import VisnavFeaturesExtractor


class TinyVisnavEnv(gym.Env):
    """Random frames in visnav's raw format, short episodes."""

    def __init__(self) -> None:
        self.observation_space = visnav_observation_space(32, 32, preprocessed=False)
        self.observation_space.spaces["state"] = spaces.Box(-10, 10, (8,), np.float32)
        self.action_space = spaces.Discrete(6)
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.observation_space.seed(seed)
        self._t = 0
        return self.observation_space.sample(), {}

    def step(self, action):
        self._t += 1
        return self.observation_space.sample(), float(action == 0), False, self._t >= 8, {}


def test_extractor_features_dim_and_single_scaling():
    space = visnav_observation_space(32, 32, preprocessed=False)
    ext_sb3 = VisnavFeaturesExtractor(space, encoder="paper_cnn", normalize_images=True)
    ext_raw = VisnavFeaturesExtractor(space, encoder="paper_cnn", normalize_images=False)
    ext_raw.load_state_dict(ext_sb3.state_dict())
    assert ext_sb3.features_dim == 264
    rgb = torch.randint(0, 256, (2, 3, 32, 32)).float()
    depth = torch.randint(0, 256, (2, 1, 32, 32)).float()
    state = torch.rand(2, 8)
    # SB3 divided by 255 already vs. raw 0..255 floats: same features either way.
    a = ext_sb3({"rgb": rgb / 255.0, "depth": depth / 255.0, "state": state})
    b = ext_raw({"rgb": rgb, "depth": depth, "state": state})
    torch.testing.assert_close(a, b)


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_sb3_trains_a_few_steps_with_our_encoder(algo):
    from stable_baselines3 import DQN, PPO

    kwargs = dict(
        policy_kwargs=dict(
            features_extractor_class=VisnavFeaturesExtractor,
            features_extractor_kwargs=dict(encoder="res_attn_lite"),
        ),
        seed=0,
        device="cpu",
    )
    env = TinyVisnavEnv()
    if algo == "ppo":
        model = PPO("MultiInputPolicy", env, n_steps=32, batch_size=16, n_epochs=1, **kwargs)
    else:
        model = DQN("MultiInputPolicy", env, learning_starts=16, buffer_size=200, batch_size=16, **kwargs)
    model.set_logger(silent_logger())
    model.learn(total_timesteps=48)
    assert isinstance(
        model.policy.features_extractor if algo == "ppo" else model.q_net.features_extractor,
        VisnavFeaturesExtractor,
    )
    action, _ = model.predict(env.observation_space.sample(), deterministic=True)
    assert env.action_space.contains(int(action))
