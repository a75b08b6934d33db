"""Per-episode evaluation records: the :class:`EpisodeTrace` dataclass and its JSONL format.

The environment (or any evaluation loop) records one :class:`EpisodeTrace` per episode: a
set of per-decision-step arrays of equal length ``T`` (15 Hz decisions) plus per-episode
scalars. Every metric in :mod:`visnav.eval.metrics` is a pure function of these traces, so
the metric layer never touches the simulator.

Traces are stored as JSON Lines, one episode per line, with a versioned schema::

    {"schema": "visnav.episode", "schema_version": 1, "dt": 0.0667, "time": [...], ...}

``seed`` is the evaluated policy's *training* seed (the statistics use seeds as the unit of
analysis); the env's per-episode noise seed, when recorded, is ``extra["env_seed"]`` (a free-form
key, so the schema stays at version 1 and every file written so far reads unchanged).

NaN values are written as JSON ``null`` and infinities as the strings ``"inf"`` / ``"-inf"``
(strict JSON has neither); both read back exactly.
:class:`TraceRecorder` builds a trace step by step for evaluation loops.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

SCHEMA_NAME = "visnav.episode"
SCHEMA_VERSION = 1

DECISION_DT_S = 1.0 / 15.0
"""Seconds between two decisions (15 Hz camera and decision rate)."""

N_ACTIONS = 6
ACTION_NAMES: tuple[str, ...] = ("straight", "left_15", "right_15", "left_30", "right_30", "brake")
STRAIGHT, LEFT_15, RIGHT_15, LEFT_30, RIGHT_30, BRAKE = range(N_ACTIONS)
LEFT_ACTIONS: frozenset[int] = frozenset({LEFT_15, LEFT_30})
RIGHT_ACTIONS: frozenset[int] = frozenset({RIGHT_15, RIGHT_30})
STEERING_ACTIONS: frozenset[int] = LEFT_ACTIONS | RIGHT_ACTIONS
UNKNOWN_EXPERT_ACTION = -1

CollisionKind = Literal["pedestrian", "vehicle", "static", "kerb"]
COLLISION_KINDS: tuple[str, ...] = get_args(CollisionKind)

FLOAT_STEP_FIELDS: tuple[str, ...] = (
    "time",
    "x",
    "y",
    "yaw",
    "speed",
    "yaw_rate",
    "cte",
    "clearance",
    "value",
    "reward",
    "route_progress",
    "decision_latency_s",
    "planning_latency_s",
)
INT_STEP_FIELDS: tuple[str, ...] = ("action", "expert_action")
BOOL_STEP_FIELDS: tuple[str, ...] = ("obstacle_in_corridor",)
STEP_FIELDS: tuple[str, ...] = FLOAT_STEP_FIELDS + INT_STEP_FIELDS + BOOL_STEP_FIELDS
OPTIONAL_STEP_FIELDS: tuple[str, ...] = (
    "expert_action",
    "value",
    "decision_latency_s",
    "planning_latency_s",
    "obstacle_in_corridor",
)
"""Step fields that may be omitted; they default to "unknown" (-1, NaN or False)."""


class RecordError(ValueError):
    """An episode record is malformed (wrong lengths, values or schema)."""


def _encode_float(value: float) -> float | str | None:
    """Strict-JSON form of a float: NaN -> null, +-inf -> "inf" / "-inf"."""
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def _decode_float(value: float | str | None) -> float:
    if value is None:
        return math.nan
    if isinstance(value, str):
        if value not in ("inf", "-inf"):
            raise RecordError(f"unexpected string {value!r} in a float array")
        return float(value)
    return float(value)


def _float_array(values: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"{name}: not convertible to a float array ({exc})") from exc


def _int_array(values: Any, name: str) -> np.ndarray:
    raw = np.asarray(values)
    if raw.size and not np.issubdtype(raw.dtype, np.integer):
        as_float = raw.astype(np.float64)
        if not np.all(np.isfinite(as_float)) or np.any(as_float != np.round(as_float)):
            raise RecordError(f"{name}: expected integers, got {raw[:5]!r}...")
    return raw.astype(np.int64).reshape(-1)


@dataclass(eq=False)
class EpisodeTrace:
    """Everything recorded about one evaluation episode.

    Step arrays all have length ``T`` (one entry per decision step, ``dt`` apart). Entry ``t``
    describes the state observed at decision ``t`` and the action chosen from it; ``reward[t]``
    is the reward received for that action.

    Attributes:
        time: Simulated time of each decision step, seconds.
        x: Robot position x, metres (world frame).
        y: Robot position y, metres.
        yaw: Heading, radians.
        speed: Forward speed, m/s.
        yaw_rate: Yaw rate, rad/s.
        cte: Signed cross-track error to the reference path, metres (+ = left of the path).
        clearance: Centre-to-surface distance from the robot centre to the nearest obstacle,
            static or moving, metres (``inf`` or NaN when nothing is in range). Kerbs are not
            counted: a robot in the middle of its lane is ~0.6 m from one, and leaving the lane
            shows in ``cte``.
        action: Action taken, ints in 0..5 (0 straight, 1 left 15°, 2 right 15°, 3 left 30°,
            4 right 30°, 5 brake).
        expert_action: The expert (classical planner) action for the same state, or -1 when
            unknown.
        value: Critic estimate V(s_t), NaN when the policy has no critic.
        reward: Reward received after the action of step ``t``.
        route_progress: Distance travelled along the reference path, metres.
        decision_latency_s: Wall-clock seconds per decision (preprocessing + flow + policy),
            NaN if not measured; for an agent that decides for a whole batch at once, the batch's
            time divided by its size (the compute per decision, not the wait of one robot).
        planning_latency_s: Wall-clock seconds of the classical planner per decision, NaN
            unless the planner ran.
        obstacle_in_corridor: True when a moving obstacle is in the path corridor and in
            sensor range at that step.
        success: The goal was reached.
        collision: The episode ended in a collision.
        collision_kind: What was hit (``pedestrian``, ``vehicle``, ``static``, ``kerb``), None
            without a collision.
        timeout: The episode was truncated by the time limit.
        route_length: Length of the reference route, metres.
        shortest_path_length: Length of the shortest collision-free path to the goal, metres.
        path_length_driven: Distance actually driven, metres.
        scenario_id: Scenario identifier from the suite.
        suite: Evaluation suite name (``sim``, ``extreme``, ``robustness``, ``urban``, ...).
        split: ``train`` or ``test``.
        seed: Training seed of the evaluated policy (the unit of statistical analysis; 0 for
            agents without training, such as the classical planner). Not the env's seed: that is
            ``extra["env_seed"]``.
        algo: Algorithm / policy name.
        dt: Seconds between decision steps.
        extra: Free-form JSON-serialisable per-episode metadata (weather, lighting, ...). The
            evaluation runner (:mod:`visnav.eval.runner`) sets ``env_seed`` (the seed the env was
            reset with: its sensor-noise stream), ``end`` (``goal``, ``collision``, ``battery`` or
            ``timeout``), ``route_completion`` and ``layout_kind``.
    """

    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    yaw_rate: np.ndarray
    cte: np.ndarray
    clearance: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    route_progress: np.ndarray
    success: bool
    collision: bool
    timeout: bool
    route_length: float
    shortest_path_length: float
    path_length_driven: float
    collision_kind: CollisionKind | None = None
    scenario_id: str | int = ""
    suite: str = ""
    split: str = ""
    seed: int = 0
    algo: str = ""
    expert_action: np.ndarray | None = None
    value: np.ndarray | None = None
    decision_latency_s: np.ndarray | None = None
    planning_latency_s: np.ndarray | None = None
    obstacle_in_corridor: np.ndarray | None = None
    dt: float = DECISION_DT_S
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._coerce_arrays()
        self._coerce_scalars()
        self.validate()

    @property
    def n_steps(self) -> int:
        """Number of decision steps ``T``."""
        return int(self.time.shape[0])

    def _coerce_arrays(self) -> None:
        n = len(np.asarray(self.time).reshape(-1))
        defaults: dict[str, Any] = {
            "expert_action": np.full(n, UNKNOWN_EXPERT_ACTION, dtype=np.int64),
            "value": np.full(n, np.nan),
            "decision_latency_s": np.full(n, np.nan),
            "planning_latency_s": np.full(n, np.nan),
            "obstacle_in_corridor": np.zeros(n, dtype=bool),
        }
        for name in STEP_FIELDS:
            raw = getattr(self, name)
            if raw is None:
                raw = defaults[name]
            if name in FLOAT_STEP_FIELDS:
                arr = _float_array(raw, name)
            elif name in INT_STEP_FIELDS:
                arr = _int_array(raw, name)
            else:
                arr = np.asarray(raw, dtype=bool).reshape(-1)
            setattr(self, name, arr)

    def _coerce_scalars(self) -> None:
        for name in ("success", "collision", "timeout"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise RecordError(f"{name}: expected a bool, got {value!r}")
            setattr(self, name, bool(value))
        for name in ("route_length", "shortest_path_length", "path_length_driven", "dt"):
            setattr(self, name, float(getattr(self, name)))
        self.seed = int(self.seed)
        if isinstance(self.scenario_id, np.integer):
            self.scenario_id = int(self.scenario_id)

    def validate(self) -> None:
        """Check lengths, value ranges and the consistency of the episode flags.

        Raises:
            RecordError: On the first problem found; the message names the field.
        """
        n = self.n_steps
        for name in STEP_FIELDS:
            if getattr(self, name).shape != (n,):
                raise RecordError(f"{name}: length {getattr(self, name).shape[0]} != len(time) {n}")
        if n and np.any(np.diff(self.time) <= 0):
            raise RecordError("time: must be strictly increasing")
        if n and (self.action.min() < 0 or self.action.max() >= N_ACTIONS):
            raise RecordError(f"action: values must be in 0..{N_ACTIONS - 1}")
        expert = self.expert_action
        if n and (expert.min() < UNKNOWN_EXPERT_ACTION or expert.max() >= N_ACTIONS):
            raise RecordError(f"expert_action: values must be -1 (unknown) or 0..{N_ACTIONS - 1}")
        for name in ("time", "x", "y", "yaw", "speed", "cte", "reward", "route_progress"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise RecordError(f"{name}: contains NaN or inf")
        if self.collision != (self.collision_kind is not None):
            raise RecordError("collision_kind: must be set exactly when collision is True")
        if self.collision_kind is not None and self.collision_kind not in COLLISION_KINDS:
            raise RecordError(f"collision_kind: {self.collision_kind!r} is not one of {COLLISION_KINDS}")
        if self.success and (self.collision or self.timeout):
            raise RecordError("success: cannot be True together with collision or timeout")
        for name in ("route_length", "shortest_path_length", "path_length_driven", "dt"):
            if not math.isfinite(getattr(self, name)):
                raise RecordError(f"{name}: must be finite")
        if self.route_length <= 0 or self.shortest_path_length <= 0:
            raise RecordError("route_length / shortest_path_length: must be > 0")
        if self.path_length_driven < 0:
            raise RecordError("path_length_driven: must be >= 0")
        if self.dt <= 0:
            raise RecordError("dt: must be > 0")

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dict of this trace (arrays as lists, NaN as None)."""
        out: dict[str, Any] = {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in FLOAT_STEP_FIELDS:
                out[f.name] = [_encode_float(v) for v in value.tolist()]
            elif f.name in STEP_FIELDS:
                out[f.name] = value.tolist()
            else:
                out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EpisodeTrace:
        """Rebuild a trace from :meth:`to_dict` output (e.g. one parsed JSONL line).

        Raises:
            RecordError: On a wrong schema name, a newer schema version, or unknown keys.
        """
        payload = dict(data)
        schema = payload.pop("schema", SCHEMA_NAME)
        version = payload.pop("schema_version", None)
        if schema != SCHEMA_NAME:
            raise RecordError(f"schema: expected {SCHEMA_NAME!r}, got {schema!r}")
        if not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
            raise RecordError(f"schema_version: {version!r} is not supported (<= {SCHEMA_VERSION})")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(payload) - known)
        if unknown:
            raise RecordError(f"unknown key(s) in episode record: {', '.join(unknown)}")
        for name in FLOAT_STEP_FIELDS:
            if payload.get(name) is not None:
                payload[name] = [_decode_float(v) for v in payload[name]]
        return cls(**payload)

    def to_json(self) -> str:
        """One JSONL line (no trailing newline), strict JSON."""
        return json.dumps(self.to_dict(), allow_nan=False, separators=(",", ":"))

    @classmethod
    def from_json(cls, line: str) -> EpisodeTrace:
        """Parse one JSONL line written by :meth:`to_json`."""
        return cls.from_dict(json.loads(line))


