"""``visnav evaluate`` with the planner and with a freshly trained checkpoint; bad checkpoints."""

from __future__ import annotations

import json

import numpy as np
import pytest

from visnav.cli import main
from visnav.eval.records import read_jsonl


def test_evaluate_planner_json(capsys, tmp_path):
    records = tmp_path / "ep.jsonl"
    assert main(["evaluate", "--planner", "--suite", "sim", "--split", "test", "--episodes", "3", "--expert",
                 "--records", str(records), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 3 and out["algo"] == "planner"
    traces = read_jsonl(records)
    assert len(traces) == 3
    assert out["nsr"] == pytest.approx(100.0 * np.mean([t.success for t in traces]))
    # the planner labels itself: decision accuracy against the expert is 100 %
    assert out["accuracy"] == pytest.approx(100.0)


def test_planner_set_changes_the_planner_it_evaluates_and_labels_with(capsys, tmp_path):
    runs = {}
    for name, extra in (("default", []), ("stiff", ["--planner-set", "steer_cost=1.0"])):
        records = tmp_path / f"{name}.jsonl"
        assert main(["evaluate", "--planner", "--suite", "sim/curve", "--split", "test", "--episodes", "1",
                     "--expert", "--records", str(records), "--json", *extra]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["accuracy"] == pytest.approx(100.0)  # the expert is the same, re-configured planner
        runs[name] = np.asarray(read_jsonl(records)[0].action)
    # steering costs 50x more: the planner turns less often in a curve
    assert np.count_nonzero(np.isin(runs["stiff"], [1, 2, 3, 4])) < np.count_nonzero(np.isin(runs["default"],
                                                                                              [1, 2, 3, 4]))


@pytest.mark.parametrize(("args", "message"), [
    (["--planner", "--planner-set", "steer_cots=1"], "'--planner-set.steer_cots'"),
    (["--planner", "--planner-set", "steer_cost"], "KEY=VALUE"),
    (["--pretrained", "--planner-set", "steer_cost=1"], "needs --planner or --expert"),
])
def test_bad_planner_set_is_one_line_exit_2(args, message, capsys):
    assert main(["evaluate", *args, "--suite", "sim", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.fixture
def checkpoint(straight_checkpoint):
    return straight_checkpoint


def test_evaluate_checkpoint_json(checkpoint, capsys):
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(checkpoint), "--suite", "urban", "--split", "test", "--episodes",
                 "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 2 and out["algo"] == "improved-reinforce"
    assert 0.0 <= out["nsr"] <= 100.0 and out["value_rmse"] is not None


def test_evaluate_uses_the_asked_torch_threads_and_rejects_zero(checkpoint, capsys):
    import torch

    before = torch.get_num_threads()
    try:
        assert main(["evaluate", "--checkpoint", str(checkpoint), "--suite", "sim", "--episodes", "1", "--json",
                     "--threads", "1"]) == 0
        assert torch.get_num_threads() == 1
        capsys.readouterr()
        assert main(["evaluate", "--checkpoint", str(checkpoint), "--suite", "sim", "--threads", "0"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--threads" in err[0]
    finally:
        torch.set_num_threads(before)


def test_truncated_checkpoint_is_one_line_exit_2(checkpoint, tmp_path, capsys):
    src = sorted((checkpoint / "checkpoints").glob("*.safetensors"))[-1]
    bad_dir = tmp_path / "bad" / "checkpoints"
    bad_dir.mkdir(parents=True)
    for f in src.parent.iterdir():
        data = f.read_bytes()
        (bad_dir / f.name).write_bytes(data[: len(data) // 2] if f.suffix == ".safetensors" else data)
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(bad_dir.parent), "--suite", "sim", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


def test_export_matches_the_torch_policy(checkpoint, tmp_path, capsys):
    import gymnasium as gym

    import visnav
    from visnav.deploy import OnnxPolicy

    onnx_file = tmp_path / "policy.onnx"
    # the exact fp32 graph (the int8 default's agreement: tests/deploy/test_onnx.py)
    assert main(["export", "--checkpoint", str(checkpoint), "--weights", "fp32", "--out", str(onnx_file)]) == 0
    agent = visnav.load_agent(checkpoint)
    env = gym.make("VisNav-Straight-v0", **agent.env_kwargs)
    obs, _ = env.reset(seed=3)
    ort = OnnxPolicy(onnx_file)
    # a policy trained on raw observations scales its uint8 images by 1/255 inside, in the graph too
    batch = {k: v[None].astype(np.float32) for k, v in obs.items()}
    logits, value = ort(batch)
    assert int(np.argmax(logits[0])) == agent.act(obs)
    assert float(np.ravel(value)[0]) == pytest.approx(agent.value(obs), abs=1e-3)


def test_evaluate_one_suite_group(capsys, tmp_path):
    from visnav.sim.suite import get_suite

    records = tmp_path / "g.jsonl"
    assert main(["evaluate", "--planner", "--suite", "robustness/speed_2-4", "--episodes", "2", "--records",
                 str(records), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 2 and out["suite"] == "robustness/speed_2-4"
    wanted = [si.id for si in get_suite("robustness/speed_2-4", "test")[:2]]
    assert [t.scenario_id for t in read_jsonl(records)] == wanted
    assert main(["evaluate", "--planner", "--suite", "robustness/fast", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no group 'fast'" in err[0] and "speed_2-4" in err[0]
