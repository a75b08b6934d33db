"""The main job (``make run`` = ``visnav demo`` = ``visnav reproduce --preset main``) end to end, at a tiny size."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
import yaml

import visnav.reproduce.main_job as main_job
from visnav.commands.demo import sized_job
from visnav.config import load_yaml
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.pretrained import pretrained_checkpoint
from visnav.reproduce.gif import outcome
from visnav.reproduce.pipeline import INPUTS_FILE, fingerprints
from visnav.reproduce.presets import MAIN, PRESETS, MainJob
from visnav.reproduce.run import plan, run_preset


def mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_main_job_writes_a_consistent_report(tmp_path):
    job = MainJob(episodes=3, train_steps=2_000, train_imitation_steps=1_600, curve_every=1_000, curve_episodes=4,
                  gif_frames=20)
    summary = run_preset(job, tmp_path, progress=False)["summary"]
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
        # every metric has its interval, and the interval holds the value
        for m in main_job.SUMMARY_METRICS:
            if table[agent][m]:
                assert float(table[agent][f"{m}_low"]) <= float(table[agent][m]) <= float(table[agent][f"{m}_high"])
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    # the Markdown table: one row per metric with its unit, the agents as columns, value (interval)
    rows = [line for line in (tmp_path / "comparison.md").read_text().splitlines() if line.startswith("| ")]
    assert rows[0] == "| metric | unit | pretrained | planner | short_training |"
    assert rows[2].startswith("| nsr | % of episodes | ") and rows[6].startswith("| cte_rms | m | ")
    assert ("lane keeping, not safety" in report) == main_job.deviates(main_job.results(tmp_path))
    assert "visnav/assets/pretrained/" in report and "`pretrained/`" not in report
    # the GIF is an evaluated episode of the pretrained policy, replayed: the same outcome as its record
    shown = json.loads((tmp_path / "gif_episode.json").read_text())
    recorded = {t.scenario_id: t for t in read_jsonl(tmp_path / "records" / "pretrained.jsonl")}[shown["scenario_id"]]
    assert shown["outcome"] == outcome(recorded) and shown["steps"] == recorded.n_steps
    assert f"Scenario `{shown['scenario_id']}`" in report
    # a second run redoes nothing and changes no file
    before = mtimes(tmp_path)
    assert run_preset(job, tmp_path, progress=False)["seconds"] == {}
    assert mtimes(tmp_path) == before
    # other shipped weights (the recorded fingerprint differs): the pretrained evaluation and what reads it
    # (the GIF shows one of its episodes) are redone; the training and the planner are not
    recorded = json.loads((tmp_path / INPUTS_FILE).read_text())
    recorded["evaluate/pretrained"]["inputs"] = "older weights"
    (tmp_path / INPUTS_FILE).write_text(json.dumps(recorded))
    redone = run_preset(job, tmp_path, progress=False)["seconds"]
    assert set(redone) == {"evaluate/pretrained", "tables/comparison", "figures/learning_curve", "gifs/pretrained_sim",
                           "report"}
    after = mtimes(tmp_path)
    assert {p for p in after if p.startswith("records/") and after[p] != before[p]} == {"records/pretrained.jsonl"}


def test_demo_is_the_main_preset():
    assert PRESETS["main"] is MAIN
    assert sized_job(None, 40_000, 1) == MAIN
    assert [s.group for s in plan(MAIN, "unused")] == ["evaluate", "evaluate", "train", "evaluate", "tables",
                                                       "figures", "gifs", "report"]


def test_fingerprints_follow_the_weights_the_recipe_and_the_sizes(monkeypatch, tmp_path):
    def prints(job: MainJob) -> dict[str, str]:
        return fingerprints(plan(job, tmp_path))

    job = MainJob(episodes=3)
    base = prints(job)
    assert prints(MainJob(episodes=3)) == base
    changed = prints(MainJob(episodes=3, train_steps=1_000, train_imitation_steps=900, curve_every=500))
    assert changed["train/short_training"] != base["train/short_training"]
    assert changed["evaluate/pretrained"] == base["evaluate/pretrained"]
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(yaml.safe_dump({**load_yaml(main_job.recipe_path()), "learning_rate": 1.0e-4}))
    monkeypatch.setattr(main_job, "recipe_path", lambda: recipe)
    assert prints(job)["train/short_training"] != base["train/short_training"]
    monkeypatch.undo()
    copy = shutil.copytree(pretrained_checkpoint(), tmp_path / "pretrained")
    weights = next(copy.glob("*.safetensors"))
    weights.write_bytes(weights.read_bytes()[:-1] + b"\x00")
    monkeypatch.setattr("visnav.pretrained.pretrained_checkpoint", lambda: copy)
    other = prints(job)
    assert other["evaluate/pretrained"] != base["evaluate/pretrained"]
    assert other["gifs/pretrained_sim"] != base["gifs/pretrained_sim"]
    assert other["evaluate/planner"] == base["evaluate/planner"]
    assert other["train/short_training"] == base["train/short_training"]


def test_main_job_checks_its_sizes():
    with pytest.raises(ValueError, match="episodes"):
        MainJob(episodes=0)
    with pytest.raises(ValueError, match="train_imitation_steps"):
        MainJob(train_steps=2_000, train_imitation_steps=3_000, curve_every=1_000)
    with pytest.raises(ValueError, match="one seed"):
        MAIN.with_seeds((1, 2))
    assert MAIN.with_seeds((4,)).seed == 4
