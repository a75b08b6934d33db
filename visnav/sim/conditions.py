"""Lighting and weather as the numbers the renderer needs (the ``cond`` vector), plus palettes.

Parameter names follow CARLA's ``WeatherParameters`` where they apply, so a preset maps
one-to-one to a CARLA backend. Fog follows the Koschmieder model on the camera-to-point
distance ℓ: ``I = R·t + A·(1 − t)``, ``t = exp(−β·ℓ)``, ``β = 2.996 / visibility``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from visnav.config import ConfigError
from visnav.sim import kernels as K
from visnav.sim import world as W

Weather = Literal["sunny", "rain", "fog"]
Lighting = Literal["day", "night", "tunnel"]

KOSCHMIEDER = 2.996  # −ln(0.05): contrast threshold of 5 %


@dataclass(frozen=True)
class WeatherParameters:
    """Weather in CARLA's vocabulary (subset that the embedded renderer models).

    Attributes:
        cloudiness: 0–100; clouds soften direct sun light.
        precipitation: 0–100; rain intensity (streaks, darkening, depth dropout).
        precipitation_deposits: 0–100; puddles on the road (raises reflectance).
        wetness: 0–100; wet-road darkening and sky reflection.
        fog_density: 0–100; with ``fog_distance`` sets the visibility if ``visibility`` is unset.
        fog_distance: metres where fog starts in CARLA; here it scales the visibility.
        fog_falloff: CARLA's fog height falloff; kept for a one-to-one mapping (unused: the
            embedded world has no vertical fog gradient).
        sun_altitude_angle: degrees; negative is night.
        sun_azimuth_angle: degrees, counter-clockwise from +x.
        visibility: meteorological visibility in metres (Koschmieder); ``None`` derives it
            from ``fog_density`` (no fog when 0).
    """

    cloudiness: float = 10.0
    precipitation: float = 0.0
    precipitation_deposits: float = 0.0
    wetness: float = 0.0
    fog_density: float = 0.0
    fog_distance: float = 0.0
    fog_falloff: float = 0.2
    sun_altitude_angle: float = 55.0
    sun_azimuth_angle: float = 40.0
    visibility: float | None = None

    def __post_init__(self) -> None:
        for name in ("cloudiness", "precipitation", "precipitation_deposits", "wetness", "fog_density"):
            v = getattr(self, name)
            if not 0.0 <= v <= 100.0:
                raise ConfigError(f"{name}={v} outside 0..100")
        if not -90.0 <= self.sun_altitude_angle <= 90.0:
            raise ConfigError(f"sun_altitude_angle={self.sun_altitude_angle} outside -90..90")
        if self.visibility is not None and self.visibility <= 0:
            raise ConfigError(f"visibility={self.visibility} must be positive")

    @property
    def visibility_m(self) -> float:
        """Visibility in metres (``inf`` without fog)."""
        if self.visibility is not None:
            return self.visibility
        if self.fog_density <= 0.0:
            return math.inf
        # density 100 → 20 m, 50 → 40 m, 10 → 200 m; fog_distance pushes it out
        return 2000.0 / self.fog_density + self.fog_distance

    @property
    def fog_beta(self) -> float:
        v = self.visibility_m
        return 0.0 if math.isinf(v) else KOSCHMIEDER / v


WEATHER_PRESETS: dict[str, WeatherParameters] = {
    "sunny": WeatherParameters(),
    # the paper's heavy rain: CARLA precipitation 100, visibility ≤ 50 m
    "rain": WeatherParameters(cloudiness=90.0, precipitation=100.0, precipitation_deposits=60.0, wetness=90.0,
                              sun_altitude_angle=35.0, visibility=50.0),
    # the paper's thick fog: visibility ≤ 30 m
    "fog": WeatherParameters(cloudiness=70.0, fog_density=80.0, fog_distance=0.0, wetness=20.0,
                             sun_altitude_angle=40.0, visibility=30.0),
}


@dataclass(frozen=True)
class LightingParameters:
    """Light levels.

    Attributes:
        ambient: sky (diffuse) light level, 0–1.
        sun: direct sun strength at full altitude, 0–1.
        tunnel_light: light level under a tunnel roof (artificial lamps), 0–1.
        headlight: robot headlight strength (0 = off).
        headlight_half_angle_deg: half-angle of the headlight cone.
        headlight_range: distance at which the headlight falls to half, metres.
        exposure: camera exposure gain (fixed: the camera does not adapt, so tunnel entry and
            exit are sudden brightness changes).
    """

    ambient: float = 0.55
    sun: float = 0.55
    tunnel_light: float = 0.22
    headlight: float = 0.0
    headlight_half_angle_deg: float = 30.0
    headlight_range: float = 6.0
    exposure: float = 1.0


LIGHTING_PRESETS: dict[str, LightingParameters] = {
    "day": LightingParameters(),
    "night": LightingParameters(ambient=0.05, sun=0.0, tunnel_light=0.18, headlight=1.1),
    "tunnel": LightingParameters(ambient=0.6, sun=0.6, tunnel_light=0.12),
}

SKY_DAY_HORIZON = np.array([0.78, 0.85, 0.93])
SKY_DAY_ZENITH = np.array([0.35, 0.55, 0.85])
SKY_NIGHT_HORIZON = np.array([0.06, 0.07, 0.1])
SKY_NIGHT_ZENITH = np.array([0.01, 0.01, 0.03])

# Ground material albedo (rows: W.MAT_*).
PALETTE = np.array([
    [0.30, 0.52, 0.22],  # grass
    [0.32, 0.32, 0.34],  # asphalt
    [0.92, 0.82, 0.25],  # centre line (dashed, yellow)
    [0.95, 0.95, 0.95],  # edge line
    [0.75, 0.75, 0.72],  # kerb
    [0.62, 0.58, 0.54],  # sidewalk
    [0.98, 0.98, 0.98],  # goal chequer A
    [0.08, 0.08, 0.08],  # goal chequer B
    [0.93, 0.93, 0.93],  # crosswalk
    [0.9, 0.9, 0.9],  # parking line
    [0.2, 0.7, 0.95],  # start line
])
assert PALETTE.shape[0] == W.N_MATERIALS


def condition_vector(weather: WeatherParameters, lighting: LightingParameters) -> np.ndarray:
    """The renderer's ``cond`` vector for one instance."""
    cond = np.zeros(K.COND_COLS)
    alt = math.radians(max(weather.sun_altitude_angle, 0.0))
    az = math.radians(weather.sun_azimuth_angle)
    cloud = weather.cloudiness / 100.0
    rain = weather.precipitation / 100.0
    sun = lighting.sun * (1.0 - 0.8 * cloud)
    darkening = 1.0 - 0.35 * rain  # heavy rain darkens the scene
    cond[K.C_AMBIENT] = lighting.ambient * darkening * (1.0 + 0.2 * cloud)
    cond[K.C_SUN] = sun * darkening
    cond[K.C_SUN_X] = math.cos(az)
    cond[K.C_SUN_Y] = math.sin(az)
    cond[K.C_SUN_Z] = math.sin(alt)
    cond[K.C_FOG_BETA] = weather.fog_beta
    air = airlight(weather, lighting)
    cond[K.C_AIR_R], cond[K.C_AIR_G], cond[K.C_AIR_B] = air
    cond[K.C_TUNNEL_LIGHT] = lighting.tunnel_light
    cond[K.C_HEADLIGHT] = lighting.headlight
    cond[K.C_HEAD_COS] = math.cos(math.radians(lighting.headlight_half_angle_deg))
    cond[K.C_HEAD_RANGE] = lighting.headlight_range
    cond[K.C_WETNESS] = max(weather.wetness, weather.precipitation_deposits) / 100.0
    cond[K.C_EXPOSURE] = lighting.exposure
    return cond


