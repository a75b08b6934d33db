"""Double DQN: the target uses the online network's arg-max and the target network's value."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from visnav.algos.dqn import DoubleDQN, double_q_target
from visnav.algos.sb3_base import silent_logger


class _Table(torch.nn.Module):
    """A 'network' returning fixed Q-values per observation index."""

    def __init__(self, table: list[list[float]]) -> None:
        super().__init__()
        self.table = torch.tensor(table)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.table[obs.long().squeeze(-1)]


def test_double_q_target_with_known_networks():
    online = _Table([[1.0, 5.0, 2.0], [9.0, 0.0, 1.0]])  # argmax: action 1, action 0
    target = _Table([[7.0, 3.0, 8.0], [4.0, 6.0, 2.0]])  # its own max would be 8 and 6
    next_obs = torch.tensor([[0], [1], [0]])
    rewards = torch.tensor([[1.0], [2.0], [0.5]])
    dones = torch.tensor([[0.0], [0.0], [1.0]])
    y = double_q_target(online, target, next_obs, rewards, dones, gamma=0.9)
    assert torch.allclose(y, torch.tensor([[1.0 + 0.9 * 3.0], [2.0 + 0.9 * 4.0], [0.5]]))
    vanilla = rewards + 0.9 * (1 - dones) * target(next_obs).max(dim=1, keepdim=True).values
    assert not torch.allclose(y, vanilla)


def test_double_dqn_train_step_minimises_the_double_q_loss():
    env = gym.make("CartPole-v1")
    model = DoubleDQN("MlpPolicy", env, learning_rate=0.0, buffer_size=200, learning_starts=0, batch_size=32,
                      seed=3, device="cpu", policy_kwargs={"net_arch": [16]})
    # Make the two networks disagree, so the double and vanilla targets differ.
    with torch.no_grad():
        for p in model.q_net_target.parameters():
            p.add_(torch.randn_like(p))
    rng = np.random.default_rng(0)
    for _ in range(100):
        obs = rng.normal(size=(1, 4)).astype(np.float32)
        nxt = rng.normal(size=(1, 4)).astype(np.float32)
        done = np.array([rng.random() < 0.2])
        model.replay_buffer.add(obs, nxt, rng.integers(0, 2, (1, 1)), rng.normal(size=1), done, [{}])
    np.random.seed(7)  # noqa: NPY002  (SB3's replay buffer samples from the global RNG)
    batch = model.replay_buffer.sample(32)
    with torch.no_grad():
        chosen = model.q_net(batch.observations).gather(1, batch.actions.long())
        expected = F.smooth_l1_loss(chosen, double_q_target(model.q_net, model.q_net_target, batch.next_observations,
                                                            batch.rewards, batch.dones, model.gamma)).item()
        next_q = model.q_net_target(batch.next_observations).max(dim=1, keepdim=True).values
        vanilla = F.smooth_l1_loss(chosen, batch.rewards + model.gamma * (1 - batch.dones) * next_q).item()
    assert abs(expected - vanilla) > 1e-3
    model.set_logger(silent_logger())
    np.random.seed(7)  # noqa: NPY002
    model.train(gradient_steps=1, batch_size=32)
    logged = model.logger.name_to_value["train/loss"]
    assert abs(logged - expected) < 1e-6


def test_epsilon_decays_per_episode():
    env = gym.make("CartPole-v1")
    model = DoubleDQN("MlpPolicy", env, buffer_size=100, learning_starts=10_000, exploration_initial_eps=1.0,
                      exploration_final_eps=0.05, epsilon_decay=0.995, seed=0, device="cpu",
                      policy_kwargs={"net_arch": [8]})
    model.set_logger(silent_logger())
    model.learn(600)
    assert model._episode_num > 5
    assert abs(model.exploration_rate - 0.995 ** model._episode_num) < 1e-9
