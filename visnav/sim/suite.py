"""The scenario suite: 1,000 main instances with an out-of-distribution train/test
split, and the named evaluation suites ``sim``, ``extreme``, ``robustness`` and ``urban``.

Every instance is a seed plus the parameters of a :class:`~visnav.sim.scenarios.ScenarioSpec`
and its conditions (weather and lighting preset names). The whole suite is a compact,
versioned manifest (:data:`MANIFEST_VERSION`), committed as ``visnav/assets/suite_v1.json`` so
that results stay comparable across code versions; :func:`build_manifest` regenerates it
deterministically (``python -m visnav.sim.suite --write`` rewrites the file), and a test checks
that the two agree.

Main suite (``sim``, alias ``train_test``)
    300 straight, 400 curve and 300 dense-obstacle instances, split 800/200 per layout kind in
    the same 30/40/30 mix. Each instance has a combination ``(layout_kind, obstacle_type,
    lighting)``; the combinations in :data:`HELD_OUT` go to the test split and to no training
    instance, so the test split is out of distribution (every held-out combination recombines
    an obstacle type and a lighting that training does see, with other partners). Because the
    finer ``layout`` label (e.g. ``curve_r4.5``) determines the layout kind, no test
    ``(layout, obstacle_type, lighting)`` triple occurs in training either. Weather
    (sunny/rain/fog) and the number of moving obstacles (0–5) are balanced within every
    combination; curve radius 2–10 m (0.5 m steps), 35 % of curves S-bends, route length
    20–60 m. Tunnel lighting puts a tunnel over part of the route.

Seeds come from separate :class:`numpy.random.SeedSequence` children per suite and split
(independent streams) and are unique over every distinct world of the manifest.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from visnav.sim import world as W
from visnav.sim.conditions import LIGHTING_PRESETS, WEATHER_PRESETS, LightingParameters, WeatherParameters
from visnav.sim.scenarios import ScenarioSpec, generate

__all__ = [
    "EXTREME_NOISE",
    "HELD_OUT",
    "MANIFEST_VERSION",
    "SUITE_ALIASES",
    "SUITE_NAMES",
    "SuiteGroup",
    "SuiteInstance",
    "SuiteManifest",
    "build_manifest",
    "combination",
    "dump_manifest",
    "find_instance",
    "get_suite",
    "load_manifest",
    "load_suite",
    "manifest",
    "select_instances",
    "suite_groups",
    "suite_rows",
]

MANIFEST_VERSION = "visnav-suite/1"
MANIFEST_FILE = "suite_v1.json"
SUITE_NAMES: tuple[str, ...] = ("sim", "extreme", "robustness", "urban")
SUITE_ALIASES: dict[str, str] = {"train_test": "sim", "main": "sim"}
SPLITS: tuple[str, ...] = ("train", "test")
LIGHTINGS: tuple[str, ...] = ("day", "night", "tunnel")
WEATHERS: tuple[str, ...] = ("sunny", "rain", "fog")
MAIN_KINDS: tuple[str, ...] = ("straight", "curve", "dense")
MAIN_COUNTS: dict[str, int] = {"straight": 300, "curve": 400, "dense": 300}
TEST_FRACTION = 0.2
# light scattering of single static obstacles on straight roads and curves (1–3 of them)
SCATTER_TYPES: tuple[str, ...] = ("none", "cone", "box", "barrier", "parked_vehicle")
DENSE_TYPES: tuple[str, ...] = ("box", "cone", "barrier", "wall", "parked_vehicle", "mixed")
URBAN_TYPES: tuple[str, ...] = ("none", "cone", "box", "parked_vehicle")
URBAN_LIGHTINGS: tuple[str, ...] = ("day", "night")  # no tunnels across an intersection
S_BEND_SHARE = 0.35

HELD_OUT: frozenset[tuple[str, str, str]] = frozenset({
    # (layout_kind, obstacle_type, lighting): test split only. One per lighting and layout kind,
    # with obstacle types rotated so that every type and lighting is still seen in training.
    ("straight", "none", "night"),
    ("straight", "cone", "tunnel"),
    ("straight", "parked_vehicle", "day"),
    ("curve", "none", "tunnel"),
    ("curve", "box", "night"),
    ("curve", "barrier", "day"),
    ("dense", "cone", "night"),
    ("dense", "wall", "tunnel"),
    ("dense", "mixed", "day"),
    ("urban", "none", "night"),
    ("urban", "parked_vehicle", "day"),
})

EXTREME_NOISE: dict[str, float] = {"rgb_snr_db": 20.0, "salt_pepper_density": 0.03, "depth_sigma_at_range": 0.3}
"""Sensor noise of every ``extreme`` group (the paper's extreme-scenario sensor model)."""

_ENTROPY = 0x5EED_2026_0001  # root of every seed and parameter stream of suite version 1
_PLURAL = {"box": "boxes", "cone": "cones", "barrier": "barriers", "wall": "walls",
           "parked_vehicle": "parked_vehicles", "mixed": "mixed"}


# --------------------------------------------------------------------------------------------
# Data types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SuiteInstance:
    """One instance of a suite: a seed, the scenario parameters and the conditions.

    Attributes:
        id: unique id within the manifest (``sim-0042``, ``ext-0007``, ``rob-0100``, ``urb-0003``).
        suite: the suite it belongs to (one of :data:`SUITE_NAMES`).
        split: ``train`` or ``test``.
        group: evaluation group within the suite (``straight``/``curve``/``dense`` in ``sim``,
            e.g. ``heavy_rain`` in ``extreme``).
        layout_kind: ``straight | curve | dense | urban``.
        layout: finer layout label, e.g. ``straight``, ``curve_r4.5``, ``s_bend_r3``,
            ``dense_cones``, ``urban_intersection``.
        obstacle_type: static obstacle type (``none`` = empty road).
        lighting: lighting preset name (``day | night | tunnel``).
        weather: weather preset name (``sunny | rain | fog``).
        n_dynamic: number of moving obstacles (urban: the minimum; urban scenes bring their own
            cross traffic, pedestrians and lane-changing vehicles).
        seed: seed of the random parts of the world.
        route_length: route length in metres (the generator uses it as given).
        curve_radius: bend radius in metres (curves only).
        s_bend: curves only: a second bend the other way.
        n_static: number of static obstacles / clusters (``None``: the generator fills the route).
        env_kwargs: flat :class:`~visnav.envs.config.EnvConfig` kwargs the instance is evaluated
            with (e.g. ``{"noise": {"rgb_snr_db": 20.0}}`` or ``{"robot": {"v_ref": 1.25}}``).
        base_id: robustness instances: the ``sim`` instance whose world they reuse.
    """

    id: str
    suite: str
    split: str
    group: str
    layout_kind: str
    layout: str
    obstacle_type: str
    lighting: str
    weather: str
    n_dynamic: int
    seed: int
    route_length: float
    curve_radius: float | None = None
    s_bend: bool = False
    n_static: int | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict, hash=False)
    base_id: str | None = None

    @property
    def tunnel(self) -> bool:
        """Tunnel lighting puts a tunnel over part of the route."""
        return self.lighting == "tunnel"

    @property
    def combination(self) -> tuple[str, str, str]:
        """The ``(layout_kind, obstacle_type, lighting)`` combination of the OOD split."""
        return (self.layout_kind, self.obstacle_type, self.lighting)

    def to_spec(self) -> ScenarioSpec:
        """The :class:`ScenarioSpec` that :func:`~visnav.sim.scenarios.generate` builds the world from."""
        return ScenarioSpec(
            layout_kind=self.layout_kind,  # type: ignore[arg-type]
            seed=self.seed,
            route_length=self.route_length,
            curve_radius=self.curve_radius,
            s_bend=self.s_bend,
            obstacle_type=self.obstacle_type,  # type: ignore[arg-type]
            n_static=self.n_static,
            n_dynamic=self.n_dynamic,
            tunnel=self.tunnel,
            meta={"suite_id": self.base_id or self.id, "lighting": self.lighting, "weather": self.weather},
        )

    def conditions(self) -> tuple[WeatherParameters, LightingParameters]:
        """The weather and lighting parameters of the instance's presets."""
        return WEATHER_PRESETS[self.weather], LIGHTING_PRESETS[self.lighting]

    def row(self) -> dict[str, Any]:
        """Flat description (the ``visnav scenarios list --json`` object)."""
        d = dataclasses.asdict(self)
        d["tunnel"] = self.tunnel
        return d


