"""Structured channel pruning of an :class:`ActorCritic` with Torch-Pruning.

Why a custom pruner is needed: :class:`SpatialAttention` multiplies its input ``(B, C, H, W)`` by
a 1-channel gate ``(B, 1, H, W)``. Torch-Pruning's dependency graph treats the multiplication as
an element-wise op that couples the channels of both operands, so pruning any trunk channel
would have to prune "the same" channel of the 1-channel gate conv. The group check refuses that
(one channel cannot lose 32), and because the residual identity shortcuts tie the whole trunk
into a single group, *no* trunk channel is pruned — silently, with no error. Registering the
module with :class:`PassThroughPruner` tells the graph that the module maps channel ``i`` to
channel ``i`` and owns no channel-dependent parameter (its inner 2→1 conv sees only the
channel-wise mean and max). ``tests/models/test_pruning.py`` demonstrates both behaviours.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn as nn
import torch_pruning as tp

from visnav.models.layers import Bottleneck, SpatialAttention
from visnav.models.policy import ActorCritic, PositionalPolicy


class PassThroughPruner(tp.pruner.BasePruningFunc):
    """Pruner for channel-preserving, parameter-free-in-C modules (output channel i = input i).

    Pruning input channels therefore prunes the same output channels (the shared function below
    makes Torch-Pruning propagate through the module), and the module itself needs no change.
    """

    TARGET_MODULES = (SpatialAttention,)

    def prune_out_channels(self, layer: nn.Module, idxs: list[int]) -> nn.Module:
        return layer

    prune_in_channels = prune_out_channels

    def get_out_channels(self, layer: nn.Module) -> None:
        # Unknown/any: the module works with whatever number of channels it is fed.
        return None

    def get_in_channels(self, layer: nn.Module) -> None:
        return None


@dataclass
class PruneReport:
    """What pruning changed.

    Attributes:
        params_before: parameter count before pruning.
        params_after: parameter count after pruning.
        trunk_channels_before: residual-trunk width before (``None`` if the encoder has no trunk).
        trunk_channels_after: residual-trunk width after.
    """

    params_before: int
    params_after: int
    trunk_channels_before: int | None
    trunk_channels_after: int | None

    @property
    def weight_mb_after(self) -> float:
        """Float32 weight size after pruning, in MB (10^6 bytes)."""
        return self.params_after * 4 / 1e6


def count_params(module: nn.Module) -> int:
    """Number of parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())


def trunk_width(policy: ActorCritic) -> int | None:
    """Current residual-trunk width: output channels of the first ResBlock's last 1×1 conv."""
    for m in policy.encoder.modules():
        if isinstance(m, Bottleneck):
            return m.expand.out_channels
    return None


def example_inputs(policy: ActorCritic, batch: int = 1) -> tuple[torch.Tensor, ...]:
    """Random inputs in [0, 1] of the observation space's shapes (a batch axis first), in layout-key order."""
    first = next(iter(policy.parameters()))
    return tuple(torch.rand(batch, *shape, device=first.device) for shape in policy.layout.shapes)


def prune_policy(
    policy: ActorCritic,
    ratio: float = 0.5,
    inputs: tuple[torch.Tensor, ...] | None = None,
    pass_through_spatial_attention: bool = True,
    keep_feature_dim: bool = True,
    round_to: int | None = 4,
) -> PruneReport:
    """Prunes channels of ``policy`` in place (L2-magnitude importance, uniform ratio per group).

    Args:
        policy: the actor-critic to prune (deep-copy it first to keep the original).
        ratio: fraction of channels removed from every prunable group (0.5 = half).
        inputs: example inputs in layout-key order; random ones by default.
        pass_through_spatial_attention: register :class:`PassThroughPruner`; ``False`` shows
            the failure mode (trunk left unpruned).
        keep_feature_dim: keep the 256-d encoder output (so the 264-d fusion and any
            features-extractor interface stay the same); hidden layers are still pruned.
        round_to: round kept channel counts to a multiple of this (SIMD-friendly).

    Returns:
        A :class:`PruneReport`.
    """
    if not 0.0 <= ratio < 1.0:
        raise ValueError(f"ratio {ratio} outside [0, 1)")
    before, trunk_before = count_params(policy), trunk_width(policy)
    if ratio == 0.0:
        return PruneReport(before, before, trunk_before, trunk_before)
    was_training = policy.training
    wrapped = PositionalPolicy(policy)
    inputs = inputs if inputs is not None else example_inputs(policy)
    # The output layers define the action/value interface and must keep their width.
    ignored: list[nn.Module] = [policy.actor[-1], policy.critic[-1]]
    if keep_feature_dim:
        ignored.append(_encoder_output_layer(policy))
    customized = {SpatialAttention: PassThroughPruner()} if pass_through_spatial_attention else None
    pruner = tp.pruner.BasePruner(
        wrapped,
        inputs,
        importance=tp.importance.GroupMagnitudeImportance(p=2),
        pruning_ratio=ratio,
        ignored_layers=ignored,
        customized_pruners=customized,
        round_to=round_to,
        output_transform=lambda out: out[0].sum() + out[1].sum(),
    )
    pruner.step()
    policy.train(was_training)
    return PruneReport(before, count_params(policy), trunk_before, trunk_width(policy))


