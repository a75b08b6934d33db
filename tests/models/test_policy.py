"""Actor-critic: fusion widths, initialisation, bounded value, generality over spaces."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn as nn
from gymnasium import spaces

from visnav.models import build_policy, visnav_observation_space


def random_obs(space: spaces.Space, batch: int = 2):
    if isinstance(space, spaces.Dict):
        return {k: random_obs(s, batch) for k, s in space.spaces.items()}
    if space.dtype == np.uint8:
        return torch.randint(0, 256, (batch, *space.shape), dtype=torch.uint8)
    return torch.rand(batch, *space.shape)


def linear_shapes(seq: nn.Sequential) -> list[tuple[int, int]]:
    return [(m.in_features, m.out_features) for m in seq if isinstance(m, nn.Linear)]


def test_visnav_policy_fuses_264_and_has_the_paper_heads():
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn")
    assert policy.fused_dim == 264
    assert linear_shapes(policy.actor) == [(264, 256), (256, 128), (128, 6)]
    assert linear_shapes(policy.critic)[0][0] == 264 and linear_shapes(policy.critic)[-1][1] == 1
    logits, value = policy(random_obs(visnav_observation_space()))
    assert logits.shape == (2, 6) and value.shape == (2,)


def test_initialisation_he_actor_xavier_critic_bias_point_one():
    torch.manual_seed(0)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn")
    actor0, critic0 = policy.actor[0], policy.critic[0]
    he_std = math.sqrt(2.0 / actor0.in_features)
    xavier_std = math.sqrt(2.0 / (critic0.in_features + critic0.out_features))
    assert abs(actor0.weight.std().item() / he_std - 1) < 0.05
    assert abs(critic0.weight.std().item() / xavier_std - 1) < 0.05
    for head in (policy.actor, policy.critic):
        for m in head:
            if isinstance(m, nn.Linear):
                torch.testing.assert_close(m.bias, torch.full_like(m.bias, 0.1))


def test_bounded_critic_stays_in_range():
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), "paper_cnn", value_bounds=(0.0, 100.0))
    with torch.no_grad():
        policy.critic[-1].bias.fill_(1e4)  # push the raw output far out
        _, value = policy(random_obs(visnav_observation_space()))
    assert torch.all(value <= 100.0) and torch.all(value >= 0.0) and value.min() > 99.0


def test_uint8_observations_are_scaled_inside_the_policy():
    raw = visnav_observation_space(preprocessed=False)
    pre = visnav_observation_space(preprocessed=True)
    torch.manual_seed(0)
    p_raw = build_policy(raw, spaces.Discrete(6), "paper_cnn")
    p_pre = build_policy(pre, spaces.Discrete(6), "paper_cnn")
    p_pre.load_state_dict(p_raw.state_dict())
    obs = random_obs(raw)
    scaled = {k: (v.float() / 255.0 if v.dtype == torch.uint8 else v) for k, v in obs.items()}
    torch.testing.assert_close(p_raw(obs)[0], p_pre(scaled)[0])


@pytest.mark.parametrize(
    "space",
    [
        spaces.Box(0, 255, (48, 48, 3), np.uint8),  # channel-last image (users' envs)
        spaces.Box(0.0, 1.0, (2, 32, 40), np.float32),  # channel-first image
        spaces.Box(-1.0, 1.0, (17,), np.float32),  # vector
        spaces.Dict({"cam": spaces.Box(0, 255, (3, 32, 32), np.uint8), "imu": spaces.Box(-1, 1, (5,), np.float32)}),
        spaces.Dict({"a": spaces.Box(-1, 1, (3,), np.float32), "b": spaces.Box(-1, 1, (2, 2), np.float32)}),
    ],
)
def test_generic_observation_spaces(space):
    policy = build_policy(space, spaces.Discrete(4), encoder="res_attn_lite")
    logits, value = policy(random_obs(space, 3))
    assert logits.shape == (3, 4) and value.shape == (3,)
    (logits.sum() + value.sum()).backward()


def test_box_action_space_gives_one_output_per_dimension():
    policy = build_policy(visnav_observation_space(), spaces.Box(-1, 1, (2,), np.float32), "paper_cnn")
    assert policy(random_obs(visnav_observation_space()))[0].shape == (2, 2)


def test_extra_keys_flow_and_history_are_used():
    space = visnav_observation_space()
    space = spaces.Dict(
        {
            **space.spaces,
            "flow": spaces.Box(-10, 10, (36,), np.float32),
            "rgb_history": spaces.Box(0, 1, (9, 64, 64), np.float32),
        }
    )
    policy = build_policy(space, spaces.Discrete(6), "paper_cnn")
    assert policy.fused_dim == 256 + 8 + 36
    assert policy.encoder.conv1.in_channels == 3 + 1 + 9


def test_act_greedy_and_sampled():
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), "paper_cnn")
    obs = random_obs(visnav_observation_space(), 5)
    greedy = policy.act(obs)
    logits, _ = policy(obs)
    torch.testing.assert_close(greedy, logits.argmax(-1))
    assert policy.act(obs, deterministic=False).shape == (5,)
