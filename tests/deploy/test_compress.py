"""``visnav prune``: structured pruning + distillation of a trained checkpoint (and its DAgger rounds)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from visnav.agents import load_agent
from visnav.algos.torch_base import load_policy
from visnav.cli import main
from visnav.deploy import compress
from visnav.deploy.compress import compress_checkpoint


@pytest.fixture
def checkpoint(straight_checkpoint):
    return straight_checkpoint


def test_rounds_add_states_the_student_visits(checkpoint, tmp_path, monkeypatch):
    drivers = []
    real = compress.visited_states

    def spy(policy, *args, **kwargs):
        drivers.append(policy)
        return real(policy, *args, **kwargs)

    monkeypatch.setattr(compress, "visited_states", spy)
    summary = compress_checkpoint(checkpoint, tmp_path / "small", ratio=0.5, frames=48, steps=5, rounds=3)
    teacher, _ = load_policy(checkpoint)
    assert len(drivers) == 3
    assert sum(p.numel() for p in drivers[0].parameters()) == sum(p.numel() for p in teacher.parameters())
    for student in drivers[1:]:  # later rounds are driven by the pruned student
        assert sum(p.numel() for p in student.parameters()) == summary["params_after"]
    assert summary["distill_rounds"] == 3 and summary["distill_frames"] == 144 and summary["distill_steps"] == 15
    assert summary["params_after"] < 0.5 * summary["params_before"]
    agent = load_agent(summary["checkpoint"])
    obs = {"rgb": np.zeros((3, 32, 32), np.uint8), "depth": np.zeros((1, 32, 32), np.uint8),
           "state": np.zeros(8, np.float32)}
    assert 0 <= agent.act(obs) < 6
    assert torch.isfinite(agent.policy(agent._batch(obs))[1]).all()


def test_cli_prune_writes_a_checkpoint_and_rejects_bad_rounds(checkpoint, tmp_path, capsys):
    capsys.readouterr()
    assert main(["prune", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "p"), "--ratio", "0.3",
                 "--frames", "32", "--steps", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["distill_rounds"] == 1 and summary["weights_mb_after"] < summary["weights_mb_before"]
    assert main(["prune", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "q"), "--rounds", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rounds" in err[0]


def test_half_stores_float16_and_loads_the_same_policy_in_float32(checkpoint, tmp_path):
    from safetensors import safe_open

    full = compress_checkpoint(checkpoint, tmp_path / "f32", ratio=0.2, frames=32, steps=4, seed=1)
    half = compress_checkpoint(checkpoint, tmp_path / "f16", ratio=0.2, frames=32, steps=4, seed=1, half=True)
    with safe_open(half["checkpoint"], "pt") as f:
        dtypes = {f.get_tensor(k).dtype for k in f.keys() if k.startswith("policy/")}
    assert torch.float16 in dtypes and torch.float32 not in dtypes
    assert half["weights_dtype"] == "float16"
    assert half["weights_mb_after"] == pytest.approx(full["weights_mb_after"] / 2)
    a, b = load_agent(full["checkpoint"]), load_agent(half["checkpoint"])
    assert all(p.dtype == torch.float32 for p in b.policy.parameters())
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = {"rgb": rng.integers(0, 256, (3, 32, 32), dtype=np.uint8),
               "depth": rng.integers(0, 256, (1, 32, 32), dtype=np.uint8),
               "state": rng.standard_normal(8).astype(np.float32)}
        logits_a, value_a = a.policy(a._batch(obs))
        logits_b, value_b = b.policy(b._batch(obs))
        torch.testing.assert_close(logits_b, logits_a, atol=2e-2, rtol=1e-2)  # float16 weight rounding only
        torch.testing.assert_close(value_b, value_a, atol=2e-2, rtol=1e-2)