def write_jsonl(path: str | Path, traces: Iterable[EpisodeTrace]) -> int:
    """Write traces to ``path`` (overwriting), one JSON object per line.

    Returns:
        The number of episodes written.
    """
    count = 0
    with Path(path).open("w", encoding="utf-8") as handle:
        for trace in traces:
            handle.write(trace.to_json() + "\n")
            count += 1
    return count


def append_jsonl(path: str | Path, trace: EpisodeTrace) -> None:
    """Append one trace to ``path``; flushes the line so an interrupted run keeps it."""
    with Path(path).open("a", encoding="utf-8") as handle:
        handle.write(trace.to_json() + "\n")
        handle.flush()


def iter_jsonl(path: str | Path) -> Iterator[EpisodeTrace]:
    """Yield the traces of a JSONL file lazily; blank lines are skipped.

    Raises:
        RecordError: For a malformed line; the message gives the file and line number.
    """
    with Path(path).open(encoding="utf-8") as handle:
        for number, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            try:
                yield EpisodeTrace.from_json(line)
            except (json.JSONDecodeError, RecordError, TypeError) as exc:
                raise RecordError(f"{path}:{number}: {exc}") from exc


def read_jsonl(path: str | Path) -> list[EpisodeTrace]:
    """Read all traces of a JSONL file."""
    return list(iter_jsonl(path))


