"""Shared fixtures for the evaluation-layer tests (no simulator needed).

The metric layer works on recorded traces, so these tests never start the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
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
