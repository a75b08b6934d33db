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

Composed in (not in the paper, off by default): the planner-labelled warm start of
:mod:`visnav.algos.imitation`. While it is active the actor's term is its imitation loss instead
of the policy gradient (the critic learns its TD targets as usual); afterwards it may add an
imitation anchor to each update.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from visnav.algos.config import CommonConfig
from visnav.algos.envs import final_observations, finished_episodes, is_visnav, make_vector_env
from visnav.algos.imitation import ImitationConfig, WarmStart
from visnav.algos.run import Run
from visnav.algos.torch_base import adam, decide, linear, make_policy, obs_tensor, pack, unpack
from visnav.config import ConfigError
from visnav.envs.decision import DecisionRule

ADAM_EPS = 1e-5  # the paper gives none; the usual actor-critic choice (PyTorch defaults to 1e-8)


@dataclass
class Config(ImitationConfig, CommonConfig):
    """``improved-reinforce`` options (paper values where the paper gives them) and the warm start's
    (:class:`~visnav.algos.imitation.ImitationConfig`)."""

    learning_rate: float = 5e-5
    """Adam learning rate for actor and critic (paper: 5e-5)."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over ``total_steps`` (not in the paper; steadies short runs)."""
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
    value_bounds: tuple[float, float] | None = None
    """Bound the critic output to ``[lo, hi]`` (the paper's [0, 100]); ``None`` = unbounded."""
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
        try:
            DecisionRule(self.decision_rule, self.interpolation_smoothing)
        except ValueError as exc:
            raise ConfigError(f"decision_rule/interpolation_smoothing: {exc}") from exc
        self.check_imitation()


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


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains with ``cfg`` in ``run``; returns the last evaluation and the final checkpoint path."""
    torch.set_num_threads(cfg.torch_threads)
    rule = DecisionRule.from_config(vars(cfg))
    if rule.continuous and not is_visnav(cfg.env_id):
        raise ConfigError(f"decision_rule: interpolation needs a VisNav env (its interpolation action mode), "
                          f"not {cfg.env_id}")
    envs = make_vector_env(cfg.env_id, cfg.num_envs, cfg.env_kwargs, cfg.vectorization)
    # channels-last conv weights: about 1.5x faster forward + backward on CPU (oneDNN); same state dict
    policy = make_policy(envs.single_observation_space, envs.single_action_space, cfg.encoder,
                         image_keys=cfg.image_keys, value_bounds=cfg.value_bounds, channels_last=True)
    optimizer = adam(policy, cfg.learning_rate, ADAM_EPS)
    rng = np.random.default_rng(cfg.seed)
    n_actions = int(envs.single_action_space.n)
    step = run.start_step
    if run.restored is not None:
        unpack(run.restored, policy, optimizer, rng)

    obs, _ = envs.reset(seed=run.env_seed)
    # the replay buffer is not checkpointed, so a run resumed after its warm start goes on without the anchor
    warm = WarmStart(cfg, envs, obs, n_actions, cfg.max_grad_norm) if cfg.imitation_steps > step else None
    stats: dict[str, Any] = {}
    while step < cfg.total_steps:
        # --- rollout: n_steps batched forward passes (graph kept for the update) -----------------
        epsilon = linear(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_fraction, step / cfg.total_steps)
        lr = cfg.learning_rate * (1.0 - step / cfg.total_steps) if cfg.anneal_lr else cfg.learning_rate
        for group in optimizer.param_groups:
            group["lr"] = lr
        imitating = warm is not None and warm.active(step)
        logps, values, entropies, rewards, dones = [], [], [], [], []
        for _ in range(cfg.n_steps):
            logits, value = policy(obs_tensor(obs))
            dist = torch.distributions.Categorical(logits=logits)
            action = dist.sample()
            explore = torch.from_numpy(rng.random(cfg.num_envs) < epsilon)
            if explore.any():
                action = torch.where(explore, torch.from_numpy(rng.integers(0, n_actions, cfg.num_envs)), action)
            if imitating:
                warm.label(obs, logits)
            obs, reward, terminated, truncated, info = envs.step(action.numpy())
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
        value_loss = 0.5 * (target - values_t).pow(2).mean()
        entropy = torch.stack(entropies).mean()
        if imitating:  # warm start: the actor imitates the planner; the critic learns as usual
            policy_loss = warm.actor_loss()
        else:
            policy_loss = -(adv * torch.stack(logps)).mean()
        loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
        anchor = warm.anchor_loss(policy, rng) if warm is not None and not imitating else None
        if anchor is not None:
            loss = loss + anchor
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
        optimizer.step()
        if imitating:
            warm.replay(policy, optimizer, rng)
            if not warm.active(step):
                warm.end()
                warm = warm if cfg.imitation_anchor_coef > 0 else None

        # --- bookkeeping ------------------------------------------------------------------------
        run.logger.progress(step)
        stats = {"losses/policy_loss": policy_loss, "losses/value_loss": value_loss, "losses/entropy": entropy,
                 "losses/grad_norm": grad_norm, "charts/epsilon": epsilon, "charts/learning_rate": lr,
                 **(warm.stats if warm is not None else {})}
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
