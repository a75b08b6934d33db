"""Planner-labelled imitation (the DAgger-style warm start of improved-reinforce)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.algos.conftest import FAST_ENV, metric
from visnav.algos.envs import make_vector_env
from visnav.algos.imitation import (
    ExpertLabeller,
    LabelledBuffer,
    PhotometricJitter,
    cost_logits,
    fatal_actions,
    imitation_loss,
    soft_targets,
    takeover_mask,
)
from visnav.algos.planner import ClassicalPlanner, PlannerConfig
from visnav.config import ConfigError
from visnav.train import train


def _batch(values: list[int]) -> dict[str, np.ndarray]:
    v = np.asarray(values)
    return {"rgb": np.repeat(v.astype(np.uint8)[:, None, None, None], 3, axis=1),
            "state": v.astype(np.float32)[:, None]}


def _onehot(values: list[int], n: int = 8) -> np.ndarray:
    return np.eye(n, dtype=np.float32)[values]


def test_buffer_overwrites_the_oldest_states_and_keeps_targets_aligned():
    buf = LabelledBuffer(5, _batch([0, 0]), n_actions=8)
    buf.add(_batch([1, 2, 3]), _onehot([1, 2, 3]))
    assert buf.size == 3
    buf.add(_batch([4, 5, 6, 7]), _onehot([4, 5, 6, 7]))
    assert buf.size == 5
    assert sorted(buf.targets.argmax(1).tolist()) == [3, 4, 5, 6, 7]  # 1 and 2 were overwritten
    obs, targets, fatal = buf.sample(64, np.random.default_rng(0))
    assert obs["rgb"].dtype.is_floating_point is False and obs["rgb"].shape == (5, 3, 1, 1)
    assert fatal.dtype == torch.bool and not fatal.any()  # added without masks: nothing marked
    # every sampled state carries its own target
    labels = targets.argmax(1).numpy()
    np.testing.assert_array_equal(obs["state"][:, 0].numpy().astype(int), labels)
    np.testing.assert_array_equal(obs["rgb"][:, 0, 0, 0].numpy().astype(int), labels)


def test_buffer_keeps_each_states_fatal_mask_with_it():
    buf = LabelledBuffer(4, _batch([0]), n_actions=8)
    values = [1, 2, 3, 4, 5, 6]
    buf.add(_batch(values), _onehot(values), np.eye(8, dtype=bool)[[(v + 1) % 8 for v in values]])
    obs, _, fatal = buf.sample(32, np.random.default_rng(1))
    np.testing.assert_array_equal(fatal.numpy().argmax(1), (obs["state"][:, 0].numpy().astype(int) + 1) % 8)
    assert fatal.sum(1).eq(1).all()


def test_buffer_rejects_zero_capacity():
    with pytest.raises(ConfigError, match="imitation_buffer"):
        LabelledBuffer(0, _batch([0]), n_actions=6)


def test_soft_targets_rank_actions_by_cost():
    costs = np.array([[0.0, 0.05, 1.0, 1000.0, 0.0, 3.0], [5.0, 5.0, 5.0, 5.0, 5.0, 5.0]])
    t = soft_targets(costs, 0.1)
    np.testing.assert_allclose(t.sum(1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(t[0, 1] / t[0, 0], np.exp(-0.5), rtol=1e-5)  # a near-tie keeps mass
    assert t[0, 3] == 0.0 and t[0, 0] == t[0, 4]  # a predicted collision gets none; equal costs, equal mass
    np.testing.assert_allclose(t[1], 1 / 6, rtol=1e-6)  # all equal: uniform
    assert np.argmax(soft_targets(costs, 10.0)[0]) in (0, 4) and soft_targets(costs, 10.0)[0, 3] < 1e-20


def test_imitation_loss_is_cross_entropy_for_one_hot_and_soft_targets():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 3.0]])
    labels = torch.tensor([0, 2])
    np.testing.assert_allclose(imitation_loss(logits, torch.eye(3)[labels]).item(),
                               torch.nn.functional.cross_entropy(logits, labels).item(), rtol=1e-6)
    soft = torch.tensor([[0.5, 0.5, 0.0], [0.2, 0.0, 0.8]])
    expected = -(soft * torch.log_softmax(logits, 1)).sum(1).mean()
    np.testing.assert_allclose(imitation_loss(logits, soft).item(), expected.item(), rtol=1e-6)


def test_sharp_weight_counts_sure_targets_more():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 3.0], [0.0, 1.0, 0.0]])
    targets = torch.tensor([[1.0, 0.0, 0.0], [1 / 3, 1 / 3, 1 / 3], [0.0, 0.7, 0.3]])
    ce = -(targets * torch.log_softmax(logits, 1)).sum(1)
    weights = torch.tensor([1.0 + 4.0, 1.0, 1.0 + 4.0 * (0.7 - 1 / 3) / (2 / 3)])  # one-hot 1 + w, uniform 1
    np.testing.assert_allclose(imitation_loss(logits, targets, sharp_weight=4.0).item(),
                               ((weights * ce).sum() / weights.sum()).item(), rtol=1e-6)
    assert imitation_loss(logits, targets, sharp_weight=0.0).item() == pytest.approx(ce.mean().item())
    # the sure state's gradient grows relative to the near-tie's
    x = logits.clone().requires_grad_(True)
    plain = torch.autograd.grad(imitation_loss(x, targets), x)[0]
    sharp = torch.autograd.grad(imitation_loss(x, targets, sharp_weight=4.0), x)[0]
    assert sharp[0].abs().sum() / sharp[1].abs().sum() > 4 * plain[0].abs().sum() / plain[1].abs().sum()


def test_cost_logits_are_minus_log1p_of_the_excess_cost():
    costs = np.array([[2.0, 2.15, 1002.0, 2.0, 3.5, 2.3]])
    logits = cost_logits(costs, 0.15)
    np.testing.assert_allclose(logits[0], -np.log1p(np.array([0.0, 0.15, 1000.0, 0.0, 1.5, 0.3]) / 0.15), rtol=1e-6)
    assert logits.dtype == np.float32 and logits[0, 0] == 0.0 and logits[0, 1] == pytest.approx(-np.log(2))
    assert -9.0 < logits[0, 2] < -8.5  # a predicted collision: far below, not thousands below
    np.testing.assert_allclose(cost_logits(costs + 50.0, 0.15), logits)  # only the excess matters


def test_cost_regression_is_a_centred_squared_error():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 3.0]])
    targets = torch.tensor([[0.0, -0.7, -8.8], [-2.0, 0.0, -0.5]])
    error = logits - targets
    centred = error - error.mean(1, keepdim=True)
    np.testing.assert_allclose(imitation_loss(logits, targets, regression=True).item(),
                               0.5 * centred.pow(2).mean().item(), rtol=1e-6)
    # a common shift of a state's logits changes neither the policy nor the loss
    shifted = logits + torch.tensor([[5.0], [-3.0]])
    assert imitation_loss(shifted, targets, regression=True).item() == pytest.approx(
        imitation_loss(logits, targets, regression=True).item(), rel=1e-6)
    assert imitation_loss(targets + 1.0, targets, regression=True).item() == pytest.approx(0.0, abs=1e-10)


def test_cost_regression_picks_the_least_expected_cost_where_states_look_alike():
    """Two states the actor cannot tell apart (one shared logit vector). In 3 of 4 the planner finds action 0
    best by a hair over action 1; in the 4th action 0 collides. The cross-entropy's fit still prefers action
    0 (most often near the best); the regression's fit prefers action 1 (least expected cost)."""
    costs = np.array([[0.0, 0.2, 1.0]] * 3 + [[1000.0, 0.0, 1.0]])
    fits = {}
    for regression in (False, True):
        targets = torch.from_numpy(cost_logits(costs, 0.15) if regression else soft_targets(costs, 0.15))
        shared = torch.zeros(1, 3, requires_grad=True)
        optimizer = torch.optim.Adam([shared], lr=0.05)
        for _ in range(2000):
            optimizer.zero_grad()
            imitation_loss(shared.expand(4, 3), targets, regression=regression).backward()
            optimizer.step()
        fits[regression] = shared.detach()[0]
    assert fits[False].argmax() == 0
    assert fits[True].argmax() == 1
    # the regression's fit is the mean target, centred
    mean = cost_logits(costs, 0.15).mean(0)
    np.testing.assert_allclose((fits[True] - fits[True].mean()).numpy(), mean - mean.mean(), atol=1e-3)


