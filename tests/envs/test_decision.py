"""Decision rules: arg-max, and the interpolation rule that hands the policy's probabilities to the env."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from visnav.envs.action import ActionConfig, InterpolatedActions
from visnav.envs.decision import SCORE_TEMPERATURE, DecisionRule
from visnav.envs.nav_env import VisNavEnv
from visnav.sim.robot import RobotConfig, discrete_wheel_table

LOGITS = arrays(np.float64, (3, 6), elements=st.floats(-25.0, 25.0, allow_nan=False))


def softmax(x: np.ndarray) -> np.ndarray:
    e = np.exp(x - x.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def interpolation_part(rule: DecisionRule, n: int) -> InterpolatedActions:
    action = rule.env_kwargs()["action"]
    cfg = ActionConfig(**action)
    return InterpolatedActions(cfg, RobotConfig(), n)


@given(LOGITS)
@settings(max_examples=60, deadline=None)
def test_interpolation_executes_the_probability_weighted_mean_of_the_wheel_commands(logits):
    rule = DecisionRule("interpolation")
    scores = rule.commands(logits)
    assert scores.dtype == np.float32 and scores.shape == (3, 6) and np.all(np.abs(scores) <= 1.0)
    wheels = interpolation_part(rule, 3).wheels(scores)
    expected = softmax(logits) @ discrete_wheel_table(RobotConfig().v_ref)
    # float32 scores of log p / 30 lose ~1e-7 relative precision; the clip cuts only p < e^-30
    np.testing.assert_allclose(wheels, expected, atol=1e-4)


@given(LOGITS)
@settings(max_examples=30, deadline=None)
def test_argmax_rule_is_the_most_probable_action_and_discrete_action_agrees(logits):
    argmax, interp = DecisionRule(), DecisionRule("interpolation")
    np.testing.assert_array_equal(argmax.commands(logits), logits.argmax(axis=1))
    for row in range(3):
        top = int(logits[row].argmax())
        if np.sort(logits[row])[-2] < logits[row, top] - 1e-3:  # no near-tie that float32 rounding could flip
            assert interp.discrete_action(interp.commands(logits)[row]) == top
        assert argmax.discrete_action(np.int64(top)) == top


def test_smoothing_blends_with_the_previous_command():
    rule = DecisionRule("interpolation", smoothing=0.5)
    part = interpolation_part(rule, 1)
    table = discrete_wheel_table(RobotConfig().v_ref)
    straight, brake = np.full((1, 6), -20.0), np.full((1, 6), -20.0)
    straight[0, 0], brake[0, 5] = 20.0, 20.0
    np.testing.assert_allclose(part.wheels(rule.commands(straight)), table[[0]], atol=1e-6)
    np.testing.assert_allclose(part.wheels(rule.commands(brake)), 0.5 * table[[0]], atol=1e-6)


def test_env_kwargs_select_the_interpolation_mode_and_keep_the_rest():
    base = {"width": 32, "height": 32, "action_mode": "discrete", "action": {"max_speed": 3.0}}
    assert DecisionRule().env_kwargs(base) == base
    kwargs = DecisionRule("interpolation", 0.3).env_kwargs(base)
    assert "action_mode" not in kwargs and kwargs["width"] == 32
    assert kwargs["action"] == {"max_speed": 3.0, "mode": "interpolation",
                                "interpolation_temperature": SCORE_TEMPERATURE, "interpolation_smoothing": 0.3}
    env = VisNavEnv(layout="straight", **kwargs)
    try:
        assert env.action_space.shape == (6,)
        env.reset(seed=0)
        env.step(DecisionRule("interpolation").commands(np.zeros((1, 6)))[0])
    finally:
        env.close()


def test_from_config_and_bad_rules():
    assert DecisionRule.from_config({}) == DecisionRule()
    assert DecisionRule.from_config({"interpolation_smoothing": 0.4}) == DecisionRule()
    assert DecisionRule.from_config({"decision_rule": "interpolation", "interpolation_smoothing": 0.4}) == \
        DecisionRule("interpolation", 0.4)
    with pytest.raises(ValueError, match="'softmax' is not one of argmax, interpolation"):
        DecisionRule("softmax")
    with pytest.raises(ValueError, match="smoothing 1.0 must be in"):
        DecisionRule("interpolation", 1.0)
