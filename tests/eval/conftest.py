"""Shared fixtures for the evaluation-layer tests.

The metric layer works on recorded traces (:func:`build_trace`), so those tests never start the
simulator; :func:`handmade_checkpoint` writes a small untrained policy checkpoint for the agent
and runner tests.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from visnav.eval.records import EpisodeTrace


def build_trace(n_steps: int = 10, dt: float = 0.1, **overrides: Any) -> EpisodeTrace:
    """A straight, uneventful, successful episode; any field can be overridden.

    Step arrays given in ``overrides`` set ``n_steps`` from their length.
    """
    for key in ("action", "cte", "speed", "clearance", "reward", "obstacle_in_corridor", "value"):
        if key in overrides and overrides[key] is not None:
            n_steps = len(overrides[key])
            break
    time = np.arange(n_steps) * dt
    speed = np.full(n_steps, 2.0)
    fields: dict[str, Any] = {
        "time": time,
        "x": speed * time,
        "y": np.zeros(n_steps),
        "yaw": np.zeros(n_steps),
        "speed": speed,
        "yaw_rate": np.zeros(n_steps),
        "cte": np.zeros(n_steps),
        "clearance": np.full(n_steps, 5.0),
        "action": np.zeros(n_steps, dtype=int),
        "reward": np.ones(n_steps),
        "route_progress": speed * time,
        "success": True,
        "collision": False,
        "timeout": False,
        "route_length": 40.0,
        "shortest_path_length": 40.0,
        "path_length_driven": 40.0,
        "scenario_id": "straight-0001",
        "suite": "sim",
        "split": "test",
        "seed": 0,
        "algo": "improved-reinforce",
        "dt": dt,
    }
    fields.update(overrides)
    return EpisodeTrace(**fields)


@pytest.fixture(scope="session")
def make_trace() -> Callable[..., EpisodeTrace]:
    """Factory fixture around :func:`build_trace`."""
    return build_trace


HANDMADE_ENV = "VisNav-Straight-v0"
HANDMADE_ENV_KWARGS = {"width": 32, "height": 32}


def handmade_checkpoint(folder: Path, algo: str = "improved-reinforce", reward_scale: float = 1.0, seed: int = 0,
                        critic_bias: float = 1.5, **config: Any) -> Path:
    """An untrained ``paper_cnn`` actor-critic saved as a ``visnav train`` checkpoint (run folder ``folder``).

    The weights are seeded (``torch.manual_seed(0)``), so every call builds the same network; the
    critic's output bias is set to ``critic_bias`` so that V(s) is clearly non-zero. ``config`` adds run
    config fields (e.g. ``decision_rule``).

    Returns:
        The run folder (``folder``, with ``checkpoints/step_000000000.*``).
    """
    import torch

    from visnav.algos.checkpoint import module_tensors, save_checkpoint
    from visnav.algos.envs import make_vector_env
    from visnav.algos.torch_base import make_policy

    env = make_vector_env(HANDMADE_ENV, 1, HANDMADE_ENV_KWARGS, "sync")
    torch.manual_seed(0)
    policy = make_policy(env.single_observation_space, env.single_action_space, "paper_cnn")
    env.close()
    with torch.no_grad():
        policy.critic[-1].bias.fill_(critic_bias)
    config = {"env_id": HANDMADE_ENV, "env_kwargs": dict(HANDMADE_ENV_KWARGS), "encoder": "paper_cnn",
              "vectorization": "sync", "reward_scale": reward_scale, "seed": seed, **config}
    save_checkpoint(Path(folder) / "checkpoints", 0, module_tensors("policy", policy.state_dict()),
                    {"algo": algo, "config": config})
    return Path(folder)
