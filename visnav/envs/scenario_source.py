"""Where an environment's scenario instances come from: procedural layouts or the suite."""

from __future__ import annotations

from collections import OrderedDict
from typing import Protocol

import numpy as np

from visnav.envs.config import EnvConfig
from visnav.sim.conditions import LIGHTING_PRESETS, WEATHER_PRESETS, LightingParameters, WeatherParameters
from visnav.sim.scenarios import ScenarioSpec, generate
from visnav.sim.world import World

STATIC_TYPES = ("box", "cone", "barrier", "wall", "parked_vehicle")


class Instance:
    """A scenario instance with its conditions.

    Attributes:
        spec: the scenario parameters.
        world: the generated world.
        weather: weather parameters.
        lighting: lighting parameters.
        instance_id: suite id, or ``None`` for procedurally drawn instances.
    """

    def __init__(self, spec: ScenarioSpec, world: World, weather: WeatherParameters,
                 lighting: LightingParameters, instance_id: str | None = None) -> None:
        self.spec = spec
        self.world = world
        self.weather = weather
        self.lighting = lighting
        self.instance_id = instance_id


class ScenarioSource(Protocol):
    def draw(self, rng: np.random.Generator) -> Instance:
        """Draw the next instance using ``rng``."""
        ...


#: default byte bound of :data:`WORLD_CACHE`: the main suite's 200 test worlds (73.6 MiB) fit with room
#: to spare, so repeated evaluations of the test split never regenerate a world.
WORLD_CACHE_BYTES = 128 * 2**20


class _WorldCache:
    """LRU of generated worlds, bounded in bytes, so repeated instances skip generation.

    What hits: the suite's instances (a ``VisNav-Suite-v0`` env draws from a fixed selection; the
    evaluator walks it in order) and fixed seeds (``reset(seed=s)`` again). A procedural env's
    draws almost never repeat (a fresh 31-bit seed per episode), so its worlds only pass through.
    A world costs what its arrays hold (:attr:`World.nbytes`): measured with generation on one core,
    0.22 MB straight or dense, 0.54 MB curve, 1.27 MB urban, 0.39 MB on average over the main suite,
    against 2–3 ms to generate it again. Each process has its own cache, so with subprocess
    vectorisation every worker holds up to ``max_bytes``.

    A world is charged its size when it is stored and again on every hit (rendering a map adds a
    cached ground image to ``world.meta``, 3 bytes per raster cell, counted from its next hit).

    Args:
        max_bytes: the bound on the bytes of the cached worlds; ``0`` caches nothing.

    Attributes:
        max_bytes: the bound (may be changed; it applies from the next :meth:`get`).
        nbytes: the bytes of the worlds held now.
    """

    def __init__(self, max_bytes: int = WORLD_CACHE_BYTES) -> None:
        self.max_bytes = max_bytes
        self.nbytes = 0
        self._items: OrderedDict[ScenarioSpec, World] = OrderedDict()
        self._sizes: dict[ScenarioSpec, int] = {}

    def get(self, spec: ScenarioSpec) -> World:
        """The world of ``spec``: the cached one, or a newly generated one (then cached)."""
        world = self._items.get(spec)
        if world is None:
            world = generate(spec)
            self._items[spec] = world
        else:
            self._items.move_to_end(spec)
            self.nbytes -= self._sizes[spec]
        size = world.nbytes
        self._sizes[spec] = size
        self.nbytes += size
        while self.nbytes > self.max_bytes and self._items:  # evicts the world itself if it alone is too big
            old, _ = self._items.popitem(last=False)
            self.nbytes -= self._sizes.pop(old)
        return world

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        """Forget every world (benchmarks of fresh resets start from an empty cache)."""
        self._items.clear()
        self._sizes.clear()
        self.nbytes = 0


WORLD_CACHE = _WorldCache()


class LayoutSource:
    """Procedural instances of one layout kind; every unset scenario parameter is drawn from
    the environment's RNG, so ``reset(seed=s)`` reproduces the instance."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg

    def draw(self, rng: np.random.Generator) -> Instance:
        cfg = self.cfg
        o = cfg.scenario
        kind = cfg.layout
        seed = int(rng.integers(0, 2**31 - 1))
        s_bend = o.s_bend if o.s_bend is not None else bool(kind == "curve" and rng.random() < 0.4)
        if o.obstacle_type is not None:
            obstacle_type = o.obstacle_type
        elif kind == "dense":
            obstacle_type = STATIC_TYPES[int(rng.integers(len(STATIC_TYPES)))]
        else:
            obstacle_type = "none"
        lighting_name = cfg.lighting if isinstance(cfg.lighting, str) else None
        tunnel = o.tunnel if o.tunnel is not None else lighting_name == "tunnel"
        spec = ScenarioSpec(
            layout_kind=kind, seed=seed, route_length=o.route_length, curve_radius=o.curve_radius, s_bend=s_bend,
            obstacle_type=obstacle_type, n_static=o.n_static, n_dynamic=o.n_dynamic or 0, tunnel=tunnel,
        )
        world = WORLD_CACHE.get(spec)
        return Instance(spec, world, cfg.weather_parameters, cfg.lighting_parameters)


class FixedSource:
    """Always the same world (e.g. one built by hand), under the given conditions."""

    def __init__(self, world: World, weather: str | WeatherParameters = "sunny",
                 lighting: str | LightingParameters = "day", spec: ScenarioSpec | None = None) -> None:
        self.world = world
        self.weather, self.lighting = conditions(weather, lighting)
        self.spec = spec or ScenarioSpec(layout_kind=world.meta.get("layout_kind", "straight"),
                                         seed=int(world.meta.get("seed", 0)))

    def draw(self, rng: np.random.Generator) -> Instance:
        return Instance(self.spec, self.world, self.weather, self.lighting)


def conditions(weather: str | WeatherParameters, lighting: str | LightingParameters
               ) -> tuple[WeatherParameters, LightingParameters]:
    w = WEATHER_PRESETS[weather] if isinstance(weather, str) else weather
    li = LIGHTING_PRESETS[lighting] if isinstance(lighting, str) else lighting
    return w, li
