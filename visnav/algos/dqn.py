"""``dqn``: **Double** DQN (van Hasselt et al. 2016) on Stable-Baselines3's DQN, the paper's DQN baseline.

SB3's DQN is vanilla: its target is ``r + γ·max_a Q_target(s', a)``. :class:`DoubleDQN` overrides
``train`` so that the online network *selects* the next action and the target network *evaluates*
it: ``y = r + γ·(1 − done)·Q_target(s', argmax_a Q_online(s', a))`` (:func:`double_q_target`).

Paper settings: target network update every 1,000 steps, ε decay 0.995, batch 64. ε decays
multiplicatively per finished episode (counted over all envs), ``ε_k = max(ε_min, ε_0·0.995^k)``,
instead of SB3's linear schedule. Replay memory: as :mod:`visnav.algos.sac` (3.3 GB per 100,000
transitions at 64×64).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import DQN

from visnav.algos.run import Run
from visnav.algos.sb3_base import SB3Config, train_sb3


def double_q_target(q_online: torch.nn.Module, q_target: torch.nn.Module, next_obs: Any, rewards: torch.Tensor,
                    dones: torch.Tensor, gamma: float) -> torch.Tensor:
    """Double-Q target ``r + γ(1 − d)·Q_target(s', argmax_a Q_online(s', a))`` (all (B,) or (B, 1)).

    Args:
        q_online: network choosing the next action (SB3: ``policy.q_net``).
        q_target: network valuing it (SB3: ``q_net_target``).
        next_obs: batched next observations.
        rewards: rewards.
        dones: 1 where the episode terminated (no bootstrap).
        gamma: discount.
    """
    with torch.no_grad():
        best = q_online(next_obs).argmax(dim=1, keepdim=True)
        next_q = q_target(next_obs).gather(1, best).reshape(rewards.shape)
        return rewards + gamma * (1.0 - dones) * next_q


class DoubleDQN(DQN):
    """SB3 DQN with the double-Q target and a per-episode multiplicative ε decay.

    Args:
        epsilon_decay: ε is multiplied by this after every finished episode (paper: 0.995).
        *args, **kwargs: as :class:`stable_baselines3.DQN` (``exploration_initial_eps`` is ε_0,
            ``exploration_final_eps`` the floor).
    """

    def __init__(self, *args: Any, epsilon_decay: float = 0.995, **kwargs: Any) -> None:
        self.epsilon_decay = epsilon_decay
        super().__init__(*args, **kwargs)

    def _on_step(self) -> None:
        super()._on_step()  # target-network sync every target_update_interval env steps
        decayed = self.exploration_initial_eps * self.epsilon_decay ** self._episode_num
        self.exploration_rate = max(self.exploration_final_eps, decayed)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            target = double_q_target(self.q_net, self.q_net_target, batch.next_observations, batch.rewards,
                                     batch.dones, self.gamma)
            chosen = self.q_net(batch.observations).gather(1, batch.actions.long())
            loss = F.smooth_l1_loss(chosen, target)
            self.policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            losses.append(loss.item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))


@dataclass
class Config(SB3Config):
    """``dqn`` (Double DQN) options."""

    learning_rate: float = 1e-4
    """Adam learning rate."""
    buffer_size: int = 100_000
    """Replay transitions (3.3 GB at 64×64)."""
    learning_starts: int = 1_000
    """Env steps before learning."""
    target_update_interval: int = 1_000
    """Env steps between target-network syncs (paper: 1,000)."""
    epsilon_start: float = 1.0
    """Initial ε."""
    epsilon_end: float = 0.05
    """Floor of ε."""
    epsilon_decay: float = 0.995
    """ε multiplier per finished episode (paper: 0.995)."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    max_grad_norm: float = 10.0
    """Gradient clipping."""


def train(cfg: Config, run: Run) -> dict[str, Any]:
    """Trains Double DQN with ``cfg``."""
    kwargs = {"buffer_size": cfg.buffer_size, "learning_starts": cfg.learning_starts, "batch_size": cfg.batch_size,
              "target_update_interval": cfg.target_update_interval, "exploration_initial_eps": cfg.epsilon_start,
              "exploration_final_eps": cfg.epsilon_end, "epsilon_decay": cfg.epsilon_decay,
              "train_freq": cfg.train_freq, "gradient_steps": cfg.gradient_steps, "max_grad_norm": cfg.max_grad_norm}
    return train_sb3(cfg, run, DoubleDQN, kwargs, replay_buffer_size=cfg.buffer_size)