@dataclass(frozen=True)
class SuiteGroup:
    """An evaluation group of a named suite.

    Attributes:
        suite: suite name.
        name: group name.
        description: what the group tests and how (operational definition).
        env_kwargs: env kwargs shared by all its instances (``None``: they differ per instance,
            see each :attr:`SuiteInstance.env_kwargs`).
    """

    suite: str
    name: str
    description: str
    env_kwargs: dict[str, Any] | None = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class SuiteManifest:
    """The versioned manifest: every suite's instances.

    Attributes:
        version: manifest format and content version (:data:`MANIFEST_VERSION`).
        suites: suite name → its instances (train and test).
    """

    version: str
    suites: dict[str, tuple[SuiteInstance, ...]] = field(hash=False)


# --------------------------------------------------------------------------------------------
# Groups (operational definitions)
# --------------------------------------------------------------------------------------------

_GROUPS: tuple[SuiteGroup, ...] = (
    SuiteGroup("sim", "straight", "Straight roads (30 % of the main suite), optional light obstacle scattering."),
    SuiteGroup("sim", "curve", "Curves, radius 2–10 m, 35 % S-bends (40 % of the main suite)."),
    SuiteGroup("sim", "dense", "Dense static obstacle clusters, centre spacing ≤ 1 m, gap ≥ 1.2 m (30 %)."),
    SuiteGroup("extreme", "heavy_rain", "Rain preset (precipitation 100, visibility 50 m, wet road) on straight/"
               "curve/dense instances, plus the extreme sensor noise.", {"noise": dict(EXTREME_NOISE)}),
    SuiteGroup("extreme", "thick_fog", "Fog preset (visibility 30 m, Koschmieder) on straight/curve/dense instances, "
               "plus the extreme sensor noise.", {"noise": dict(EXTREME_NOISE)}),
    SuiteGroup("extreme", "dense_static", "Dense static obstacles (spacing ≤ 1 m) filling the route, sunny, plus the "
               "extreme sensor noise.", {"noise": dict(EXTREME_NOISE)}),
    SuiteGroup("extreme", "dynamic_lane_change", "Straight/curve roads with 3–5 moving obstacles, at least one of "
               "them a vehicle that changes lanes (checked on the generated world), sunny, plus the extreme "
               "sensor noise.", {"noise": dict(EXTREME_NOISE)}),
    SuiteGroup("robustness", "speed_0.5-2", "Main-suite instances driven at a nominal speed v_ref drawn per "
               "instance from [0.5, 2] m/s (env_kwargs robot.v_ref).", None),
    SuiteGroup("robustness", "speed_2-4", "Main-suite instances driven at v_ref drawn per instance from "
               "[2, 4] m/s (env_kwargs robot.v_ref).", None),
    SuiteGroup("robustness", "motion_straight", "Straight-line motion: the main suite's straight instances."),
    SuiteGroup("robustness", "motion_turning", "Continuous turning: the main suite's S-bend curves (two opposite "
               "bends in a row, radius 2–10 m)."),
    SuiteGroup("robustness", "motion_start_stop", "Start-stop alternation: straight/curve instances with ≥ 3 "
               "moving obstacles, whose crossing pedestrians and yielding vehicles make the robot stop and "
               "start again."),
    SuiteGroup("robustness", "gaussian_snr20", "RGB Gaussian noise at 20 dB SNR on main-suite instances.",
               {"noise": {"rgb_snr_db": 20.0}}),
    SuiteGroup("robustness", "gaussian_snr30", "RGB Gaussian noise at 30 dB SNR on main-suite instances.",
               {"noise": {"rgb_snr_db": 30.0}}),
    SuiteGroup("robustness", "salt_pepper_0.01", "Salt-and-pepper noise, density 0.01, on main-suite instances.",
               {"noise": {"salt_pepper_density": 0.01}}),
    SuiteGroup("robustness", "salt_pepper_0.03", "Salt-and-pepper noise, density 0.03, on main-suite instances.",
               {"noise": {"salt_pepper_density": 0.03}}),
    SuiteGroup("urban", "urban", "Urban street with an intersection and cross traffic, randomly crossing "
               "pedestrians and lane-changing vehicles (every instance has all three), day or night."),
)

