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

:class:`PlannerTargets` labels the states where the envs step; :class:`WarmStart` is what the trainer
composes in (buffer, losses, replay); :class:`ImitationConfig` holds their options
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
    """The warm start's learning side: the replay buffer, the actor's imitation loss, the replay and the anchor.

    Labels come from a :class:`PlannerTargets` on the process that steps the envs (the trainer's, or a rollout
    worker's): the trainer passes each labelled step to :meth:`store`, uses :meth:`actor_loss` in place of the
    policy-gradient term while :meth:`active`, :meth:`anchor_loss` beside it afterwards, and
    :meth:`replayed_loss` (or :meth:`replay`) after the optimizer step.

    Args:
        cfg: the warm-start options.
        n_actions: the number of discrete actions.
        max_grad_norm: gradient clipping of the replayed updates (the trainer's).
    """

    def __init__(self, cfg: ImitationConfig, n_actions: int, max_grad_norm: float) -> None:
        self.cfg = cfg
        self.n_actions = n_actions
        self.max_grad_norm = max_grad_norm
        self.buffer: LabelledBuffer | None = None  # laid out on the first stored batch
        self.jitter = PhotometricJitter(cfg.imitation_augment, cfg.imitation_rgb_dropout)
        self.stats: dict[str, float | torch.Tensor] = {}
        """The last update's figures (``losses/imitation_loss``, ``charts/planner_agreement``) for the log."""

    def active(self, step: int) -> bool:
        """Whether the actor imitates (instead of following the policy gradient) at env step ``step``."""
        return step < self.cfg.imitation_steps

    def kept_after(self, step: int) -> bool:
        """Whether the trainer still needs the warm start after env step ``step``: while it is active, and
        afterwards for the anchor (when its coefficient is positive)."""
        return self.active(step) or self.cfg.imitation_anchor_coef > 0

    def store(self, obs: dict[str, np.ndarray], targets: np.ndarray) -> None:
        """Keeps a batch of labelled states (batch-first arrays) for replay."""
        if self.buffer is None:
            self.buffer = LabelledBuffer(self.cfg.imitation_buffer, obs, self.n_actions)
        self.buffer.add(obs, targets)

    def actor_loss(self, logits: torch.Tensor, targets: np.ndarray, labels: np.ndarray) -> torch.Tensor:
        """The cross-entropy of a rollout's (M, A) logits to its (M, A) soft targets; ``labels`` are the (M,)
        planner actions (for the agreement figure)."""
        loss = imitation_loss(logits, torch.from_numpy(targets))
        agreement = (logits.detach().argmax(1).numpy() == labels).mean()
        # the cross-entropy cannot fall below the targets' own entropy (near-ties keep it high); the KL
        # divergence to them is the part the actor can still learn
        entropy = -(targets * np.log(np.clip(targets, 1e-30, None))).sum(axis=1).mean()
        self.stats = {"losses/imitation_loss": loss, "losses/imitation_kl": loss.item() - float(entropy),
                      "charts/planner_agreement": float(agreement)}
        return loss

    def replayed_loss(self, policy: torch.nn.Module, rng: np.random.Generator) -> torch.Tensor | None:
        """The cross-entropy on one replayed, jittered minibatch (None while the buffer is empty)."""
        if self.buffer is None or self.buffer.size == 0:
            return None
        obs, targets = self.buffer.sample(self.cfg.imitation_batch_size, rng)
        return imitation_loss(policy(self.jitter(obs, rng))[0], targets)

    def anchor_loss(self, policy: torch.nn.Module, rng: np.random.Generator) -> torch.Tensor | None:
        """``imitation_anchor_coef`` × the cross-entropy on one replayed minibatch (None when the coefficient
        is 0 or nothing is stored)."""
        if self.cfg.imitation_anchor_coef <= 0:
            return None
        loss = self.replayed_loss(policy, rng)
        if loss is None:
            return None
        self.stats = {"losses/imitation_loss": loss}
        return self.cfg.imitation_anchor_coef * loss

    def replay(self, policy: torch.nn.Module, optimizer: torch.optim.Optimizer, rng: np.random.Generator) -> None:
        """``imitation_updates`` clipped Adam steps on replayed, jittered minibatches."""
        for _ in range(self.cfg.imitation_updates):
            loss = self.replayed_loss(policy, rng)
            if loss is None:
                return
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
            optimizer.step()
