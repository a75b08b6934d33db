"""Planner-labelled imitation for the torch learners (a DAgger-style warm start).

A policy learning from pixels alone spends most of a short budget discovering that the road goes
somewhere. The classical planner (:mod:`visnav.algos.planner`) knows the map, so it can label
every state the learner visits with a good action; the learner then minimises the cross-entropy
to those labels beside its own loss. States come from the learner's own driving (mixed with the
planner's with a probability β that falls to 0, as in DAgger — Ross et al. 2011), so the labels
cover the mistakes the learner actually makes, not only the planner's perfect trajectories.

Labels need the privileged simulator state, so this works on visnav's native vector env only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from visnav.config import ConfigError


class ExpertLabeller:
    """The planner's action for every instance of a native visnav vector env.

    Args:
        envs: a :class:`visnav.envs.vector.VisNavVectorEnv` (or a wrapper of one).

    Raises:
        ConfigError: the env is not visnav's native vector env.
    """

    def __init__(self, envs: Any) -> None:
        from visnav.algos.planner import BatchExpert

        sim = getattr(getattr(envs, "unwrapped", envs), "sim", None)
        if sim is None:
            raise ConfigError("imitation_steps: planner labels need a visnav env with native vectorization")
        self.sim = sim
        self.expert = BatchExpert()

    def __call__(self) -> np.ndarray:
        """(N,) int64 planner actions for the current states."""
        return self.expert.actions(self.sim)


class LabelledBuffer:
    """A ring buffer of observations and their expert actions, for replayed imitation minibatches.

    Images stay uint8 (a 64×64 RGB-D state costs 16 KiB), so 100k states take about 1.6 GiB.

    Args:
        capacity: states kept (the oldest are overwritten).
        example: one batched observation (dict of arrays, batch first) fixing keys, shapes and dtypes.
    """

    def __init__(self, capacity: int, example: dict[str, np.ndarray]) -> None:
        if capacity < 1:
            raise ConfigError("imitation_buffer: must be at least 1")
        self.capacity = capacity
        self.obs = {k: np.empty((capacity, *v.shape[1:]), dtype=v.dtype) for k, v in example.items()}
        self.actions = np.empty(capacity, dtype=np.int64)
        self.size = 0
        self._next = 0

    def add(self, obs: dict[str, np.ndarray], actions: np.ndarray) -> None:
        """Appends a batch of states and their labels."""
        n = len(actions)
        idx = (self._next + np.arange(n)) % self.capacity
        for k, v in obs.items():
            self.obs[k][idx] = v
        self.actions[idx] = actions
        self._next = int((self._next + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """A uniform minibatch ``(obs tensors, action tensor)``."""
        idx = rng.integers(0, self.size, size=min(batch_size, self.size))
        return ({k: torch.from_numpy(v[idx]) for k, v in self.obs.items()}, torch.from_numpy(self.actions[idx]))


def imitation_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy of the policy's logits to the expert's actions."""
    return torch.nn.functional.cross_entropy(logits, labels)
