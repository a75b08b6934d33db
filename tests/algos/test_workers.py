"""Rollout workers (``visnav train --workers N``): V-trace, the split of the envs, a synchronous run that is
reproducible for a seed, an asynchronous one, a worker killed mid-run, resume, and nothing left behind."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from tests.ray_helpers import wait_gone
from visnav.algos.checkpoint import latest_checkpoint, load_checkpoint
from visnav.algos.improved_reinforce import advantages, env_shares, vtrace
from visnav.config import ConfigError
from visnav.train import train

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs ray")
# a small, fast run: 8 straight-road instances at 32x32, no evaluation episodes worth waiting for
SMALL = {"env_id": "VisNav-Straight-v0", "env_kwargs": {"width": 32, "height": 32}, "num_envs": 8, "n_steps": 5,
         "eval_every": 0, "eval_episodes": 1, "checkpoint_every": 0, "progress": False, "learning_rate": 3e-4}


def window(seed: int, t: int = 6, n: int = 3):
    g = torch.Generator().manual_seed(seed)
    rewards, values = torch.randn(t, n, generator=g), torch.randn(t, n, generator=g)
    dones = (torch.rand(t, n, generator=g) < 0.2).float()
    return rewards, values, dones, torch.randn(n, generator=g)


@given(seed=st.integers(0, 10_000), lam=st.sampled_from([0.0, 0.5, 0.95, 1.0]))
def test_vtrace_on_policy_is_the_lambda_return(seed, lam):
    rewards, values, dones, last = window(seed)
    targets, adv = vtrace(rewards, values, dones, last, torch.zeros_like(rewards), 0.99, lam)
    torch.testing.assert_close(targets - values, advantages(rewards, values, dones, last, 0.99, lam))
    if lam == 1.0:  # the policy-gradient advantage is the n-step TD error too
        torch.testing.assert_close(adv, advantages(rewards, values, dones, last, 0.99, 1.0))


@given(seed=st.integers(0, 10_000))
def test_vtrace_truncates_the_importance_weights(seed):
    rewards, values, dones, last = window(seed)
    on_policy = vtrace(rewards, values, dones, last, torch.zeros_like(rewards), 0.99, 1.0)
    # weights above 1 are clipped to 1: the same targets as on-policy
    for got, want in zip(vtrace(rewards, values, dones, last, torch.full_like(rewards, 3.0), 0.99, 1.0), on_policy,
                         strict=True):
        torch.testing.assert_close(got, want)
    # an action the trained policy would never take teaches nothing: targets V, advantage 0
    targets, adv = vtrace(rewards, values, dones, last, torch.full_like(rewards, -60.0), 0.99, 1.0)
    torch.testing.assert_close(targets, values)
    torch.testing.assert_close(adv, torch.zeros_like(adv))


@given(num_envs=st.integers(1, 64), workers=st.integers(1, 64))
def test_env_shares_split_every_instance_once(num_envs, workers):
    if workers > num_envs:
        return
    shares = env_shares(num_envs, workers)
    assert sum(shares) == num_envs and len(shares) == workers and max(shares) - min(shares) <= 1


@pytest.mark.parametrize(("overrides", "named"), [({"workers": 9}, "workers"), ({"workers": -1}, "workers"),
                                                  ({"workers": 2, "worker_mode": "hogwild"}, "worker_mode")])
def test_bad_worker_options_are_named(tmp_path, overrides, named):
    with pytest.raises(ConfigError, match=named):
        train("improved-reinforce", tmp_path / "run", **{**SMALL, "total_steps": 80, **overrides})
    assert not (tmp_path / "run").exists()


def policy_hash(run: Path) -> str:
    tensors, _ = load_checkpoint(latest_checkpoint(run / "checkpoints"))
    return hashlib.sha256(b"".join(tensors[k].numpy().tobytes() for k in sorted(tensors)
                                   if k.startswith("policy"))).hexdigest()


def metric(run: Path, name: str) -> list[float]:
    import csv

    with (run / "metrics.csv").open() as fh:
        return [float(r["value"]) for r in csv.DictReader(fh) if r["name"] == name]


@needs_ray
@pytest.mark.xdist_group("ray")
def test_sync_workers_reproduce_a_seed_and_resume(tmp_path, short_tmp, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp))
    runs = [tmp_path / name for name in ("a", "b")]
    for run in runs:
        result = train("improved-reinforce", run, **SMALL, total_steps=800, workers=2, log_every=400)
        assert result["step"] == 800
    assert policy_hash(runs[0]) == policy_hash(runs[1])
    assert metric(runs[0], "charts/worker_restarts") == [0.0, 0.0]
    # one worker holds different streams than two: the seed fixes the run for a worker count
    other = train("improved-reinforce", tmp_path / "c", **SMALL, total_steps=800, workers=1)
    assert other["step"] == 800 and policy_hash(tmp_path / "c") != policy_hash(runs[0])
    # --resume with workers as without: two resumes from one checkpoint give the same weights
    for run in runs:
        result = train("improved-reinforce", run, resume=True, total_steps=1200)
        assert result["step"] == 1200 and result["resumed_from"] == 800
    assert policy_hash(runs[0]) == policy_hash(runs[1])
    assert not list(short_tmp.glob("visnav-ray-*"))


@needs_ray
@pytest.mark.xdist_group("ray")
def test_async_workers_train_on_stale_rollouts_with_vtrace(tmp_path, short_tmp, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp))
    run = tmp_path / "run"
    result = train("improved-reinforce", run, **SMALL, total_steps=1200, workers=2, worker_mode="async",
                   log_every=40)
    assert result["step"] == 1200  # 30 rollouts of one worker's share (4 envs x 5 steps)
    lag, weight = metric(run, "charts/policy_lag"), metric(run, "charts/importance_weight")
    assert lag and max(lag) >= 1, "no rollout was ever stale: the workers waited for the learner"
    assert all(0.0 < w <= 1.0 for w in weight)
    assert not list(short_tmp.glob("visnav-ray-*"))


def descendants(pid: int, prefix: str = "") -> list:
    """The processes below ``pid`` (Ray's daemons and, below the raylet, its workers) whose command line starts
    with ``prefix``."""
    import psutil

    found = []
    for child in psutil.Process(pid).children(recursive=True):
        try:
            if " ".join(child.cmdline()).startswith(prefix):
                found.append(child)
        except psutil.Error:
            continue
    return found


def alive(procs: list) -> list[str]:
    """Those of ``procs`` still running after up to 20 s (Ray ends its processes asynchronously)."""
    import psutil

    deadline = time.monotonic() + 20
    while True:
        left = []
        for p in procs:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    left.append(f"{p.pid} {p.name()}")
            except psutil.Error:
                continue
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.2)


def start_training(run: Path, short_tmp: Path, home: Path, steps: int) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(short_tmp), "HOME": str(home)}
    cmd = [sys.executable, "-m", "visnav.cli", "train", "--algo", "improved-reinforce", "--out", str(run),
           "--steps", str(steps), "--workers", "2", "--no-progress", "--json", "--set", "log_every=400"]
    cmd += [a for k, v in SMALL.items() if k != "progress" for a in ("--set", f"{k}={json.dumps(v)}")]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_workers(proc: subprocess.Popen, run: Path) -> list:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not metric_ready(run) and proc.poll() is None:
        time.sleep(0.5)  # the workers are up and have sent gradients
    return descendants(proc.pid)


@needs_ray
@pytest.mark.xdist_group("ray")
def test_a_killed_worker_is_replaced_and_the_run_completes(tmp_path, short_tmp):
    run = tmp_path / "run"
    proc = start_training(run, short_tmp, tmp_path / "home", 6000)
    try:
        everything = wait_for_workers(proc, run)
        workers = [p.pid for p in everything if " ".join(p.cmdline()).startswith("ray::_Host")]
        assert len(workers) == 2, f"expected 2 rollout workers, found {workers}"
        os.kill(workers[0], signal.SIGKILL)  # as the kernel's OOM killer would
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    assert json.loads(out.strip().splitlines()[-1])["step"] == 6000
    assert "rollout worker" in err and "replaced" in err
    assert metric(run, "charts/worker_restarts")[-1] == 1.0
    steps = [int(s) for s in metric_steps(run, "charts/SPS")]
    assert steps == sorted(set(steps)) and steps[-1] == 6000  # every step counted once
    assert not alive(everything), "Ray processes left after the run"
    assert not wait_gone(short_tmp) and not list(short_tmp.glob("visnav-ray-*"))


@needs_ray
@pytest.mark.xdist_group("ray")
def test_ctrl_c_of_a_run_with_workers_leaves_nothing_behind(tmp_path, short_tmp):
    run, home = tmp_path / "run", tmp_path / "home"
    proc = start_training(run, short_tmp, home, 1_000_000)
    try:
        everything = wait_for_workers(proc, run)
        assert any(" ".join(p.cmdline()).startswith("ray::_Host") for p in everything), "no workers to stop"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert not alive(everything), "Ray processes left after Ctrl-C"
    assert not list(short_tmp.glob("visnav-ray-*")) and not (home / ".ray").exists()


@needs_ray
@pytest.mark.xdist_group("ray")
def test_more_workers_than_cpus_is_refused(tmp_path, short_tmp, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(short_tmp))
    too_many = (os.cpu_count() or 1) + 1
    with pytest.raises(ConfigError, match=f"{too_many} workers need {too_many} CPUs"):
        train("improved-reinforce", tmp_path / "run", **{**SMALL, "num_envs": too_many}, total_steps=80,
              workers=too_many)


def metric_ready(run: Path) -> bool:
    path = run / "metrics.csv"
    return path.exists() and "charts/SPS" in path.read_text()


def metric_steps(run: Path, name: str) -> list[float]:
    import csv

    with (run / "metrics.csv").open() as fh:
        return [float(r["step"]) for r in csv.DictReader(fh) if r["name"] == name]


def test_without_workers_ray_is_not_imported(tmp_path):
    code = ("import sys; from visnav.train import train; "
            f"train('improved-reinforce', {str(tmp_path / 'run')!r}, env_id='VisNav-Straight-v0', total_steps=80, "
            "num_envs=8, eval_every=0, eval_episodes=1, progress=False, env_kwargs={'width': 32, 'height': 32}); "
            "assert 'ray' not in sys.modules, 'ray imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def test_workers_of_another_algorithm_are_refused_in_one_line(tmp_path):
    done = subprocess.run([sys.executable, "-m", "visnav.cli", "train", "--algo", "ppo", "--out",
                           str(tmp_path / "run"), "--workers", "2", "--steps", "64"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "workers" in done.stderr
