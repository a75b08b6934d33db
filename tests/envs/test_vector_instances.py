"""Deterministic suite evaluation: reset(options={"instances": ...}) and the suite Evaluator."""

from __future__ import annotations

import numpy as np
import pytest

from visnav.algos.envs import make_vector_env
from visnav.algos.evaluation import Evaluator
from visnav.sim.suite import select_instances

SMALL = {"width": 32, "height": 32}


def test_reset_starts_each_instance_on_the_chosen_scenario():
    test_ids = [si.id for si in select_instances("sim", "test")]
    envs = make_vector_env("VisNav-Suite-v0", 3, {"split": "test", **SMALL})
    envs.reset(seed=0, options={"instances": [5, 0, 203]})
    assert [inst.instance_id for inst in envs.instances] == [test_ids[5], test_ids[0], test_ids[203 % 200]]


def test_instance_option_is_checked():
    envs = make_vector_env("VisNav-Suite-v0", 2, {"split": "test", **SMALL})
    with pytest.raises(ValueError, match="expected 2"):
        envs.reset(seed=0, options={"instances": [1]})
    straight = make_vector_env("VisNav-Straight-v0", 2, SMALL)
    with pytest.raises(ValueError, match="suite"):
        straight.reset(seed=0, options={"instances": [0, 1]})


def test_suite_evaluator_runs_the_first_n_scenarios_in_order():
    seen: list[str] = []
    evaluator = Evaluator("VisNav-Suite-v0", {"split": "test", **SMALL}, 4, 0)

    def brake(obs):
        if not seen:
            seen.extend(inst.instance_id for inst in evaluator.env.instances)
        return np.full(4, 5)

    result = evaluator(brake)
    assert seen == [si.id for si in select_instances("sim", "test")[:4]]
    assert result["success_rate"] == 0.0  # braking never reaches a goal
    assert evaluator.last_successes.tolist() == [False] * 4


def test_evaluator_keeps_each_instances_success_in_order():
    evaluator = Evaluator("VisNav-Straight-v0", SMALL, 3, 0)
    result = evaluator(lambda obs: np.where(np.arange(3) == 1, 5, 0))  # instance 1 brakes, the others drive on
    flags = evaluator.last_successes
    assert flags.tolist() == [True, False, True] and flags.mean() == pytest.approx(result["success_rate"])
    cut = Evaluator("VisNav-Straight-v0", SMALL, 2, 0, max_steps=3)  # nobody finishes: no flags to pair
    cut(lambda obs: np.zeros(2, dtype=np.int64))
    assert cut.last_successes is None
