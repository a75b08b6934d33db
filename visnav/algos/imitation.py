"""Planner-labelled imitation for the torch learners (a DAgger-style warm start).

A policy learning from pixels alone spends most of a short budget discovering that the road goes
somewhere. The classical planner (:mod:`visnav.algos.planner`) knows the map, so it can label
every state the learner visits with a good action; the learner then minimises the cross-entropy
to those labels beside its own loss. States come from the learner's own driving (mixed with the
planner's with a probability β that falls to 0, as in DAgger — Ross et al. 2011), so the labels
cover the mistakes the learner actually makes, not only the planner's perfect trajectories.

Targets are either the planner's action (one-hot) or, with a temperature, a softmax over the
planner's cost of every first action (:attr:`ClassicalPlanner.last_action_costs`): near-ties
(straight vs. a slight turn on an open road differ by a few hundredths) then share the mass instead
of flipping a hard label at random, and an action the planner predicts to end in a collision gets
almost none — the learner is told which actions are fatal, not only which one the planner took
(distillation with soft targets, Hinton et al. 2015).

Labels need the privileged simulator state, so this works on visnav's native vector env only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from visnav.config import ConfigError


class ExpertLabeller:
    """The planner's action, and an imitation target, for every instance of a native visnav vector env.

    Args:
        envs: a :class:`visnav.envs.vector.VisNavVectorEnv` (or a wrapper of one).
        temperature: 0 = one-hot targets on the planner's action; > 0 = ``softmax(−(c − min c) / T)``
            over the planner's per-action costs ``c`` (cost units; a typical near-tie is ~0.05, a
            predicted collision ~1000).
        memoryless: label with the planner's :meth:`~visnav.algos.planner.PlannerConfig.memoryless`
            variant, so a label depends on the state only, not on the labeller's previous decisions
            (which the learner did not necessarily follow).

    Raises:
        ConfigError: the env is not visnav's native vector env, or the temperature is negative.
    """

    def __init__(self, envs: Any, temperature: float = 0.0, memoryless: bool = False) -> None:
        from visnav.algos.planner import BatchExpert, PlannerConfig

        sim = getattr(getattr(envs, "unwrapped", envs), "sim", None)
        if sim is None:
            raise ConfigError("imitation_steps: planner labels need a visnav env with native vectorization")
        if temperature < 0:
            raise ConfigError("imitation_temperature: must not be negative")
        self.sim = sim
        self.expert = BatchExpert(PlannerConfig().memoryless() if memoryless else None)
        self.temperature = temperature
        self.costs: np.ndarray | None = None  # (N, 6) planner costs of the last call

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, targets)``: (N,) int64 planner actions and (N, 6) float32 target distributions.
        The planner's (N, 6) per-action costs of the same decision are kept in :attr:`costs`."""
        actions = self.expert.actions(self.sim)
        self.costs = self.expert.action_costs()
        if self.temperature == 0:
            targets = np.zeros((len(actions), self.expert.n_actions), dtype=np.float32)
            targets[np.arange(len(actions)), actions] = 1.0
            return actions, targets
        return actions, soft_targets(self.costs, self.temperature)


def takeover_mask(costs: np.ndarray, actions: np.ndarray, margin: float) -> np.ndarray:
    """(N,) bool: where the planner's cost of the chosen ``actions`` exceeds the cheapest action's by more
    than ``margin`` (the planner then intervenes; ``margin`` ≤ 0 = never)."""
    if margin <= 0:
        return np.zeros(len(actions), dtype=bool)
    chosen = costs[np.arange(len(actions)), actions]
    return chosen - costs.min(axis=1) > margin


def soft_targets(costs: np.ndarray, temperature: float) -> np.ndarray:
    """(N, A) float32 ``softmax(−(costs − row min) / temperature)`` (the cheapest action gets the most mass)."""
    z = -(costs - costs.min(axis=1, keepdims=True)) / temperature
    weights = np.exp(z)
    return (weights / weights.sum(axis=1, keepdims=True)).astype(np.float32)


class LabelledBuffer:
    """A ring buffer of observations and their imitation targets, for replayed imitation minibatches.

    Images stay uint8 (a 64×64 RGB-D state costs 16 KiB), so 100k states take about 1.6 GiB.

    Args:
        capacity: states kept (the oldest are overwritten).
        example: one batched observation (dict of arrays, batch first) fixing keys, shapes and dtypes.
        n_actions: width of the target distributions.
    """

    def __init__(self, capacity: int, example: dict[str, np.ndarray], n_actions: int) -> None:
        if capacity < 1:
            raise ConfigError("imitation_buffer: must be at least 1")
        self.capacity = capacity
        self.obs = {k: np.empty((capacity, *v.shape[1:]), dtype=v.dtype) for k, v in example.items()}
        self.targets = np.empty((capacity, n_actions), dtype=np.float32)
        self.size = 0
        self._next = 0

    def add(self, obs: dict[str, np.ndarray], targets: np.ndarray) -> None:
        """Appends a batch of states and their (N, A) target distributions."""
        n = len(targets)
        idx = (self._next + np.arange(n)) % self.capacity
        for k, v in obs.items():
            self.obs[k][idx] = v
        self.targets[idx] = targets
        self._next = int((self._next + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """A uniform minibatch ``(obs tensors, target tensor)``."""
        idx = rng.integers(0, self.size, size=min(batch_size, self.size))
        return ({k: torch.from_numpy(v[idx]) for k, v in self.obs.items()}, torch.from_numpy(self.targets[idx]))


def imitation_loss(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy of the policy's logits to (N, A) target distributions (one-hot: the expert's actions)."""
    return -(targets * torch.log_softmax(logits, dim=1)).sum(dim=1).mean()