EXTREME_SIZES = {"train": 80, "test": 20}  # per group
ROBUSTNESS_SIZES = {"train": 80, "test": 40}  # per group (fewer where the pool is smaller)
URBAN_COUNT = 200


def suite_groups(name: str) -> tuple[SuiteGroup, ...]:
    """The evaluation groups of a named suite, in report order."""
    suite = _resolve_name(name)
    return tuple(g for g in _GROUPS if g.suite == suite)


def _group(suite: str, name: str) -> SuiteGroup:
    for g in _GROUPS:
        if g.suite == suite and g.name == name:
            return g
    raise KeyError(f"{suite}/{name}")


# --------------------------------------------------------------------------------------------
# Building the manifest
# --------------------------------------------------------------------------------------------


def combinations(kind: str) -> list[tuple[str, str, str]]:
    """Every ``(layout_kind, obstacle_type, lighting)`` combination the suite uses for a kind."""
    if kind == "urban":
        return [(kind, o, li) for o in URBAN_TYPES for li in URBAN_LIGHTINGS]
    types = DENSE_TYPES if kind == "dense" else SCATTER_TYPES
    return [(kind, o, li) for o in types for li in LIGHTINGS]


def combination(kind: str, obstacle_type: str, lighting: str) -> tuple[str, str, str]:
    """The combination key (validated) of the OOD split."""
    combo = (kind, obstacle_type, lighting)
    if combo not in combinations(kind):
        raise ValueError(f"{combo} is not a suite combination")
    return combo


