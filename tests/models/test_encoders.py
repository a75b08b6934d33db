"""Encoder shapes (paper_cnn layer by layer), structure, and gradient flow."""

from __future__ import annotations

import pytest
import torch
import torch.nn as nn

from visnav.models import available_encoders, build_encoder
from visnav.models.layers import AttentionUnit, Bottleneck, SeparableConv2d, SpatialAttention
from visnav.models.paper_cnn import PaperCNN

IMAGE_ENCODERS = ["paper_cnn", "res_attn", "res_attn_lite", "transformer"]
RESOLUTIONS = [(64, 64), (128, 128), (120, 160)]


def test_registry_lists_the_paper_encoders():
    assert set(IMAGE_ENCODERS) | {"mlp"} <= set(available_encoders())
    with pytest.raises(KeyError, match="unknown encoder"):
        build_encoder("resnet9000", (4, 64, 64))


@pytest.mark.parametrize("name", IMAGE_ENCODERS)
@pytest.mark.parametrize("hw", RESOLUTIONS)
def test_every_encoder_gives_a_256d_feature(name, hw):
    enc = build_encoder(name, (4, *hw))
    out = enc(torch.rand(2, 4, *hw))
    assert out.shape == (2, 256) and enc.feature_dim == 256
    assert torch.isfinite(out).all()


def test_paper_cnn_layer_by_layer_at_64():
    enc = build_encoder("paper_cnn", (4, 64, 64))
    assert isinstance(enc, PaperCNN)
    specs = [(enc.conv1, 4, 16, 5), (enc.conv2, 16, 32, 3), (enc.conv3, 32, 64, 3)]
    for conv, cin, cout, k in specs:
        assert (conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride) == (
            cin,
            cout,
            (k, k),
            (2, 2),
        )
    assert enc.pool1.kernel_size == 2 and enc.pool2.kernel_size == 2
    assert sum(isinstance(m, nn.MaxPool2d) for m in enc.modules()) == 2
    x = torch.rand(1, 4, 64, 64)
    shapes = []
    for layer in enc.features:
        x = layer(x)
        if not isinstance(layer, nn.ReLU):
            shapes.append(tuple(x.shape[1:]))
    assert shapes == [(16, 32, 32), (16, 16, 16), (32, 8, 8), (32, 4, 4), (64, 2, 2)]
    assert (enc.dense.in_features, enc.dense.out_features) == (256, 256)


@pytest.mark.parametrize("hw, flat", [((128, 128), 64 * 4 * 4), ((120, 160), 64 * 4 * 5)])
def test_paper_cnn_dense_input_at_other_resolutions(hw, flat):
    assert build_encoder("paper_cnn", (4, *hw)).dense.in_features == flat


def test_res_attn_follows_the_paper_block_structure():
    enc = build_encoder("res_attn", (4, 64, 64))
    blocks = [m for m in enc.trunk]
    # groups of three ResBlocks, each group followed by an attention unit
    kinds = ["R" if isinstance(m, Bottleneck) else "A" if isinstance(m, AttentionUnit) else "?" for m in blocks]
    assert "".join(kinds) == "RRRA" * enc.config.groups
    block = blocks[0]
    assert (block.reduce.kernel_size, block.reduce.in_channels, block.reduce.out_channels) == (
        (1, 1),
        256,
        64,
    )
    assert (block.spatial.kernel_size, block.spatial.out_channels) == ((3, 3), 64)
    assert (block.expand.kernel_size, block.expand.out_channels) == ((1, 1), 256)
    unit = blocks[3]
    assert isinstance(unit.spatial_attention, SpatialAttention)
    assert unit.branch_channel.point.kernel_size == (1, 1) and unit.branch_channel.context.kernel_size == (
        3,
        3,
    )
    assert not any(isinstance(m, SeparableConv2d) for m in enc.modules())


def test_res_attn_identity_shortcut():
    block = Bottleneck(8, 4)
    nn.init.zeros_(block.expand.weight)
    nn.init.zeros_(block.expand.bias)
    x = torch.rand(1, 8, 5, 5)  # non-negative, so ReLU(x + 0) == x
    torch.testing.assert_close(block(x), x)


def test_lite_is_separable_and_much_smaller():
    lite = build_encoder("res_attn_lite", (4, 64, 64))
    full = build_encoder("res_attn", (4, 64, 64))
    assert any(isinstance(m, SeparableConv2d) for m in lite.modules())
    lite_params = sum(p.numel() for p in lite.parameters())
    full_params = sum(p.numel() for p in full.parameters())
    assert lite_params * 10 < full_params


@pytest.mark.parametrize("name", IMAGE_ENCODERS)
def test_no_batchnorm_anywhere(name):
    enc = build_encoder(name, (4, 64, 64))
    assert not any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in enc.modules())


@pytest.mark.parametrize("name", IMAGE_ENCODERS)
def test_gradients_reach_every_parameter(name):
    torch.manual_seed(0)
    enc = build_encoder(name, (4, 64, 64))
    enc(torch.rand(4, 4, 64, 64)).square().sum().backward()
    missing = [n for n, p in enc.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert not missing, missing


def test_batch_size_one_matches_batched():
    enc = build_encoder("res_attn_lite", (4, 64, 64)).eval()
    x = torch.rand(3, 4, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(enc(x)[1:2], enc(x[1:2]), atol=1e-5, rtol=1e-4)