def airlight(weather: WeatherParameters, lighting: LightingParameters) -> np.ndarray:
    """Colour of the fog/haze veil: bright grey by day, dark at night."""
    level = min(1.0, lighting.ambient + lighting.sun * 0.5)
    return np.array([0.78, 0.8, 0.82]) * level * (1.0 - 0.3 * weather.precipitation / 100.0)


def sky_rows(height: int, weather: WeatherParameters, lighting: LightingParameters) -> np.ndarray:
    """(H, 3) sky colour per image row (gradient from zenith to horizon, fog-veiled)."""
    night = lighting.ambient < 0.2
    hor = SKY_NIGHT_HORIZON if night else SKY_DAY_HORIZON
    zen = SKY_NIGHT_ZENITH if night else SKY_DAY_ZENITH
    cloud = weather.cloudiness / 100.0
    grey = np.array([0.7, 0.72, 0.74]) * (0.1 if night else 1.0)
    hor = hor * (1 - cloud) + grey * cloud
    zen = zen * (1 - cloud) + grey * 0.85 * cloud
    rain = weather.precipitation / 100.0
    a = np.clip(np.arange(height) / max(height / 2 - 1, 1), 0, 1)[:, None]
    rows = zen[None] * (1 - a) + hor[None] * a
    rows *= 1.0 - 0.4 * rain
    if weather.fog_beta > 0:
        rows = rows * 0.0 + airlight(weather, lighting)[None]
    return rows