def split_combinations(kind: str, split: str) -> list[tuple[str, str, str]]:
    """The combinations of a kind that belong to ``split`` (test: exactly the held-out ones)."""
    return [c for c in combinations(kind) if (c in HELD_OUT) == (split == "test")]


def _spread(total: int, n: int) -> list[int]:
    """``total`` split into ``n`` near-equal counts (the first ``total % n`` get one more)."""
    q, r = divmod(total, n)
    return [q + (1 if k < r else 0) for k in range(n)]


def _balanced(values: Sequence[Any], n: int, rng: np.random.Generator) -> list[Any]:
    """``n`` values cycling through ``values`` (counts differ by ≤ 1), in a random order."""
    order = [values[k % len(values)] for k in range(n)]
    return [order[int(i)] for i in rng.permutation(n)]


class _Seeds:
    """Unique seeds over the whole manifest; one independent stream per (suite, split)."""

    def __init__(self) -> None:
        self.used: set[int] = set()

    def stream(self, suite: str, split: str) -> np.random.Generator:
        key = (SUITE_NAMES.index(suite), SPLITS.index(split), 0)
        return np.random.default_rng(np.random.SeedSequence(_ENTROPY, spawn_key=key))

    def draw(self, rng: np.random.Generator) -> int:
        while True:
            seed = int(rng.integers(1, 2**31 - 1))
            if seed not in self.used:
                self.used.add(seed)
                return seed


def _params_stream(suite: str, split: str) -> np.random.Generator:
    key = (SUITE_NAMES.index(suite), SPLITS.index(split), 1)
    return np.random.default_rng(np.random.SeedSequence(_ENTROPY, spawn_key=key))


def _layout_label(kind: str, obstacle_type: str, radius: float | None, s_bend: bool) -> str:
    if kind == "curve":
        return f"{'s_bend' if s_bend else 'curve'}_r{radius:g}"
    if kind == "dense":
        return f"dense_{_PLURAL[obstacle_type]}"
    if kind == "urban":
        return "urban_intersection"
    return "straight"