def test_fatal_actions_are_those_far_above_the_cheapest_and_never_the_cheapest():
    costs = np.array([[0.0, 0.05, 251.0, 1000.0, 250.0, 3.0], [900.0, 1300.0, 1000.0, 1151.0, 2000.0, 1150.0]])
    np.testing.assert_array_equal(fatal_actions(costs, 250.0), [[False, False, True, True, False, False],
                                                                [False, True, False, True, True, False]])
    assert not fatal_actions(np.full((3, 6), 1000.0), 250.0).any()  # all equally bad: none stands out


def test_unlikelihood_adds_minus_log_of_the_safe_mass():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 0.5, 3.0]])
    soft = torch.tensor([[0.5, 0.5, 0.0], [0.2, 0.0, 0.8]])
    fatal = torch.tensor([[False, False, True], [False, True, False]])
    probs = torch.softmax(logits, 1)
    safe = 1 - (probs * fatal).sum(1)
    expected = imitation_loss(logits, soft) - 2.0 * torch.log(safe).mean()
    np.testing.assert_allclose(imitation_loss(logits, soft, fatal, 2.0).item(), expected.item(), rtol=1e-6)
    assert imitation_loss(logits, soft, fatal, 0.0).item() == imitation_loss(logits, soft).item()
    # a state where the actor puts almost all its mass on the fatal action is punished hard, and the
    # gradient moves mass off it faster than the cross-entropy alone does
    sure = torch.tensor([[-5.0, 6.0, -5.0]], requires_grad=True)
    target, bad = torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([[False, True, False]])
    assert imitation_loss(sure, target, bad, 1.0).item() > imitation_loss(sure, target).item() + 10
    grad_ce = torch.autograd.grad(imitation_loss(sure, target), sure)[0]
    grad_ul = torch.autograd.grad(imitation_loss(sure, target, bad, 1.0), sure)[0]
    assert grad_ul[0, 1] > 1.5 * grad_ce[0, 1] > 0


