"""The one stage runner of ``visnav reproduce`` and ``visnav demo``, and its caching rule.

A job (a preset) is a list of :class:`Stage` objects in run order. Each stage names the files that
are its finished outputs, what they are made from (``inputs``, hashed with the visnav version into
its *fingerprint*) and the earlier stages whose outputs it reads (``needs``). ``OUT/stage_inputs.json``
records, per stage, the fingerprint it last ran with, the runs of its needs it read, and (once it
has finished) a token of that run of its own.

The rule, applied to every stage in order: a stage is **up to date** when its fingerprint and the
runs of its needs are those recorded and every output exists; it is then skipped. Otherwise:

- its fingerprint or a need's run differs (or nothing is recorded): its outputs and workspace are
  deleted and it runs, so its dependents then run too;
- the same, but an output is missing (an interrupted run): it runs again on what is there, so a
  training resumes from its newest checkpoint and an evaluation keeps its finished files.

Stages write their outputs atomically, so an output that exists is complete. The time of every
stage that ran is kept in ``OUT/timings.json``; a rerun in which nothing changed writes no file.

Given a :class:`Pool` (``visnav reproduce --ray``: :class:`visnav.reproduce.distributed.RayPool`), the
same rule is applied to each stage as soon as the stages it needs have ended, and the stages to run
go to the pool, so independent ones (trainings × seeds, evaluations) run at the same time. A stage
that fails there does not stop the others: the stages that need it are not run, and once nothing
else can run, :class:`StagesFailed` names them all; a rerun redoes only those.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Protocol

import visnav
from visnav.util import atomic_write_text

INPUTS_FILE = "stage_inputs.json"
TIMINGS_FILE = "timings.json"


class Pool(Protocol):
    """Where :func:`run_stages` runs stages concurrently (:class:`visnav.reproduce.distributed.RayPool`)."""

    def submit(self, name: str, fn: Callable[[], Any], exclusive: bool = False) -> None:
        """Starts ``fn``, alone on its machine when ``exclusive``."""

    def pending(self) -> int:
        """How many started stages have not been returned by :meth:`finished`."""

    def finished(self) -> list[tuple[str, float | None, BaseException | None]]:
        """Waits a little; ``(name, seconds, None)`` or ``(name, None, error)`` of each stage that ended."""


class StagesFailed(RuntimeError):
    """Stages that failed in a :class:`Pool` (``failed``: name -> error) and those not run because they need one
    (``blocked``)."""

    def __init__(self, failed: Mapping[str, BaseException], blocked: Sequence[str]) -> None:
        self.failed, self.blocked = dict(failed), list(blocked)
        lines = [f"{name}: {type(exc).__name__}: {exc}".splitlines()[0] for name, exc in self.failed.items()]
        more = f"; not run, as they need a failed stage: {', '.join(self.blocked)}" if self.blocked else ""
        super().__init__(f"{len(self.failed)} stage(s) failed: {'; '.join(lines)}{more}")


@dataclass(frozen=True)
class Stage:
    """One step of a job.

    Attributes:
        name: unique within the job, ``GROUP`` or ``GROUP/...`` (e.g. ``train/ppo/seed0``); the group
            (``train``, ``evaluate``, ...) is what ``--stages`` selects.
        run: does the work; called with no arguments.
        outputs: the files that exist once the stage has finished.
        inputs: what the outputs are made from, besides the stages in ``needs``: JSON data, where
            mappings, sets, dataclasses and paths are allowed too.
        needs: names of earlier stages whose outputs this one reads.
        workspace: further paths the stage writes to (a training's run folder), deleted with the
            outputs when the fingerprint changes.
        summary: one line on what the finished outputs say (an evaluation's success rate), read from
            them; logged as soon as the stage finishes, and for a stage a rerun skips.
        exclusive: run alone on its machine when stages run concurrently (a stage that measures times).
    """

    name: str
    run: Callable[[], Any]
    outputs: tuple[Path, ...]
    inputs: Any = None
    needs: tuple[str, ...] = ()
    workspace: tuple[Path, ...] = field(default_factory=tuple)
    summary: Callable[[], str] | None = None
    exclusive: bool = False

    @property
    def group(self) -> str:
        """The first part of the name (the ``--stages`` choice)."""
        return self.name.split("/", 1)[0]


def _plain(obj: Any) -> Any:
    """JSON form of what :func:`json.dumps` cannot write itself (read-only mappings, sets, dataclasses, paths)."""
    if isinstance(obj, Mapping):
        return dict(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: getattr(obj, f.name) for f in fields(obj)}
    return str(obj)


def fingerprints(stages: Sequence[Stage]) -> dict[str, str]:
    """The fingerprint of every stage: a hash of its ``inputs`` and the visnav version.

    Raises:
        ValueError: a repeated name, or a ``needs`` entry naming no earlier stage.
    """
    prints: dict[str, str] = {}
    for stage in stages:
        if stage.name in prints:
            raise ValueError(f"two stages are named {stage.name!r}")
        missing = [n for n in stage.needs if n not in prints]
        if missing:
            raise ValueError(f"stage {stage.name!r} needs {missing}, which do not come before it")
        text = json.dumps({"inputs": stage.inputs, "visnav": visnav.__version__}, sort_keys=True, default=_plain)
        prints[stage.name] = hashlib.sha256(text.encode()).hexdigest()
    return prints


def _read_json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.exists() else {}


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


class _Ledger:
    """The caching rule's records in a job's folder: whether a stage is stored, and what each run leaves.

    Both ways of running stages (here, one after another, or in a pool) decide and record through it.
    """

    def __init__(self, out: Path, stages: Sequence[Stage], say: Callable[[str], None]) -> None:
        self.out = out
        self.say = say
        self.prints = fingerprints(stages)
        # an entry in another form (a folder written by an older visnav) counts as never recorded
        self.recorded: dict[str, dict[str, Any]] = {k: v for k, v in _read_json(out / INPUTS_FILE).items()
                                                    if isinstance(v, dict)}
        self.skipped = 0

    def _save(self) -> None:
        atomic_write_text(self.out / INPUTS_FILE, json.dumps(self.recorded, indent=1, sort_keys=True))

    def prepare(self, stage: Stage, label: str) -> dict[str, Any] | None:
        """``None`` when ``stage`` is stored (counted and said); else its record-to-be, with the outputs of
        other inputs removed and the stage recorded as begun."""
        now = {"inputs": self.prints[stage.name],
               "made_from": {n: self.recorded.get(n, {}).get("done") for n in stage.needs}}
        before = self.recorded.get(stage.name, {})
        same = all(before.get(k) == v for k, v in now.items())
        if same and before.get("done") and all(p.exists() for p in stage.outputs):
            self.skipped += 1
            if stage.summary is not None:
                self.say(f"{label} {stage.name}: stored, made from the same inputs: {stage.summary()}")
            return None
        if not same:
            stale = [p for p in (*stage.outputs, *stage.workspace) if p.exists()]
            if stale:
                self.say(f"{stage.name}: made from other inputs, redoing it")
            for path in stale:
                _remove(path)
            # recorded before it runs: an interrupted stage is resumed next time, not wiped again
            self.recorded[stage.name] = {**now, "done": None}
            self._save()
        self.say(f"{label} {stage.name} ...")
        return now

    @staticmethod
    def missing_outputs(stage: Stage) -> Exception | None:
        """The error of a stage that ended without writing all its outputs (``None`` when it wrote them)."""
        missing = [str(p) for p in stage.outputs if not p.exists()]
        return RuntimeError(f"stage {stage.name} finished without writing {missing}") if missing else None

    def done(self, stage: Stage, label: str, now: dict[str, Any], seconds: float) -> None:
        """Records a run of ``stage`` that took ``seconds`` (a new run: the stages that read it are redone)."""
        self.recorded[stage.name] = {**now, "done": uuid.uuid4().hex}
        self._save()
        said = f": {stage.summary()}" if stage.summary is not None else ""
        self.say(f"{label} {stage.name}: {seconds:.1f} s{said}")
        atomic_write_text(self.out / TIMINGS_FILE,
                          json.dumps({**_read_json(self.out / TIMINGS_FILE), stage.name: seconds}, indent=1))

    def report_skipped(self, n: int) -> None:
        if self.skipped:
            self.say(f"{self.skipped} of {n} stages done before with the same inputs: skipped")


def run_stages(out: str | Path, stages: Sequence[Stage], groups: Sequence[str] | None = None,
               log: Callable[[str], None] | None = None, pool: Pool | None = None) -> dict[str, float]:
    """Runs the stages of one job in ``out`` by the caching rule of the module docstring.

    Args:
        out: the job's folder (created).
        stages: the job, in run order.
        groups: run only the stages of these groups (default: all); the others keep their outputs.
        log: receives one line before and after each stage that runs (with its ``summary``), one with the
            ``summary`` of each skipped stage that has one, and a count of those skipped.
        pool: run the stages there, each as soon as those it needs have ended (default: one after another here).

    Returns:
        ``{stage name: wall seconds}`` of the stages that ran.

    Raises:
        StagesFailed: with a ``pool``, once every stage that could run has ended, if any failed.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ledger = _Ledger(out, stages, log or (lambda line: None))
    chosen = [s for s in stages if groups is None or s.group in groups]
    if pool is not None:
        return _run_in_pool(ledger, chosen, pool)

    seconds: dict[str, float] = {}
    for i, stage in enumerate(chosen, 1):
        label = f"[{i}/{len(chosen)}]"
        now = ledger.prepare(stage, label)
        if now is None:
            continue
        start = time.perf_counter()
        stage.run()
        error = ledger.missing_outputs(stage)
        if error is not None:
            raise error
        seconds[stage.name] = round(time.perf_counter() - start, 2)
        ledger.done(stage, label, now, seconds[stage.name])
    ledger.report_skipped(len(chosen))
    return seconds


def _run_in_pool(ledger: _Ledger, chosen: Sequence[Stage], pool: Pool) -> dict[str, float]:
    """:func:`run_stages` with a pool: the same rule and records, each stage decided once its needs have ended."""
    n = len(chosen)
    label = {s.name: f"[{i}/{n}]" for i, s in enumerate(chosen, 1)}
    waiting = list(chosen)
    ended: set[str] = set()  # ran or skipped; a need outside ``chosen`` is taken as it is on disk
    failed: dict[str, BaseException] = {}
    blocked: list[str] = []
    running: dict[str, tuple[Stage, dict[str, Any]]] = {}
    seconds: dict[str, float] = {}

    def settled(need: str) -> bool:
        return need not in label or need in ended

    def _ready(stage: Stage) -> bool:
        return all(settled(need) for need in stage.needs)

    while waiting or running:
        for stage in list(waiting):
            if any(need in failed or need in blocked for need in stage.needs):
                waiting.remove(stage)
                blocked.append(stage.name)
                ledger.say(f"{label[stage.name]} {stage.name}: not run, it needs a stage that failed")
                continue
            if not all(settled(need) for need in stage.needs):
                continue
            if stage.exclusive and (running or any(_ready(s) for s in waiting if not s.exclusive)):
                # it runs alone, so it waits until nothing else can: a pending task asking for every CPU keeps
                # Ray from starting one-CPU tasks beside the running ones (seen: one core idle for minutes)
                continue
            waiting.remove(stage)
            now = ledger.prepare(stage, label[stage.name])
            if now is None:
                ended.add(stage.name)
                continue
            pool.submit(stage.name, stage.run, stage.exclusive)
            running[stage.name] = (stage, now)
        if not running:
            continue  # everything left waits on a stage that just failed or was skipped: decided next round
        for name, took, error in pool.finished():
            stage, now = running.pop(name)
            error = error if error is not None else ledger.missing_outputs(stage)
            if error is not None:
                failed[name] = error
                first = (str(error).splitlines() or [""])[0]
                ledger.say(f"{label[name]} {name}: FAILED: {type(error).__name__}: {first}")
                continue
            seconds[name] = round(float(took or 0.0), 2)
            ledger.done(stage, label[name], now, seconds[name])
            ended.add(name)
    ledger.report_skipped(n)
    if failed:
        raise StagesFailed(failed, blocked)
    return seconds


def group_seconds(out: str | Path) -> dict[str, float]:
    """Wall seconds per stage group, summed over the stages' latest runs recorded in ``out``."""
    totals: dict[str, float] = {}
    for name, value in _read_json(Path(out) / TIMINGS_FILE).items():
        group = name.split("/", 1)[0]
        totals[group] = totals.get(group, 0.0) + float(value)
    return totals