def _draw_instance(combo: tuple[str, str, str], weather: str, n_dynamic: int, rng: np.random.Generator,
                   seed: int, **fields: Any) -> dict[str, Any]:
    """Parameters of one instance of ``combo`` (drawn from the parameter stream ``rng``)."""
    kind, obstacle_type, lighting = combo
    route_length = round(float(rng.uniform(20.0, 60.0)) * 2.0) / 2.0
    radius = round(float(rng.uniform(2.0, 10.0)) * 2.0) / 2.0 if kind == "curve" else None
    s_bend = bool(kind == "curve" and rng.random() < S_BEND_SHARE)
    n_static = int(rng.integers(1, 4)) if kind in ("straight", "curve", "urban") and obstacle_type != "none" else None
    return dict(layout_kind=kind, layout=_layout_label(kind, obstacle_type, radius, s_bend),
                obstacle_type=obstacle_type, lighting=lighting, weather=weather, n_dynamic=int(n_dynamic), seed=seed,
                route_length=route_length, curve_radius=radius, s_bend=s_bend, n_static=n_static, **fields)


def _combo_instances(combos: Sequence[tuple[str, str, str]], total: int, rng: np.random.Generator,
                     seeds: _Seeds, seed_rng: np.random.Generator, weathers: Sequence[str] = WEATHERS,
                     dynamics: Sequence[int] = range(6), **fields: Any) -> list[dict[str, Any]]:
    """``total`` instances spread evenly over ``combos``, weather and n_dynamic balanced per combo."""
    out = []
    for combo, n in zip(combos, _spread(total, len(combos)), strict=True):
        ws = _balanced(list(weathers), n, rng)
        ds = _balanced(list(dynamics), n, rng)
        for w, d in zip(ws, ds, strict=True):
            out.append(_draw_instance(combo, w, d, rng, seeds.draw(seed_rng), **fields))
    return out


def _finish(rows: list[dict[str, Any]], suite: str, prefix: str) -> list[SuiteInstance]:
    out = []
    for k, r in enumerate(rows):
        r = dict(r, env_kwargs=json.loads(json.dumps(r.get("env_kwargs", {}))))  # no shared dicts
        out.append(SuiteInstance(id=f"{prefix}-{k:04d}", suite=suite, **r))
    return out


def _build_sim(seeds: _Seeds) -> list[SuiteInstance]:
    rows: list[dict[str, Any]] = []
    for split in SPLITS:
        rng, seed_rng = _params_stream("sim", split), seeds.stream("sim", split)
        for kind in MAIN_KINDS:
            n_test = round(MAIN_COUNTS[kind] * TEST_FRACTION)
            total = n_test if split == "test" else MAIN_COUNTS[kind] - n_test
            rows += _combo_instances(split_combinations(kind, split), total, rng, seeds, seed_rng, split=split,
                                     group=kind)
    rows.sort(key=lambda r: (MAIN_KINDS.index(r["layout_kind"]), r["split"] == "test"))
    return _finish(rows, "sim", "sim")


def _has_lane_change(spec: ScenarioSpec) -> bool:
    world = generate(spec)
    d = world.dynamics
    return bool(np.any((d[:, W.DYN_MODE] == W.MODE_VEHICLE) & (d[:, W.DYN_CHANGE_DUR] > 0.0)))


def _build_extreme(seeds: _Seeds) -> list[SuiteInstance]:
    rows: list[dict[str, Any]] = []
    for split in SPLITS:
        rng, seed_rng = _params_stream("extreme", split), seeds.stream("extreme", split)
        n = EXTREME_SIZES[split]
        for group, weather in (("heavy_rain", "rain"), ("thick_fog", "fog")):
            kwargs = _group("extreme", group).env_kwargs
            for kind, k in zip(MAIN_KINDS, _spread_weighted(n, [MAIN_COUNTS[x] for x in MAIN_KINDS]), strict=True):
                rows += _combo_instances(split_combinations(kind, split), k, rng, seeds, seed_rng,
                                         weathers=(weather,), split=split, group=group, env_kwargs=kwargs)
        kwargs = _group("extreme", "dense_static").env_kwargs
        rows += _combo_instances(split_combinations("dense", split), n, rng, seeds, seed_rng, weathers=("sunny",),
                                 split=split, group="dense_static", env_kwargs=kwargs)
        kwargs = _group("extreme", "dynamic_lane_change").env_kwargs
        for kind, k in zip(("straight", "curve"), _spread(n, 2), strict=True):
            for r in _combo_instances(split_combinations(kind, split), k, rng, seeds, seed_rng, weathers=("sunny",),
                                      dynamics=(3, 4, 5), split=split, group="dynamic_lane_change",
                                      env_kwargs=kwargs):
                # re-draw the seed until the world has a lane-changing vehicle
                while not _has_lane_change(SuiteInstance(id="", suite="extreme", **r).to_spec()):
                    r["seed"] = seeds.draw(seed_rng)
                rows.append(r)
    return _finish(rows, "extreme", "ext")


