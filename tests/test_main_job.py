"""The main job (``make run`` = ``visnav demo``) end to end, at a tiny size."""

from __future__ import annotations

import csv
import json
import shutil

import pytest

import visnav.pretrained
from visnav.demo import MainJob, run_main
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl

pytestmark = pytest.mark.slow


def test_main_job_writes_a_consistent_report(tmp_path):
    job = MainJob(episodes=3, train_steps=2_000, train_imitation_steps=1_600, curve_every=1_000, curve_episodes=4,
                  gif_frames=20)
    summary = run_main(tmp_path, job)
    report = (tmp_path / "report.md").read_text()
    for name in ("learning_curve.png", "pretrained_sim.gif"):
        assert (tmp_path / name).stat().st_size > 5_000, name
        assert name in report
    for name in ("comparison.md", "comparison.csv"):
        assert (tmp_path / name).stat().st_size > 200, name
    # the table's NSR is the one recomputed from the per-episode records
    with (tmp_path / "comparison.csv").open() as fh:
        table = {row["agent"]: row for row in csv.DictReader(fh)}
    for agent in ("pretrained", "planner", "short_training"):
        traces = read_jsonl(tmp_path / "records" / f"{agent}.jsonl")
        assert len(traces) == 3
        assert float(table[agent]["nsr"]) == pytest.approx(aggregate_metrics(traces)["nsr"], abs=0.01)
        assert summary[f"{agent}_nsr"] == pytest.approx(aggregate_metrics(traces)["nsr"])
    assert json.loads((tmp_path / "summary.json").read_text())["out"] == str(tmp_path.resolve())
    # a second run resumes: nothing is redone, the records stay as they are
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / "records").glob("*.jsonl")}
    run_main(tmp_path, job)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "records").glob("*.jsonl")} == before
    # new shipped weights (their fingerprint differs): only the pretrained stage is redone
    inputs = json.loads((tmp_path / "stage_inputs.json").read_text())
    (tmp_path / "stage_inputs.json").write_text(json.dumps({**inputs, "pretrained": "older weights"}))
    run_main(tmp_path, job)
    after = {p: p.stat().st_mtime_ns for p in (tmp_path / "records").glob("*.jsonl")}
    assert {p.stem for p in after if after[p] != before[p]} == {"pretrained"}
    assert json.loads((tmp_path / "stage_inputs.json").read_text()) == inputs


def test_stage_inputs_follow_the_weights_the_recipe_and_the_sizes(monkeypatch, tmp_path):
    import visnav.demo as demo

    job = MainJob(episodes=3)
    base = demo._stage_inputs(job)
    assert demo._stage_inputs(MainJob(episodes=3)) == base
    changed = demo._stage_inputs(MainJob(episodes=3, train_steps=1_000))
    assert changed["short_training"] != base["short_training"] and changed["pretrained"] == base["pretrained"]
    other_recipe = tmp_path / "recipe.yaml"
    other_recipe.write_text(demo.RECIPE.read_text() + "\n# edited\n")
    monkeypatch.setattr(demo, "RECIPE", other_recipe)
    assert demo._stage_inputs(job)["short_training"] != base["short_training"]
    copy = shutil.copytree(visnav.pretrained.pretrained_checkpoint(), tmp_path / "pretrained")
    weights = next(copy.glob("*.safetensors"))
    weights.write_bytes(weights.read_bytes()[:-1] + b"\x00")
    monkeypatch.setattr(visnav.pretrained, "pretrained_checkpoint", lambda: copy)
    assert demo._stage_inputs(job)["pretrained"] != base["pretrained"]
