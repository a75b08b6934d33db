"""The main job (``make run`` = ``visnav demo``) end to end, at a tiny size."""

from __future__ import annotations

import csv
import json

import pytest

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