def test_training_applies_the_unlikelihood_to_the_planners_fatal_actions(tmp_path, monkeypatch):
    import visnav.algos.improved_reinforce as ir

    calls = []
    original = ir.imitation_loss

    def spy(logits, targets, fatal=None, fatal_coef=0.0, sharp_weight=0.0, regression=False):
        assert sharp_weight == 2.0 and not regression  # every imitation term gets the run's settings
        calls.append((fatal_coef, fatal.shape, bool(fatal.all(1).any()), bool((targets[fatal] < 1e-6).all()),
                      int(fatal.sum())))
        return original(logits, targets, fatal, fatal_coef, sharp_weight)

    monkeypatch.setattr(ir, "imitation_loss", spy)
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=480,
          num_envs=8, imitation_steps=400, imitation_updates=1, imitation_batch_size=32, imitation_temperature=0.15,
          imitation_fatal_coef=0.5, imitation_sharp_weight=2.0, finetune_imitation_coef=1.0, eval_every=0,
          eval_episodes=2, seed=0, progress=False, checkpoint_every=0)
    # 12 updates: 10 imitating (rollout + 1 replayed batch), 2 fine-tuning (1 replayed batch)
    assert len(calls) == 10 * 2 + 2
    assert all(coef == 0.5 and shape[1] == 6 and not all_fatal and zero_target
               for coef, shape, all_fatal, zero_target, _ in calls)
    assert sum(c[-1] for c in calls) > 0  # hard turns off the curve's road are fatal: masks are not all empty


def test_cost_regression_trains_on_the_labellers_cost_logits(tmp_path, monkeypatch):
    import visnav.algos.improved_reinforce as ir

    calls = []
    original = ir.imitation_loss

    def spy(logits, targets, fatal=None, fatal_coef=0.0, sharp_weight=0.0, regression=False):
        calls.append((regression, float(targets.max(1).values.abs().max()), float(targets.min())))
        return original(logits, targets, fatal, fatal_coef, sharp_weight, regression)

    monkeypatch.setattr(ir, "imitation_loss", spy)
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=480,
          num_envs=8, imitation_steps=400, imitation_updates=1, imitation_batch_size=32, imitation_temperature=0.15,
          imitation_objective="cost_regression", finetune_imitation_coef=1.0, eval_every=0, eval_episodes=2,
          seed=0, progress=False, checkpoint_every=0)
    assert len(calls) == 10 * 2 + 2  # rollout and replay while imitating, replay while fine-tuning
    # every target row is a cost logit vector: 0 at the cheapest action, negative elsewhere, and the curve's
    # hard turns off the road are priced as collisions (about −8.8)
    assert all(regression and row_max == 0.0 for regression, row_max, _ in calls)
    assert min(low for *_, low in calls) < -8.0


def test_imitation_objective_is_checked():
    with pytest.raises(ConfigError, match="imitation_objective: 'mse' is not one of cross_entropy, cost_regression"):
        train("improved-reinforce", "/nonexistent/never", imitation_objective="mse")
    for bad in ({}, {"imitation_sharp_weight": 1.0}, {"imitation_choice_weight": 0.5}):
        settings = {"imitation_temperature": 0.15, **bad} if bad else {}
        with pytest.raises(ConfigError, match="imitation_objective: cost_regression needs"):
            train("improved-reinforce", "/nonexistent/never", imitation_objective="cost_regression", **settings)


def test_fatal_settings_are_checked():
    with pytest.raises(ConfigError, match="imitation_fatal_coef"):
        train("improved-reinforce", "/nonexistent/never", imitation_fatal_coef=-1.0)
    with pytest.raises(ConfigError, match="imitation_fatal_margin"):
        train("improved-reinforce", "/nonexistent/never", imitation_fatal_margin=0.0)
    with pytest.raises(ConfigError, match="imitation_sharp_weight"):
        train("improved-reinforce", "/nonexistent/never", imitation_sharp_weight=-1.0)


def test_labeller_matches_a_planner_driving_the_same_instance():
    envs = make_vector_env("VisNav-Straight-v0", 2, FAST_ENV)
    envs.reset(seed=5)
    labeller = ExpertLabeller(envs)
    reference = ClassicalPlanner()
    reference.reset(envs.sim, 1)
    for _ in range(30):
        labels, targets = labeller()
        assert labels.shape == (2,) and labels.dtype == np.int64
        assert labels[1] == reference.act(envs.sim, 1)
        np.testing.assert_array_equal(targets.argmax(1), labels)  # one-hot at temperature 0
        envs.step(labels)