class TraceRecorder:
    """Collects an episode step by step and produces an :class:`EpisodeTrace`.

    Example::

        rec = TraceRecorder(dt=1 / 15)
        for t in ...:
            rec.record_step(time=t, x=..., y=..., ..., action=a, reward=r)
        trace = rec.finish(success=True, collision=False, timeout=False, route_length=..., ...)

    Optional step fields (``expert_action``, ``value``, latencies, ``obstacle_in_corridor``)
    may be left out of :meth:`record_step`; they are filled with -1 / NaN / False.
    """

    def __init__(self, dt: float = DECISION_DT_S) -> None:
        self.dt = dt
        self._steps: dict[str, list[Any]] = {name: [] for name in STEP_FIELDS}
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def record_step(self, **values: Any) -> None:
        """Append one decision step.

        Raises:
            RecordError: When a required step field is missing or a key is unknown.
        """
        unknown = sorted(set(values) - set(STEP_FIELDS))
        if unknown:
            raise RecordError(f"unknown step field(s): {', '.join(unknown)}")
        missing = sorted(set(STEP_FIELDS) - set(OPTIONAL_STEP_FIELDS) - set(values))
        if missing:
            raise RecordError(f"missing step field(s): {', '.join(missing)}")
        fill = {"expert_action": UNKNOWN_EXPERT_ACTION, "obstacle_in_corridor": False}
        for name in STEP_FIELDS:
            self._steps[name].append(values.get(name, fill.get(name, np.nan)))
        self._n += 1

    def finish(self, **scalars: Any) -> EpisodeTrace:
        """Build the trace from the recorded steps and the per-episode scalars."""
        return EpisodeTrace(**self._steps, dt=self.dt, **scalars)