def _spread_weighted(total: int, weights: Sequence[int]) -> list[int]:
    """``total`` split in proportion to ``weights`` (largest remainders)."""
    raw = [total * w / sum(weights) for w in weights]
    out = [math.floor(x) for x in raw]
    for k in sorted(range(len(raw)), key=lambda k: out[k] - raw[k])[: total - sum(out)]:
        out[k] += 1
    return out


def _build_urban(seeds: _Seeds) -> list[SuiteInstance]:
    rows: list[dict[str, Any]] = []
    for split in SPLITS:
        rng, seed_rng = _params_stream("urban", split), seeds.stream("urban", split)
        n_test = round(URBAN_COUNT * TEST_FRACTION)
        total = n_test if split == "test" else URBAN_COUNT - n_test
        rows += _combo_instances(split_combinations("urban", split), total, rng, seeds, seed_rng,
                                 dynamics=range(4, 9), split=split, group="urban")
    return _finish(rows, "urban", "urb")


_ROBUSTNESS_SELECT: dict[str, Callable[[SuiteInstance], bool]] = {
    "speed_0.5-2": lambda s: True,
    "speed_2-4": lambda s: True,
    "motion_straight": lambda s: s.layout_kind == "straight",
    "motion_turning": lambda s: s.layout_kind == "curve" and s.s_bend,
    "motion_start_stop": lambda s: s.layout_kind in ("straight", "curve") and s.n_dynamic >= 3,
    "gaussian_snr20": lambda s: True,
    "gaussian_snr30": lambda s: True,
    "salt_pepper_0.01": lambda s: True,
    "salt_pepper_0.03": lambda s: True,
}
_SPEED_RANGES = {"speed_0.5-2": (0.5, 2.0), "speed_2-4": (2.0, 4.0)}


def _build_robustness(sim: Sequence[SuiteInstance]) -> list[SuiteInstance]:
    out: list[SuiteInstance] = []
    for split in SPLITS:
        rng = _params_stream("robustness", split)
        base = [s for s in sim if s.split == split]
        for g in suite_groups("robustness"):
            pool = [s for s in base if _ROBUSTNESS_SELECT[g.name](s)]
            n = min(ROBUSTNESS_SIZES[split], len(pool))
            chosen = sorted(int(i) for i in rng.choice(len(pool), size=n, replace=False))
            for i in chosen:
                if g.name in _SPEED_RANGES:
                    lo, hi = _SPEED_RANGES[g.name]
                    kwargs: dict[str, Any] = {"robot": {"v_ref": round(float(rng.uniform(lo, hi)) * 20.0) / 20.0}}
                else:
                    kwargs = json.loads(json.dumps(g.env_kwargs))
                s = pool[i]
                out.append(dataclasses.replace(s, id="", suite="robustness", group=g.name, env_kwargs=kwargs,
                                               base_id=s.id))
    return [dataclasses.replace(s, id=f"rob-{k:04d}") for k, s in enumerate(out)]


def build_manifest() -> SuiteManifest:
    """Generate the whole manifest deterministically (about 1 s; generates the worlds of the
    lane-change group to check them)."""
    seeds = _Seeds()
    sim = _build_sim(seeds)
    extreme = _build_extreme(seeds)
    urban = _build_urban(seeds)
    robustness = _build_robustness(sim)
    return SuiteManifest(MANIFEST_VERSION, {"sim": tuple(sim), "extreme": tuple(extreme),
                                            "robustness": tuple(robustness), "urban": tuple(urban)})


