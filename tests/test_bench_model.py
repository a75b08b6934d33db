"""visnav bench model: the export-format rows."""

from __future__ import annotations

import torch
from gymnasium import spaces

from visnav.bench.model import measure_exports
from visnav.deploy.onnx_export import WEIGHT_FORMATS
from visnav.models import build_policy, visnav_observation_space


def test_measure_exports_gives_every_weight_format_smallest_first(tmp_path):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    policy = build_policy(visnav_observation_space(), spaces.Discrete(6), encoder="paper_cnn")
    rows = measure_exports(policy, tmp_path, runs=20, warmup=2)
    assert [r["weights"] for r in rows] == list(WEIGHT_FORMATS) == ["int8", "fp16", "fp32"]
    sizes = [r["onnx_file_mb"] for r in rows]
    # 292,919 parameters: ~1.17 MB as float32, half that as float16, ~a quarter as int8
    assert 1.1 < sizes[2] < 1.25 and 0.5 < sizes[1] / sizes[2] < 0.52 and sizes[0] / sizes[2] < 0.3
    for r in rows:
        assert (tmp_path / f"exported_{r['weights']}.onnx").stat().st_size == round(r["onnx_file_mb"] * 1e6)
        assert 0 < r["ort"]["median_ms"] <= r["ort"]["p95_ms"] < 50
