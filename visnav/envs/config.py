"""Typed environment configuration, built from ``gymnasium.make`` kwargs or YAML."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from visnav.config import ConfigError, from_dict, require_finite, unknown_key_message
from visnav.envs.action import ActionConfig
from visnav.envs.reward import RewardConfig
from visnav.sim.camera import CameraConfig
from visnav.sim.conditions import LIGHTING_PRESETS, WEATHER_PRESETS, LightingParameters, WeatherParameters
from visnav.sim.noise import NoiseConfig
from visnav.sim.robot import RobotConfig
from visnav.sim.scenarios import LAYOUT_KINDS

OBSERVATION_KEYS = ("rgb", "depth", "state")
#: keys an observation may also hold when asked for (see :mod:`visnav.envs.route` and
#: :mod:`visnav.envs.flow_features`; ``objects`` is privileged ground truth, :mod:`visnav.envs.objects`)
OPTIONAL_OBSERVATION_KEYS = ("route", "objects", "flow")


@dataclass(frozen=True)
class ScenarioOverrides:
    """Fixes parts of the procedurally drawn scenarios (``None`` = drawn from the seed).

    Attributes:
        route_length: metres.
        curve_radius: metres (curve layouts).
        s_bend: curve layouts: ``True``/``False`` forces an S-bend or a single bend.
        obstacle_type: static obstacle type (``box, cone, barrier, wall, parked_vehicle, mixed,
            none``).
        n_static: number of static obstacle clusters.
        n_dynamic: number of moving agents.
        tunnel: put a tunnel over part of the route.
    """

    route_length: float | None = None
    curve_radius: float | None = None
    s_bend: bool | None = None
    obstacle_type: str | None = None
    n_static: int | None = None
    n_dynamic: int | None = None
    tunnel: bool | None = None

    def __post_init__(self) -> None:
        for name in ("n_static", "n_dynamic"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ConfigError(f"scenario.{name}={value} must not be negative")


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a visnav environment.

    Attributes:
        layout: ``straight | curve | dense | urban | suite``.
        camera: camera model (resolution, FOV, range, distortion).
        robot: robot model.
        reward: reward terms.
        action: action part (``discrete | continuous | interpolation``).
        observation_keys: which of ``rgb, depth, state`` (and the optional ``route``, ``objects``,
            ``flow``) the observation holds.
        weather: preset name (``sunny | rain | fog``) or explicit CARLA-style parameters.
        lighting: preset name (``day | night | tunnel``) or explicit parameters.
        noise: sensor noise (all off by default).
        scenario: fixes parts of the drawn scenarios.
        split: suite layout only: ``train | test``.
        suite: suite layout only: named suite (``train_test`` = the 1,000-instance suite).
    """

    layout: str = "straight"
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    observation_keys: tuple[str, ...] = OBSERVATION_KEYS
    weather: str | WeatherParameters = "sunny"
    lighting: str | LightingParameters = "day"
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    scenario: ScenarioOverrides = field(default_factory=ScenarioOverrides)
    split: str = "train"
    suite: str = "train_test"

    def __post_init__(self) -> None:
        if self.layout not in (*LAYOUT_KINDS, "suite"):
            raise ConfigError(f"layout: {self.layout!r} is not one of {[*LAYOUT_KINDS, 'suite']}")
        known = OBSERVATION_KEYS + OPTIONAL_OBSERVATION_KEYS
        for key in self.observation_keys:
            if key not in known:
                raise ConfigError(f"observation_keys: unknown key {key!r} (known: {', '.join(known)})")
        if not self.observation_keys:
            raise ConfigError("observation_keys: at least one key is needed")
        if isinstance(self.weather, str) and self.weather not in WEATHER_PRESETS:
            raise ConfigError(f"weather: {self.weather!r} is not one of {sorted(WEATHER_PRESETS)}")
        if isinstance(self.lighting, str) and self.lighting not in LIGHTING_PRESETS:
            raise ConfigError(f"lighting: {self.lighting!r} is not one of {sorted(LIGHTING_PRESETS)}")
        if self.split not in ("train", "test"):
            raise ConfigError(f"split: {self.split!r} is not 'train' or 'test'")
        require_finite(self)  # a NaN setting would reach the simulator's state (sections built in Python)

    @property
    def weather_parameters(self) -> WeatherParameters:
        return WEATHER_PRESETS[self.weather] if isinstance(self.weather, str) else self.weather

    @property
    def lighting_parameters(self) -> LightingParameters:
        return LIGHTING_PRESETS[self.lighting] if isinstance(self.lighting, str) else self.lighting


# Flat kwargs accepted by gymnasium.make and where they go in EnvConfig.
_CAMERA_KWARGS = {f.name for f in dataclasses.fields(CameraConfig)}
_SCENARIO_KWARGS = {f.name for f in dataclasses.fields(ScenarioOverrides)}
_ALIASES = {"action_mode": ("action", "mode"), "hfov": ("camera", "hfov_deg")}


_FIELDS = {f.name for f in dataclasses.fields(EnvConfig) if f.init}


def env_config_from_kwargs(layout: str, kwargs: dict[str, Any]) -> EnvConfig:
    """Build an :class:`EnvConfig` from ``gymnasium.make`` kwargs.

    Camera fields (``width``, ``height``, ``hfov_deg``, ``k1``, ...) and scenario overrides
    (``n_dynamic``, ``obstacle_type``, ...) may be given flat; ``action_mode`` sets
    ``action.mode``. Nested sections (``robot={...}``, ``reward={...}``) are accepted too.

    Raises:
        ConfigError: naming the first unknown key.
    """
    data: dict[str, Any] = {"layout": layout}
    nested: dict[str, dict[str, Any]] = {"camera": {}, "scenario": {}, "action": {}}
    for key, value in kwargs.items():
        if key in _ALIASES:
            section, name = _ALIASES[key]
            nested[section][name] = value
        elif key in _CAMERA_KWARGS:
            nested["camera"][key] = value
        elif key in _SCENARIO_KWARGS:
            nested["scenario"][key] = value
        elif key in ("weather", "lighting") and isinstance(value, (WeatherParameters, LightingParameters)):
            data[key] = value
        elif key == "noise" and isinstance(value, NoiseConfig):
            data[key] = value
        elif key == "observation_keys":
            data[key] = tuple(value)
        elif key in _FIELDS:
            data[key] = value
        else:  # a flat typo ("widht") would otherwise be reported as an unknown EnvConfig field without a hint
            raise ConfigError(unknown_key_message(key, [*_FIELDS, *_ALIASES, *_CAMERA_KWARGS, *_SCENARIO_KWARGS]))
    for section, values in nested.items():
        if values:
            base = data.get(section, {})
            if dataclasses.is_dataclass(base):
                base = dataclasses.asdict(base)
            data[section] = {**base, **values}
    return from_dict(EnvConfig, data)
