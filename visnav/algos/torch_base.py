"""Pieces shared by the two torch learners (``improved-reinforce`` and ``reinforce``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from visnav.algos.checkpoint import (
    CheckpointError,
    load_checkpoint,
    module_state,
    module_tensors,
    optimizer_from,
    optimizer_state,
    require_config,
)
from visnav.algos.checkpoint import restore_rng as _restore_rng
from visnav.algos.envs import as_dict_obs, make_vector_env
from visnav.config import ConfigError
from visnav.envs.decision import DecisionRule
from visnav.models import ActorCritic, build_policy
from visnav.models.pruning import load_pruned_state_dict

ActFn = Callable[[Any], np.ndarray]
"""A deterministic batched policy: batched observation → batched env commands."""


def obs_tensor(obs: Any) -> dict[str, torch.Tensor]:
    """A batched NumPy observation (Dict or bare array) as tensors, without copying.

    uint8 images stay uint8: the policy scales them by 1/255 inside (cheaper than converting
    them to float here, and a quarter of the bytes if they are stored).
    """
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in as_dict_obs(obs).items()}


def make_policy(observation_space: spaces.Space, action_space: spaces.Space, encoder: str,
                channels_last: bool = False, image_keys: tuple[str, ...] | list[str] | None = None,
                **policy_kwargs: Any) -> ActorCritic:
    """The shared-encoder actor-critic for a discrete-action env (one Box/Dict observation).

    ``channels_last`` stores the conv weights channels-last (NHWC), which oneDNN runs markedly faster
    on CPU; the state dict is unchanged by it. ``image_keys`` is the config option of that name.

    Raises:
        ConfigError: a non-Discrete action space, an unknown encoder, bad ``image_keys``, an image too
            small for the encoder or an observation space the policy cannot take.
    """
    if not isinstance(action_space, spaces.Discrete):
        raise ConfigError(f"env: this algorithm needs a Discrete action space, got {type(action_space).__name__}")
    try:
        policy = build_policy(observation_space, action_space, encoder=encoder, image_keys=image_keys,
                              **policy_kwargs)
        return policy.to(memory_format=torch.channels_last) if channels_last else policy
    except ConfigError:
        raise
    except KeyError as exc:
        raise ConfigError(f"encoder: {exc.args[0]}") from exc
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env: unsupported observation space ({exc})") from exc


def adam(policy: torch.nn.Module, lr: float, eps: float) -> torch.optim.Adam:
    """Adam over all parameters (actor, critic and the shared encoder), fused kernel when available."""
    try:
        return torch.optim.Adam(policy.parameters(), lr=lr, eps=eps, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(policy.parameters(), lr=lr, eps=eps)


def decide(policy: ActorCritic, rule: DecisionRule | None = None) -> ActFn:
    """The policy's deterministic action function for batched NumPy observations under ``rule``.

    ``rule`` defaults to the arg-max; an ``interpolation`` rule returns the score vectors of the
    interpolation action mode, so the env must be built with ``rule.env_kwargs(...)``.
    """
    rule = rule or DecisionRule()

    def act(obs: Any) -> np.ndarray:
        with torch.no_grad():
            logits, _ = policy(obs_tensor(obs))
        return rule.commands(logits.numpy())

    return act


def linear(start: float, end: float, fraction: float, progress: float) -> float:
    """Linear schedule from ``start`` to ``end`` over the first ``fraction`` of training (then ``end``)."""
    if fraction <= 0:
        return end
    return start + (end - start) * min(1.0, progress / fraction)


def pack(policy: torch.nn.Module, optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """Policy weights and optimizer state as checkpoint tensors + JSON metadata."""
    opt_tensors, opt_meta = optimizer_state("optimizer", optimizer.state_dict())
    return {**module_tensors("policy", policy.state_dict()), **opt_tensors}, {"optimizer": opt_meta}


def unpack(restored: tuple[dict[str, torch.Tensor], dict], policy: torch.nn.Module,
           optimizer: torch.optim.Optimizer, generator: np.random.Generator | None = None) -> dict:
    """Loads what :func:`pack` (and :meth:`Run.save`) wrote; returns the checkpoint's metadata."""
    tensors, meta = restored
    try:
        policy.load_state_dict(module_state("policy", tensors))
        optimizer.load_state_dict(optimizer_from("optimizer", tensors, meta["optimizer"]))
    except (RuntimeError, KeyError, ValueError) as exc:
        raise CheckpointError(f"checkpoint does not fit this run: {str(exc).splitlines()[0]}") from exc
    _restore_rng(tensors, meta["rng"], generator)
    return meta


def load_policy(path: str | Path, trust_env_module: bool = False) -> tuple[ActorCritic, dict]:
    """Rebuilds the trained policy of an ``improved-reinforce`` / ``reinforce`` checkpoint.

    Args:
        path: a checkpoint file or a run folder (its newest checkpoint).
        trust_env_module: allow a config ``env_id`` ``module:EnvId`` outside visnav (importing it runs it),
            see :func:`visnav.algos.checkpoint.load_checkpoint`.

    Returns:
        ``(policy, meta)``; ``meta["config"]`` is the run's config.

    Raises:
        CheckpointError: a missing, corrupt or incomplete checkpoint, an untrusted env module, or tensors
            that do not fit the config.
    """
    tensors, meta = load_checkpoint(path, trust_env_module)
    return policy_from_checkpoint(tensors, meta, path), meta


def policy_from_checkpoint(tensors: dict[str, torch.Tensor], meta: dict, where: str | Path) -> ActorCritic:
    """The policy of a loaded (verified) ``improved-reinforce`` / ``reinforce`` checkpoint, in eval mode.

    Raises:
        CheckpointError: the config lacks what the policy is built from, or the tensors do not fit it.
    """
    cfg = require_config(meta, where, ("env_id", "encoder"))
    env = make_vector_env(cfg["env_id"], 1, cfg.get("env_kwargs") or {}, cfg.get("vectorization", "auto"))
    bounds = cfg.get("value_bounds")
    policy = make_policy(env.single_observation_space, env.single_action_space, cfg["encoder"],
                         image_keys=cfg.get("image_keys"), value_bounds=tuple(bounds) if bounds else None)
    env.close()
    try:  # a pruned policy (visnav.deploy.compress) has narrower layers: resize, then load strictly
        load_pruned_state_dict(policy, module_state("policy", tensors))
    except (RuntimeError, TypeError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {where} does not fit its config: {str(exc).splitlines()[0]}") from exc
    return policy.eval()
