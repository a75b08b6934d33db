"""The ablation's halves of ``res_attn_lite``: ``res_noattn`` ("+ResBlock") and ``res_attnonly`` ("+attention")."""

from __future__ import annotations

import torch

from visnav.models import available_encoders, build_encoder
from visnav.models.layers import AttentionUnit, Bottleneck


def _parts(encoder: torch.nn.Module) -> tuple[int, int]:
    modules = list(encoder.modules())
    return (sum(isinstance(m, Bottleneck) for m in modules), sum(isinstance(m, AttentionUnit) for m in modules))


def _shares_stem_and_head(half: torch.nn.Module, lite: torch.nn.Module) -> bool:
    lite_shapes = {n: p.shape for n, p in lite.named_parameters()}
    return all(n.startswith("trunk") or lite_shapes[n] == p.shape for n, p in half.named_parameters())


def test_res_noattn_is_res_attn_lite_without_attention():
    assert "res_noattn" in available_encoders()
    plain = build_encoder("res_noattn", (4, 32, 32))
    lite = build_encoder("res_attn_lite", (4, 32, 32))
    assert _parts(lite) == (6, 2)
    assert _parts(plain) == (6, 0)
    assert sum(p.numel() for p in plain.parameters()) < sum(p.numel() for p in lite.parameters())
    assert _shares_stem_and_head(plain, lite)
    out = plain(torch.rand(2, 4, 32, 32))
    assert out.shape == (2, 256) and torch.isfinite(out).all()


def test_res_attnonly_is_res_attn_lite_without_resblocks():
    assert "res_attnonly" in available_encoders()
    attn = build_encoder("res_attnonly", (4, 32, 32))
    lite = build_encoder("res_attn_lite", (4, 32, 32))
    assert _parts(attn) == (0, 2)
    assert _shares_stem_and_head(attn, lite)
    # the full model's parameters are exactly the two halves' trunks on one shared stem and head
    count = lambda m, trunk: sum(p.numel() for n, p in m.named_parameters() if n.startswith("trunk") == trunk)  # noqa: E731
    plain = build_encoder("res_noattn", (4, 32, 32))
    assert count(attn, True) + count(plain, True) == count(lite, True)
    assert count(attn, False) == count(lite, False)
    x = torch.rand(2, 4, 32, 32)
    out = attn(x)
    assert out.shape == (2, 256) and torch.isfinite(out).all()
    # the attention gates depend on the input: two different images give different features
    assert not torch.allclose(out[0], out[1])
