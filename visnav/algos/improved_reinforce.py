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

Parallel (the paper's Fig 3, ``workers`` ≥ 1): Ray actors (:mod:`visnav.algos.workers`) step the instances
between them, each with its own planner labels; the learner holds the policy and Adam and sends its weights
through Ray's object store. ``sync``: each worker returns the gradient of its share of the batch and the
learner steps on their mean, the update of the whole batch. ``async``: workers never wait; the learner trains
on each rollout as it comes, and :func:`vtrace` corrects for the older weights that acted.

Composed in (not in the paper, off by default): the planner-labelled warm start of
:mod:`visnav.algos.imitation`. While it is active the actor's term is its imitation loss instead
of the policy gradient (the critic learns its TD targets as usual); afterwards it may add an
imitation anchor to each update.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import torch

from visnav.algos.config import CommonConfig
from visnav.algos.envs import final_observations, finished_episodes, is_visnav, make_vector_env
from visnav.algos.imitation import ImitationConfig, PlannerTargets, WarmStart
from visnav.algos.run import Run
from visnav.algos.torch_base import adam, decide, linear, make_policy, obs_tensor, pack, unpack
from visnav.algos.workers import WorkerPool
from visnav.cluster import RaySession
from visnav.config import ConfigError
from visnav.envs.decision import DecisionRule
from visnav.models import ActorCritic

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
    workers: int = 0
    """Rollout workers: Ray actors of one CPU each that step the ``num_envs`` instances between them (with their
    own planner labels in the warm start); 0 = everything in this process, and Ray is not imported."""
    worker_mode: str = "sync"
    """With ``workers``: ``sync`` (each update waits for every worker's gradient on its share of the batch: the
    update of the whole batch, reproducible for a seed) or ``async`` (the paper's asynchronous parallel updates:
    workers keep collecting with the weights they were last sent, the learner trains on each rollout as it comes,
    and V-trace corrects for the older weights that acted)."""
    ray_address: str | None = None
    """With ``workers``: the Ray cluster to run them on (``HOST:PORT``, as ``ray start --head`` prints it);
    ``null`` = a Ray instance of this run on this machine, on 127.0.0.1, stopped when the run ends."""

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
        if not 0 <= self.workers <= self.num_envs:
            raise ConfigError(f"workers: must be between 0 and num_envs ({self.num_envs}), got {self.workers}")
        if self.worker_mode not in ("sync", "async"):
            raise ConfigError(f"worker_mode: {self.worker_mode!r} is not one of sync, async")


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


def vtrace(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_value: torch.Tensor,
           log_rho: torch.Tensor, gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """V-trace (Espeholt et al. 2018, eq. 1 and §4.2) over a (T, N) window of off-policy experience.

    ``log_rho[t] = log π(a_t|s_t) − log μ(a_t|s_t)`` compares the policy being trained with the (older) one
    that acted. With ρ_t = min(ρ̄, e^log_rho), c_t = λ·min(c̄, e^log_rho) and δ_t = ρ_t (r_t + γ V(s_{t+1}) − V(s_t)):

        v_s − V(s_s) = δ_s + γ c_s (v_{s+1} − V(s_{s+1}))         the value targets
        A_s          = ρ_s (r_s + γ v_{s+1} − V(s_s))             the policy-gradient advantages

    with ρ̄ = c̄ = 1 (:data:`VTRACE_CLIP`). On-policy (``log_rho = 0``) ``v − V`` is the λ-return advantage of
    :func:`advantages`, and at λ = 1 ``A`` is too. Inputs are detached; returns ``(targets, advantages)``.
    """
    ratio = log_rho.exp()
    rho = ratio.clamp(max=VTRACE_CLIP)
    c = lam * ratio.clamp(max=VTRACE_CLIP)
    alive = 1.0 - dones
    next_values = torch.cat([values[1:], last_value[None]])
    deltas = rho * (rewards + gamma * alive * next_values - values)
    corrections = torch.zeros_like(values)
    running = torch.zeros_like(last_value)
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = deltas[t] + gamma * alive[t] * c[t] * running
        corrections[t] = running
    targets = values + corrections
    next_targets = torch.cat([targets[1:], last_value[None]])
    return targets, rho * (rewards + gamma * alive * next_targets - values)


VTRACE_CLIP = 1.0
"""ρ̄ = c̄ of V-trace: IMPALA's choice, which keeps the targets those of the trained policy."""


@dataclass
class Rollout:
    """``n_steps`` × N of experience. In-process (and in synchronous workers) ``logits`` and ``values`` carry the
    graph of the acting forward pass; for the asynchronous learner they are detached, and ``obs``,
    ``behaviour_logp`` and ``last_obs`` let it recompute them under newer weights."""

    logits: torch.Tensor
    """(T, N, A) action logits of the acting policy."""
    values: torch.Tensor
    """(T, N) V(s_t) of the acting policy."""
    actions: torch.Tensor
    """(T, N) actions taken (int64)."""
    rewards: torch.Tensor
    """(T, N) scaled rewards; a truncated step's holds the bootstrap γ·V(final observation)."""
    dones: torch.Tensor
    """(T, N) 1.0 where the episode ended at step t."""
    imitating: bool
    """Whether the warm start labelled these states (``targets``/``labels`` are set)."""
    targets: np.ndarray | None = None
    """(T·N, A) the planner's soft targets (warm start)."""
    labels: np.ndarray | None = None
    """(T·N,) the planner's actions (warm start)."""
    obs: dict[str, np.ndarray] | None = None
    """(T·N, ...) the observations (asynchronous mode)."""
    behaviour_logp: torch.Tensor | None = None
    """(T, N) log-probability of each action under the ε-greedy behaviour policy (asynchronous mode)."""
    last_obs: dict[str, np.ndarray] | None = None
    """The observations after the last step (asynchronous mode)."""


class Collector:
    """One process's share of a training: its envs, its copy of the policy, its random stream and the warm start.

    The collector builds its policy (:func:`new_policy`), which it acts with and whose gradient its losses give.
    In-process the run has one collector over all ``num_envs`` instances; with rollout workers each worker holds
    one over its share. :meth:`rollout` steps the envs ``n_steps`` times, :meth:`loss` turns a rollout into the
    update's loss (the paper's, or the warm start's imitation), :meth:`replayed_loss` gives the warm start's
    replayed minibatches.

    Args:
        cfg: the options (``num_envs`` = this collector's instances).
        env_seed: instance ``i`` resets with seed ``env_seed + i``.
        rng: exploration, replay sampling and jitter.
        step: the run's step at the start (the warm start is set up only if it is still ahead).
        keep_labels: keep labelled states for replay here (``False``: the learner keeps them, asynchronous mode).
    """

    def __init__(self, cfg: Config, env_seed: int, rng: np.random.Generator, step: int = 0,
                 keep_labels: bool = True) -> None:
        self.cfg, self.rng = cfg, rng
        self.envs = make_vector_env(cfg.env_id, cfg.num_envs, cfg.env_kwargs, cfg.vectorization)
        self.policy = new_policy(cfg, self.envs)
        self.n_actions = int(self.envs.single_action_space.n)
        self.obs, _ = self.envs.reset(seed=env_seed)
        warm = cfg.imitation_steps > step
        self.labeller = PlannerTargets(self.envs, cfg.imitation_temperature) if warm else None
        # the replay buffer is not checkpointed, so a run resumed after its warm start goes on without the anchor
        self.warm = WarmStart(cfg, self.n_actions, cfg.max_grad_norm) if warm and keep_labels else None
        self.episodes: list[tuple[float, int, bool | None]] = []
        """``(return, length, success)`` of the episodes that ended since the caller last emptied it."""

    def imitating(self, step: int) -> bool:
        """Whether the warm start labels the rollout that starts at ``step``."""
        return self.labeller is not None and step < self.cfg.imitation_steps

    def rollout(self, step: int, keep_graph: bool = True) -> Rollout:
        """``n_steps`` ε-greedy steps of every instance from run step ``step`` (ε and the warm start follow it)."""
        cfg, policy, rng = self.cfg, self.policy, self.rng
        epsilon = linear(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_fraction, step / cfg.total_steps)
        imitating = self.imitating(step)
        logits_, values, actions, rewards, dones, targets, labels, seen, mu = [], [], [], [], [], [], [], [], []
        for _ in range(cfg.n_steps):
            with torch.set_grad_enabled(keep_graph):
                logits, value = policy(obs_tensor(self.obs))
            dist = torch.distributions.Categorical(logits=logits)
            action = dist.sample()
            explore = torch.from_numpy(rng.random(cfg.num_envs) < epsilon)
            if explore.any():
                action = torch.where(explore, torch.from_numpy(rng.integers(0, self.n_actions, cfg.num_envs)), action)
            if imitating:
                label, target = self.labeller()
                if self.warm is not None:
                    self.warm.store(self.obs, target)
                labels.append(label)
                targets.append(target)
            if not keep_graph:
                seen.append(self.obs)
                probs = dist.probs.gather(1, action[:, None])[:, 0]
                mu.append(torch.log((1.0 - epsilon) * probs + epsilon / self.n_actions))
            self.obs, reward, terminated, truncated, info = self.envs.step(action.numpy())
            reward = torch.as_tensor(reward, dtype=torch.float32) * cfg.reward_scale
            cut = np.flatnonzero(truncated & ~terminated)
            if cut.size:  # time limit: bootstrap from the value of the true last observation
                with torch.no_grad():
                    _, final_value = policy(obs_tensor(final_observations(info, cut)))
                reward[cut] += cfg.gamma * final_value
            logits_.append(logits)
            values.append(value)
            actions.append(action)
            rewards.append(reward)
            dones.append(torch.as_tensor(terminated | truncated, dtype=torch.float32))
            self.episodes += [(ret, length, success) for _, ret, length, success in finished_episodes(info)]
        out = Rollout(torch.stack(logits_), torch.stack(values), torch.stack(actions), torch.stack(rewards),
                      torch.stack(dones), imitating)
        if imitating:
            out.targets, out.labels = np.concatenate(targets), np.concatenate(labels)
        if not keep_graph:
            out.obs = {k: np.concatenate([o[k] for o in seen]) for k in seen[0]}
            out.behaviour_logp = torch.stack(mu)
            out.last_obs = {k: np.array(v) for k, v in self.obs.items()}
        return out

    def loss(self, step: int) -> tuple[torch.Tensor, dict[str, Any]]:
        """Collects a rollout from ``step`` and returns the update's loss and its parts (for the log)."""
        rollout = self.rollout(step)
        with torch.no_grad():
            _, last_value = self.policy(obs_tensor(self.obs))
        return update_loss(self.cfg, rollout, rollout.logits, rollout.values, last_value, self.warm, self.policy,
                           self.rng)

    def replayed_loss(self) -> torch.Tensor | None:
        """The warm start's loss on one replayed minibatch (None without a warm start or labels), for a rollout
        worker whose learner steps on it (in one process the warm start replays itself)."""
        return self.warm.replayed_loss(self.policy, self.rng) if self.warm is not None else None

    def updated(self, step: int) -> None:
        """Called after each update: frees the planners when the warm start ends at ``step``, and the replay
        buffer too when no anchor needs it."""
        if step >= self.cfg.imitation_steps:
            self.labeller = None
        if self.warm is not None and not self.warm.kept_after(step):
            self.warm = None

    def close(self) -> None:
        self.envs.close()


def update_loss(cfg: Config, rollout: Rollout, logits: torch.Tensor, values: torch.Tensor, last_value: torch.Tensor,
                warm: WarmStart | None, policy: ActorCritic, rng: np.random.Generator
                ) -> tuple[torch.Tensor, dict[str, Any]]:
    """The update's loss on a rollout, from ``logits``/``values`` of the policy being trained.

    Advantages are n-step TD errors (:func:`advantages`); for a rollout that records its behaviour policy
    (``behaviour_logp``, asynchronous mode) they are V-trace's, with the importance weights of the trained over
    the acting policy (their truncated mean is logged as ``charts/importance_weight``). While the rollout is
    labelled the actor's term is the warm start's imitation loss; afterwards the warm start's anchor (if any) is
    added.
    """
    dist = torch.distributions.Categorical(logits=logits)
    extra: dict[str, Any] = {}
    if rollout.behaviour_logp is None:
        adv = advantages(rollout.rewards, values.detach(), rollout.dones, last_value, cfg.gamma, cfg.gae_lambda)
        target = adv + values.detach()
    else:
        log_rho = (dist.log_prob(rollout.actions) - rollout.behaviour_logp).detach()
        target, adv = vtrace(rollout.rewards, values.detach(), rollout.dones, last_value, log_rho, cfg.gamma,
                             cfg.gae_lambda)
        extra["charts/importance_weight"] = float(log_rho.exp().clamp(max=VTRACE_CLIP).mean())
    value_loss = 0.5 * (target - values).pow(2).mean()
    entropy = dist.entropy().mean()
    if rollout.imitating and warm is not None:  # warm start: the actor imitates the planner; the critic learns as usual
        policy_loss = warm.actor_loss(logits.flatten(0, 1), rollout.targets, rollout.labels)
    else:
        policy_loss = -(adv * dist.log_prob(rollout.actions)).mean()
    loss = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
    anchor = warm.anchor_loss(policy, rng) if warm is not None and not rollout.imitating else None
    if anchor is not None:
        loss = loss + anchor
    stats = {"losses/policy_loss": policy_loss, "losses/value_loss": value_loss, "losses/entropy": entropy,
             **(warm.stats if warm is not None else {}), **extra}
    return loss, stats


def _step(policy: ActorCritic, optimizer: torch.optim.Optimizer, loss: torch.Tensor,
          max_grad_norm: float) -> torch.Tensor:
    """One clipped Adam step on ``loss``; returns the gradient norm before clipping."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), max_grad_norm)
    optimizer.step()
    return grad_norm


def new_policy(cfg: Config, envs: Any) -> ActorCritic:
    """The actor-critic for ``envs``' spaces, its conv weights channels-last (about 1.5× faster forward and
    backward on CPU with oneDNN; the state dict is the same)."""
    return make_policy(envs.single_observation_space, envs.single_action_space, cfg.encoder,
                       image_keys=cfg.image_keys, value_bounds=cfg.value_bounds, channels_last=True)


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains with ``cfg`` in ``run``; returns the last evaluation and the final checkpoint path.

    With ``cfg.workers`` the envs step in Ray workers (:func:`_train_with_workers`), else in this process.
    """
    torch.set_num_threads(cfg.torch_threads)
    rule = DecisionRule.from_config(vars(cfg))
    if rule.continuous and not is_visnav(cfg.env_id):
        raise ConfigError(f"decision_rule: interpolation needs a VisNav env (its interpolation action mode), "
                          f"not {cfg.env_id}")
    if cfg.workers:
        return _train_with_workers(cfg, run, rule)
    rng = np.random.default_rng(cfg.seed)
    collector = Collector(cfg, run.env_seed, rng, run.start_step)
    policy = collector.policy
    optimizer = _optimizer(cfg, run, policy, rng)
    step = run.start_step
    stats: dict[str, Any] = {}
    while step < cfg.total_steps:
        imitating = collector.imitating(step)
        stats = _schedules(cfg, optimizer, step)
        loss, parts = collector.loss(step)
        step += cfg.n_steps * cfg.num_envs
        grad_norm = _step(policy, optimizer, loss, cfg.max_grad_norm)
        if imitating:
            collector.warm.replay(policy, optimizer, rng)
        collector.updated(step)
        for episode in collector.episodes:
            run.logger.episode(*episode)
        collector.episodes.clear()
        stats.update(parts)
        stats["losses/grad_norm"] = grad_norm
        _bookkeeping(run, step, stats, policy, optimizer, rng, rule)
    collector.close()
    return _finish(run, step, stats, policy, optimizer, rng, rule)


def _optimizer(cfg: Config, run: Run, policy: ActorCritic, rng: np.random.Generator) -> torch.optim.Adam:
    """The run's Adam, with the policy, the optimizer and ``rng`` restored when the run resumes."""
    optimizer = adam(policy, cfg.learning_rate, ADAM_EPS)
    if run.restored is not None:
        unpack(run.restored, policy, optimizer, rng)
    return optimizer


def _schedules(cfg: Config, optimizer: torch.optim.Optimizer, step: int) -> dict[str, Any]:
    """Sets the learning rate of the update that starts at ``step``; returns it and ε for the log."""
    epsilon = linear(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_fraction, step / cfg.total_steps)
    lr = cfg.learning_rate * (1.0 - step / cfg.total_steps) if cfg.anneal_lr else cfg.learning_rate
    for group in optimizer.param_groups:
        group["lr"] = lr
    return {"charts/epsilon": epsilon, "charts/learning_rate": lr}


def _bookkeeping(run: Run, step: int, stats: dict[str, Any], policy: ActorCritic, optimizer: torch.optim.Optimizer,
                 rng: np.random.Generator, rule: DecisionRule) -> None:
    run.logger.progress(step)
    if run.log_due(step):
        _log(run, step, stats)
    if run.eval_due(step):
        run.evaluate(step, decide(policy, rule), rule.env_kwargs)
    if run.ckpt_due(step):
        run.save(step, *pack(policy, optimizer), generator=rng)


def _finish(run: Run, step: int, stats: dict[str, Any], policy: ActorCritic, optimizer: torch.optim.Optimizer,
            rng: np.random.Generator, rule: DecisionRule) -> dict[str, Any]:
    _log(run, step, stats)
    result = run.evaluate(step, decide(policy, rule), rule.env_kwargs)
    path = run.save(step, *pack(policy, optimizer), generator=rng)
    return {"step": step, "eval": result, "checkpoint": str(path)}


def _log(run: Run, step: int, stats: dict[str, Any]) -> None:
    run.logger.scalars({k: v.item() if torch.is_tensor(v) else float(v) for k, v in stats.items() if v is not None},
                       step)
    run.logger.log_window(step)


# --- rollout workers (``workers`` ≥ 1) --------------------------------------------------------------------


def env_shares(num_envs: int, workers: int) -> list[int]:
    """How many of the ``num_envs`` instances each worker steps (the first ones take the remainder)."""
    base, extra = divmod(num_envs, workers)
    return [base + (i < extra) for i in range(workers)]


class RolloutWorker:
    """What rollout worker ``index`` holds: a :class:`Collector` over its share of the instances, in a Ray actor.

    Its instances are those the in-process run would step at the same places (instance ``k`` of the run, seed
    ``seed + step + k``); its random streams come from ``(seed, index, step)``. Its share of the warm start's
    replay buffer and minibatches is its share of the instances. Every call brings the learner's newest weights.

    Args:
        cfg: the run's options.
        index: which worker.
        step: the run's step when the worker starts (0, the resumed step, or the step a dead worker is replaced at).
    """

    def __init__(self, cfg: Config, index: int, step: int) -> None:
        torch.set_num_threads(cfg.torch_threads)
        shares = env_shares(cfg.num_envs, cfg.workers)
        share, first = shares[index], sum(shares[:index])
        seed = int(np.random.SeedSequence([cfg.seed, index, step]).generate_state(1)[0])
        torch.manual_seed(seed)
        local = replace(cfg, num_envs=share, workers=0,
                        imitation_batch_size=max(1, round(cfg.imitation_batch_size * share / cfg.num_envs)),
                        imitation_buffer=max(1, cfg.imitation_buffer * share // cfg.num_envs))
        self.collector = Collector(local, cfg.seed + step + first, np.random.default_rng(seed), step,
                                   keep_labels=cfg.worker_mode == "sync")
        self.params = list(self.collector.policy.parameters())

    def _load(self, weights: np.ndarray, step: int) -> None:
        self.collector.updated(step)
        with torch.no_grad():
            for p, chunk in _pieces(weights, self.params):
                p.copy_(chunk)  # copy_ keeps the channels-last layout

    def _gradient(self, loss: torch.Tensor) -> np.ndarray:
        for p in self.params:
            p.grad = None
        loss.backward()
        return _flat([p.grad if p.grad is not None else torch.zeros_like(p) for p in self.params])

    def _episodes(self) -> list[tuple[float, int, bool | None]]:
        done, self.collector.episodes = self.collector.episodes, []
        return done

    def gradient(self, weights: np.ndarray, step: int) -> dict[str, Any]:
        """The gradient of the update's loss on a rollout from ``step`` under ``weights`` (synchronous mode)."""
        self._load(weights, step)
        imitating = self.collector.imitating(step)
        loss, parts = self.collector.loss(step)
        local = self.collector.cfg
        return {"grad": self._gradient(loss), "samples": local.n_steps * local.num_envs,
                "stats": {k: float(v.detach() if torch.is_tensor(v) else v) for k, v in parts.items()},
                "episodes": self._episodes(), "imitating": imitating}

    def replay_gradient(self, weights: np.ndarray, step: int) -> dict[str, Any]:
        """The gradient of the warm start's loss on one replayed minibatch under ``weights`` (synchronous mode;
        ``samples`` 0 when this worker holds no labelled states yet)."""
        self._load(weights, step)
        loss = self.collector.replayed_loss()
        if loss is None:
            return {"grad": None, "samples": 0}
        return {"grad": self._gradient(loss), "samples": self.collector.cfg.imitation_batch_size}

    def rollout(self, weights: np.ndarray, step: int) -> dict[str, Any]:
        """A rollout from ``step`` under ``weights``, without graph, for the learner (asynchronous mode)."""
        self._load(weights, step)
        out = self.collector.rollout(step, keep_graph=False)
        return {"rollout": {k: (v.detach().numpy() if torch.is_tensor(v) else v) for k, v in vars(out).items()},
                "episodes": self._episodes()}


def _flat(tensors: list[torch.Tensor]) -> np.ndarray:
    """Tensors (parameters or their gradients, channels-last or not) as one flat array, in logical order."""
    return torch.cat([t.detach().reshape(-1) for t in tensors]).numpy()


def _pieces(flat: np.ndarray, params: list[torch.Tensor]) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """``(parameter, its piece of flat shaped like it)`` for a :func:`_flat` array (copied: Ray's are read-only)."""
    chunks = torch.from_numpy(np.array(flat)).split([p.numel() for p in params])
    return [(p, chunk.view(p.shape)) for p, chunk in zip(params, chunks, strict=True)]


def _weights(policy: ActorCritic) -> np.ndarray:
    return _flat(list(policy.parameters()))


def _set_gradient(policy: ActorCritic, answers: list[dict[str, Any]]) -> bool:
    """Sets the parameters' gradients to the answers' mean, weighted by their samples (the gradient of the loss
    over the whole batch); False when no answer holds one."""
    total = sum(a["samples"] for a in answers if a["grad"] is not None)
    if total == 0:
        return False
    flat = sum(a["grad"] * (a["samples"] / total) for a in answers if a["grad"] is not None)
    for p, chunk in _pieces(flat, list(policy.parameters())):
        p.grad = torch.empty_like(p).copy_(chunk)
    return True


def _apply(policy: ActorCritic, optimizer: torch.optim.Optimizer, answers: list[dict[str, Any]],
           max_grad_norm: float) -> torch.Tensor | None:
    """One clipped Adam step on the workers' gradients; returns the gradient norm before clipping."""
    if not _set_gradient(policy, answers):
        return None
    grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), max_grad_norm)
    optimizer.step()
    return grad_norm


def _train_with_workers(cfg: Config, run: Run, rule: DecisionRule) -> dict[str, Any]:
    """The learner of a run with rollout workers: it holds the policy and Adam, evaluates and checkpoints.

    ``sync``: each update sends the weights to every worker, which collects its share of the batch and returns
    its gradient; the learner steps Adam on their sample-weighted mean, which is the gradient of the whole
    batch's loss (then the warm start's replayed minibatches the same way). ``async``: every worker collects one
    rollout after another with the weights it was last sent; the learner trains on each as it arrives, with
    V-trace targets and advantages for the staleness of the weights that acted (:func:`vtrace`).
    """
    rng = np.random.default_rng(cfg.seed)
    probe = make_vector_env(cfg.env_id, 1, cfg.env_kwargs, cfg.vectorization)
    policy = new_policy(cfg, probe)
    n_actions = int(probe.single_action_space.n)
    probe.close()
    optimizer = _optimizer(cfg, run, policy, rng)
    step = run.start_step
    restarts: list[int] = []

    def restarted(index: int, reason: str) -> None:
        restarts.append(index)
        run.logger.note(f"rollout worker {index} died ({reason}); replaced, its envs start fresh episodes")

    with RaySession(cfg.ray_address) as session:
        pool = WorkerPool(session, partial(RolloutWorker, cfg), cfg.workers, step, on_restart=restarted)
        try:
            if cfg.worker_mode == "sync":
                step, stats = _learn_sync(cfg, run, rule, pool, policy, optimizer, rng, step, restarts)
            else:
                step, stats = _learn_async(cfg, run, rule, pool, policy, optimizer, rng, step, restarts, n_actions)
        finally:
            pool.close()
    return _finish(run, step, stats, policy, optimizer, rng, rule)


def _learn_sync(cfg: Config, run: Run, rule: DecisionRule, pool: WorkerPool, policy: ActorCritic,
                optimizer: torch.optim.Optimizer, rng: np.random.Generator, step: int,
                restarts: list[int]) -> tuple[int, dict[str, Any]]:
    stats: dict[str, Any] = {}
    while step < cfg.total_steps:
        stats = _schedules(cfg, optimizer, step)
        answers = pool.call_all(step, "gradient", pool.put(_weights(policy)), step)
        grad_norm = _apply(policy, optimizer, answers, cfg.max_grad_norm)
        if any(a["imitating"] for a in answers):
            for _ in range(cfg.imitation_updates):
                _apply(policy, optimizer, pool.call_all(step, "replay_gradient", pool.put(_weights(policy)), step),
                       cfg.max_grad_norm)
        step += cfg.n_steps * cfg.num_envs
        total = sum(a["samples"] for a in answers)
        for name in answers[0]["stats"]:
            stats[name] = sum(a["stats"].get(name, 0.0) * a["samples"] for a in answers) / total
        stats["losses/grad_norm"] = grad_norm
        stats["charts/worker_restarts"] = len(restarts)
        for answer in answers:
            for episode in answer["episodes"]:
                run.logger.episode(*episode)
        _bookkeeping(run, step, stats, policy, optimizer, rng, rule)
    return step, stats


def _learn_async(cfg: Config, run: Run, rule: DecisionRule, pool: WorkerPool, policy: ActorCritic,
                 optimizer: torch.optim.Optimizer, rng: np.random.Generator, step: int, restarts: list[int],
                 n_actions: int) -> tuple[int, dict[str, Any]]:
    # each rollout is one worker's share of the batch, so it gets that share of the replayed states
    replayed = replace(cfg, imitation_batch_size=max(1, round(cfg.imitation_batch_size / cfg.workers)))
    warm = WarmStart(replayed, n_actions, cfg.max_grad_norm) if cfg.imitation_steps > step else None
    weights = pool.put(_weights(policy))
    updates = 0  # the learner's updates so far: the version of its weights
    sent = [0] * len(pool)  # the version each worker's rollout in flight acts with
    for index in range(len(pool)):
        pool.submit(index, "rollout", weights, step)
    stats: dict[str, Any] = {}
    while step < cfg.total_steps:
        index, answer = pool.next_answer(step)
        lag = updates - sent[index]
        sent[index] = updates
        pool.submit(index, "rollout", weights, step)  # at once, with the newest weights: workers never wait
        stats = _schedules(cfg, optimizer, step)
        data = answer["rollout"]
        # Ray's arrays are read-only: copied before torch (or the replay buffer) holds them
        rollout = Rollout(**{k: torch.from_numpy(np.array(v)) if k in _TENSORS else
                             np.array(v) if isinstance(v, np.ndarray) else v for k, v in data.items()})
        t, n = rollout.rewards.shape
        batch = {k: np.concatenate([data["obs"][k], data["last_obs"][k]]) for k in data["obs"]}
        logits, values = policy(obs_tensor(batch))
        last_value = values[t * n:].detach()
        logits, values = logits[:t * n].view(t, n, -1), values[:t * n].view(t, n)
        if rollout.imitating and warm is not None:
            warm.store(data["obs"], rollout.targets)
        loss, parts = update_loss(cfg, rollout, logits, values, last_value, warm, policy, rng)
        step += t * n
        grad_norm = _step(policy, optimizer, loss, cfg.max_grad_norm)
        if rollout.imitating and warm is not None:
            warm.replay(policy, optimizer, rng)
        if warm is not None and not warm.kept_after(step):
            warm = None
        weights = pool.put(_weights(policy))
        updates += 1
        stats.update(parts)
        stats.update({"losses/grad_norm": grad_norm, "charts/worker_restarts": len(restarts), "charts/policy_lag": lag})
        for episode in answer["episodes"]:
            run.logger.episode(*episode)
        _bookkeeping(run, step, stats, policy, optimizer, rng, rule)
    return step, stats


_TENSORS = ("logits", "values", "actions", "rewards", "dones", "behaviour_logp")
