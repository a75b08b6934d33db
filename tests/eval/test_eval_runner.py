"""The evaluation runner on real suite instances with a scripted agent."""

from __future__ import annotations

import numpy as np
import pytest

from visnav.demo import lane_keeper_action
from visnav.eval.metrics import aggregate_metrics
from visnav.eval.records import read_jsonl, write_jsonl
from visnav.eval.runner import evaluate
from visnav.sim.suite import get_suite


class LaneKeeper:
    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs, deterministic=True):
        return lane_keeper_action(obs)

    def value(self, obs):
        return 10.0


@pytest.fixture(scope="module")
def traces():
    return evaluate(lambda env: LaneKeeper(), "robustness", "test", episodes=6, algo="lane_keeper",
                    env_kwargs={"width": 32, "height": 32}, progress=False)


def test_one_trace_per_instance_in_suite_order(traces):
    ids = [si.id for si in get_suite("robustness", "test")[:6]]
    assert [t.scenario_id for t in traces] == ids
    assert all(t.algo == "lane_keeper" and t.split == "test" for t in traces)


def test_records_are_consistent_with_outcomes(traces, tmp_path):
    for t in traces:
        assert t.n_steps > 0
        assert np.all(np.diff(t.time) > 0)
        assert t.success == (t.extra["end"] == "goal")
        assert (t.collision_kind is not None) == t.collision
        if t.success:
            assert t.route_progress[-1] >= t.route_length - 0.35
        assert np.all(t.value == 10.0)
    m = aggregate_metrics(traces)
    assert m["nsr"] == pytest.approx(100.0 * np.mean([t.success for t in traces]))
    path = tmp_path / "ep.jsonl"
    write_jsonl(path, traces)
    again = read_jsonl(path)
    assert aggregate_metrics(again)["nsr"] == m["nsr"]
    assert [t.n_steps for t in again] == [t.n_steps for t in traces]


def test_speed_group_kwargs_reach_the_robot(traces):
    """robustness/speed groups set robot.v_ref: a straight driver's cruise speed follows it."""
    insts = get_suite("robustness", "test")[:6]
    checked = 0
    for si, t in zip(insts, traces, strict=True):
        v_ref = si.env_kwargs["robot"]["v_ref"]
        if t.success:
            assert np.max(t.speed) == pytest.approx(v_ref, rel=0.05)
            checked += 1
    assert checked >= 1