def test_soft_labeller_puts_the_most_mass_on_the_planners_action():
    envs = make_vector_env("VisNav-Curve-v0", 3, FAST_ENV)
    envs.reset(seed=3)
    labeller = ExpertLabeller(envs, temperature=0.2)
    spread = []
    for _ in range(40):
        labels, targets = labeller()
        assert targets.shape == (3, 6) and np.allclose(targets.sum(1), 1.0, rtol=1e-5)
        # the planner's choice is the cheapest action, so it gets the largest share (ties aside)
        np.testing.assert_allclose(targets[np.arange(3), labels], targets.max(1), rtol=1e-6)
        spread.append((targets > 0.05).sum(1))
        envs.step(labels)
    assert np.mean(spread) > 1.2  # near-ties share the mass: not one-hot


def test_choice_weight_moves_that_share_of_the_soft_target_onto_the_planners_choice():
    soft_envs, mixed_envs = (make_vector_env("VisNav-Curve-v0", 3, FAST_ENV) for _ in range(2))
    soft_envs.reset(seed=3)
    mixed_envs.reset(seed=3)
    soft, mixed = ExpertLabeller(soft_envs, temperature=0.2), ExpertLabeller(mixed_envs, 0.2, choice_weight=0.3)
    for _ in range(25):
        labels, soft_targets_ = soft()
        mixed_labels, targets = mixed()
        np.testing.assert_array_equal(mixed_labels, labels)  # same planner, same states
        expected = 0.7 * soft_targets_
        expected[np.arange(3), labels] += 0.3
        np.testing.assert_allclose(targets, expected, atol=1e-6)
        assert targets.dtype == np.float32
        soft_envs.step(labels)
        mixed_envs.step(labels)
    with pytest.raises(ConfigError, match="imitation_choice_weight"):
        train("improved-reinforce", "/nonexistent/never", imitation_choice_weight=1.5)


@pytest.mark.parametrize(("options", "settings"), [
    ({"first_hold": 6}, {"first_steps": 6}),
    ({"planner": {"soft_kerb": 0.6, "soft_static": 1.1}}, {"soft_kerb": 0.6, "soft_static": 1.1}),
    ({"planner": {"continuation_temperature": 0.3}}, {"continuation_temperature": 0.3}),
])
def test_labeller_prices_actions_as_the_planner_it_is_configured_to_be(options, settings):
    from dataclasses import replace

    envs = make_vector_env("VisNav-Curve-v0", 2, FAST_ENV)
    envs.reset(seed=4)
    labeller = ExpertLabeller(envs, temperature=0.15, **options)
    base = PlannerConfig()
    reference = ClassicalPlanner(replace(base, local=replace(base.local, **settings)))
    reference.reset(envs.sim, 0)
    default = ClassicalPlanner()
    default.reset(envs.sim, 0)
    differs = 0
    for _ in range(40):
        labels, _ = labeller()
        assert labels[0] == reference.act(envs.sim, 0)
        np.testing.assert_allclose(labeller.costs[0], reference.last_action_costs)
        default.act(envs.sim, 0)
        differs += not np.allclose(default.last_action_costs, reference.last_action_costs)
        envs.step(labels)
    assert differs > 10  # the setting changes the prices, it is not ignored


def test_planner_overrides_are_checked_by_name_and_type():
    with pytest.raises(ConfigError, match="'imitation_planner.soft_dynamik'"):
        train("improved-reinforce", "/nonexistent/never", imitation_planner={"soft_dynamik": 1.6})
    with pytest.raises(ConfigError, match="imitation_planner.soft_dynamic: expected a number"):
        train("improved-reinforce", "/nonexistent/never", imitation_planner={"soft_dynamic": "far"})
    with pytest.raises(ConfigError, match="imitation_first_hold"):
        train("improved-reinforce", "/nonexistent/never", imitation_planner={"first_steps": 4})
    with pytest.raises(ConfigError, match="imitation_planner: continuation_temperature must be >= 0"):
        train("improved-reinforce", "/nonexistent/never", imitation_planner={"continuation_temperature": -1.0})


def test_continuation_cost_of_the_usual_hold_is_the_decisions_cost_of_its_choice():
    from dataclasses import replace

    envs = make_vector_env("VisNav-Curve-v0", 1, FAST_ENV)
    envs.reset(seed=2)
    base = PlannerConfig()
    planner = ClassicalPlanner(replace(base, local=replace(base.local, warm_start=False)))
    planner.reset(envs.sim, 0)
    with pytest.raises(RuntimeError, match="act"):
        planner.continuation_cost([0] * 4)
    kerb = []
    for _ in range(30):
        action = planner.act(envs.sim, 0)
        costs = planner.last_action_costs.copy()
        assert planner.continuation_cost([action] * 2) == pytest.approx(costs[action])
        for a in range(6):  # the others' decision costs are lower bounds (their trap check may be skipped)
            assert planner.continuation_cost([a] * 2) >= costs[a] - 1e-9
        kerb.append(planner.continuation_cost([4] * 12) - costs[4])
        envs.step(np.array([action]))
    # hard right for 0.8 s from the right lane runs into the kerb: a predicted collision
    assert np.median(kerb) > base.local.collision_cost
    with pytest.raises(ValueError, match="0..5"):
        planner.continuation_cost([0, 6])
    with pytest.raises(ValueError, match="non-empty"):
        planner.continuation_cost([])


