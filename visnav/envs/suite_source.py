"""Scenario source of ``VisNav-Suite-v0``: instances of the scenario suite (:mod:`visnav.sim.suite`).

``gymnasium.make("VisNav-Suite-v0", split="test")`` draws uniformly from the 200 test
instances of the main suite; ``suite=`` picks a named suite (``sim | extreme | robustness |
urban``, ``train_test`` = ``sim``), one of its groups (``suite="robustness/gaussian_snr20"``) or a
single instance by id (``suite="sim-0042"``, then ``split`` is ignored). Each instance brings its
own weather and lighting (the env's ``weather=``/``lighting=`` kwargs do not apply to suite
instances); a group's ``env_kwargs`` (noise, robot speed) are *not* applied by the source — build
one env per group with them (:func:`suite_env_kwargs`), as the evaluator does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from visnav.config import ConfigError
from visnav.envs.config import EnvConfig
from visnav.envs.scenario_source import WORLD_CACHE, Instance, conditions
from visnav.sim.suite import SuiteInstance, find_instance, select_instances

__all__ = ["SuiteSource", "suite_env_kwargs"]


class SuiteSource:
    """Draws the instances of ``cfg.suite`` / ``cfg.split`` uniformly at random.

    Args:
        cfg: environment config; ``cfg.suite`` selects the instances (see the module docstring)
            and ``cfg.split`` the split.
        instances: explicit instance list instead of ``cfg.suite``/``cfg.split``.

    Raises:
        ConfigError: unknown suite, group or instance id, or an empty selection.
    """

    def __init__(self, cfg: EnvConfig, instances: Sequence[SuiteInstance] | None = None) -> None:
        self.cfg = cfg
        if instances is None:
            try:
                instances = select_instances(cfg.suite, cfg.split)
            except KeyError as e:
                raise ConfigError(f"suite: {e.args[0]}") from None
        self.instances: tuple[SuiteInstance, ...] = tuple(instances)
        if not self.instances:
            raise ConfigError(f"suite: {cfg.suite!r} has no {cfg.split!r} instances")

    def __len__(self) -> int:
        return len(self.instances)

    def instance(self, i: int) -> Instance:
        """The ``i``-th instance of the selection (deterministic iteration for evaluation)."""
        si = self.instances[i]
        spec = si.to_spec()
        world = WORLD_CACHE.get(spec)
        weather, lighting = conditions(si.weather, si.lighting)
        return Instance(spec, world, weather, lighting, instance_id=si.id)

    def draw(self, rng: np.random.Generator) -> Instance:
        """A uniformly drawn instance (one integer from ``rng``)."""
        return self.instance(int(rng.integers(len(self.instances))))


def suite_env_kwargs(instance: SuiteInstance | str, **kwargs: Any) -> dict[str, Any]:
    """``gymnasium.make("VisNav-Suite-v0", **result)`` kwargs that run exactly this instance with
    its own ``env_kwargs`` (noise, robot speed), merged with ``kwargs`` (which win)."""
    si = find_instance(instance) if isinstance(instance, str) else instance
    return {**si.env_kwargs, "suite": si.id, "split": si.split, **kwargs}
