"""Checkpoints: round trip, atomic writes, clear errors; runs killed mid-way resume at the saved step."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from tests.algos.conftest import cli, metric
from visnav.algos import checkpoint as ck
from visnav.algos.checkpoint import CheckpointError, list_checkpoints, load_checkpoint, save_checkpoint
from visnav.train import train

CARTPOLE = dict(env_id="CartPole-v1", num_envs=4, eval_episodes=2, eval_every=0, progress=False, torch_threads=1,
                learning_rate=1e-3)


def test_round_trip_optimizer_and_rng(tmp_path):
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    net(torch.randn(4, 3)).sum().backward()
    opt.step()
    gen = np.random.default_rng(5)
    opt_t, opt_m = ck.optimizer_state("optimizer", opt.state_dict())
    rng_t, rng_m = ck.rng_state(gen)
    save_checkpoint(tmp_path, 10, {**ck.module_tensors("net", net.state_dict()), **opt_t, **rng_t},
                    {"optimizer": opt_m, "rng": rng_m})
    expected_draw, expected_torch = gen.random(), torch.rand(1)
    gen.random(), torch.rand(1)  # move both RNGs on
    tensors, meta = load_checkpoint(tmp_path)
    assert meta["step"] == 10
    net2 = torch.nn.Linear(3, 2)
    net2.load_state_dict(ck.module_state("net", tensors))
    assert torch.equal(net2.weight, net.weight)
    opt2 = torch.optim.Adam(net2.parameters(), lr=1e-3)
    opt2.load_state_dict(ck.optimizer_from("optimizer", tensors, meta["optimizer"]))
    assert torch.equal(opt2.state_dict()["state"][0]["exp_avg"], opt.state_dict()["state"][0]["exp_avg"])
    ck.restore_rng(tensors, meta["rng"], gen)
    assert gen.random() == expected_draw and torch.equal(torch.rand(1), expected_torch)


def test_keeps_newest_and_interrupted_write_leaves_no_checkpoint(tmp_path, monkeypatch):
    for step in (1, 2, 3, 4):
        save_checkpoint(tmp_path, step, {"w": torch.ones(2) * step}, {}, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["step_000000003.json", "step_000000004.json"]
    real_replace = os.replace

    def crash_on_json(src, dst):
        if str(dst).endswith(".json"):
            raise KeyboardInterrupt  # killed between the tensor file and its sidecar
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_json)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, 5, {"w": torch.zeros(2)}, {}, keep=2)
    monkeypatch.setattr(os, "replace", real_replace)
    assert list_checkpoints(tmp_path)[-1].name == "step_000000004.json"  # step 5 never became a checkpoint
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert torch.equal(load_checkpoint(tmp_path)[0]["w"], torch.full((2,), 4.0))


def test_truncated_or_corrupt_checkpoint_raises_one_line(tmp_path):
    path = save_checkpoint(tmp_path, 7, {"w": torch.arange(1000.0)}, {})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated") as info:
        load_checkpoint(tmp_path)
    assert "\n" not in str(info.value)
    path.write_bytes(data[:-4] + b"\x00\x00\x00\x00")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path)
    path.with_suffix(".json").write_text('{"format": "visnav-chec')
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(path.with_suffix(".json"))


def test_resume_restores_optimizer_and_continues_at_saved_step(tmp_path):
    out = tmp_path / "run"
    train("improved-reinforce", out, total_steps=2_000, checkpoint_every=1_000, **CARTPOLE)
    result = train("improved-reinforce", out, resume=True, total_steps=4_000)
    assert result["resumed_from"] == 2_000 and result["step"] == 4_000
    tensors, meta = load_checkpoint(out)
    # Adam's step count covers both segments: one update per n_steps × num_envs = 20 env steps.
    assert float(tensors["optimizer/0/step"]) == 4_000 / 20
    steps = [s for s, _ in metric(out, "charts/SPS")]
    assert steps == sorted(steps) and steps[-1] == 4_000


def test_killed_run_resumes_at_saved_step_via_cli(tmp_path):
    out = tmp_path / "killed"
    args = ["train", "--algo", "improved-reinforce", "--env", "CartPole-v1", "--steps", "400000", "--out", str(out),
            "--no-progress", "--set", "checkpoint_every=2000", "--set", "eval_every=0", "--set", "torch_threads=1",
            "--set", "keep_checkpoints=100"]
    proc = subprocess.Popen([sys.executable, "-m", "visnav.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while len(list_checkpoints(out / "checkpoints")) < 3 and time.time() < deadline:
            time.sleep(0.2)
        assert len(list_checkpoints(out / "checkpoints")) >= 3
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    for sidecar in list_checkpoints(out / "checkpoints"):  # every checkpoint that exists is complete
        load_checkpoint(sidecar)
    saved = json.loads(list_checkpoints(out / "checkpoints")[-1].read_text())["step"]
    res = cli(*args[:6], str(saved + 1000), *args[7:], "--resume", "--json")
    assert res.returncode == 0, res.stderr
    result = json.loads(res.stdout.strip().splitlines()[-1])
    assert result["resumed_from"] == saved and saved + 1000 <= result["step"] < saved + 1000 + 80  # one update


def test_truncated_checkpoint_gives_one_line_cli_error(tmp_path):
    out = tmp_path / "run"
    train("improved-reinforce", out, total_steps=400, **CARTPOLE)
    blob = list((out / "checkpoints").glob("*.safetensors"))[-1]
    blob.write_bytes(blob.read_bytes()[:100])
    res = cli("train", "--algo", "improved-reinforce", "--out", str(out), "--resume", "--steps", "800")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "truncated" in lines[0], res.stderr


def test_existing_run_without_resume_is_refused(tmp_path):
    out = tmp_path / "run"
    train("improved-reinforce", out, total_steps=200, **CARTPOLE)
    res = cli("train", "--algo", "improved-reinforce", "--env", "CartPole-v1", "--out", str(out), "--steps", "200")
    assert res.returncode == 2 and "--resume" in res.stderr


def test_training_wall_clock_leaves_out_every_evaluation(tmp_path):
    from visnav.algos.config import CommonConfig
    from visnav.algos.run import Run

    run = Run("improved-reinforce", CommonConfig(env_id="VisNav-Straight-v0", progress=False), tmp_path / "run")

    class SlowEvaluator:
        def __call__(self, act):
            time.sleep(0.4)
            return {"success_rate": 1.0}

        def close(self):
            pass

    run._evaluator = SlowEvaluator()
    first = run.evaluate(100, act=None)["train_wall_s"]
    time.sleep(0.1)  # "training" between the evaluations
    second = run.evaluate(200, act=None)["train_wall_s"]
    assert first < 0.3  # not the 0.4 s of its own evaluation
    assert 0.09 < second - first < 0.3  # only the 0.1 s between them, neither evaluation
    run.close()