def test_buffer_add_returns_the_slots_and_relabel_replaces_one_states_target():
    buffer = LabelledBuffer(3, _batch([0, 0]), n_actions=8)
    np.testing.assert_array_equal(buffer.add(_batch([1, 2]), _onehot([1, 2])), [0, 1])
    np.testing.assert_array_equal(buffer.add(_batch([3, 4]), _onehot([3, 4])), [2, 0])
    assert buffer.written == 4 and buffer.size == 3
    fatal = np.zeros(8, dtype=bool)
    fatal[5] = True
    buffer.relabel(2, _onehot([6])[0], fatal)
    np.testing.assert_array_equal(buffer.targets[2], _onehot([6])[0])
    np.testing.assert_array_equal(buffer.fatal[2], fatal)
    np.testing.assert_array_equal(buffer.targets[1], _onehot([2])[0])  # the others are untouched


def _drive_with_hindsight(steps: int, action: int, n_steps: int, capacity: int = 1000):
    """Two instances steer ``action`` for ``n_steps`` decisions with labels and hindsight re-pricing; returns
    the buffer, the targets as labelled (in write order), the expected re-priced target of every state whose
    ``steps`` decisions came in (by slot), the relabeller and whether an episode ended."""
    from visnav.algos.imitation import HindsightRelabeller

    envs = make_vector_env("VisNav-Curve-v0", 2, FAST_ENV)
    obs, _ = envs.reset(seed=1)
    labeller = ExpertLabeller(envs, temperature=0.15)
    buffer = LabelledBuffer(capacity, obs, 6)
    hindsight = HindsightRelabeller(labeller, buffer, steps, fatal_margin=250.0)
    original, expected, done_any = [], {}, False
    labelled = []  # (slot, instance, snapshot, costs, planner's choice, decisions since)
    for _ in range(n_steps):
        labels, targets = labeller()
        slots = buffer.add(obs, targets)
        hindsight.begin(labels)
        original.append(targets.copy())
        for i in range(2):
            labelled.append((int(slots[i]), i, labeller.expert.planners[i].snapshot(), labeller.costs[i].copy(),
                             int(labels[i]), []))
        executed = np.full(2, action)
        obs, _, terminated, truncated, _ = envs.step(executed)
        done = terminated | truncated
        done_any |= bool(done.any())
        hindsight.step(executed, done)
        for entry in labelled:
            entry[5].append(action)
    for slot, i, snapshot, costs, choice, actions in labelled:
        if len(actions) >= steps and not done_any:
            repriced = costs.copy()
            repriced[action] = labeller.expert.planners[i].continuation_cost(actions[:steps], snapshot)
            expected[slot] = labeller.targets(repriced[None], np.array([choice]))[0]
    return buffer, np.concatenate(original), expected, hindsight, done_any


def test_hindsight_reprices_the_learners_action_by_its_own_next_decisions():
    # the learner steers hard right on a left curve: the planner would correct at once, so its label
    # gives that action some mass; priced with the learner's own next 8 decisions it is a kerb collision
    buffer, original, expected, hindsight, done_any = _drive_with_hindsight(steps=8, action=4, n_steps=14)
    assert not done_any
    assert hindsight.relabelled == 2 * (14 - 8 + 1)
    for slot, target in expected.items():
        np.testing.assert_allclose(buffer.targets[slot], target, rtol=1e-5, atol=1e-7)
    relabelled = np.array(sorted(expected))
    assert buffer.targets[relabelled, 4].mean() < 0.5 * original[relabelled, 4].mean()
    assert buffer.fatal[relabelled, 4].any()  # a predicted collision: marked fatal
    assert hindsight.raised > 0
    untouched = np.arange(2 * (14 - 8 + 1), 28)  # the newest states still wait for their decisions
    np.testing.assert_array_equal(buffer.targets[untouched], original[untouched])


def test_hindsight_skips_states_overwritten_in_the_buffer_meanwhile():
    # 2 instances, room for 3 states: the first decision's state of instance 0 is overwritten by the
    # second decision's state of instance 1 before its 2 decisions are in; instance 1's is not
    buffer, original, _, hindsight, _ = _drive_with_hindsight(steps=2, action=4, n_steps=2, capacity=3)
    assert hindsight.relabelled == 1
    np.testing.assert_array_equal(buffer.targets[0], original[3])  # the newer state's target is untouched


def test_hindsight_reprices_an_ended_episodes_states_with_the_decisions_it_had():
    from visnav.sim import world as W

    buffer, original, _, hindsight, done_any = _drive_with_hindsight(steps=30, action=4, n_steps=40)
    assert done_any  # hard right runs off the road: the episode ends before 30 decisions
    assert hindsight.relabelled > 0 and hindsight.raised > 0
    envs = make_vector_env("VisNav-Curve-v0", 1, FAST_ENV)
    envs.reset(seed=3)
    tracks, track_n = W.track_table(envs.sim.worlds.worlds[0])
    np.testing.assert_array_equal(track_n, envs.sim.worlds.track_n[0])
    np.testing.assert_array_equal(tracks, envs.sim.worlds.tracks[0])


