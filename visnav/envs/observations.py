"""The observation keys of the visnav envs: their spaces and how a batch of them is assembled."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from visnav.envs.config import EnvConfig
from visnav.envs.flow_features import FLOW_KEY, FlowFeatures, flow_config_for
from visnav.envs.objects import OBJECTS_DIM, nearest_objects
from visnav.envs.route import ROUTE_DIM, route_points
from visnav.sim.kernels import STATE_CLIP
from visnav.sim.simulator import BatchSimulator


def observation_space(cfg: EnvConfig) -> spaces.Dict:
    """The Dict observation space of an environment config."""
    h, w = cfg.camera.height, cfg.camera.width
    parts = {
        "rgb": spaces.Box(0, 255, shape=(3, h, w), dtype=np.uint8),
        "depth": spaces.Box(0, 255, shape=(1, h, w), dtype=np.uint8),
        "state": spaces.Box(-STATE_CLIP, STATE_CLIP, shape=(8,), dtype=np.float32),
        "route": spaces.Box(-STATE_CLIP, STATE_CLIP, shape=(ROUTE_DIM,), dtype=np.float32),
        "objects": spaces.Box(-STATE_CLIP, STATE_CLIP, shape=(OBJECTS_DIM,), dtype=np.float32),
        FLOW_KEY: spaces.Box(-STATE_CLIP, STATE_CLIP, shape=(flow_config_for(cfg).feature_dim,), dtype=np.float32),
    }
    return spaces.Dict({k: parts[k] for k in cfg.observation_keys})


class ObservationAssembler:
    """Turns the sensed frames of a batch of instances into their observation dicts.

    Keeps the per-instance history that the ``flow`` key needs (each instance's previous frame), so
    one assembler serves one env's ``n`` instances for its whole life.

    Args:
        cfg: the env's config (its ``observation_keys`` decide what is computed).
        n: number of instances.
    """

    def __init__(self, cfg: EnvConfig, n: int) -> None:
        self.keys = cfg.observation_keys
        self._all = np.arange(n)
        self._flow = FlowFeatures.for_config(cfg, n)

    def __call__(self, sim: BatchSimulator, sel: np.ndarray | None, rgb: np.ndarray, depth: np.ndarray,
                 start: bool) -> dict[str, np.ndarray]:
        """Observations of instances ``sel``.

        Args:
            sim: the simulator the instances live in (state, route, objects are read from it).
            sel: instance indices; ``None`` = all, in order.
            rgb: their sensed colour frames (len(sel), 3, H, W).
            depth: their sensed depth frames (len(sel), 1, H, W).
            start: their episodes just began (the flow restarts); otherwise every instance has
                stepped and ``sel`` covers all of them.
        """
        if sel is None:
            state = sim.state.copy()
            sel = self._all
        else:
            state = sim.state[sel]  # fancy indexing copies
        obs = {"rgb": rgb, "depth": depth, "state": state}
        if "route" in self.keys:
            obs["route"] = route_points(sim, sel)
        if "objects" in self.keys:
            obs["objects"] = nearest_objects(sim, sel)
        if self._flow is not None:
            obs[FLOW_KEY] = self._flow.start(sel, rgb) if start else self._flow.push(rgb)
        return {k: obs[k] for k in self.keys}