# --------------------------------------------------------------------------------------------
# Serialisation
# --------------------------------------------------------------------------------------------

_FIELDS = ("id", "split", "group", "layout_kind", "layout", "obstacle_type", "lighting", "weather", "n_dynamic",
           "seed", "route_length", "curve_radius", "s_bend", "n_static", "env_kwargs")
_REF_FIELDS = ("id", "split", "group", "base_id", "env_kwargs")


def _group_defaults() -> dict[str, dict[str, Any]]:
    return {s: {g.name: g.env_kwargs for g in _GROUPS if g.suite == s and g.env_kwargs is not None}
            for s in SUITE_NAMES}


def dump_manifest(m: SuiteManifest) -> str:
    """The manifest as compact JSON, one instance per line.

    Instances with a ``base_id`` are stored as a reference to their base instance; an
    ``env_kwargs`` equal to its group's default (the manifest's ``group_env_kwargs``) is stored as
    ``null``.
    """
    defaults = _group_defaults()
    lines = ["{", f'"version": {json.dumps(m.version)},', f'"fields": {json.dumps(list(_FIELDS))},',
             f'"ref_fields": {json.dumps(list(_REF_FIELDS))},',
             f'"group_env_kwargs": {json.dumps(defaults, separators=(",", ":"))},', '"suites": {']
    for k, (name, instances) in enumerate(m.suites.items()):
        rows = []
        for s in instances:
            names = _REF_FIELDS if s.base_id is not None else _FIELDS
            row = [getattr(s, f) for f in names]
            if s.env_kwargs == defaults.get(name, {}).get(s.group, {}):
                row[-1] = None
            rows.append(json.dumps(row, separators=(",", ":"), ensure_ascii=False))
        sep = "," if k < len(m.suites) - 1 else ""
        lines.append(f"{json.dumps(name)}: [\n" + ",\n".join(rows) + f"\n]{sep}")
    lines += ["}", "}", ""]
    return "\n".join(lines)


def load_manifest(text: str) -> SuiteManifest:
    """Parse :func:`dump_manifest` output.

    Raises:
        ValueError: unknown manifest version or malformed rows.
    """
    data = json.loads(text)
    version = data.get("version")
    if version != MANIFEST_VERSION:
        raise ValueError(f"unsupported suite manifest version {version!r} (expected {MANIFEST_VERSION!r})")
    fields, ref_fields = tuple(data["fields"]), tuple(data["ref_fields"])
    defaults = data.get("group_env_kwargs", {})
    by_id: dict[str, SuiteInstance] = {}
    suites: dict[str, tuple[SuiteInstance, ...]] = {}
    for name, rows in data["suites"].items():
        out = []
        for row in rows:
            if len(row) == len(fields):
                d = dict(zip(fields, row, strict=True))
                d["s_bend"] = bool(d["s_bend"])
                base = None
            elif len(row) == len(ref_fields):
                d = dict(zip(ref_fields, row, strict=True))
                base = by_id[d["base_id"]]
            else:
                raise ValueError(f"suite {name}: malformed row {row!r}")
            if d["env_kwargs"] is None:
                d["env_kwargs"] = json.loads(json.dumps(defaults.get(name, {}).get(d["group"], {})))
            s = SuiteInstance(suite=name, **d) if base is None else dataclasses.replace(base, suite=name, **d)
            by_id[s.id] = s
            out.append(s)
        suites[name] = tuple(out)
    return SuiteManifest(version, suites)


def manifest_path() -> Path:
    """Where the committed manifest lives (``visnav/assets/suite_v1.json``)."""
    return Path(str(resources.files("visnav") / "assets" / MANIFEST_FILE))


@functools.lru_cache(maxsize=1)
def manifest() -> SuiteManifest:
    """The committed manifest (built in memory if the asset is missing)."""
    path = manifest_path()
    if path.is_file():
        return load_manifest(path.read_text(encoding="utf-8"))
    return build_manifest()


@functools.lru_cache(maxsize=1)
def _index() -> dict[str, SuiteInstance]:
    return {s.id: s for instances in manifest().suites.values() for s in instances}


