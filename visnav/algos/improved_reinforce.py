"""``improved-reinforce``: the paper's method (Hu 2026, §3.1), REINFORCE improved with an actor-critic.

One shared encoder feeds an actor (softmax over the actions) and a critic (state value). N env
instances step together; each step, the *central batched predictor* is one forward pass of the
policy over all N observations, and every ``n_steps`` steps the *trainer* makes one Adam update on
the ``n_steps × N`` batch:

    A_t     = R_t − V(s_t),  R_t = r_t + γ r_{t+1} + … + γ^k V(s_{t+k})   (n-step TD error; n = 1 is
                                                                           the paper's one-step δ_t)
    loss    = −mean(A_t · log π(a_t|s_t)) + c_v · mean((R_t − V(s_t))²)/2 − c_H · mean(H[π(·|s_t)])

Actions are ε-greedy over the softmax policy: with probability ε a uniformly random action, else a
sample from π. Gradients are clipped at norm 10; on truncation (time limit) the return bootstraps
from V(final observation), on termination (goal, collision, battery) it does not.

The graph of each acting forward pass is kept for the update, so every observation goes through
the network exactly once (plus one no-grad pass per update for the bootstrap value).

Optional warm start (not in the paper, off by default): for the first ``imitation_steps`` the
classical planner labels every visited state, and the actor learns ``imitation_coef · CE(π, expert)``
on the rollout plus replayed labelled minibatches (:mod:`visnav.algos.imitation`) *instead of* the
policy-gradient term, while the critic learns its TD targets as usual (so the paper's update starts
from a driving actor and a fitted critic). With probability β (falling linearly to 0) the planner's
action is executed instead of the policy's (DAgger). After the warm start,
``finetune_imitation_coef > 0`` keeps a replayed imitation term in each policy-gradient update.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import torch

from visnav.algos.config import CommonConfig
from visnav.algos.envs import final_observations, finished_episodes, is_visnav, make_vector_env
from visnav.algos.imitation import (
    ExpertLabeller,
    HindsightRelabeller,
    LabelledBuffer,
    LookaheadTargets,
    PhotometricJitter,
    check_cost_regression,
    fatal_actions,
    imitation_loss,
    labelling_planner,
    takeover_mask,
)
from visnav.algos.run import Run
from visnav.algos.torch_base import adam, decide, linear, make_policy, obs_tensor, pack, unpack
from visnav.config import ConfigError
from visnav.envs.decision import DecisionRule

IMITATION_OBJECTIVES = ("cross_entropy", "cost_regression")


@dataclass
class Config(CommonConfig):
    """``improved-reinforce`` options (paper values where the paper gives them)."""

    learning_rate: float = 5e-5
    """Adam learning rate for actor and critic (paper: 5e-5)."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over ``total_steps`` (not in the paper; steadies short runs)."""
    adam_eps: float = 1e-5
    """Adam epsilon."""
    gamma: float = 0.99
    """Discount factor (paper: 0.99)."""
    n_steps: int = 5
    """Steps per env between updates; 1 = the paper's single-step TD update, 5 = short n-step returns
    (more stable targets and 5× fewer optimizer steps for the same data)."""
    gae_lambda: float = 1.0
    """λ of the advantage: 1 = plain n-step TD error, 0 = one-step TD error at every step of the window."""
    epsilon_start: float = 0.1
    """ε at the start: probability of a uniformly random action instead of a softmax sample."""
    epsilon_end: float = 0.01
    """ε after the schedule."""
    epsilon_fraction: float = 0.5
    """Fraction of ``total_steps`` over which ε falls linearly from start to end."""
    ent_coef: float = 0.01
    """Entropy bonus coefficient (the paper's "regularisation" of the actor output; 0 = none)."""
    vf_coef: float = 0.5
    """Weight of the critic's squared TD error in the shared loss."""
    max_grad_norm: float = 10.0
    """Gradient clipping threshold (paper: 10)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before learning (1 = the paper's raw rewards)."""
    normalize_advantage: bool = False
    """Standardise advantages per batch (not in the paper)."""
    value_bounds: tuple[float, float] | None = None
    """Bound the critic output to ``[lo, hi]`` (the paper's [0, 100]); ``None`` = unbounded."""
    channels_last: bool = True
    """Keep conv weights in channels-last memory format (about 1.5× faster forward + backward on CPU)."""
    imitation_steps: int = 0
    """Env steps at the start in which the classical planner labels every state and the actor imitates it
    instead of following the policy gradient (DAgger-style warm start; not in the paper; 0 = the paper's pure
    RL). Needs a visnav env, native vectorization."""
    imitation_coef: float = 1.0
    """Weight of the cross-entropy to the planner's targets during the imitation phase."""
    imitation_temperature: float = 0.0
    """Imitation targets: 0 = the planner's action (one-hot); > 0 = softmax of minus the planner's cost of each
    first action over this temperature (cost units: a near-tie is ~0.05, a predicted collision ~1000), which
    spreads near-ties and tells the actor which actions are fatal."""
    imitation_choice_weight: float = 0.0
    """With soft targets, the share of each imitation target put on the action the planner chose:
    ``(1 − w)·softmax(costs) + w·one-hot(choice)``. Where the first-action costs nearly tie (straight against a
    slight turn), the soft target splits evenly and the learner's arg-max keeps driving straight while the planner,
    held by its hysteresis, drifts aside for many decisions in a row; the choice breaks such ties its way. 0 = soft
    targets only."""
    imitation_fatal_coef: float = 0.0
    """Weight of an unlikelihood term ``−log(1 − π(fatal))`` beside every imitation cross-entropy, where the fatal
    actions of a state are those the planner costs more than ``imitation_fatal_margin`` above its cheapest (a
    predicted collision or trap): the cross-entropy alone leaves real mass on a fatal action wherever it is
    near-tied in the actor's eyes with the one safe action; 0 = none (see
    :func:`visnav.algos.imitation.imitation_loss`)."""
    imitation_fatal_margin: float = 250.0
    """Cost above the cheapest action's that marks an action fatal for ``imitation_fatal_coef`` (cost units: a
    trap ~300, a predicted collision ~1000, near-ties below 1)."""
    imitation_sharp_weight: float = 0.0
    """Weight the imitation cross-entropy of each state by ``1 + w·(max target − 1/A)/(1 − 1/A)`` (1 for a uniform
    target, 1 + w for a one-hot one), so the states where the planner is sure of one action count more than the
    near-ties of an open road (:func:`visnav.algos.imitation.imitation_loss`); 0 = a plain mean."""
    imitation_objective: str = "cross_entropy"
    """What the actor learns from the planner's costs: ``cross_entropy`` to the soft targets (their mean over the
    states the camera cannot tell apart, whose arg-max is the action most often near the best) or
    ``cost_regression``, the logits regress ``−log1p((c − min c)/T)`` with a squared loss (their mean, so the
    arg-max is the action of least expected cost; :func:`visnav.algos.imitation.imitation_loss`). Needs
    ``imitation_temperature`` > 0; ``imitation_sharp_weight`` and ``imitation_choice_weight`` do not apply."""
    imitation_memoryless: bool = False
    """Label with the planner without its hysteresis (no switch cost, no warm-started plan), so a label is a
    function of the current state alone; False = the planner exactly as it drives."""
    imitation_first_hold: int = 2
    """Decision steps the labelling planner holds the first action of each candidate before its continuation
    (its ``first_steps``; 2 = the planner as it drives). Longer holds price an action by what happens when the
    learner keeps it for a while: a swerve the learner starts late, or an action that stays safe only if an
    exact correction follows at once, then costs more."""
    imitation_planner: dict[str, Any] = field(default_factory=dict)
    """Overrides of the labelling planner's local-search settings, by their names in
    :class:`visnav.algos.planner.LocalPlannerConfig` (e.g. ``{steer_cost: 0.0}``); the planner baseline is not
    affected; empty = the planner as it drives. Check a teacher on its own first (``visnav evaluate --planner
    --planner-set KEY=VALUE``): its tuning is tight, e.g. ``soft_dynamic: 1.6`` (more clearance to agents) makes
    the planner itself time out in 12 % of the sim test instances."""
    imitation_hindsight_steps: int = 0
    """> 0: this many learner decisions after each labelled state, the cost of the action the learner took there
    is replaced, in the replay buffer, by the planner's cost of the learner's actual next decisions followed by
    the planner's best continuation, and the state's target is rebuilt (AggreVaTe-style: the learner's choice
    priced by the learner's own continuation, see :class:`visnav.algos.imitation.HindsightRelabeller`); needs
    the replay buffer; 0 = off."""
    expert_mix_start: float = 0.5
    """DAgger β at the start: probability that the planner's action is executed instead of the policy's;
    falls linearly to 0 over the imitation phase."""
    imitation_lookahead: int = 0
    """Replace each replayed state's target, ``k`` decisions after it was labelled, by the mean of its own and the
    next ``k`` targets along the learner's path in the same episode, so mass moves onto a swerve the planner
    will need shortly (:class:`visnav.algos.imitation.LookaheadTargets`); 0 = each state keeps its own target.
    Needs the replay buffer; not combinable with ``imitation_hindsight_steps``."""
    imitation_rollout_temperature: float = 1.0
    """During the warm start the learner drives a sample of ``softmax(logits / T)`` (ε-greedy still applies):
    1 = its own softmax, as the policy-gradient update needs; 0 = its arg-max, so the labelled states are those
    of the greedy policy that is evaluated and shipped; in between, samples closer to the greedy path (the warm
    start imitates, so the executed action only decides which states get labelled)."""
    takeover_margin: float = 0.0
    """During the warm start, where the planner's cost of the action about to be executed exceeds the cheapest
    action's by more than this (cost units: a trap ~300, a predicted collision ~1000), the planner's action is
    executed instead — an expert intervention as in HG-DAgger (Kelly et al. 2019), which keeps the learner's
    episodes out of collisions and traps while it drives; 0 = off (β-mixing only)."""
    imitation_buffer: int = 100_000
    """Labelled states kept for replay during the imitation phase (uint8 images: ~16 KiB each at 64×64)."""
    imitation_batch_size: int = 256
    """States per replayed imitation minibatch."""
    imitation_updates: int = 1
    """Replayed imitation minibatch updates after each rollout update (0 = imitate the rollout only)."""
    imitation_augment: float = 0.0
    """Strength of the photometric jitter (brightness, contrast, colour balance) of the ``rgb`` image in replayed
    imitation minibatches, so the actor does not learn obstacles by their colour under the training light (the
    test split's lighting combinations are new); 0 = none. See :class:`visnav.algos.imitation.PhotometricJitter`."""
    imitation_rgb_dropout: float = 0.0
    """Probability that a replayed imitation state's ``rgb`` image is replaced by flat grey, so the actor must
    also drive from depth alone; 0 = never."""
    finetune_imitation_coef: float = 0.0
    """After the warm start, the weight of a replayed imitation term (one minibatch of the warm start's
    labelled states) added to each policy-gradient update, which keeps the fine-tuned actor near the planner
    (DAPG-style, Rajeswaran et al. 2018); 0 = the paper's update alone."""
    decision_rule: str = "argmax"
    """How the trained policy drives in every evaluation of the run and in ``visnav evaluate`` of its
    checkpoints: ``argmax`` (greedy: the most probable action) or ``interpolation`` (the paper's action
    interpolation: the probability-weighted mean of the 6 actions' wheel commands, smoothed; VisNav envs only,
    see :mod:`visnav.envs.decision`). Training itself samples discrete actions either way."""
    interpolation_smoothing: float = 0.0
    """With ``decision_rule: interpolation``: weight of the previous wheel command in the exponential smoothing of
    the interpolated commands (0 = none, must be below 1)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_steps < 1:
            raise ConfigError("n_steps: must be at least 1")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"gamma: {self.gamma} is outside (0, 1]")
        if not (0.0 <= self.epsilon_end <= 1.0 and 0.0 <= self.epsilon_start <= 1.0):
            raise ConfigError("epsilon_start/epsilon_end: must be in [0, 1]")
        if not 0.0 <= self.expert_mix_start <= 1.0:
            raise ConfigError("expert_mix_start: must be in [0, 1]")
        if self.finetune_imitation_coef < 0:
            raise ConfigError("finetune_imitation_coef: must not be negative")
        if self.imitation_fatal_coef < 0 or self.imitation_fatal_margin <= 0:
            raise ConfigError("imitation_fatal_coef: must not be negative; imitation_fatal_margin: must be positive")
        if self.imitation_temperature < 0:
            raise ConfigError("imitation_temperature: must not be negative")
        if self.imitation_objective not in IMITATION_OBJECTIVES:
            raise ConfigError(f"imitation_objective: {self.imitation_objective!r} is not one of "
                              f"{', '.join(IMITATION_OBJECTIVES)}")
        if self.imitation_objective == "cost_regression":
            check_cost_regression(self.imitation_temperature, self.imitation_choice_weight, self.imitation_sharp_weight)
        if self.imitation_sharp_weight < 0:
            raise ConfigError("imitation_sharp_weight: must not be negative (0 = off)")
        if not 0.0 <= self.imitation_choice_weight <= 1.0:
            raise ConfigError(f"imitation_choice_weight: {self.imitation_choice_weight} is outside [0, 1]")
        if self.imitation_first_hold < 1:
            raise ConfigError("imitation_first_hold: must be at least 1")
        if not self.imitation_rollout_temperature >= 0:
            raise ConfigError("imitation_rollout_temperature: must not be negative (0 = arg-max)")
        labelling_planner(self.imitation_planner)  # names a bad override
        if self.imitation_hindsight_steps < 0:
            raise ConfigError("imitation_hindsight_steps: must not be negative (0 = off)")
        if self.imitation_lookahead < 0:
            raise ConfigError("imitation_lookahead: must not be negative (0 = off)")
        rewriters = [name for name in ("imitation_lookahead", "imitation_hindsight_steps") if getattr(self, name)]
        if len(rewriters) > 1:
            raise ConfigError("imitation_lookahead: cannot be combined with imitation_hindsight_steps (both "
                              "rewrite the replayed targets)")
        if rewriters and self.imitation_updates == 0 and self.finetune_imitation_coef == 0:
            raise ConfigError(f"{rewriters[0]}: rewrites the replay buffer's targets, which is only kept with "
                              "imitation_updates > 0 or finetune_imitation_coef > 0")
        try:
            DecisionRule(self.decision_rule, self.interpolation_smoothing)
        except ValueError as exc:
            raise ConfigError(f"decision_rule/interpolation_smoothing: {exc}") from exc
        if self.takeover_margin < 0:
            raise ConfigError("takeover_margin: must not be negative (0 = off)")
        PhotometricJitter(self.imitation_augment, self.imitation_rgb_dropout)  # validates both
        if self.imitation_steps < 0 or self.imitation_updates < 0 or self.imitation_batch_size < 1:
            raise ConfigError("imitation_steps/imitation_updates: must not be negative; imitation_batch_size ≥ 1")


def advantages(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_value: torch.Tensor,
               gamma: float, lam: float) -> torch.Tensor:
    """(T, N) advantages from rewards, values V(s_t), done flags and V(s_T) (all detached).

    ``dones[t]`` marks that the episode ended at step t (rewards of truncated steps already hold the
    bootstrap γ·V(final obs)), so nothing flows back across an episode boundary.
    """
    adv = torch.zeros_like(rewards)
    running = torch.zeros_like(last_value)
    next_value = last_value
    for t in range(rewards.shape[0] - 1, -1, -1):
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * alive * next_value - values[t]
        running = delta + gamma * lam * alive * running
        adv[t] = running
        next_value = values[t]
    return adv


def behaviour_action(logits: torch.Tensor, temperature: float) -> torch.Tensor:
    """(N,) actions sampled from ``softmax(logits / temperature)``; the arg-max at temperature 0."""
    if temperature == 0:
        return logits.argmax(1)
    return torch.distributions.Categorical(logits=logits / temperature).sample()


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains with ``cfg`` in ``run``; returns the last evaluation and the final checkpoint path."""
    torch.set_num_threads(cfg.torch_threads)
    rule = DecisionRule.from_config(vars(cfg))
    if rule.continuous and not is_visnav(cfg.env_id):
        raise ConfigError(f"decision_rule: interpolation needs a VisNav env (its interpolation action mode), "
                          f"not {cfg.env_id}")
    envs = make_vector_env(cfg.env_id, cfg.num_envs, cfg.env_kwargs, cfg.vectorization)
    policy = make_policy(envs.single_observation_space, envs.single_action_space, cfg.encoder,
                         value_bounds=cfg.value_bounds, channels_last=cfg.channels_last)
    optimizer = adam(policy, cfg.learning_rate, cfg.adam_eps)
    rng = np.random.default_rng(cfg.seed)
    n_actions = int(envs.single_action_space.n)
    step = run.start_step
    if run.restored is not None:
        unpack(run.restored, policy, optimizer, rng)

    obs, _ = envs.reset(seed=run.env_seed)
    regress = cfg.imitation_objective == "cost_regression"
    bc = partial(imitation_loss, fatal_coef=cfg.imitation_fatal_coef, sharp_weight=cfg.imitation_sharp_weight,
                 regression=regress)
    labeller = None
    if cfg.imitation_steps > step:
        labeller = ExpertLabeller(envs, cfg.imitation_temperature, cfg.imitation_memoryless,
                                  cfg.imitation_first_hold, cfg.imitation_choice_weight, cfg.imitation_planner,
                                  regression=regress)
    keep_buffer = cfg.imitation_updates > 0 or cfg.finetune_imitation_coef > 0
    buffer = LabelledBuffer(cfg.imitation_buffer, obs, n_actions) if labeller is not None and keep_buffer else None
    hindsight = None
    if buffer is not None and cfg.imitation_hindsight_steps > 0:
        hindsight = HindsightRelabeller(labeller, buffer, cfg.imitation_hindsight_steps, cfg.imitation_fatal_margin)
    lookahead = None
    if buffer is not None and cfg.imitation_lookahead > 0:
        lookahead = LookaheadTargets(buffer, cfg.imitation_lookahead)
    jitter = PhotometricJitter(cfg.imitation_augment, cfg.imitation_rgb_dropout)
    stats: dict[str, Any] = {}
    while step < cfg.total_steps:
        # --- rollout: n_steps batched forward passes (graph kept for the update) -----------------
        epsilon = linear(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_fraction, step / cfg.total_steps)
        lr = cfg.learning_rate * (1.0 - step / cfg.total_steps) if cfg.anneal_lr else cfg.learning_rate
        for group in optimizer.param_groups:
            group["lr"] = lr
        imitating = labeller is not None and step < cfg.imitation_steps
        beta = linear(cfg.expert_mix_start, 0.0, 1.0, step / cfg.imitation_steps) if imitating else 0.0
        logps, values, entropies, rewards, dones = [], [], [], [], []
        all_logits, labels, targets, fatal = [], [], [], []
        takeovers = 0
        for _ in range(cfg.n_steps):
            logits, value = policy(obs_tensor(obs))
            dist = torch.distributions.Categorical(logits=logits)
            if imitating and cfg.imitation_rollout_temperature != 1.0:
                action = behaviour_action(logits.detach(), cfg.imitation_rollout_temperature)
            else:
                action = dist.sample()
            explore = torch.from_numpy(rng.random(cfg.num_envs) < epsilon)
            if explore.any():
                action = torch.where(explore, torch.from_numpy(rng.integers(0, n_actions, cfg.num_envs)), action)
            if imitating:
                label, target = labeller()
                fatal_now = fatal_actions(labeller.costs, cfg.imitation_fatal_margin)
                if buffer is not None:
                    slots = buffer.add(obs, target, fatal_now)
                    if lookahead is not None:
                        lookahead.add(slots, target)
                    if hindsight is not None:
                        hindsight.begin(label)
                mixed = rng.random(cfg.num_envs) < beta
                takeover = takeover_mask(labeller.costs, action.numpy(), cfg.takeover_margin) & ~mixed
                takeovers += int(takeover.sum())
                label = torch.from_numpy(label)
                action = torch.where(torch.from_numpy(mixed | takeover), label, action)
                all_logits.append(logits)
                labels.append(label)
                targets.append(torch.from_numpy(target))
                fatal.append(torch.from_numpy(fatal_now))
            executed = action.numpy()
            obs, reward, terminated, truncated, info = envs.step(executed)
            if imitating and hindsight is not None:
                hindsight.step(executed, terminated | truncated)
            if imitating and lookahead is not None:
                lookahead.end(terminated | truncated)
            reward = torch.as_tensor(reward, dtype=torch.float32) * cfg.reward_scale
            cut = np.flatnonzero(truncated & ~terminated)
            if cut.size:  # time limit: bootstrap from the value of the true last observation
                with torch.no_grad():
                    _, final_value = policy(obs_tensor(final_observations(info, cut)))
                reward[cut] += cfg.gamma * final_value
            logps.append(dist.log_prob(action))
            values.append(value)
            entropies.append(dist.entropy())
            rewards.append(reward)
            dones.append(torch.as_tensor(terminated | truncated, dtype=torch.float32))
            for _, ret, length, success in finished_episodes(info):
                run.logger.episode(ret, length, success)
            step += cfg.num_envs

        # --- update: one Adam step on the n_steps × N batch ------------------------------------
        with torch.no_grad():
            _, last_value = policy(obs_tensor(obs))
        values_t = torch.stack(values)
        adv = advantages(torch.stack(rewards), values_t.detach(), torch.stack(dones), last_value,
                         cfg.gamma, cfg.gae_lambda)
        target = adv + values_t.detach()
        if cfg.normalize_advantage and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        value_loss = 0.5 * (target - values_t).pow(2).mean()
        entropy = torch.stack(entropies).mean()
        if imitating:  # warm start: the actor imitates the planner; the critic learns as usual
            bc_loss = bc(torch.cat(all_logits), torch.cat(targets), torch.cat(fatal))
            policy_loss = cfg.imitation_coef * bc_loss
        else:
            policy_loss = -(adv * torch.stack(logps)).mean()
        loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        if not imitating and buffer is not None and cfg.finetune_imitation_coef > 0:
            replay_obs, replay_targets, replay_fatal = buffer.sample(cfg.imitation_batch_size, rng)
            bc_loss = bc(policy(jitter(replay_obs, rng))[0], replay_targets, replay_fatal)
            loss = loss + cfg.finetune_imitation_coef * bc_loss
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
        optimizer.step()
        if imitating and buffer is not None:
            for _ in range(cfg.imitation_updates):
                replay_obs, replay_targets, replay_fatal = buffer.sample(cfg.imitation_batch_size, rng)
                replay_loss = cfg.imitation_coef * bc(policy(jitter(replay_obs, rng))[0], replay_targets, replay_fatal)
                optimizer.zero_grad(set_to_none=True)
                replay_loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
                optimizer.step()
        if labeller is not None and step >= cfg.imitation_steps:
            # the warm start is over: free the planners (and the replay unless fine-tuning uses it)
            labeller = hindsight = lookahead = None
            buffer = buffer if cfg.finetune_imitation_coef > 0 else None

        # --- bookkeeping ------------------------------------------------------------------------
        run.logger.progress(step)
        stats = {"losses/policy_loss": policy_loss, "losses/value_loss": value_loss, "losses/entropy": entropy,
                 "losses/grad_norm": grad_norm, "charts/epsilon": epsilon, "charts/learning_rate": lr}
        if imitating:
            agree = (torch.cat(all_logits).argmax(1) == torch.cat(labels)).float().mean()
            stats.update({"losses/imitation_loss": bc_loss, "charts/expert_agreement": agree,
                          "charts/expert_mix": beta, "charts/takeover_rate": takeovers / (cfg.n_steps * cfg.num_envs)})
            if hindsight is not None and hindsight.relabelled:
                stats["charts/hindsight_raised"] = hindsight.raised / hindsight.relabelled
        elif buffer is not None and cfg.finetune_imitation_coef > 0:
            stats["losses/imitation_loss"] = bc_loss
        if run.log_due(step):
            _log(run, step, stats)
        if run.eval_due(step):
            run.evaluate(step, decide(policy, rule), rule.env_kwargs)
        if run.ckpt_due(step):
            run.save(step, *pack(policy, optimizer), generator=rng)

    _log(run, step, stats)
    result = run.evaluate(step, decide(policy, rule), rule.env_kwargs)
    path = run.save(step, *pack(policy, optimizer), generator=rng)
    envs.close()
    return {"step": step, "eval": result, "checkpoint": str(path)}


def _log(run: Run, step: int, stats: dict[str, Any]) -> None:
    run.logger.scalars({k: v.item() if torch.is_tensor(v) else float(v) for k, v in stats.items()}, step)
    run.logger.log_window(step)