def _encoder_output_layer(policy: ActorCritic) -> nn.Module:
    dense = getattr(policy.encoder, "dense", None)
    if isinstance(dense, nn.Linear):
        return dense
    linears = [m for m in policy.encoder.modules() if isinstance(m, (nn.Linear, nn.LayerNorm))]
    return linears[-1]


def finetune(
    model: nn.Module,
    loss_fn: Callable[[nn.Module, Any], torch.Tensor],
    batches: Iterable[Any],
    steps: int = 300,
    lr: float = 1e-3,
    max_grad_norm: float = 10.0,
) -> list[float]:
    """Generic fine-tuning loop after pruning: Adam on ``loss_fn(model, batch)``.

    Args:
        model: the pruned model.
        loss_fn: returns a scalar loss for one batch.
        batches: an iterable of batches, cycled until ``steps`` updates are done.
        steps: number of Adam steps.
        lr: learning rate.
        max_grad_norm: gradient clipping threshold (10 as in training).

    Returns:
        The loss of every step.
    """
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    losses: list[float] = []
    cached = list(batches)
    if not cached:
        raise ValueError("finetune needs at least one batch")
    for step in range(steps):
        loss = loss_fn(model, cached[step % len(cached)])
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), max_grad_norm)
        optimiser.step()
        losses.append(float(loss.detach()))
    model.eval()
    return losses


def distillation_loss(
    teacher: ActorCritic, temperature: float = 1.0, value_weight: float = 0.5
) -> Callable[[nn.Module, Mapping[str, torch.Tensor]], torch.Tensor]:
    """Loss that pulls a pruned student toward the unpruned teacher's logits and value.

    ``KL(softmax(teacher/T) ‖ softmax(student/T))·T² + value_weight·MSE(value)``; the value term
    is scaled by the teacher's value spread so that returns of any magnitude weigh alike.
    """
    teacher.eval()

    def loss(student: nn.Module, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        with torch.no_grad():
            t_logits, t_value = teacher(obs)
        s_logits, s_value = student(obs)
        kl = nn.functional.kl_div(
            torch.log_softmax(s_logits / temperature, dim=-1),
            torch.log_softmax(t_logits / temperature, dim=-1),
            log_target=True,
            reduction="batchmean",
        ) * (temperature**2)
        scale = t_value.std().clamp_min(1e-3)
        return kl + value_weight * nn.functional.mse_loss(s_value / scale, t_value / scale)

    return loss


def finetune_distill(
    student: ActorCritic,
    teacher: ActorCritic,
    observations: Mapping[str, torch.Tensor],
    steps: int = 300,
    batch_size: int = 64,
    lr: float = 1e-3,
    seed: int = 0,
) -> list[float]:
    """Fine-tunes a pruned policy by distillation on a set of (preprocessed) observations.

    Args:
        student: the pruned policy (trained in place).
        teacher: the unpruned policy.
        observations: dict of batched tensors (e.g. a few thousand frames from rollouts).
        steps: Adam steps.
        batch_size: minibatch size.
        lr: learning rate.
        seed: minibatch sampling seed.

    Returns:
        The loss per step.
    """
    n = len(next(iter(observations.values())))
    generator = torch.Generator().manual_seed(seed)
    batches = []
    for _ in range(steps):
        idx = torch.randint(0, n, (min(batch_size, n),), generator=generator)
        batches.append({k: v[idx] for k, v in observations.items()})
    return finetune(student, distillation_loss(teacher), batches, steps=steps, lr=lr)


def load_pruned_state_dict(policy: ActorCritic, state_dict: Mapping[str, torch.Tensor]) -> ActorCritic:
    """Loads the weights of a pruned policy into a freshly built (unpruned) one, in place.

    Pruning changes layer widths, so a plain ``load_state_dict`` fails. This resizes every
    Conv2d / Linear / LayerNorm to the saved shapes (depthwise convolutions keep
    ``groups == channels``) and then loads strictly, so checkpoints can stay plain tensors
    (e.g. safetensors) instead of pickled modules.

    Args:
        policy: built with the same ``build_policy`` arguments as the pruned one.
        state_dict: ``pruned_policy.state_dict()``.

    Returns:
        ``policy``, now with the pruned architecture and weights.
    """
    for name, module in policy.named_modules():
        key = f"{name}.weight" if name else "weight"
        if key not in state_dict or not hasattr(module, "weight"):
            continue
        shape = tuple(state_dict[key].shape)
        if tuple(module.weight.shape) == shape:
            continue
        if isinstance(module, nn.Conv2d):
            depthwise = module.groups > 1 and module.groups == module.in_channels
            module.out_channels = shape[0]
            module.in_channels = shape[0] if depthwise else shape[1] * module.groups
            if depthwise:
                module.groups = shape[0]
        elif isinstance(module, nn.Linear):
            module.out_features, module.in_features = shape
        elif isinstance(module, nn.LayerNorm):
            module.normalized_shape = shape
        else:
            raise TypeError(f"cannot resize {type(module).__name__} at {name!r}")
        module.weight = nn.Parameter(torch.empty(shape))
        if getattr(module, "bias", None) is not None:
            module.bias = nn.Parameter(torch.empty(tuple(state_dict[f"{name}.bias"].shape)))
    policy.load_state_dict(state_dict, strict=True)
    return policy
