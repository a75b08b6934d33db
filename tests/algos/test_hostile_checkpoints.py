"""Hostile and half-valid run folders (issue #28): loading runs no code, every bad file is a one-line error,
a failed run or resume leaves the folder as it was, ``metrics.csv`` has one row per metric and step."""

from __future__ import annotations

import collections
import csv
import json
import shutil
import sys

import pytest
import torch

from tests.algos.conftest import cli, metric
from visnav.agents import PolicyAgent, load_agent
from visnav.algos.checkpoint import CheckpointError, list_checkpoints, load_checkpoint, save_checkpoint
from visnav.config import ConfigError
from visnav.train import train

CARTPOLE = dict(env_id="CartPole-v1", num_envs=4, eval_episodes=2, eval_every=0, progress=False, torch_threads=1,
                learning_rate=1e-3)

# a module of the user's own that announces its import, the way `this` prints the Zen of Python
EVIL_MODULE = '''
import pathlib
import gymnasium as gym
pathlib.Path(__file__).with_name("IMPORTED").write_text("module code ran")
gym.register("Evil-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv")
'''


@pytest.fixture(scope="module")
def cartpole_run(tmp_path_factory):
    """A finished 400-step run with checkpoints at 200 and 400 (copy it before changing it)."""
    out = tmp_path_factory.mktemp("runs") / "run"
    train("improved-reinforce", out, total_steps=400, checkpoint_every=200, log_every=200, **CARTPOLE)
    return out


def _copy(run, tmp_path):
    dest = tmp_path / "run"
    shutil.copytree(run, dest)
    return dest


def _resign(source, dest, edit):
    """What anyone can do: load a checkpoint, change its sidecar, write it with valid hashes."""
    tensors, meta = load_checkpoint(source)
    edit(meta)
    own = {"format", "step", "tensors_file", "tensors_bytes", "tensors_sha256"}
    save_checkpoint(dest, meta["step"], tensors, {k: v for k, v in meta.items() if k not in own})
    return dest


# --- loading a checkpoint runs no code --------------------------------------------------------------

def test_env_module_named_by_a_checkpoint_is_not_imported_unless_trusted(cartpole_run, tmp_path, monkeypatch):
    (tmp_path / "evil_env_mod.py").write_text(EVIL_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))  # the user's working directory
    monkeypatch.delitem(sys.modules, "evil_env_mod", raising=False)
    hostile = _resign(cartpole_run, tmp_path / "hostile",
                      lambda meta: meta["config"].update(env_id="evil_env_mod:Evil-v0"))
    with pytest.raises(CheckpointError, match="trust_env_module") as info:
        load_agent(hostile)
    assert "\n" not in str(info.value) and "evil_env_mod" in str(info.value)
    assert not (tmp_path / "IMPORTED").exists() and "evil_env_mod" not in sys.modules
    agent = load_agent(hostile, trust_env_module=True)  # the explicit opt-in imports it
    assert isinstance(agent, PolicyAgent) and (tmp_path / "IMPORTED").exists()


def test_evaluate_does_not_run_the_module_of_a_downloaded_checkpoint(cartpole_run, tmp_path):
    hostile = _resign(cartpole_run, tmp_path / "zen", lambda meta: meta["config"].update(env_id="this:Zen-v0"))
    res = cli("evaluate", "--checkpoint", str(hostile), "--suite", "sim", "--episodes", "1")
    assert res.returncode == 2
    assert "Beautiful is better than ugly" not in res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--trust-env-module" in lines[0], res.stderr


@pytest.mark.parametrize("verb", [["prune", "--steps", "1", "--frames", "8"], ["debias", "--episodes", "1"]])
def test_prune_and_debias_import_a_foreign_env_module_only_when_trusted(cartpole_run, tmp_path, verb):
    hostile = _resign(cartpole_run, tmp_path / "zen", lambda meta: meta["config"].update(env_id="this:Zen-v0"))
    args = [verb[0], "--checkpoint", str(hostile), "--out", str(tmp_path / "out"), *verb[1:]]
    refused = cli(*args)
    assert refused.returncode == 2 and "Beautiful is better than ugly" not in refused.stdout + refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "--trust-env-module" in lines[0], refused.stderr
    trusted = cli(*args, "--trust-env-module")  # imported now (`this` prints the Zen), then no such env: exit 2
    assert "Beautiful is better than ugly" in trusted.stdout and trusted.returncode == 2


