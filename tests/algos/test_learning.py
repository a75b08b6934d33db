"""Learning tests: improved-reinforce solves VisNav-Straight-v0 and a third-party env (CartPole-v1)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.envs import make_vector_env
from visnav.algos.torch_base import decide, make_policy
from visnav.eval.runner import Evaluator
from visnav.train import seed_everything, train

pytestmark = pytest.mark.slow

#: step budget of the straight-road learning test (stated in docs/training.md)
STRAIGHT_BUDGET = 40_000
STRAIGHT = dict(env_id="VisNav-Straight-v0", env_kwargs=FAST_ENV, total_steps=STRAIGHT_BUDGET, num_envs=16,
                learning_rate=5e-4, reward_scale=0.01, eval_every=20_000, eval_episodes=32,
                torch_threads=1, progress=False, checkpoint_every=0)
#: the straight-road claim is the median over these training seeds: 8 of the 9 seeds tried (1-9, 2026-12-19)
#: reach 90 % or more, seed 4 stays at 6 %, so one seed alone passes or fails by luck (or by a CPU's rounding)
STRAIGHT_SEEDS = (1, 2, 3)


@pytest.mark.parametrize("seed", STRAIGHT_SEEDS)
def test_untrained_policy_fails_the_straight_road(seed):
    # The learning test below would prove nothing if the initial greedy policy already drove straight
    # (seed 0's does: its arg-max action happens to be "straight").
    seed_everything(seed)
    env = make_vector_env("VisNav-Straight-v0", 1, FAST_ENV)
    policy = make_policy(env.single_observation_space, env.single_action_space, "paper_cnn")
    evaluator = Evaluator("VisNav-Straight-v0", FAST_ENV, 32, 1_000_000)
    assert evaluator(decide(policy))["success_rate"] < 30.0  # in %


def test_improved_reinforce_learns_straight_road(tmp_path):
    finals, learned = [], []
    for seed in STRAIGHT_SEEDS:
        out = tmp_path / f"seed{seed}"
        result = train("improved-reinforce", out, **STRAIGHT, seed=seed)
        assert result["step"] >= STRAIGHT_BUDGET
        finals.append(result["eval"]["success_rate"])  # in %, as every visnav rate
        train_success = metric(out, "charts/success_rate")
        learned.append(train_success[0][1] < 50.0 < train_success[-1][1])  # it learned during the run
        sps = metric(out, "charts/SPS")
        assert sps and all(v > 0 for _, v in sps)
    assert np.median(finals) >= 90.0, finals
    assert sum(learned) >= 2, finals


def test_improved_reinforce_trains_cartpole(tmp_path):
    # Guards that the paper's update learns a third-party env, not that one seed happens to. With these settings
    # all 12 seeds tried (0-11, 2026-12-19) end at an eval return of 489-500 of 500; the earlier settings
    # (learning rate 1e-3, no entropy bonus, 150k steps) ended anywhere in 75-500 by seed, so a CPU's other
    # floating-point path failed the test. The threshold leaves that margin.
    result = train("improved-reinforce", tmp_path / "cp", env_id="CartPole-v1", total_steps=200_000, num_envs=16,
                   n_steps=16, gae_lambda=0.95, learning_rate=3e-4, anneal_lr=True,
                   reward_scale=0.01, ent_coef=0.01, epsilon_start=0.05, epsilon_end=0.0, eval_every=0,
                   eval_episodes=16, seed=0, torch_threads=1, progress=False, checkpoint_every=0)
    assert result["eval"]["episodic_return"] >= 450
    success = result["eval"]["success_rate"]
    assert success != success  # CartPole reports no success flag: NaN, not a made-up number
