"""The planner-labelled warm start of ``improved-reinforce`` (DAgger on soft targets; not in the paper).

A policy that learns from pixels alone spends most of a short budget discovering that the road
goes somewhere. The classical planner (:mod:`visnav.planner`) reads the simulator's map and the
moving agents, so it can price every action in every state the learner visits. For the first
``imitation_steps`` the learner drives (every decision is its own, as in DAgger with β = 0, Ross et
al. 2011), the planner labels each visited state, and the actor minimises the cross-entropy to
the planner's *soft* targets instead of following the policy gradient:

    target(a) = softmax_a(−(c_a − min c) / T)     c_a: the planner's cost of starting with action a

so near-ties share the mass and an action the planner predicts to end in a collision gets almost
none (distillation with soft targets, Hinton et al. 2015). Every labelled state also goes into a
replay buffer; after each rollout update, ``imitation_updates`` minibatches of it are replayed with
photometric jitter (RAD-style augmentation, Laskin et al. 2020). After the warm start, one replayed
minibatch per update keeps an imitation *anchor* beside the policy gradient (DAPG-style,
Rajeswaran et al. 2018).

:class:`WarmStart` is what the trainer composes in; :class:`ImitationConfig` holds its options
(the shipped recipe's values are the defaults; ``imitation_steps: 0`` turns it off). Labels need
the privileged simulator state, so this works on visnav's native vector env only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from visnav.config import ConfigError
from visnav.planner import BatchPlanner


@dataclass
class ImitationConfig:
    """Options of the planner-labelled warm start (one prefix: ``imitation_``)."""

    imitation_steps: int = 0
    """Env steps at the start during which the planner labels every visited state and the actor imitates it
    instead of following the policy gradient; 0 = off (the paper's pure actor-critic). Needs a visnav env with
    native vectorization."""
    imitation_temperature: float = 0.15
    """Temperature of the soft targets ``softmax(−(c − min c) / T)`` over the planner's per-action costs (cost
    units: a near-tie is ~0.05, a predicted collision ~1000)."""
    imitation_updates: int = 4
    """Replayed imitation minibatch updates after each rollout update during the warm start (0 = imitate the
    rollout only)."""
    imitation_batch_size: int = 128
    """States per replayed minibatch."""
    imitation_buffer: int = 100_000
    """Labelled states kept for replay (uint8 images: ~16 KiB each at 64×64 RGB-D)."""
    imitation_augment: float = 0.6
    """Strength ``s`` of the photometric jitter of every replayed ``rgb`` image: brightness ``exp(U(−s, s))``,
    contrast ``exp(U(−s/2, s/2))`` and per-channel gain ``exp(U(−s/3, s/3))``, per sample; 0 = none."""
    imitation_rgb_dropout: float = 0.15
    """Probability that a replayed state's ``rgb`` image is replaced by flat grey, so the actor also learns to
    drive from depth alone; 0 = never."""
    imitation_anchor_coef: float = 1.0
    """After the warm start, weight of the cross-entropy on one replayed minibatch added to every policy-gradient
    update (keeps the fine-tuned actor near what it imitated); 0 = the paper's update alone."""

    def check_imitation(self) -> None:
        """Raises ConfigError naming the first invalid warm-start option."""
        if self.imitation_steps < 0:
            raise ConfigError("imitation_steps: must not be negative (0 = off)")
        if not self.imitation_temperature > 0:
            raise ConfigError(f"imitation_temperature: must be positive, got {self.imitation_temperature}")
        if self.imitation_updates < 0:
            raise ConfigError("imitation_updates: must not be negative")
        if self.imitation_batch_size < 1:
            raise ConfigError("imitation_batch_size: must be at least 1")
        if self.imitation_buffer < 1:
            raise ConfigError("imitation_buffer: must be at least 1")
        if self.imitation_augment < 0:
            raise ConfigError("imitation_augment: must not be negative")
        if not 0.0 <= self.imitation_rgb_dropout <= 1.0:
            raise ConfigError(f"imitation_rgb_dropout: {self.imitation_rgb_dropout} is outside [0, 1]")
        if self.imitation_anchor_coef < 0:
            raise ConfigError("imitation_anchor_coef: must not be negative")


def soft_targets(costs: np.ndarray, temperature: float) -> np.ndarray:
    """(N, A) float32 ``softmax(−(costs − row min) / temperature)`` (the cheapest action gets the most mass)."""
    weights = np.exp(-(costs - costs.min(axis=1, keepdims=True)) / temperature)
    return (weights / weights.sum(axis=1, keepdims=True)).astype(np.float32)


