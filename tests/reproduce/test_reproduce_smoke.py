"""``visnav reproduce --preset smoke`` end to end: every table, figure and GIF, their agreement with the
per-episode records, and resume (a second run on the same folder changes nothing)."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest

from visnav.cli import main
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl
from visnav.reproduce.figures import FIGURES
from visnav.sim.suite import SUITE_NAMES

pytestmark = pytest.mark.slow

TABLES = [f"table{k}" for k in range(2, 11)]


def snapshot(root: Path) -> dict[str, tuple[int, str]]:
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "smoke"
    start = time.perf_counter()
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--no-progress"]) == 0
    return out, time.perf_counter() - start


def test_every_output_exists_and_is_linked(smoke):
    out, _ = smoke
    report = (out / "report.md").read_text()
    for name in TABLES:
        for suffix in (".csv", ".md"):
            path = out / "tables" / f"{name}{suffix}"
            assert path.stat().st_size > 0, path
            assert f"tables/{name}{suffix}" in report
    for name in FIGURES:
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000
        assert f"figures/{name}.png" in report
    for suite in SUITE_NAMES:
        gif = out / "gifs" / f"{suite}.gif"
        assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
        assert f"gifs/{suite}.gif" in report
    assert "## Beside the paper" in report and "lower" in report


def test_table2_nsr_equals_the_records(smoke):
    out, _ = smoke
    table = pd.read_csv(out / "tables" / "table2.csv")
    assert {"improved_reinforce", "reinforce", "ddpg", "dqn", "planner"} <= set(table["agent"])
    for row in table.to_dict("records"):
        files = sorted((out / "records" / "sim").glob(f"*/{row['agent']}__s*.jsonl"))
        traces = [t for f in files for t in read_jsonl(f)]
        assert len(traces) == row["episodes"] > 0
        assert aggregate_metrics(traces)["nsr"] == pytest.approx(row["nsr"], abs=0.005)
        assert len({t.seed for t in traces}) == row["seeds"]


def test_tables_agree_with_each_other(smoke):
    out, _ = smoke
    t2 = pd.read_csv(out / "tables" / "table2.csv").set_index("agent")
    t7 = pd.read_csv(out / "tables" / "table7.csv").set_index("agent")
    t6 = pd.read_csv(out / "tables" / "table6.csv").set_index("agent")
    ours = "improved_reinforce"
    assert t7.loc[ours, "nsr"] == t2.loc[ours, "nsr"] == t6.loc[ours, "nsr"]
    assert {"ppo", "sac", "transformer_ppo"} <= set(t7.index) and {"ir_resblock", "ir_attention_only"} <= set(t6.index)
    t5 = pd.read_csv(out / "tables" / "table5.csv")
    assert {"anova", "tukey", "iqm", "p_improvement"} <= set(t5["analysis"])
    t9 = pd.read_csv(out / "tables" / "table9.csv").set_index("agent")
    assert (t9["params"] > 0).all() and (t9["flops_m"] > 0).all()
    assert t9.loc[ours, "ort_median_ms"] > 0


def test_second_run_resumes_and_changes_nothing(smoke):
    out, first = smoke
    before = snapshot(out)
    start = time.perf_counter()
    assert main(["reproduce", "--preset", "smoke", "--out", str(out), "--no-progress"]) == 0
    elapsed = time.perf_counter() - start
    assert snapshot(out) == before
    assert elapsed < max(20.0, 0.2 * first)


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    capsys.readouterr()
    assert main(["reproduce", "--preset", "smoke", "--out", str(tmp_path), "--stages", "train,bogus"]) == 2
    assert main(["reproduce", "--preset", "smoke", "--out", str(tmp_path), "--seeds", "1,x"]) == 2
    assert main(["reproduce", "--preset", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error:") for line in err)


MEASURED = ("_ms", "_mb")
"""Table columns (and comparison metrics) that are this machine's clock and memory: differ between any two runs."""
MEASURED_FIELDS = ("decision_latency_s", "planning_latency_s")


def comparable_tables(out: Path) -> dict[str, str]:
    tables = {}
    for csv in sorted((out / "tables").glob("*.csv")):
        frame = pd.read_csv(csv)
        frame = frame[[c for c in frame.columns if not c.endswith(MEASURED)]]
        if "metric" in frame.columns:
            frame = frame[~frame["metric"].astype(str).str.endswith(MEASURED)]
        tables[csv.name] = frame.to_csv(index=False)
    return tables


def comparable_records(out: Path) -> dict[str, list[dict]]:
    return {str(p.relative_to(out)): [{k: v for k, v in json.loads(t.to_json()).items() if k not in MEASURED_FIELDS}
                                      for t in read_jsonl(p)]
            for p in sorted((out / "records").rglob("*.jsonl"))}


def test_ray_run_gives_the_same_tables_and_a_rerun_skips_it_all(smoke, tmp_path, short_tmp, monkeypatch):
    if importlib.util.find_spec("ray") is None:
        pytest.skip("needs ray")
    psutil = pytest.importorskip("psutil")
    out, _ = smoke
    temp = short_tmp
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where the local Ray instance keeps its files
    distributed = tmp_path / "ray"
    assert main(["reproduce", "--preset", "smoke", "--out", str(distributed), "--no-progress", "--ray"]) == 0
    assert comparable_tables(distributed) == comparable_tables(out)
    assert comparable_records(distributed) == comparable_records(out)
    # the same files: figures, GIFs, report (TensorBoard names its event files after the clock and process)
    def files(root: Path) -> list[str]:
        return [p for p in snapshot(root) if "tfevents" not in p]

    assert files(distributed) == files(out)
    before = snapshot(distributed)
    assert main(["reproduce", "--preset", "smoke", "--out", str(distributed), "--no-progress", "--ray"]) == 0
    assert snapshot(distributed) == before
    assert not list(temp.glob("visnav-ray-*"))  # its temporary folder removed
    deadline = time.monotonic() + 20
    while (left := [p.pid for p in psutil.process_iter() if _names(p, temp)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not left, "Ray processes of the run are still there"


def _names(proc, folder: Path) -> bool:
    try:
        return str(folder) in " ".join(proc.cmdline())
    except Exception:  # noqa: BLE001 - gone, or not ours to read
        return False
