"""Agents that act on one raw observation as the env returns it (SPEC §8 ``load_agent``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

# env options a trained policy depends on (its input); the rest may change at evaluation
POLICY_ENV_KEYS = ("width", "height", "hfov_deg", "k1", "k2", "observation_keys", "action_mode", "camera")


class PolicyAgent:
    """A trained actor-critic policy (improved-reinforce / reinforce checkpoints).

    Args:
        policy: the :class:`visnav.models.ActorCritic`.
        env_kwargs: the env options the policy was trained with (camera, observation keys).
        meta: the checkpoint's metadata.
    """

    def __init__(self, policy: Any, env_kwargs: dict[str, Any], meta: dict[str, Any]) -> None:
        self.policy = policy
        self.env_kwargs = {k: v for k, v in env_kwargs.items() if k in POLICY_ENV_KEYS}
        self.meta = meta

    def reset(self) -> None:
        """The policy has no memory between steps."""

    def _batch(self, obs: dict[str, np.ndarray]):
        from visnav.algos.torch_base import obs_tensor

        return obs_tensor({k: np.asarray(v)[None] for k, v in obs.items()})

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int:
        import torch

        with torch.no_grad():
            return int(self.policy.act(self._batch(obs), deterministic=deterministic)[0])

    def value(self, obs: dict[str, np.ndarray]) -> float:
        """The critic's V(s)."""
        import torch

        with torch.no_grad():
            return float(self.policy(self._batch(obs))[1][0])


def load_agent(path: str | Path) -> PolicyAgent:
    """Load a trained agent from a checkpoint file or run folder.

    Args:
        path: an ``improved-reinforce`` / ``reinforce`` checkpoint (``.safetensors``) or its run
            folder (the newest checkpoint is used).

    Raises:
        visnav.algos.checkpoint.CheckpointError: missing, truncated or corrupt checkpoint.
    """
    from visnav.algos.torch_base import load_policy

    p = Path(path)
    if p.is_dir() and (p / "checkpoints").is_dir():
        p = p / "checkpoints"
    policy, meta = load_policy(p)
    cfg = meta["config"]
    return PolicyAgent(policy, dict(cfg.get("env_kwargs") or {}), meta)