def imitation_loss(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy of the policy's (N, A) logits to (N, A) target distributions."""
    return -(targets * torch.log_softmax(logits, dim=1)).sum(dim=1).mean()


class PlannerTargets:
    """The planner's action and soft target for every instance of a native visnav vector env.

    Args:
        envs: a :class:`visnav.envs.vector.VisNavVectorEnv` (or a wrapper of one).
        temperature: of :func:`soft_targets`.

    Raises:
        ConfigError: the env is not visnav's native vector env.
    """

    def __init__(self, envs: Any, temperature: float) -> None:
        sim = getattr(getattr(envs, "unwrapped", envs), "sim", None)
        if sim is None:
            raise ConfigError("imitation_steps: planner labels need a visnav env with native vectorization")
        self.sim = sim
        self.temperature = temperature
        self.planner = BatchPlanner()

    def __call__(self) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, targets)`` of the current states: (N,) int64 planner actions, (N, 6) float32 targets."""
        actions = self.planner.actions(self.sim)
        return actions, soft_targets(self.planner.action_costs(), self.temperature)


class LabelledBuffer:
    """A ring buffer of observations and their imitation targets, for replayed minibatches.

    Images stay uint8 (a 64×64 RGB-D state costs 16 KiB), so 100k states take about 1.6 GiB.

    Args:
        capacity: states kept (the oldest are overwritten).
        example: one batched observation (dict of arrays, batch first) fixing keys, shapes and dtypes.
        n_actions: width of the target distributions.
    """

    def __init__(self, capacity: int, example: dict[str, np.ndarray], n_actions: int) -> None:
        self.capacity = capacity
        self.obs = {k: np.empty((capacity, *v.shape[1:]), dtype=v.dtype) for k, v in example.items()}
        self.targets = np.empty((capacity, n_actions), dtype=np.float32)
        self.size = 0
        self._next = 0

    def add(self, obs: dict[str, np.ndarray], targets: np.ndarray) -> None:
        """Appends a batch of states and their (N, A) target distributions."""
        idx = (self._next + np.arange(len(targets))) % self.capacity
        for k, v in obs.items():
            self.obs[k][idx] = v
        self.targets[idx] = targets
        self._next = int((self._next + len(targets)) % self.capacity)
        self.size = min(self.capacity, self.size + len(targets))

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """A uniform minibatch ``(obs tensors, target tensor)``."""
        idx = rng.integers(0, self.size, size=min(batch_size, self.size))
        return {k: torch.from_numpy(v[idx]) for k, v in self.obs.items()}, torch.from_numpy(self.targets[idx])


class PhotometricJitter:
    """Random photometric changes to the ``rgb`` image of replayed minibatches (data augmentation).

    The suite's test split holds (layout, obstacle, lighting) combinations never seen in training, so a
    policy that recognises obstacles by their colour under the training light drives into them under a new
    one. Jittering brightness, contrast and colour balance, and now and then removing the colour image
    altogether (flat grey), pushes the policy to rely on what lighting does not change: the depth image and
    the shapes in the colour one. Depth and vector keys are left alone.

    Args:
        strength: ``s`` of the log-uniform factors (see :attr:`ImitationConfig.imitation_augment`); 0 = none.
        dropout: probability that a sample's colour image is replaced by flat grey (its mean).

    The settings are checked with the rest of the warm start's (:meth:`ImitationConfig.check_imitation`).
    """

    def __init__(self, strength: float, dropout: float = 0.0) -> None:
        self.strength = strength
        self.dropout = dropout

    @property
    def active(self) -> bool:
        """Whether a call changes anything."""
        return self.strength > 0 or self.dropout > 0

    def __call__(self, obs: dict[str, torch.Tensor], rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """``obs`` with its channel-first uint8 ``rgb`` (B, 3, H, W) jittered (other keys unchanged)."""
        rgb = obs.get("rgb")
        if not self.active or rgb is None or rgb.dtype != torch.uint8 or rgb.ndim != 4 or rgb.shape[1] != 3:
            return obs
        n, s = rgb.shape[0], self.strength
        x = rgb.float()
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        contrast = torch.from_numpy(np.exp(rng.uniform(-s / 2, s / 2, (n, 1, 1, 1)))).float()
        gain = np.exp(rng.uniform(-s, s, (n, 1, 1, 1)) + rng.uniform(-s / 3, s / 3, (n, 3, 1, 1)))
        x = ((x - mean) * contrast + mean) * torch.from_numpy(gain).float()
        drop = torch.from_numpy(rng.random(n) < self.dropout)
        if drop.any():
            x[drop] = mean[drop].expand(-1, 3, *x.shape[2:])
        return {**obs, "rgb": x.round_().clamp_(0, 255).to(torch.uint8)}


class WarmStart:
    """The warm start as the trainer uses it: labels during the rollout, the actor's loss, the replay.

    The trainer calls, per rollout step while :meth:`active`, :meth:`label` with the observation and the
    actor's logits before stepping; per update, :meth:`actor_loss` in place of the policy-gradient term while
    active and :meth:`anchor_loss` beside it afterwards; :meth:`replay` after the optimizer step.

    Args:
        cfg: the warm-start options.
        envs: the training vector env (visnav's native one).
        example: one batched observation (fixes the replay buffer's layout).
        n_actions: the number of discrete actions.
        max_grad_norm: gradient clipping of the replayed updates (the trainer's).
    """

    def __init__(self, cfg: ImitationConfig, envs: Any, example: dict[str, np.ndarray], n_actions: int,
                 max_grad_norm: float) -> None:
        self.cfg = cfg
        self.max_grad_norm = max_grad_norm
        self._targets: PlannerTargets | None = PlannerTargets(envs, cfg.imitation_temperature)
        self.buffer = LabelledBuffer(cfg.imitation_buffer, example, n_actions)
        self.jitter = PhotometricJitter(cfg.imitation_augment, cfg.imitation_rgb_dropout)
        self._logits: list[torch.Tensor] = []
        self._labels: list[np.ndarray] = []
        self._soft: list[np.ndarray] = []
        self.stats: dict[str, float | torch.Tensor] = {}
        """The last update's figures (``losses/imitation_loss``, ``charts/planner_agreement``) for the log."""

    def active(self, step: int) -> bool:
        """Whether the actor imitates (instead of following the policy gradient) at env step ``step``."""
        return step < self.cfg.imitation_steps

    def label(self, obs: dict[str, np.ndarray], logits: torch.Tensor) -> None:
        """Labels the current states (before the env steps) and stores them for replay; keeps ``logits`` (with
        their graph) for :meth:`actor_loss`."""
        assert self._targets is not None, "label() after the warm start ended"
        actions, targets = self._targets()
        self.buffer.add(obs, targets)
        self._logits.append(logits)
        self._labels.append(actions)
        self._soft.append(targets)

    def actor_loss(self) -> torch.Tensor:
        """The cross-entropy of this rollout's logits to its labels (consumes what :meth:`label` kept)."""
        logits = torch.cat(self._logits)
        soft = np.concatenate(self._soft)
        loss = imitation_loss(logits, torch.from_numpy(soft))
        agreement = (logits.argmax(1).numpy() == np.concatenate(self._labels)).mean()
        # the cross-entropy cannot fall below the targets' own entropy (near-ties keep it high); the KL
        # divergence to them is the part the actor can still learn
        entropy = -(soft * np.log(np.clip(soft, 1e-30, None))).sum(axis=1).mean()
        self.stats = {"losses/imitation_loss": loss, "losses/imitation_kl": loss.item() - float(entropy),
                      "charts/planner_agreement": float(agreement)}
        self._logits, self._labels, self._soft = [], [], []
        return loss

    def _replayed_loss(self, policy: torch.nn.Module, rng: np.random.Generator) -> torch.Tensor:
        obs, targets = self.buffer.sample(self.cfg.imitation_batch_size, rng)
        return imitation_loss(policy(self.jitter(obs, rng))[0], targets)

    def anchor_loss(self, policy: torch.nn.Module, rng: np.random.Generator) -> torch.Tensor | None:
        """``imitation_anchor_coef`` × the cross-entropy on one replayed minibatch (None when the coefficient
        is 0)."""
        if self.cfg.imitation_anchor_coef <= 0:
            return None
        loss = self._replayed_loss(policy, rng)
        self.stats = {"losses/imitation_loss": loss}
        return self.cfg.imitation_anchor_coef * loss

    def replay(self, policy: torch.nn.Module, optimizer: torch.optim.Optimizer, rng: np.random.Generator) -> None:
        """``imitation_updates`` clipped Adam steps on replayed, jittered minibatches."""
        for _ in range(self.cfg.imitation_updates):
            loss = self._replayed_loss(policy, rng)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
            optimizer.step()

    def end(self) -> None:
        """The warm start is over: frees the planners (the buffer stays for the anchor)."""
        self._targets = None