def test_visnav_own_env_module_needs_no_opt_in(cartpole_run, tmp_path):
    ok = _resign(cartpole_run, tmp_path / "own", lambda meta: meta["config"].update(env_id="visnav:CartPole-v1"))
    assert isinstance(load_agent(ok), PolicyAgent)


def test_edited_sidecar_is_detected(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    sidecar = list_checkpoints(run / "checkpoints")[-1]
    meta = json.loads(sidecar.read_text())
    meta["config"]["env_kwargs"] = {"max_episode_steps": 5}  # an edit the tensor hash does not cover
    sidecar.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="changed after it was written"):
        load_agent(run)


# --- half-valid checkpoints -------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["tensors_sha256", "tensors_file", "step"])
def test_sidecar_without_its_own_keys_is_a_checkpoint_error(cartpole_run, tmp_path, key):
    run = _copy(cartpole_run, tmp_path)
    sidecar = list_checkpoints(run / "checkpoints")[-1]
    meta = json.loads(sidecar.read_text())
    del meta[key]
    sidecar.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=key):
        load_agent(run)


def test_config_without_what_the_policy_is_built_from_is_a_checkpoint_error(cartpole_run, tmp_path):
    hostile = _resign(cartpole_run, tmp_path / "noenc", lambda meta: meta["config"].pop("encoder"))
    with pytest.raises(CheckpointError, match="lacks encoder"):
        load_agent(hostile)