def test_hindsight_needs_a_replay_buffer_and_a_positive_length():
    from visnav.algos.imitation import HindsightRelabeller

    with pytest.raises(ConfigError, match="imitation_hindsight_steps"):
        train("improved-reinforce", "/nonexistent/never", imitation_steps=100, imitation_hindsight_steps=4,
              imitation_updates=0, finetune_imitation_coef=0.0)
    with pytest.raises(ConfigError, match="imitation_hindsight_steps"):
        train("improved-reinforce", "/nonexistent/never", imitation_hindsight_steps=-1)
    envs = make_vector_env("VisNav-Curve-v0", 1, FAST_ENV)
    obs, _ = envs.reset(seed=0)
    with pytest.raises(ConfigError, match="at least 1"):
        HindsightRelabeller(ExpertLabeller(envs), LabelledBuffer(4, obs, 6), 0, 250.0)


def test_first_hold_must_be_positive():
    with pytest.raises(ConfigError, match="imitation_first_hold"):
        train("improved-reinforce", "/nonexistent/never", imitation_first_hold=0)


def test_labeller_needs_the_native_vector_env():
    envs = make_vector_env("CartPole-v1", 2)
    with pytest.raises(ConfigError, match="native"):
        ExpertLabeller(envs)


def test_takeover_only_where_the_chosen_action_costs_more_than_the_margin():
    costs = np.array([[0.0, 0.1, 350.0, 1000.0, 5.0, 0.2], [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]])
    np.testing.assert_array_equal(takeover_mask(costs, np.array([2, 3]), 200.0), [True, False])
    np.testing.assert_array_equal(takeover_mask(costs, np.array([4, 0]), 200.0), [False, False])
    np.testing.assert_array_equal(takeover_mask(costs, np.array([3, 0]), 0.0), [False, False])  # 0 = off


def test_takeover_lets_the_planner_drive_an_untrained_actor(tmp_path):
    # β = 0: only interventions put the planner's action on the road; with a margin below every cost gap
    # the planner overrides each choice that is not its cheapest, so the episodes succeed like its own.
    out = tmp_path / "run"
    train("improved-reinforce", out, env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=2_400,
          num_envs=8, reward_scale=0.01, imitation_steps=2_400, expert_mix_start=0.0, imitation_temperature=0.15,
          takeover_margin=1e-6, imitation_updates=0, eval_every=0, seed=3, progress=False, checkpoint_every=0,
          log_every=80)
    rates = [v for _, v in metric(out, "charts/takeover_rate")]
    assert rates[0] > 0.4  # an untrained actor rarely picks the planner's cheapest action
    success = [v for _, v in metric(out, "charts/success_rate")]
    assert success and success[-1] >= 0.8


def _rgbd_batch(n: int = 64) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    return {"rgb": torch.randint(40, 200, (n, 3, 8, 8), dtype=torch.uint8, generator=gen),
            "depth": torch.randint(0, 256, (n, 1, 8, 8), dtype=torch.uint8, generator=gen),
            "state": torch.randn(n, 8, generator=gen)}


def test_jitter_changes_only_the_colour_image_within_its_factor_range():
    obs = _rgbd_batch()
    out = PhotometricJitter(0.6)(obs, np.random.default_rng(0))
    assert out["rgb"].dtype == torch.uint8 and out["rgb"].shape == obs["rgb"].shape
    assert out["depth"] is obs["depth"] and out["state"] is obs["state"]
    ratio = out["rgb"].float().mean(dim=(1, 2, 3)) / obs["rgb"].float().mean(dim=(1, 2, 3))
    # brightness × channel gain lie in exp(±0.8); clipping at 255 only lowers bright samples
    assert ratio.min() > np.exp(-0.8) - 0.02 and ratio.max() < np.exp(0.8) + 0.02
    assert ratio.std() > 0.15  # factors differ from sample to sample
    same = PhotometricJitter(0.6)(obs, np.random.default_rng(0))
    assert torch.equal(same["rgb"], out["rgb"])  # the run's generator makes it reproducible


def test_jitter_dropout_makes_flat_grey_images_and_off_is_the_identity():
    obs = _rgbd_batch(400)
    out = PhotometricJitter(0.0, dropout=0.25)(obs, np.random.default_rng(1))
    flat = (out["rgb"].flatten(1).float().std(dim=1) == 0)
    assert 0.17 < flat.float().mean() < 0.33
    mean = obs["rgb"].float().mean(dim=(1, 2, 3))
    np.testing.assert_allclose(out["rgb"][flat][:, 0, 0, 0].float(), mean[flat].round(), atol=0.51)
    assert torch.equal(out["rgb"][~flat], obs["rgb"][~flat])  # strength 0: kept samples are untouched
    rng = np.random.default_rng(2)
    state = rng.bit_generator.state
    assert PhotometricJitter(0.0, 0.0)(obs, rng) is obs and rng.bit_generator.state == state  # off: no draws


