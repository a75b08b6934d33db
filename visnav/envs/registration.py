"""Registration of the visnav environment IDs with Gymnasium (done on ``import visnav``)."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "VisNav-Straight-v0": "straight",
    "VisNav-Curve-v0": "curve",
    "VisNav-Dense-v0": "dense",
    "VisNav-Urban-v0": "urban",
    "VisNav-Suite-v0": "suite",
}


def register_envs() -> None:
    """Register every ``VisNav-*-v0`` ID (idempotent).

    No ``max_episode_steps`` is set: each instance has its own time limit (~2× the route
    length at ``v_ref``), which the environment reports as truncation itself.
    """
    for env_id, layout in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point="visnav.envs.nav_env:VisNavEnv", kwargs={"layout": layout},
                     vector_entry_point="visnav.envs.vector:VisNavVectorEnv")
