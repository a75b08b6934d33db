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
