"""Actor-critic: fusion widths, initialisation, bounded value, generality over spaces (image or vector)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn as nn
from gymnasium import spaces

from visnav.config import ConfigError
from visnav.models import build_policy, visnav_observation_space
from visnav.models.mlp import MLPEncoder
from visnav.models.obs_layout import ObservationLayout, is_image_box
from visnav.models.paper_cnn import PaperCNN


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


@pytest.mark.parametrize(
    ("space", "image_shape", "vector_dim"),
    [
        (spaces.Box(0, 255, (16, 16, 3), np.uint8), (3, 16, 16), 0),  # RGB, channels last
        (spaces.Box(0, 255, (3, 16, 16), np.uint8), (3, 16, 16), 0),  # RGB, channels first
        (spaces.Box(0, 255, (64, 64), np.uint8), (1, 64, 64), 0),  # grey image without a channel axis
        (spaces.Box(0.0, 1.0, (1, 16, 16), np.float32), (1, 16, 16), 0),  # float image
        (spaces.Box(-1.0, 1.0, (5, 5), np.float32), None, 25),  # 5 vehicles x 5 features (driving envs)
        (spaces.Box(0.0, 1.0, (64, 64), np.float32), None, 4096),  # any float 2-D Box is a table
        (spaces.Box(0, 255, (7, 7, 3), np.uint8), None, 147),  # a grid world's symbolic 7x7 view
        (spaces.Box(-1.0, 1.0, (4, 5, 5), np.float32), None, 100),  # stacked tables
        (spaces.Box(-1.0, 1.0, (2, 3, 4, 5), np.float32), None, 120),  # higher rank: flattened
        (spaces.Box(-1.0, 1.0, (17,), np.float32), None, 17),
    ],
)
def test_image_or_vector_as_the_field_decides(space, image_shape, vector_dim):
    layout = ObservationLayout.from_space(space)
    assert (layout.image_shape, layout.vector_dim) == (image_shape, vector_dim)
    assert is_image_box(space) == (image_shape is not None)
    policy = build_policy(space, spaces.Discrete(3), encoder="paper_cnn")
    assert isinstance(policy.encoder, PaperCNN if image_shape else MLPEncoder)
    logits, value = policy(random_obs(space, 2))
    assert logits.shape == (2, 3) and value.shape == (2,)


def test_dict_of_every_kind_splits_by_entry():
    space = spaces.Dict({"camera": spaces.Box(0, 255, (16, 16, 3), np.uint8),
                         "vehicles": spaces.Box(-1, 1, (5, 5), np.float32),
                         "speed": spaces.Box(0, 1, (1,), np.float32)})
    layout = ObservationLayout.from_space(space)
    assert [e.key for e in layout.images] == ["camera"] and layout.images[0].channels_last
    assert layout.vector_keys == ("speed", "vehicles") and layout.vector_dim == 26
    policy = build_policy(space, spaces.Discrete(2), encoder="paper_cnn")
    assert policy.fused_dim == 256 + 26


def test_image_keys_override_the_rule():
    table = spaces.Box(-1.0, 1.0, (12, 12), np.float32)
    forced = build_policy(table, spaces.Discrete(2), encoder="paper_cnn", image_keys=["obs"])
    assert forced.layout.image_shape == (1, 12, 12) and isinstance(forced.encoder, PaperCNN)
    image = spaces.Box(0, 255, (3, 16, 16), np.uint8)
    flat = build_policy(image, spaces.Discrete(2), encoder="paper_cnn", image_keys=[])
    assert flat.layout.image_shape is None and flat.layout.vector_dim == 768 and isinstance(flat.encoder, MLPEncoder)
    space = spaces.Dict({"a": image, "b": spaces.Box(-1, 1, (3,), np.float32)})
    with pytest.raises(ConfigError, match=r"^image_keys: 'cam' is not an observation key \(keys: a, b\)$"):
        ObservationLayout.from_space(space, image_keys=["cam"])
    with pytest.raises(ConfigError, match=r"^image_keys: 'b' has shape \(3,\); an image has 2 or 3 axes$"):
        ObservationLayout.from_space(space, image_keys=["a", "b"])


@pytest.mark.parametrize(
    ("shape", "encoder", "smallest", "image_keys"),
    [((3, 9, 9), "paper_cnn", 11, None),  # an image by the rule, too small for the paper's CNN
     ((3, 7, 7), "transformer", 8, ["cam"])],  # a vector by the rule, forced to be an image
)
def test_too_small_image_is_a_config_error_naming_the_size(shape, encoder, smallest, image_keys):
    space = spaces.Dict({"cam": spaces.Box(0, 255, shape, np.uint8), "v": spaces.Box(-1, 1, (2,), np.float32)})
    h, w = shape[1:]
    with pytest.raises(ConfigError, match=rf"^encoder: the image 'cam' is {h}×{w} pixels, too small for '{encoder}', "
                                          rf"which takes {smallest}×{smallest} or more; .*image_keys: \[\]"):
        build_policy(space, spaces.Discrete(2), encoder=encoder, image_keys=image_keys)
    big = spaces.Box(0, 255, (3, smallest, smallest), np.uint8)
    assert build_policy(big, spaces.Discrete(2), encoder=encoder).layout.image_shape == (3, smallest, smallest)


def test_problems_name_missing_keys_and_wrong_shapes():
    layout = ObservationLayout.from_space(visnav_observation_space(32, 32))
    good = {k: np.zeros(s.shape) for k, s in visnav_observation_space(32, 32).spaces.items()}
    assert layout.problems(good) == [] and layout.problems({**good, "extra": 1}) == []
    assert layout.problems({k: v[None].repeat(4, 0) for k, v in good.items()}, batched=True) == []
    wrong = {"rgb": np.zeros((3, 64, 64))}
    assert layout.problems(wrong) == ["missing keys 'depth', 'state'",
                                      "'rgb' has shape (3, 64, 64) instead of (3, 32, 32)"]
