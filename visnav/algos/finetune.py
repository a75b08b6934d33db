"""Staged reinforcement-learning fine-tune of a warm-started actor-critic (not in the paper, off by default).

Starting the paper's update from an imitation policy tends to collapse it: the advantages of a fresh
critic are noise, and the first large actor steps forget the states the imitation covered (Wolczyk
et al. 2024). The fine-tune is staged as PIRLNav does (Ramrakhya et al. 2023):

1. the policy starts from the weights of a warm-start checkpoint (``finetune_from``);
2. for ``finetune_critic_steps`` only the critic head learns (actor and shared encoder frozen);
3. then the actor's and encoder's learning rate ramps from 0 to ``learning_rate`` over
   ``finetune_ramp_steps``;
4. throughout, an anchor ``finetune_kl_coef · KL(π ‖ π_warm)`` on the rollout states keeps the policy near
   a frozen copy of the warm start (the reverse KL lets it commit to one of the actions the warm start
   spreads its mass over), its weight halving every ``finetune_kl_halflife`` env steps.

:class:`FineTune` is what the trainer composes in; :class:`FinetuneConfig` holds its options.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from visnav.algos.torch_base import load_policy
from visnav.config import ConfigError


@dataclass
class FinetuneConfig:
    """Options of the staged fine-tune (one prefix: ``finetune_``)."""

    finetune_from: str = ""
    """A checkpoint file or run folder of ``improved-reinforce`` whose policy weights start this run and serve as
    the frozen anchor; "" = off (the policy starts from its initialisation)."""
    finetune_critic_steps: int = 0
    """Env steps at the start in which only the critic head learns (actor and shared encoder frozen)."""
    finetune_ramp_steps: int = 0
    """Env steps after the critic-only phase over which the actor's and encoder's learning rate ramps from 0 to
    ``learning_rate`` (0 = at once)."""
    finetune_kl_coef: float = 0.0
    """Weight of the reverse KL divergence of the policy from the frozen warm start on the rollout states; 0 = no
    anchor."""
    finetune_kl_halflife: int = 300_000
    """Env steps after which the KL anchor's weight has halved."""
    finetune_sharpen: float = 1.0
    """Temperature T applied once to the warm start: its actor's output layer is divided by T (T < 1 sharpens the
    policy, so that the sampled behaviour policy the update optimises is close to the greedy one deployed); the
    frozen anchor is sharpened alike. 1 = unchanged."""

    def check_finetune(self) -> None:
        """Raises ConfigError naming the first invalid fine-tune option."""
        if self.finetune_critic_steps < 0 or self.finetune_ramp_steps < 0:
            raise ConfigError("finetune_critic_steps/finetune_ramp_steps: must not be negative")
        if self.finetune_kl_coef < 0:
            raise ConfigError("finetune_kl_coef: must not be negative")
        if not 0 < self.finetune_sharpen <= 1:
            raise ConfigError("finetune_sharpen: must be in (0, 1]")
        if self.finetune_kl_halflife < 1:
            raise ConfigError("finetune_kl_halflife: must be at least 1")
        staged = self.finetune_critic_steps or self.finetune_ramp_steps or self.finetune_kl_coef
        if staged and not self.finetune_from:
            raise ConfigError("finetune_from: the staged fine-tune options need a warm-start checkpoint to start from")


def critic_parameters(policy: torch.nn.Module) -> list[torch.nn.Parameter]:
    """The parameters of the critic head (what learns while the actor is frozen)."""
    return list(policy.critic.parameters())


def actor_parameters(policy: torch.nn.Module) -> list[torch.nn.Parameter]:
    """Every parameter outside the critic head: the actor head and the shared encoder."""
    critic = {id(p) for p in critic_parameters(policy)}
    return [p for p in policy.parameters() if id(p) not in critic]


class FineTune:
    """The staged fine-tune as the trainer uses it.

    The trainer calls :meth:`load_into` once on a fresh policy, :meth:`actor_lr_scale` per update for the
    learning rate of :func:`actor_parameters` (0 freezes them), :meth:`observe` per rollout step and adds
    :meth:`anchor_loss` to each update's loss.

    Args:
        cfg: the fine-tune options (``finetune_from`` set).

    Raises:
        visnav.algos.checkpoint.CheckpointError: the checkpoint cannot be read.
    """

    def __init__(self, cfg: FinetuneConfig) -> None:
        self.cfg = cfg
        self.reference, _ = load_policy(cfg.finetune_from)
        with torch.no_grad():
            self.reference.actor[-1].weight.div_(cfg.finetune_sharpen)
            self.reference.actor[-1].bias.div_(cfg.finetune_sharpen)
        for p in self.reference.parameters():
            p.requires_grad_(False)
        self.stats: dict[str, float] = {}
        """The last update's figures (``losses/finetune_kl``, ``charts/finetune_kl_coef``) for the log."""
        self._logits: list[torch.Tensor] = []
        self._warm: list[torch.Tensor] = []

    def load_into(self, policy: torch.nn.Module) -> None:
        """Copies the warm start's weights into ``policy`` (same architecture).

        Raises:
            ConfigError: the warm start's network does not fit ``policy`` (another env, encoder or pruned).
        """
        try:
            policy.load_state_dict(copy.deepcopy(self.reference.state_dict()))
        except RuntimeError as exc:
            raise ConfigError(f"finetune_from: {self.cfg.finetune_from} does not fit this run's network "
                              f"({str(exc).splitlines()[0]})") from exc

    def actor_lr_scale(self, step: int) -> float:
        """0 during the critic-only phase, then a linear ramp to 1 over ``finetune_ramp_steps``."""
        into = step - self.cfg.finetune_critic_steps
        if into < 0:
            return 0.0
        if self.cfg.finetune_ramp_steps == 0:
            return 1.0
        return min(1.0, into / self.cfg.finetune_ramp_steps)

    def kl_coef(self, step: int) -> float:
        """The anchor's weight at env step ``step`` (halving every ``finetune_kl_halflife``)."""
        return self.cfg.finetune_kl_coef * 0.5 ** (step / self.cfg.finetune_kl_halflife)

    def observe(self, obs: dict[str, torch.Tensor], logits: torch.Tensor, step: int) -> None:
        """Keeps a rollout step's policy ``logits`` (with their graph) and the warm start's log-probabilities of
        the same states ``obs`` for :meth:`anchor_loss` (nothing while the anchor's weight is 0)."""
        if self.kl_coef(step) <= 0:
            return
        with torch.no_grad():
            self._warm.append(torch.log_softmax(self.reference(obs)[0], dim=1))
        self._logits.append(logits)

    def anchor_loss(self, step: int) -> torch.Tensor | None:
        """``kl_coef(step) · mean KL(π ‖ π_warm)`` over the states :meth:`observe` kept since the last call (None
        when it kept none)."""
        if not self._logits:
            return None
        log_p = torch.log_softmax(torch.cat(self._logits), dim=1)
        kl = (log_p.exp() * (log_p - torch.cat(self._warm))).sum(dim=1).mean()
        self._logits, self._warm = [], []
        coef = self.kl_coef(step)
        self.stats = {"losses/finetune_kl": kl.item(), "charts/finetune_kl_coef": coef}
        return coef * kl
