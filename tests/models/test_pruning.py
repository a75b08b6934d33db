"""Structured pruning: the residual trunk really shrinks (with the pass-through pruner), fine-tuning."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from gymnasium import spaces

from visnav.models import build_policy, visnav_observation_space
from visnav.models.layers import Bottleneck
from visnav.models.pruning import count_params, example_inputs, finetune_distill, prune_policy


def make_policy(encoder: str = "res_attn_lite", seed: int = 0):
    torch.manual_seed(seed)
    return build_policy(visnav_observation_space(), spaces.Discrete(6), encoder=encoder)


def obs_batch(n: int, seed: int = 1) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "rgb": torch.rand(n, 3, 64, 64, generator=g),
        "depth": torch.rand(n, 1, 64, 64, generator=g),
        "state": torch.randn(n, 8, generator=g),
    }


def trunk_widths(policy) -> set[int]:
    return {m.expand.out_channels for m in policy.encoder.modules() if isinstance(m, Bottleneck)}


@pytest.mark.parametrize("encoder, width", [("res_attn_lite", 64), ("res_attn", 256)])
def test_half_ratio_halves_the_residual_trunk(encoder, width):
    policy = make_policy(encoder)
    assert trunk_widths(policy) == {width}
    report = prune_policy(policy, ratio=0.5)
    assert trunk_widths(policy) == {width // 2}
    assert report.trunk_channels_after == width // 2
    # Channel pruning at 0.5 removes ~3/4 of every conv between two pruned groups; only the
    # 4-channel input, the kept 256-d feature and the 6/1-wide outputs stay.
    assert report.params_after < 0.5 * report.params_before
    assert report.params_after == count_params(policy)
    logits, value = policy(obs_batch(3))
    assert logits.shape == (3, 6) and value.shape == (3,)
    (logits.sum() + value.sum()).backward()
    assert all(p.grad is not None for p in policy.parameters())


def test_without_the_pass_through_pruner_the_trunk_silently_stays_unpruned():
    policy = make_policy("res_attn_lite")
    report = prune_policy(policy, ratio=0.5, pass_through_spatial_attention=False)
    assert trunk_widths(policy) == {64}  # the claimed uniform trunk width, verified
    assert report.params_after > report.params_before * 0.5  # only side branches were pruned


def test_pruned_lite_policy_meets_the_1mb_weight_budget():
    policy = make_policy("res_attn_lite")
    report = prune_policy(policy, ratio=0.5)
    assert report.weight_mb_after <= 1.0
    assert policy.fused_dim == 264 and policy.encoder.dense.out_features == 256  # interface kept


def test_ratio_zero_is_a_no_op():
    policy = make_policy("paper_cnn")
    before = copy.deepcopy(policy.state_dict())
    report = prune_policy(policy, ratio=0.0)
    assert report.params_after == report.params_before
    for k, v in policy.state_dict().items():
        torch.testing.assert_close(v, before[k])


def test_distillation_finetune_recovers_the_teacher():
    teacher = make_policy("res_attn_lite").eval()
    student = copy.deepcopy(teacher)
    prune_policy(student, ratio=0.5)
    data = obs_batch(256)
    held_out = obs_batch(64, seed=7)

    def gap(model):
        with torch.no_grad():
            t_logits, _ = teacher(held_out)
            s_logits, _ = model(held_out)
        return torch.nn.functional.kl_div(
            s_logits.log_softmax(-1), t_logits.log_softmax(-1), log_target=True, reduction="batchmean"
        ).item()

    before = gap(student)
    losses = finetune_distill(student, teacher, data, steps=80, batch_size=32, lr=1e-3)
    assert len(losses) == 80
    assert gap(student) < 0.5 * before, (before, gap(student))


def test_pruned_weights_load_into_a_fresh_policy(tmp_path):
    from safetensors.torch import load_file, save_file

    from visnav.models.pruning import load_pruned_state_dict

    pruned = make_policy("res_attn_lite").eval()
    prune_policy(pruned, ratio=0.5)
    save_file(pruned.state_dict(), tmp_path / "pruned.safetensors")
    fresh = make_policy("res_attn_lite", seed=5).eval()
    load_pruned_state_dict(fresh, load_file(tmp_path / "pruned.safetensors"))
    assert count_params(fresh) == count_params(pruned)
    obs = obs_batch(2)
    with torch.no_grad():
        for a, b in zip(fresh(obs), pruned(obs), strict=True):
            torch.testing.assert_close(a, b)


def test_example_inputs_have_the_observation_spaces_shapes():
    # The exported ONNX graph takes these shapes: a float table stays (5, 5), not its flattened 25.
    space = spaces.Dict({"camera": spaces.Box(0, 255, (16, 16, 3), np.uint8),
                         "vehicles": spaces.Box(-1, 1, (5, 5), np.float32),
                         "speed": spaces.Box(0, 1, (1,), np.float32)})
    policy = build_policy(space, spaces.Discrete(2), encoder="paper_cnn")
    inputs = example_inputs(policy, batch=3)
    assert [tuple(t.shape) for t in inputs] == [(3, 16, 16, 3), (3, 1), (3, 5, 5)]  # layout order: camera, speed, ...
    assert policy(dict(zip(policy.layout.keys, inputs, strict=True)))[0].shape == (3, 2)
