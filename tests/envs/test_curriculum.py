"""``curriculum``: suite instances drawn partly in proportion to the learner's failures."""

from __future__ import annotations

import collections

import gymnasium as gym
import numpy as np
import pytest

import visnav  # noqa: F401
from visnav.algos.envs import make_vector_env
from visnav.config import ConfigError
from visnav.envs.config import EnvConfig
from visnav.envs.suite_source import SuiteSource
from visnav.sim.robot import BRAKE_ACTION

SMALL = {"width": 16, "height": 16}


def _combo_counts(source: SuiteSource, draws: int, seed: int = 0) -> collections.Counter:
    rng = np.random.default_rng(seed)
    ids = {si.id: si.combination for si in source.instances}
    return collections.Counter(ids[source.draw(rng).instance_id] for _ in range(draws))


def test_reported_failures_shift_the_draws_to_their_combination():
    source = SuiteSource(EnvConfig(layout="suite", split="test", curriculum=0.5))
    hard = source.combinations[0]
    instance = next(source.instance(k) for k, si in enumerate(source.instances) if si.combination == hard)
    for _ in range(30):
        source.report(instance, success=False)
    for k, si in enumerate(source.instances):  # one success on every other combination
        if si.combination != hard and source.episodes[source.combinations.index(si.combination)] == 0:
            source.report(source.instance(k), success=True)
    weights = source.failure_weights()
    # Laplace rates: 31/32 for the failed combination, 1/3 for the others
    uniform = sum(si.combination == hard for si in source.instances) / len(source.instances)
    expected = 0.5 * uniform + 0.5 * weights[0]
    assert weights[0] == pytest.approx((31 / 32) / (31 / 32 + (len(weights) - 1) / 3))
    share = _combo_counts(source, 4000)[hard] / 4000
    assert share == pytest.approx(expected, abs=0.02)
    assert share > 1.5 * uniform


def test_no_curriculum_keeps_the_uniform_draws_and_their_random_stream():
    plain = SuiteSource(EnvConfig(layout="suite", split="test"))
    for k in range(50):
        plain.report(plain.instance(k), success=False)
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    drawn = [plain.draw(rng_a).instance_id for _ in range(20)]
    assert drawn == [plain.instances[int(rng_b.integers(len(plain.instances)))].id for _ in range(20)]


def test_both_envs_report_episode_outcomes_to_their_source():
    env = gym.make("VisNav-Suite-v0", split="test", curriculum=0.5, stuck_timeout_s=0.2, **SMALL)
    env.reset(seed=0)
    for _ in range(3):  # braking from the start: stuck after 0.2 s, a failed episode
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(BRAKE_ACTION)
        env.reset()
    source = env.unwrapped._source
    assert source.episodes.sum() == 3 and source.failures.sum() == 3
    envs = make_vector_env("VisNav-Suite-v0", 2, {"split": "test", "curriculum": 0.5, "stuck_timeout_s": 0.2,
                                                   **SMALL})
    envs.reset(seed=0)
    for _ in range(12):
        envs.step(np.full(2, BRAKE_ACTION))
    vsource = envs.unwrapped._source
    assert vsource.episodes.sum() >= 4 and vsource.failures.sum() == vsource.episodes.sum()
    envs.close()


def test_curriculum_is_validated():
    with pytest.raises(ConfigError, match="curriculum"):
        EnvConfig(layout="suite", curriculum=1.5)
    with pytest.raises(ConfigError, match="curriculum: needs the suite"):
        EnvConfig(layout="straight", curriculum=0.5)
