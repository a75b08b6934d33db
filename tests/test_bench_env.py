"""``visnav bench env``: the probe, the comparison with an earlier commit and with ViZDoom."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import pytest

import visnav
from visnav.bench import env as bench_env
from visnav.cli import main
from visnav.config import ConfigError

ROOT = Path(visnav.__file__).resolve().parents[1]
IN_GIT = (ROOT / ".git").exists()


def test_probe_in_a_fresh_process_measures_this_checkout():
    figures = bench_env._probe(ROOT, "VisNav-Dense-v0", 32, 32, 300, 0)
    assert set(figures) == {"step", "with_resets", "episodes"}
    # step-only time is part of the total, so it is never the slower figure
    assert figures["step"] >= figures["with_resets"] > 0
    # random actions crash within ~50 steps (the with-resets figure is a worst case)
    assert figures["episodes"] >= 2


def test_comparison_reports_median_ratio_and_per_repeat_range():
    c = bench_env._comparison([100.0, 300.0, 200.0], [100.0, 100.0, 50.0])
    assert c == {"ours_sps": 200, "theirs_sps": 100, "ratio": 2.0, "ratio_range": [1.0, 4.0]}


@pytest.mark.skipif(not IN_GIT, reason="needs the git checkout")
def test_worktree_is_the_commit_and_is_removed_afterwards():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD~1"], capture_output=True, text=True,
                          check=True).stdout.strip()
    with bench_env._worktree("HEAD~1") as (path, commit):
        assert commit == head
        checked_out = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True,
                                     text=True, check=True).stdout.strip()
        assert checked_out == head
        assert (path / "visnav" / "__init__.py").exists()
    assert not path.exists()
    listed = subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True, text=True,
                            check=True).stdout
    assert str(path) not in listed


@pytest.mark.skipif(not IN_GIT, reason="needs the git checkout")
def test_compare_against_interleaves_both_checkouts(monkeypatch):
    calls = []

    def fake_probe(root, env_id, width, height, steps, seed):
        calls.append((root == ROOT, env_id))
        fast = root == ROOT
        return {"step": 300.0 if fast else 100.0, "with_resets": 150.0 if fast else 100.0, "episodes": 1}

    monkeypatch.setattr(bench_env, "_probe", fake_probe)
    out = bench_env.compare_against("HEAD", steps=10, seed=0, repeats=2)
    # this checkout, then the other, per repeat and per case
    assert calls[:4] == [(True, "VisNav-Dense-v0"), (False, "VisNav-Dense-v0")] * 2
    assert len(calls) == 4 * len(bench_env.AGAINST_CASES)
    ratios = {(r["env"], r["measure"]): r["ratio"] for r in out["rows"]}
    assert ratios[("VisNav-Dense-v0", "step")] == 3.0
    assert ratios[("VisNav-Urban-v0", "with_resets")] == 1.5
    text = bench_env.to_markdown({"machine": {"cpu": "x", "cores": 2, "python": "3"}, "date": "d", "rows": [],
                                  "against": out})
    assert "| VisNav-Dense-v0 | 64x64 | step | 300 | 100 | 3.00× (3.00–3.00) |" in text


def test_against_a_commit_that_does_not_exist_is_one_line_and_exit_2(capsys):
    with pytest.raises(ConfigError, match="not a commit"):
        bench_env.compare_against("no-such-rev-xyz", steps=10, seed=0, repeats=1)
    assert main(["bench", "env", "--repeats", "0"]) == 2
    err = capsys.readouterr().err
    assert "argument --repeats: expected an integer >= 1, got 0" in err and len(err.strip().splitlines()) == 1


def test_vizdoom_missing_is_skipped_with_a_message(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "vizdoom" else real(name, *a))
    out = bench_env.compare_vizdoom(steps=10, seed=0, repeats=1)
    assert "skipped" in out and "pip install vizdoom" in out["skipped"]
    text = bench_env.to_markdown({"machine": {"cpu": "x", "cores": 2, "python": "3"}, "date": "d", "rows": [],
                                  "vizdoom": out})
    assert out["skipped"] in text


@pytest.mark.skipif(importlib.util.find_spec("vizdoom") is None, reason="ViZDoom not installed")
def test_vizdoom_side_by_side_runs_both_engines():
    out = bench_env.compare_vizdoom(steps=400, seed=0, repeats=1)
    assert out["ours_sps"] > 0 and out["theirs_sps"] > 0
    assert out["ratio"] == pytest.approx(out["ours_sps"] / out["theirs_sps"], rel=0.01)
    assert out["target"] == 2.0


def test_every_in_process_measurement_starts_from_an_empty_world_cache(monkeypatch):
    from visnav.envs.scenario_source import WORLD_CACHE
    from visnav.sim.scenarios import ScenarioSpec

    seen = []

    def fake(kind):
        def measure(env_id, width, height, steps, seed, **kwargs):
            seen.append((kind, len(WORLD_CACHE._items)))
            WORLD_CACHE.get(ScenarioSpec(layout_kind="straight", seed=len(seen)))  # as a measurement would
            return {"step": 2.0, "with_resets": 1.0, "episodes": 1}
        return measure

    monkeypatch.setattr(bench_env.env_probe, "measure", fake("single"))
    monkeypatch.setattr(bench_env, "_vector", fake("vector"))
    monkeypatch.setattr(bench_env, "compare_vizdoom", lambda *a: {"skipped": "no"})
    out = bench_env.run(steps=10, seed=0, extra=None)
    # sunny and rainy scenes at both resolutions, single then vector env: none finds a cached world
    assert seen == [("single", 0), ("vector", 0)] * 4
    assert [r["step_target_sps"] for r in out["rows"]] == [15_000, 7_500] * 2
