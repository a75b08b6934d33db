"""EpisodeTrace validation, TraceRecorder and the JSONL round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visnav.eval.records import (
    SCHEMA_VERSION,
    STEP_FIELDS,
    EpisodeTrace,
    RecordError,
    TraceRecorder,
    append_jsonl,
    read_jsonl,
    write_jsonl,
)


def assert_traces_equal(a: EpisodeTrace, b: EpisodeTrace) -> None:
    for name in STEP_FIELDS:
        left, right = getattr(a, name), getattr(b, name)
        assert left.dtype == right.dtype, name
        np.testing.assert_array_equal(left, right, err_msg=name)  # NaN == NaN here
    for name in (
        "success",
        "collision",
        "collision_kind",
        "timeout",
        "route_length",
        "shortest_path_length",
        "path_length_driven",
        "scenario_id",
        "suite",
        "split",
        "seed",
        "algo",
        "dt",
        "extra",
    ):
        assert getattr(a, name) == getattr(b, name), name


def test_defaults_fill_optional_step_fields(make_trace):
    trace = make_trace(n_steps=4)
    assert trace.n_steps == 4
    np.testing.assert_array_equal(trace.expert_action, [-1, -1, -1, -1])
    assert np.isnan(trace.value).all() and np.isnan(trace.decision_latency_s).all()
    assert trace.obstacle_in_corridor.dtype == bool and not trace.obstacle_in_corridor.any()
    assert trace.action.dtype == np.int64 and trace.cte.dtype == np.float64


def test_jsonl_round_trip_is_exact_and_strict_json(make_trace, tmp_path):
    rng = np.random.default_rng(3)
    n = 7
    value = rng.normal(size=n)
    value[2] = np.nan
    clearance = rng.uniform(0.3, 8, size=n)
    clearance[4] = np.inf
    traces = [
        make_trace(
            cte=rng.normal(0, 0.3, size=n),
            clearance=clearance,
            action=rng.integers(0, 6, size=n),
            expert_action=[0, -1, 2, 3, 4, 5, 1],
            value=value,
            decision_latency_s=rng.uniform(0.001, 0.01, size=n),
            obstacle_in_corridor=[False, True, True, False, False, True, False],
            reward=rng.normal(size=n),
            extra={"weather": "fog", "lighting": "night"},
        ),
        make_trace(
            n_steps=3,
            success=False,
            collision=True,
            collision_kind="pedestrian",
            path_length_driven=12.5,
            seed=4,
            scenario_id=17,
            suite="urban",
        ),
        make_trace(n_steps=0, success=False, timeout=True),
    ]
    path = tmp_path / "episodes.jsonl"
    assert write_jsonl(path, traces) == 3
    lines = path.read_text().splitlines()
    assert len(lines) == 3
    for line in lines:
        assert "NaN" not in line and "Infinity" not in line
        record = json.loads(line)
        assert record["schema"] == "visnav.episode" and record["schema_version"] == SCHEMA_VERSION
    assert json.loads(lines[0])["value"][2] is None
    assert json.loads(lines[0])["clearance"][4] == "inf"
    loaded = read_jsonl(path)
    for original, back in zip(traces, loaded, strict=True):
        assert_traces_equal(original, back)
    assert math.isinf(loaded[0].clearance[4])


def test_append_jsonl_accumulates(make_trace, tmp_path):
    path = tmp_path / "run.jsonl"
    for seed in range(3):
        append_jsonl(path, make_trace(seed=seed))
    assert [t.seed for t in read_jsonl(path)] == [0, 1, 2]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"action": [0, 1, 6]}, "action"),
        ({"action": [0, 1, 2], "expert_action": [0, -2, 1]}, "expert_action"),
        ({"action": [0, 1, 2], "cte": [0.0, 0.1]}, "cte"),
        ({"collision": True, "success": False}, "collision_kind"),
        ({"collision_kind": "vehicle"}, "collision_kind"),
        ({"success": False, "collision": True, "collision_kind": "tree"}, "collision_kind"),
        ({"timeout": True}, "success"),
        ({"route_length": 0.0}, "route_length"),
        ({"path_length_driven": float("nan")}, "path_length_driven"),
        ({"success": 1}, "success"),
        ({"action": [0.5, 1, 2]}, "action"),
    ],
)
def test_validation_names_the_field(make_trace, overrides, message):
    with pytest.raises(RecordError, match=message):
        make_trace(**overrides)


def test_time_must_increase(make_trace):
    with pytest.raises(RecordError, match="time"):
        make_trace(n_steps=3, time=[0.0, 0.1, 0.1])


def test_schema_checks_on_read(make_trace, tmp_path):
    record = make_trace(n_steps=2).to_dict()
    with pytest.raises(RecordError, match="schema_version"):
        EpisodeTrace.from_dict({**record, "schema_version": SCHEMA_VERSION + 1})
    with pytest.raises(RecordError, match="schema"):
        EpisodeTrace.from_dict({**record, "schema": "something.else"})
    with pytest.raises(RecordError, match="bogus"):
        EpisodeTrace.from_dict({**record, "bogus": 1})
    path = tmp_path / "bad.jsonl"
    path.write_text(json.dumps(record) + "\n\n{not json\n")
    with pytest.raises(RecordError, match=r"bad.jsonl:3"):
        read_jsonl(path)


def test_trace_recorder_builds_the_same_trace(make_trace):
    reference = make_trace(n_steps=5, expert_action=[0, 1, -1, 2, 0])
    recorder = TraceRecorder(dt=reference.dt)
    for t in range(reference.n_steps):
        step = {
            name: getattr(reference, name)[t]
            for name in STEP_FIELDS
            if name not in ("value", "decision_latency_s", "planning_latency_s", "obstacle_in_corridor")
        }
        recorder.record_step(**step)
    assert len(recorder) == 5
    built = recorder.finish(
        **{
            name: getattr(reference, name)
            for name in (
                "success",
                "collision",
                "timeout",
                "route_length",
                "shortest_path_length",
                "path_length_driven",
                "scenario_id",
                "suite",
                "split",
                "seed",
                "algo",
            )
        }
    )
    assert_traces_equal(reference, built)
    with pytest.raises(RecordError, match="missing"):
        recorder.record_step(time=1.0)
    with pytest.raises(RecordError, match="unknown"):
        recorder.record_step(**step, wheel_speed=1.0)


finite_or_nan = st.one_of(st.floats(-1e6, 1e6), st.just(float("nan")), st.just(float("inf")))


@settings(max_examples=30, deadline=None)
@given(
    values=st.lists(finite_or_nan, min_size=0, max_size=20),
    actions=st.lists(st.integers(0, 5), min_size=20, max_size=20),
)
def test_round_trip_property(make_trace, values, actions):
    n = len(values)
    trace = make_trace(
        n_steps=n,
        action=actions[:n],
        value=values,
        clearance=values,
        expert_action=actions[::-1][:n],
    )
    back = EpisodeTrace.from_json(trace.to_json())
    assert_traces_equal(trace, back)
