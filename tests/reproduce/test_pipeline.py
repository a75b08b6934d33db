"""The stage runner's caching rule: a rerun redoes only the stages whose inputs changed, and resumes an
interrupted one without wiping what it had done."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from visnav.reproduce.pipeline import INPUTS_FILE, TIMINGS_FILE, Stage, fingerprints, group_seconds, run_stages


class Job:
    """Three stages: ``make/a`` and ``make/b`` write a number each, ``sum`` adds them; every call is counted."""

    def __init__(self, out: Path, a: int = 1, b: int = 2) -> None:
        self.out, self.a, self.b = out, a, b
        self.calls: list[str] = []
        self.fail_b_after: int | None = None

    def write(self, name: str, value: int) -> None:
        self.calls.append(name)
        work = self.out / f"{name}_work"
        work.mkdir(exist_ok=True)
        (work / "part").write_text("partial")  # what an interrupted stage leaves behind
        if name == "b" and self.fail_b_after is not None:
            raise KeyboardInterrupt
        (self.out / f"{name}.txt").write_text(str(value))

    def add(self) -> None:
        self.calls.append("sum")
        total = sum(int((self.out / f"{n}.txt").read_text()) for n in "ab")
        (self.out / "sum.txt").write_text(str(total))

    def stages(self) -> list[Stage]:
        out = self.out
        return [Stage("make/a", lambda: self.write("a", self.a), (out / "a.txt",), {"value": self.a},
                      workspace=(out / "a_work",)),
                Stage("make/b", lambda: self.write("b", self.b), (out / "b.txt",), {"value": self.b},
                      workspace=(out / "b_work",)),
                Stage("sum", self.add, (out / "sum.txt",), needs=("make/a", "make/b"))]


def mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_rerun_with_the_same_inputs_runs_nothing_and_writes_nothing(tmp_path):
    job = Job(tmp_path)
    lines: list[str] = []
    seconds = run_stages(tmp_path, job.stages(), log=lines.append)
    assert job.calls == ["a", "b", "sum"] and set(seconds) == {"make/a", "make/b", "sum"}
    assert (tmp_path / "sum.txt").read_text() == "3"
    assert set(json.loads((tmp_path / INPUTS_FILE).read_text())) == {"make/a", "make/b", "sum"}
    assert set(group_seconds(tmp_path)) == {"make", "sum"}
    before = mtimes(tmp_path)
    job.calls.clear()
    lines.clear()
    assert run_stages(tmp_path, job.stages(), log=lines.append) == {}
    assert job.calls == [] and mtimes(tmp_path) == before
    assert lines == ["3 of 3 stages done before with the same inputs: skipped"]


def test_changed_inputs_redo_that_stage_and_those_that_read_it(tmp_path):
    run_stages(tmp_path, Job(tmp_path).stages())
    (tmp_path / "b_work" / "stale").write_text("from the old inputs")
    changed = Job(tmp_path, b=5)
    run_stages(tmp_path, changed.stages())
    assert changed.calls == ["b", "sum"]
    assert (tmp_path / "sum.txt").read_text() == "6"
    assert not (tmp_path / "b_work" / "stale").exists()  # the workspace was cleared before the stage ran
    # a stage recorded by no earlier run counts as changed: its old outputs are not trusted, and the
    # stages that read them are redone after it
    recorded = json.loads((tmp_path / INPUTS_FILE).read_text())
    recorded["make/a"] = "a fingerprint in an older form"
    (tmp_path / INPUTS_FILE).write_text(json.dumps(recorded))
    again = Job(tmp_path, b=5)
    run_stages(tmp_path, again.stages())
    assert again.calls == ["a", "sum"]


def test_an_interrupted_stage_resumes_on_what_it_left(tmp_path):
    job = Job(tmp_path, b=7)
    job.fail_b_after = 0
    with pytest.raises(KeyboardInterrupt):
        run_stages(tmp_path, job.stages())
    assert (tmp_path / "a.txt").exists() and not (tmp_path / "b.txt").exists()
    (tmp_path / "b_work" / "checkpoint").write_text("kept")
    resumed = Job(tmp_path, b=7)
    run_stages(tmp_path, resumed.stages())
    assert resumed.calls == ["b", "sum"]
    assert (tmp_path / "b_work" / "checkpoint").read_text() == "kept"  # same inputs: nothing was wiped
    assert (tmp_path / "sum.txt").read_text() == "8"


def test_groups_select_stages_and_a_missing_output_is_an_error(tmp_path):
    job = Job(tmp_path)
    run_stages(tmp_path, job.stages(), groups=["make"])
    assert job.calls == ["a", "b"] and not (tmp_path / "sum.txt").exists()
    assert set(json.loads((tmp_path / TIMINGS_FILE).read_text())) == {"make/a", "make/b"}
    lazy = Stage("lazy", lambda: None, (tmp_path / "never.txt",))
    with pytest.raises(RuntimeError, match="never.txt"):
        run_stages(tmp_path, [lazy])


def test_fingerprints_follow_the_inputs_and_needs_come_first(tmp_path):
    base = fingerprints(Job(tmp_path).stages())
    other = fingerprints(Job(tmp_path, a=9).stages())
    assert other["make/a"] != base["make/a"] and other["make/b"] == base["make/b"] and other["sum"] == base["sum"]
    stage = Job(tmp_path).stages()[0]
    with pytest.raises(ValueError, match="two stages"):
        fingerprints([stage, stage])
    with pytest.raises(ValueError, match="do not come before"):
        fingerprints(list(reversed(Job(tmp_path).stages())))


def test_a_stage_summary_is_logged_when_it_finishes_and_when_a_rerun_skips_it(tmp_path):
    job = Job(tmp_path)
    stages = job.stages()
    told = Stage("sum", job.add, (tmp_path / "sum.txt",), needs=("make/a", "make/b"),
                 summary=lambda: f"total {(tmp_path / 'sum.txt').read_text()}")
    lines: list[str] = []
    run_stages(tmp_path, [*stages[:2], told], log=lines.append)
    # the result as soon as the stage is done, before anything later runs
    assert [x for x in lines if x.startswith("[3/3] sum:")] == [lines[-1]]
    assert lines[-1].endswith("s: total 3")
    lines.clear()
    job.calls.clear()
    run_stages(tmp_path, [*stages[:2], told], log=lines.append)
    assert job.calls == []
    assert lines == ["[3/3] sum: stored, made from the same inputs: total 3",
                     "3 of 3 stages done before with the same inputs: skipped"]


class StepPool:
    """A pool that runs each submitted stage when asked for finished ones, one per call, recording what ran with
    what: the concurrency a real pool would see."""

    def __init__(self) -> None:
        self.queue: list[tuple[str, object, bool]] = []
        self.alongside: dict[str, set[str]] = {}

    def submit(self, name, fn, exclusive=False) -> None:
        self.queue.append((name, fn, exclusive))
        for other, _, _ in self.queue:
            self.alongside.setdefault(name, set()).add(other)
            self.alongside.setdefault(other, set()).add(name)

    def pending(self) -> int:
        return len(self.queue)

    def finished(self):
        if not self.queue:
            return []
        name, fn, _ = self.queue.pop(0)
        fn()
        return [(name, 0.0, None)]


def test_an_exclusive_stage_waits_until_nothing_else_can_run(tmp_path):
    """A stage that times things runs alone: after the stages that are running or ready, before those that need it."""
    out = tmp_path
    stages = [Stage(f"w/{k}", (lambda k=k: (out / f"w{k}").write_text("x")), (out / f"w{k}",)) for k in range(3)]
    stages.insert(1, Stage("timing", lambda: (out / "t").write_text("x"), (out / "t",), exclusive=True))
    stages.append(Stage("after", lambda: (out / "a").write_text("x"), (out / "a",), needs=("timing", "w/0")))
    pool = StepPool()
    run_stages(out, stages, pool=pool)
    assert pool.alongside["timing"] == {"timing"}  # nothing was submitted while it was pending or running
    assert pool.alongside["w/0"] >= {"w/1", "w/2"}  # the others ran together
