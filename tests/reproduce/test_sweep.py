"""``visnav sweep``: the grid's trials as Ray Tune trials, a failed trial in the table, a re-run that trains only
what did not finish, and nothing of Ray left behind."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.ray_helpers import wait_gone
from visnav.config import ConfigError
from visnav.reproduce.sweep import Trial, parse_grid, table_rows, trials

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs ray")


def test_the_grid_is_every_combination_with_every_seed():
    grid = parse_grid(["learning_rate=1e-4,3e-4", "env_kwargs.width=32,64"])
    assert grid == {"learning_rate": [1e-4, 3e-4], "env_kwargs.width": [32, 64]}
    got = trials(grid, [1, 2])
    assert len(got) == 8 and len(set(got)) == 8
    assert got[0].overrides() == {"learning_rate": 1e-4, "env_kwargs": {"width": 32}, "seed": 1}
    assert got[0].setting_name == "learning_rate=0.0001__env_kwargs.width=32"


@pytest.mark.parametrize(("items", "named"), [(["learning_rate"], "KEY=V1"), (["a=1", "a=2"], "twice"),
                                              (["a="], "no values")])
def test_bad_grids_are_named(items, named):
    with pytest.raises(ConfigError, match=named):
        parse_grid(items)


def test_the_table_gives_the_mean_its_t_interval_and_the_failed_seeds():
    a, b = (("lr", 1),), (("lr", 2),)
    todo = [Trial(a, 1), Trial(a, 2), Trial(a, 3), Trial(b, 1), Trial(b, 2)]
    values = {Trial(a, 1): 80.0, Trial(a, 2): 90.0, Trial(a, 3): 85.0, Trial(b, 1): 50.0}
    rows = table_rows(["lr"], todo, values, {Trial(b, 2): "ValueError: bad"}, "success_rate")
    first, second = rows
    assert first["seeds"] == 3 and first["success_rate mean"] == pytest.approx(85.0)
    # t(0.975, 2) = 4.303, sd 5, n 3: half-width 12.42
    assert first["95% high"] - first["success_rate mean"] == pytest.approx(12.42, abs=0.01)
    assert second["seeds"] == 1 and second["failed"] == "seed 2: ValueError: bad"


def sweep(out: Path, short_tmp: Path, home: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "TMPDIR": str(short_tmp), "HOME": str(home)}
    return subprocess.run([sys.executable, "-m", "visnav.cli", "sweep", "--algo", "improved-reinforce",
                           "--grid", "learning_rate=3e-4,-1", "--seeds", "1,2", "--steps", "160", "--out", str(out),
                           "--config", str(out.parent / "base.yaml")],
                          env=env, capture_output=True, text=True, timeout=600)


@needs_ray
@pytest.mark.xdist_group("ray")
def test_a_sweep_reports_its_failed_trials_and_a_rerun_skips_the_finished(tmp_path, short_tmp):
    (tmp_path / "base.yaml").write_text("env_id: VisNav-Straight-v0\nenv_kwargs: {width: 32, height: 32}\n"
                                        "num_envs: 4\neval_every: 0\neval_episodes: 2\n")
    out, home = tmp_path / "sweep", tmp_path / "home"
    first = sweep(out, short_tmp, home)
    # a negative learning rate passes the config but fails in Adam: its trials fail, the others finish
    assert first.returncode == 2, first.stderr[-3000:]
    assert "2 trials failed" in first.stderr.strip().splitlines()[-1]
    table = (out / "sweep.csv").read_text().splitlines()
    assert table[0].startswith("learning_rate,seeds,success_rate mean")
    assert table[1].startswith("0.0003,2,") and table[2].startswith("-1,0,")
    assert "seed 1: ValueError: Invalid learning rate: -1.0" in table[2]
    assert (out / "sweep.png").stat().st_size > 5_000 and (out / "sweep.md").exists()
    done = out / "trials" / "learning_rate=0.0003" / "seed1" / "result.json"
    assert json.loads(done.read_text())["step"] == 160
    stamp = done.stat().st_mtime_ns

    second = sweep(out, short_tmp, home)
    assert "4 trials (2 settings x 2 seeds); 2 finished before: skipped" in second.stderr
    assert "running 2 trials" in second.stderr
    assert done.stat().st_mtime_ns == stamp
    assert not wait_gone(short_tmp), "Ray processes left after the sweep"
    assert not list(short_tmp.glob("visnav-ray-*")) and not (home / ".ray").exists()
