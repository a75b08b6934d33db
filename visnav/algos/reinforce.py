"""``reinforce``: classic REINFORCE as the paper describes it (Hu 2026, Fig 1), the method it improves on.

Full-episode Monte-Carlo returns, a moving-average return baseline, roulette-wheel (categorical)
sampling, a greedy rollout on held-out seeds as the upper-bound reference ("test success"), Adam
1e-4 cosine-annealed to 1e-5, and three stopping rules: ``max_iterations`` iterations, the test
success stabilising (change < 1 % over 10 iterations) or the gradient norm falling below 1e-5.

One *iteration* = one update on ``episodes_per_iteration`` finished episodes:

    G_t  = Σ_k γ^k r_{t+k}   (to the episode end; no bootstrap: REINFORCE has no critic)
    loss = −mean_t((G_t − b) · log π(a_t|s_t)),   b ← β·b + (1 − β)·mean(G)   (after the update)

The network is the same actor-critic as ``improved-reinforce``; only the actor head is trained.
Episodes still running at an update finish under the updated policy (their first part is slightly
off-policy; ignored, as usual for parallel REINFORCE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from visnav.algos.config import CommonConfig
from visnav.algos.envs import as_dict_obs, finished_episodes, make_vector_env
from visnav.algos.run import Run
from visnav.algos.torch_base import adam, decide, make_policy, obs_tensor, pack, unpack
from visnav.config import ConfigError


@dataclass
class Config(CommonConfig):
    """``reinforce`` options (the paper's values; its comparison setting is ``configs/reinforce_comparison.yaml``)."""

    num_envs: int = 8
    """Parallel environment instances (each contributes whole episodes)."""
    learning_rate: float = 1e-4
    """Initial Adam learning rate (paper: 1e-4; comparison setting: 1e-3)."""
    learning_rate_end: float = 1e-5
    """Learning rate at the end of the cosine annealing (paper: 1e-5)."""
    gamma: float = 0.99
    """Discount factor (paper: 0.99; comparison setting: 0.98)."""
    episodes_per_iteration: int = 8
    """Finished episodes per update."""
    baseline_decay: float = 0.9
    """β of the moving-average return baseline."""
    max_iterations: int = 100_000
    """Stopping rule 1: at most this many iterations (also bounded by ``total_steps``)."""
    test_every: int = 1
    """Greedy reference rollout on held-out seeds every this many iterations (0 = use ``eval_every``)."""
    stability_window: int = 10
    """Stopping rule 2: stop when the last this many test success rates ..."""
    stability_threshold: float = 1.0
    """... differ by less than this many points (max − min; success rates are in %) ..."""
    stability_min_success: float = 50.0
    """... and the latest is at least this, in % (so a policy stuck at 0 % is not "stable"; not in the paper)."""
    min_grad_norm: float = 1e-5
    """Stopping rule 3: stop when the gradient norm falls below this."""
    max_grad_norm: float = 0.0
    """Clip the gradient norm at this (0 = no clipping, as in the paper)."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before learning."""
    update_chunk: int = 1024
    """Samples per forward/backward chunk of the update (bounds memory; gradients accumulate)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.episodes_per_iteration < 1 or self.max_iterations < 1 or self.update_chunk < 1:
            raise ConfigError("episodes_per_iteration, max_iterations and update_chunk must be at least 1")
        if not 0.0 <= self.baseline_decay < 1.0:
            raise ConfigError("baseline_decay: must be in [0, 1)")


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Return-to-go ``G_t = r_t + γ G_{t+1}`` of one episode."""
    out = np.empty(len(rewards), dtype=np.float64)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def cosine_lr(start: float, end: float, progress: float) -> float:
    """Cosine annealing from ``start`` (progress 0) to ``end`` (progress 1)."""
    return end + 0.5 * (start - end) * (1.0 + math.cos(math.pi * min(1.0, progress)))


class _Episodes:
    """Per-instance buffers of the running episodes; finished ones are moved to ``done``."""

    def __init__(self, n: int) -> None:
        self.running: list[list[tuple[dict[str, np.ndarray], int, float]]] = [[] for _ in range(n)]
        self.done: list[list[tuple[dict[str, np.ndarray], int, float]]] = []

    def add(self, obs: dict[str, np.ndarray], actions: np.ndarray, rewards: np.ndarray, ended: np.ndarray) -> None:
        for i, steps in enumerate(self.running):
            steps.append(({k: v[i] for k, v in obs.items()}, int(actions[i]), float(rewards[i])))
            if ended[i]:
                self.done.append(steps)
                self.running[i] = []

    def take(self) -> list[list[tuple[dict[str, np.ndarray], int, float]]]:
        out, self.done = self.done, []
        return out


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains with ``cfg`` in ``run``; returns the last test, the stop reason and the final checkpoint."""
    torch.set_num_threads(cfg.torch_threads)
    envs = make_vector_env(cfg.env_id, cfg.num_envs, cfg.env_kwargs, cfg.vectorization)
    policy = make_policy(envs.single_observation_space, envs.single_action_space, cfg.encoder,
                         image_keys=cfg.image_keys, channels_last=True)
    optimizer = adam(policy, cfg.learning_rate, 1e-8)
    step, iteration, baseline, tests = run.start_step, 0, None, []
    if run.restored is not None:
        meta = unpack(run.restored, policy, optimizer)
        iteration, baseline, tests = meta["iteration"], meta["baseline"], meta["tests"]

    obs, _ = envs.reset(seed=run.env_seed)
    obs = as_dict_obs(obs)
    buffers = _Episodes(cfg.num_envs)
    stop_reason = "total_steps"
    while step < cfg.total_steps:
        # --- collect episodes with roulette-wheel sampling ---------------------------------------
        while len(buffers.done) < cfg.episodes_per_iteration and step < cfg.total_steps:
            with torch.no_grad():
                logits, _ = policy(obs_tensor(obs))
            actions = torch.distributions.Categorical(logits=logits).sample().numpy()
            next_obs, rewards, terminated, truncated, info = envs.step(actions)
            buffers.add(obs, actions, rewards * cfg.reward_scale, terminated | truncated)
            for _, ret, length, success in finished_episodes(info):
                run.logger.episode(ret, length, success)
            obs = as_dict_obs(next_obs)
            step += cfg.num_envs
            run.logger.progress(step)
        episodes = buffers.take()
        if not episodes:
            break

        # --- one policy-gradient update on the whole episodes ------------------------------------
        returns = np.concatenate([discounted_returns(np.array([s[2] for s in ep]), cfg.gamma) for ep in episodes])
        advantage = torch.as_tensor(returns - (returns.mean() if baseline is None else baseline), dtype=torch.float32)
        flat = [s for ep in episodes for s in ep]
        lr = cosine_lr(cfg.learning_rate, cfg.learning_rate_end,
                       max(step / cfg.total_steps, iteration / cfg.max_iterations))
        for group in optimizer.param_groups:
            group["lr"] = lr
        optimizer.zero_grad(set_to_none=True)
        loss_total = 0.0
        for lo in range(0, len(flat), cfg.update_chunk):
            chunk = flat[lo:lo + cfg.update_chunk]
            batch = {k: torch.from_numpy(np.stack([s[0][k] for s in chunk])) for k in chunk[0][0]}
            actions = torch.tensor([s[1] for s in chunk])
            logits, _ = policy(batch)
            logp = torch.distributions.Categorical(logits=logits).log_prob(actions)
            loss = -(advantage[lo:lo + len(chunk)] * logp).sum() / len(flat)
            loss.backward()
            loss_total += loss.item()
        max_norm = cfg.max_grad_norm if cfg.max_grad_norm > 0 else float("inf")
        grad_norm = float(torch.nn.utils.clip_grad_norm_(policy.parameters(), max_norm))
        optimizer.step()
        mean_return = float(returns.mean())
        beta = cfg.baseline_decay
        baseline = mean_return if baseline is None else beta * baseline + (1 - beta) * mean_return
        iteration += 1

        # --- greedy reference rollout, logging, stopping rules -----------------------------------
        run.logger.scalars({"losses/policy_loss": loss_total, "losses/grad_norm": grad_norm,
                            "charts/learning_rate": lr, "charts/baseline": baseline, "charts/iteration": iteration},
                           step)
        if run.log_due(step):
            run.logger.log_window(step)
        if (cfg.test_every and iteration % cfg.test_every == 0) or (not cfg.test_every and run.eval_due(step)):
            tests.append(run.evaluate(step, decide(policy))["success_rate"])
        if run.ckpt_due(step):
            run.save(step, *_pack(policy, optimizer, iteration, baseline, tests))
        window = tests[-cfg.stability_window:]
        if grad_norm < cfg.min_grad_norm:
            stop_reason = "gradient norm"
            break
        if (len(window) == cfg.stability_window and max(window) - min(window) < cfg.stability_threshold
                and window[-1] >= cfg.stability_min_success):
            stop_reason = "test success stable"
            break
        if iteration >= cfg.max_iterations:
            stop_reason = "max iterations"
            break

    run.logger.log_window(step)
    result = run.evaluate(step, decide(policy))
    path = run.save(step, *_pack(policy, optimizer, iteration, baseline, tests))
    envs.close()
    return {"step": step, "iterations": iteration, "stop_reason": stop_reason, "eval": result,
            "checkpoint": str(path)}


def _pack(policy, optimizer, iteration: int, baseline: float | None, tests: list[float]):
    tensors, meta = pack(policy, optimizer)
    return tensors, {**meta, "iteration": iteration, "baseline": baseline,
                     "tests": [t for t in tests if t == t][-100:]}
