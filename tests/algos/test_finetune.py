"""The staged fine-tune of improved-reinforce (visnav.algos.finetune)."""

from __future__ import annotations

import pytest
import torch

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.finetune import FineTune, FinetuneConfig, actor_parameters, critic_parameters
from visnav.algos.torch_base import load_policy
from visnav.config import ConfigError
from visnav.train import train

RUN = dict(env_id="VisNav-Straight-v0", env_kwargs=FAST_ENV, num_envs=8, learning_rate=1e-3, reward_scale=0.01,
           eval_every=0, eval_episodes=2, progress=False, log_every=40)


@pytest.fixture(scope="module")
def warm_start(tmp_path_factory):
    out = tmp_path_factory.mktemp("warm") / "run"
    train("improved-reinforce", out, total_steps=400, seed=0, checkpoint_every=0, **RUN)
    return out


def _flat(params) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in params])


def test_schedule_freezes_then_ramps_the_actor_and_halves_the_anchor(warm_start):
    cfg = FinetuneConfig(finetune_from=str(warm_start), finetune_critic_steps=100, finetune_ramp_steps=200,
                         finetune_kl_coef=0.4, finetune_kl_halflife=1000)
    ft = FineTune(cfg)
    assert [ft.actor_lr_scale(s) for s in (0, 99, 100, 200, 300, 10_000)] == [0.0, 0.0, 0.0, 0.5, 1.0, 1.0]
    assert ft.kl_coef(0) == pytest.approx(0.4) and ft.kl_coef(1000) == pytest.approx(0.2)
    assert ft.kl_coef(3000) == pytest.approx(0.05)


def test_critic_only_phase_leaves_the_actor_and_encoder_at_the_warm_start(warm_start, tmp_path):
    reference, _ = load_policy(warm_start)
    out = tmp_path / "ft"
    train("improved-reinforce", out, total_steps=400, seed=1, checkpoint_every=0, finetune_from=str(warm_start),
          finetune_critic_steps=10_000, **RUN)
    tuned, _ = load_policy(out)
    assert torch.equal(_flat(actor_parameters(tuned)), _flat(actor_parameters(reference)))
    assert not torch.equal(_flat(critic_parameters(tuned)), _flat(critic_parameters(reference)))


def test_after_the_critic_phase_the_actor_learns_and_the_kl_anchor_is_logged(warm_start, tmp_path):
    reference, _ = load_policy(warm_start)
    out = tmp_path / "ft"
    train("improved-reinforce", out, total_steps=800, seed=1, checkpoint_every=0, finetune_from=str(warm_start),
          finetune_critic_steps=200, finetune_ramp_steps=200, finetune_kl_coef=0.5, **RUN)
    tuned, _ = load_policy(out)
    assert not torch.equal(_flat(actor_parameters(tuned)), _flat(actor_parameters(reference)))
    kl = metric(out, "losses/finetune_kl")
    assert kl and all(v >= -1e-6 for _, v in kl)
    assert kl[0][1] < 1e-4  # the policy starts as the warm start: no divergence yet
    assert max(v for _, v in kl) > kl[0][1]


def test_staged_options_need_a_warm_start_and_a_fitting_network(warm_start):
    with pytest.raises(ConfigError, match="finetune_from"):
        train("improved-reinforce", "/nonexistent/never", finetune_critic_steps=100)
    with pytest.raises(ConfigError, match="finetune_kl_coef"):
        FinetuneConfig(finetune_from="x", finetune_kl_coef=-1.0).check_finetune()
    with pytest.raises(ConfigError, match="does not fit"):
        train("improved-reinforce", "/tmp/never_written_ft", total_steps=80, finetune_from=str(warm_start),
              **{**RUN, "env_kwargs": {"width": 48, "height": 48}})


def test_a_fine_tune_is_reproducible(warm_start, tmp_path):
    runs = [train("improved-reinforce", tmp_path / name, total_steps=320, seed=3, checkpoint_every=0,
                  finetune_from=str(warm_start), finetune_ramp_steps=80, finetune_kl_coef=0.2, **RUN)
            for name in ("a", "b")]
    ta, tb = (load_policy(r["checkpoint"])[0] for r in runs)
    assert torch.equal(_flat(ta.parameters()), _flat(tb.parameters()))