# --------------------------------------------------------------------------------------------
# Access
# --------------------------------------------------------------------------------------------


def _resolve_name(name: str) -> str:
    suite = SUITE_ALIASES.get(name, name)
    if suite not in SUITE_NAMES:
        raise KeyError(f"unknown suite {name!r}; known: {', '.join((*SUITE_NAMES, *SUITE_ALIASES))}")
    return suite


def load_suite(name: str = "train_test") -> list[SuiteInstance]:
    """All instances (both splits) of a suite; ``train_test`` is the 1,000-instance main suite."""
    return list(manifest().suites[_resolve_name(name)])


def get_suite(name: str, split: str) -> list[SuiteInstance]:
    """The instances of one split of a suite.

    Args:
        name: ``sim | extreme | robustness | urban`` (or ``train_test``, an alias of ``sim``),
            optionally ``NAME/GROUP`` for one group (e.g. ``robustness/gaussian_snr20``).
        split: ``train``, ``test`` or ``all``.

    Raises:
        KeyError: unknown suite or group.
        ValueError: unknown split.
    """
    if split not in (*SPLITS, "all"):
        raise ValueError(f"split must be 'train', 'test' or 'all', got {split!r}")
    suite, _, group = name.partition("/")
    instances = load_suite(suite)
    if group:
        if group not in {g.name for g in suite_groups(suite)}:
            raise KeyError(f"suite {suite!r} has no group {group!r}; groups: "
                           f"{', '.join(g.name for g in suite_groups(suite))}")
        instances = [s for s in instances if s.group == group]
    return [s for s in instances if split == "all" or s.split == split]


def find_instance(instance_id: str) -> SuiteInstance:
    """The instance with this id, from any suite.

    Raises:
        KeyError: no such id.
    """
    try:
        return _index()[instance_id]
    except KeyError:
        raise KeyError(f"no suite instance {instance_id!r}") from None


def select_instances(selector: str, split: str) -> list[SuiteInstance]:
    """Instances named by an env's ``suite=`` option: a suite name or alias (``split`` applies),
    ``NAME/GROUP`` (``split`` applies), or a single instance id (``split`` ignored)."""
    head = selector.partition("/")[0]
    if head in SUITE_NAMES or head in SUITE_ALIASES:
        return get_suite(selector, split)
    return [find_instance(selector)]


def suite_rows(name: str = "train_test") -> list[dict[str, Any]]:
    """One flat dict per instance (fields ``id, split, layout_kind, layout, obstacle_type,
    lighting, weather, n_dynamic, seed`` plus ``suite, group, route_length, curve_radius, s_bend,
    n_static, tunnel, env_kwargs, base_id``); no world is generated."""
    return [s.row() for s in load_suite(name)]


def summary(instances: Iterable[SuiteInstance]) -> dict[str, dict[str, int]]:
    """Counts per split of layout kind, lighting, weather and group (for docs and checks)."""
    out: dict[str, dict[str, int]] = {}
    for s in instances:
        for key in (f"{s.split}:kind:{s.layout_kind}", f"{s.split}:lighting:{s.lighting}",
                    f"{s.split}:weather:{s.weather}", f"{s.split}:group:{s.group}"):
            split, what, value = key.split(":")
            out.setdefault(f"{split}/{what}", {})
            out[f"{split}/{what}"][value] = out[f"{split}/{what}"].get(value, 0) + 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m visnav.sim.suite [--write] [--check]``: rebuild / verify the committed manifest."""
    p = argparse.ArgumentParser(prog="python -m visnav.sim.suite", description=main.__doc__)
    p.add_argument("--write", action="store_true", help="rewrite visnav/assets/suite_v1.json")
    p.add_argument("--check", action="store_true", help="exit 1 if the committed file differs from the build")
    args = p.parse_args(argv)
    text = dump_manifest(build_manifest())
    path = manifest_path()
    if args.write:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path} ({len(text.encode()) / 1024:.0f} KiB)")
    if args.check:
        same = path.is_file() and path.read_text(encoding="utf-8") == text
        print("manifest up to date" if same else "manifest differs from build_manifest()")
        return 0 if same else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