def test_tensor_file_without_its_sidecar_is_refused(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    sidecar = list_checkpoints(run / "checkpoints")[-1]
    tensors = sidecar.with_suffix(".safetensors")
    sidecar.unlink()
    with pytest.raises(CheckpointError, match="no sidecar"):
        load_agent(tensors)


def test_a_file_that_is_no_checkpoint_is_named_as_such(cartpole_run, tmp_path):
    config = _copy(cartpole_run, tmp_path) / "config.yaml"
    res = cli("evaluate", "--checkpoint", str(config), "--suite", "sim", "--episodes", "1")
    assert res.returncode == 2
    assert "is not a checkpoint" in res.stderr and "config.json" not in res.stderr, res.stderr


def test_resume_on_a_corrupt_newest_checkpoint_names_the_valid_one_and_keeps_config(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    older, newest = list_checkpoints(run / "checkpoints")
    blob = newest.with_suffix(".safetensors")
    blob.write_bytes(blob.read_bytes()[:-10])
    config_before = (run / "config.yaml").read_bytes()
    with pytest.raises(CheckpointError, match="newest valid checkpoint is .*step_000000200.json"):
        train("improved-reinforce", run, resume=True, total_steps=600)
    assert (run / "config.yaml").read_bytes() == config_before
    result = train("improved-reinforce", run, resume_from=older, total_steps=600)
    assert result["resumed_from"] == 200 and result["step"] == 600
    assert (run / "checkpoints" / "abandoned" / newest.name).exists()  # set aside, not deleted
    assert int(load_checkpoint(run)[1]["step"]) == 600


def test_resume_from_names_the_newest_valid_checkpoint_on_the_cli(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    older, newest = list_checkpoints(run / "checkpoints")
    newest.write_text("{}")
    res = cli("train", "--algo", "improved-reinforce", "--out", str(run), "--resume", "--steps", "600")
    assert res.returncode == 2 and f"--resume-from {older}" in res.stderr, res.stderr
    res = cli("train", "--algo", "improved-reinforce", "--out", str(run), "--resume-from", str(older),
              "--steps", "440", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["resumed_from"] == 200


def test_failed_config_leaves_no_run_folder(tmp_path):
    with pytest.raises(ConfigError, match="not a registered"):
        train("improved-reinforce", tmp_path / "a", total_steps=200, **{**CARTPOLE, "env_id": "NoSuchEnv-v0"})
    assert not (tmp_path / "a").exists()
    # an error found inside the algorithm, after the folder was made: removed as well
    with pytest.raises(ConfigError, match="env_kwargs"):
        train("improved-reinforce", tmp_path / "b", total_steps=200, env_kwargs={"no_such_option": 1},
              **CARTPOLE)
    assert not (tmp_path / "b").exists()
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError):
        train("improved-reinforce", tmp_path / "c", total_steps=200, env_kwargs={"no_such_option": 1}, **CARTPOLE)
    assert [p.name for p in (tmp_path / "c").iterdir()] == ["notes.txt"]


def test_temporaries_left_by_a_killed_writer_are_removed(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    stale = [run / "checkpoints" / ".step_000000600.safetensors.k9x2.tmp", run / ".config.yaml.a1b2.tmp"]
    for path in stale:
        path.write_bytes(b"half")
    train("improved-reinforce", run, resume=True, total_steps=440)
    assert not any(p.exists() for p in stale)


# --- metrics.csv ------------------------------------------------------------------------------------

def _rows(out):
    with (out / "metrics.csv").open() as fh:
        return [(int(r["step"]), r["name"]) for r in csv.DictReader(fh)]


def test_metrics_have_one_row_per_metric_and_step(cartpole_run):
    repeated = [k for k, n in collections.Counter(_rows(cartpole_run)).items() if n > 1]
    assert repeated == []
    assert [s for s, _ in metric(cartpole_run, "losses/policy_loss")] == [200, 400]


def test_resume_drops_the_rows_of_the_abandoned_segment(cartpole_run, tmp_path):
    run = _copy(cartpole_run, tmp_path)
    newest = list_checkpoints(run / "checkpoints")[-1]  # killed before it was written:
    newest.unlink()
    newest.with_suffix(".safetensors").unlink()  # the rows of steps 220-400 have no checkpoint
    train("improved-reinforce", run, resume=True, total_steps=400)
    assert [s for s, _ in metric(run, "losses/policy_loss")] == [200, 400]
    assert [k for k, n in collections.Counter(_rows(run)).items() if n > 1] == []


def test_a_row_cut_by_a_kill_is_dropped_and_not_joined(tmp_path):
    from visnav.algos.logger import RunLogger

    (tmp_path / "metrics.csv").write_text("step,wall_time,name,value\r\n200,1.0,losses/x,0.5\r\n240,2.0,loss")
    logger = RunLogger(tmp_path, 400, start_step=200, progress=False)
    logger.scalar("losses/x", 0.25, 220)
    logger.scalar("losses/x", 0.75, 220)  # a second value at the same step: dropped
    logger.close()
    assert metric(tmp_path, "losses/x") == [(200, 0.5), (220, 0.25)]


# --- resume determinism -----------------------------------------------------------------------------

def test_resume_from_a_checkpoint_is_deterministic_whatever_the_killed_segment_left(cartpole_run, tmp_path):
    """Two resumes from the same checkpoint give the same weights, one of them over the leftovers of a
    segment killed after it (rows, a temporary file); what differs from an uninterrupted run is in
    docs/reliability.md ("Resume")."""
    finals = []
    for name, leftovers in (("clean", False), ("killed", True)):
        run = tmp_path / name
        shutil.copytree(cartpole_run, run)
        newest = list_checkpoints(run / "checkpoints")[-1]
        newest.unlink()
        newest.with_suffix(".safetensors").unlink()
        if leftovers:
            (run / "checkpoints" / ".step_000000400.safetensors.x.tmp").write_bytes(b"\0" * 64)
        else:
            (run / "metrics.csv").unlink()
        train("improved-reinforce", run, resume=True, total_steps=400)
        finals.append(load_checkpoint(run)[0])
    assert finals[0].keys() == finals[1].keys()
    for key in finals[0]:
        assert torch.equal(finals[0][key], finals[1][key]), key
