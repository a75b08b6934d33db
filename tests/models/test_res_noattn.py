"""``res_noattn``: the residual encoder without attention units (the ablation's "+ResBlock")."""

from __future__ import annotations

import torch

from visnav.models import available_encoders, build_encoder
from visnav.models.layers import AttentionUnit, Bottleneck


def test_res_noattn_is_res_attn_lite_without_attention():
    assert "res_noattn" in available_encoders()
    plain = build_encoder("res_noattn", (4, 32, 32))
    lite = build_encoder("res_attn_lite", (4, 32, 32))
    assert not any(isinstance(m, AttentionUnit) for m in plain.modules())
    assert any(isinstance(m, AttentionUnit) for m in lite.modules())
    blocks = [m for m in plain.modules() if isinstance(m, Bottleneck)]
    assert len(blocks) == len([m for m in lite.modules() if isinstance(m, Bottleneck)]) == 6
    # same stem and ResBlocks: every parameter shape of res_noattn occurs in res_attn_lite
    lite_shapes = {n: p.shape for n, p in lite.named_parameters()}
    plain_params = dict(plain.named_parameters())
    assert sum(p.numel() for p in plain_params.values()) < sum(p.numel() for p in lite.parameters())
    assert all(n.startswith("trunk") or lite_shapes[n] == p.shape for n, p in plain_params.items())
    out = plain(torch.rand(2, 4, 32, 32))
    assert out.shape == (2, 256) and torch.isfinite(out).all()
