"""Deterministic suite evaluation: reset(options={"instances": ...}) of the vector env."""

from __future__ import annotations

import pytest

from visnav.algos.envs import make_vector_env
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