def test_training_jitters_every_replayed_minibatch_and_nothing_else(tmp_path, monkeypatch):
    seen = []
    original = PhotometricJitter.__call__

    def spy(self, obs, rng):
        out = original(self, obs, rng)
        seen.append((len(obs["rgb"]), torch.equal(out["rgb"], obs["rgb"])))
        return out

    monkeypatch.setattr(PhotometricJitter, "__call__", spy)
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=640,
          num_envs=8, imitation_steps=480, imitation_updates=2, imitation_batch_size=32, imitation_augment=0.5,
          finetune_imitation_coef=1.0, eval_every=0, eval_episodes=2, seed=0, progress=False, checkpoint_every=0)
    # 640 steps = 16 updates of 5 × 8 states: 12 imitating (2 replayed batches each), 4 fine-tuning (1 each)
    assert len(seen) == 12 * 2 + 4
    assert all(n == 32 for n, _ in seen[2:]) and not any(unchanged for _, unchanged in seen)


def test_jitter_rejects_bad_settings():
    with pytest.raises(ConfigError, match="imitation_augment"):
        PhotometricJitter(-0.1)
    with pytest.raises(ConfigError, match="imitation_rgb_dropout"):
        train("improved-reinforce", "/nonexistent/never", imitation_rgb_dropout=1.5)


def test_improved_reinforce_config_rejects_bad_mix():
    with pytest.raises(ConfigError, match="expert_mix_start"):
        train("improved-reinforce", "/nonexistent/never", expert_mix_start=1.5)


def test_warm_start_drives_with_the_planner_and_imitates_it(tmp_path):
    # β = 1 at the start (the planner drives) and falls; the actor's loss is the cross-entropy to the
    # planner's labels (no policy-gradient term) and falls as the actor learns them.
    out = tmp_path / "run"
    train("improved-reinforce", out, env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=3_000,
          num_envs=8, learning_rate=1e-3, reward_scale=0.01, imitation_steps=3_000, expert_mix_start=1.0,
          imitation_updates=2, imitation_batch_size=64, epsilon_start=0.0, epsilon_end=0.0, eval_every=0,
          eval_episodes=4, seed=2, progress=False, checkpoint_every=0, log_every=40)
    imitation = [v for _, v in metric(out, "losses/imitation_loss")]
    policy = [v for _, v in metric(out, "losses/policy_loss")]
    np.testing.assert_allclose(policy, imitation, rtol=1e-5)  # imitation_coef 1: the actor loss is the CE
    assert np.mean(imitation[-3:]) < 0.9 * imitation[0]  # labels on curves stay partly ambiguous (docs)
    mix = [v for _, v in metric(out, "charts/expert_mix")]
    assert mix[0] > 0.9 and mix[-1] < 0.2  # β falls from 1 over the phase


@pytest.mark.parametrize("greedy_rollout", [True, False])
def test_greedy_rollout_drives_the_arg_max_during_the_warm_start_only(tmp_path, monkeypatch, greedy_rollout):
    import visnav.algos.improved_reinforce as ir

    policies, seen = [], []
    make_policy, make_envs = ir.make_policy, ir.make_vector_env

    def policy_spy(*args, **kwargs):
        policies.append(make_policy(*args, **kwargs))
        return policies[-1]

    def envs_spy(*args, **kwargs):
        envs = make_envs(*args, **kwargs)
        reset, step, last = envs.reset, envs.step, {}

        def tracked_reset(**kw):
            last["obs"], info = reset(**kw)
            return last["obs"], info

        def tracked_step(action):
            with torch.no_grad():
                arg_max = policies[0](ir.obs_tensor(last["obs"]))[0].argmax(1).numpy()
            seen.append(np.array_equal(action, arg_max))
            last["obs"], *rest = step(action)
            return (last["obs"], *rest)

        envs.reset, envs.step = tracked_reset, tracked_step
        return envs

    monkeypatch.setattr(ir, "make_policy", policy_spy)
    monkeypatch.setattr(ir, "make_vector_env", envs_spy)
    # β = 0 and ε = 0: the executed action is the learner's own; 30 rollout steps imitating, 10 fine-tuning
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=320,
          num_envs=8, imitation_steps=240, imitation_updates=0, expert_mix_start=0.0, epsilon_start=0.0,
          epsilon_end=0.0, imitation_temperature=0.15, imitation_rollout_temperature=0.0 if greedy_rollout else 1.0,
          eval_every=0, eval_episodes=2, seed=0, progress=False, checkpoint_every=0)
    assert len(seen) == 40
    if greedy_rollout:
        assert all(seen[:30])
    else:  # samples of an untrained actor's near-uniform softmax over 6 actions rarely match all 8 arg-maxes
        assert not any(seen[:30])
    assert not all(seen[30:])  # the policy-gradient fine-tune samples


def test_rollout_temperature_sharpens_the_behaviour_policy():
    from visnav.algos.improved_reinforce import behaviour_action

    torch.manual_seed(0)
    logits = torch.log(torch.tensor([[0.4, 0.3, 0.1, 0.1, 0.05, 0.05]])).repeat(20000, 1)
    for temperature in (1.0, 0.5):
        counts = np.bincount(behaviour_action(logits, temperature).numpy(), minlength=6) / len(logits)
        expected = torch.softmax(logits[0] / temperature, 0).numpy()
        np.testing.assert_allclose(counts, expected, atol=0.015)
    assert (behaviour_action(logits, 0.0) == 0).all()
    with pytest.raises(ConfigError, match="imitation_rollout_temperature"):
        train("improved-reinforce", "/nonexistent/never", imitation_rollout_temperature=-0.5)


def _lookahead_run(steps: int, targets: list[np.ndarray], dones: list[np.ndarray], capacity: int = 100):
    from visnav.algos.imitation import LookaheadTargets

    n = len(targets[0])
    buffer = LabelledBuffer(capacity, _batch([0] * n), targets[0].shape[1])
    lookahead = LookaheadTargets(buffer, steps)
    for target, done in zip(targets, dones, strict=True):
        lookahead.add(buffer.add(_batch([0] * n), target), target)
        lookahead.end(done)
    return buffer


def test_lookahead_replaces_each_target_by_the_mean_over_its_window_once_the_window_is_full():
    rng = np.random.default_rng(0)
    targets = [rng.dirichlet(np.ones(6), size=3).astype(np.float32) for _ in range(7)]
    never = np.zeros(3, dtype=bool)
    buffer = _lookahead_run(2, targets, [never] * 7)
    stacked = np.stack(targets)  # (decision, instance, action)
    for t in range(5):  # decisions 0..4 have their 2 successors: mean over t, t+1, t+2
        np.testing.assert_allclose(buffer.targets[3 * t:3 * t + 3], stacked[t:t + 3].mean(0), rtol=1e-6)
    # the last two decisions are still waiting: they keep their own targets
    np.testing.assert_array_equal(buffer.targets[15:21], np.concatenate(targets[5:]))


def test_lookahead_stops_the_average_at_the_end_of_the_episode():
    a, b, c = np.eye(3, dtype=np.float32)
    targets = [np.stack([a, a]), np.stack([b, b]), np.stack([c, c]), np.stack([a, a])]
    # instance 1's episode ends after decision 1: decision 2 is a new episode's first state
    dones = [np.array([False, False]), np.array([False, True]), np.array([False, False]), np.array([False, False])]
    buffer = _lookahead_run(2, targets, dones)
    np.testing.assert_allclose(buffer.targets[0], (a + b + c) / 3)  # instance 0, decision 0
    np.testing.assert_allclose(buffer.targets[1], (a + b) / 2)  # instance 1, decision 0: its episode ended
    np.testing.assert_allclose(buffer.targets[2], (b + c + a) / 3)
    np.testing.assert_array_equal(buffer.targets[3], b)  # the episode's last state: nothing after it


def test_lookahead_leaves_slots_overwritten_meanwhile_alone():
    a, b = np.eye(2, dtype=np.float32)
    targets = [np.stack([a, a]), np.stack([b, b]), np.stack([b, b])]
    buffer = _lookahead_run(2, targets, [np.zeros(2, dtype=bool)] * 3, capacity=4)
    # capacity 4: decision 0's slots were overwritten by decision 2 before its window closed
    np.testing.assert_array_equal(buffer.targets[:2], np.stack([b, b]))


def test_training_with_lookahead_replays_window_means_of_the_planners_targets(tmp_path, monkeypatch):
    from visnav.algos import imitation

    written: list[np.ndarray] = []
    original_add = imitation.LabelledBuffer.add

    def spy(self, obs, targets, fatal=None):
        written.append(targets.copy())
        return original_add(self, obs, targets, fatal)

    buffers = []
    original_init = imitation.LookaheadTargets.__init__

    def keep(self, buffer, steps):
        buffers.append(buffer)
        original_init(self, buffer, steps)

    monkeypatch.setattr(imitation.LabelledBuffer, "add", spy)
    monkeypatch.setattr(imitation.LookaheadTargets, "__init__", keep)
    train("improved-reinforce", tmp_path / "run", env_id="VisNav-Curve-v0", env_kwargs=FAST_ENV, total_steps=160,
          num_envs=4, imitation_steps=160, imitation_updates=1, imitation_batch_size=8, imitation_temperature=0.15,
          imitation_lookahead=3, eval_every=0, eval_episodes=1, seed=0, progress=False, checkpoint_every=0)
    (buffer,) = buffers
    labelled = np.stack(written)  # (40 decisions, 4 instances, 6)
    stored = buffer.targets[:160].reshape(40, 4, 6)
    # no episode of the fast curve ends within 40 decisions, so every finished window is a plain mean
    np.testing.assert_allclose(stored[:37], np.stack([labelled[t:t + 4].mean(0) for t in range(37)]), atol=1e-6)
    np.testing.assert_array_equal(stored[37:], labelled[37:])
    assert not np.allclose(stored[:37], labelled[:37])


def test_lookahead_settings_are_checked():
    with pytest.raises(ConfigError, match="imitation_lookahead"):
        train("improved-reinforce", "/nonexistent/never", imitation_lookahead=-1)
    with pytest.raises(ConfigError, match="imitation_lookahead"):
        train("improved-reinforce", "/nonexistent/never", imitation_steps=100, imitation_lookahead=3,
              imitation_hindsight_steps=2)
    with pytest.raises(ConfigError, match="imitation_lookahead"):
        train("improved-reinforce", "/nonexistent/never", imitation_steps=100, imitation_lookahead=3,
              imitation_updates=0, finetune_imitation_coef=0.0)
