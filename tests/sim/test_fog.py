"""Koschmieder fog on the rendered image: t = exp(−β·ℓ) on a wall at known distances."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.conftest import obstacle_row, straight_world
from visnav.envs.nav_env import VisNavEnv
from visnav.envs.scenario_source import FixedSource
from visnav.sim import world as W
from visnav.sim.conditions import KOSCHMIEDER, LIGHTING_PRESETS, WEATHER_PRESETS, airlight

VISIBILITY = 30.0


def wall_frame(distance: float, weather) -> tuple[np.ndarray, VisNavEnv]:
    """Camera frame at the start with a dark wall across the road whose face is ``distance`` ahead."""
    wall = obstacle_row(1, distance + 0.1, 0.0, 0.1, 2.0, kind=W.KIND_BOX, height=2.0)
    wall[W.OBS_R:W.OBS_B + 1] = (0.08, 0.1, 0.12)
    world = straight_world(30.0, [wall])
    env = VisNavEnv(source=FixedSource(world, weather=weather, lighting="day"), width=64, height=64)
    obs, _ = env.reset(seed=0)
    return obs["rgb"].astype(float) / 255.0, env


@pytest.mark.parametrize("distance", [2.0, 5.0, 10.0, 15.0])
def test_fog_transmission_on_a_wall(distance):
    clear = WEATHER_PRESETS["sunny"]
    foggy = dataclasses.replace(clear, visibility=VISIBILITY)  # only the fog differs
    r_clear, env = wall_frame(distance, clear)
    r_fog, _ = wall_frame(distance, foggy)
    a = airlight(foggy, LIGHTING_PRESETS["day"])
    beta = KOSCHMIEDER / VISIBILITY
    rows, cols = [30, 31], [30, 31, 32, 33]  # just above the horizon, centre columns: the wall
    for r in rows:
        for c in cols:
            ell = distance * env.sim.norm[r, c]  # Euclidean camera-to-point distance
            expected = np.exp(-beta * ell)
            t = (r_fog[:, r, c] - a) / (r_clear[:, r, c] - a)
            # uint8 quantisation: ±0.5/255 on each of two images over a contrast of ≥ 0.3
            assert t == pytest.approx(np.full(3, expected), abs=0.015)
    # depth is the same camera distance, independent of fog
    assert env.sim.depth[0, 0, 31, 32] == round(255 * distance * env.sim.norm[31, 32] / 20.0)


def test_visibility_is_where_contrast_falls_to_five_percent():
    assert np.exp(-KOSCHMIEDER / VISIBILITY * VISIBILITY) == pytest.approx(0.05, rel=1e-3)
    assert WEATHER_PRESETS["fog"].visibility_m <= 30.0
    assert WEATHER_PRESETS["rain"].visibility_m <= 50.0


def test_night_is_dark_outside_the_headlight_cone():
    """At night, image corners (outside the cone) are far darker than the centre of the lit road."""
    world = straight_world(30.0)
    env = VisNavEnv(source=FixedSource(world, lighting="night"), width=64, height=64)
    obs, _ = env.reset(seed=0)
    lum = obs["rgb"].astype(float).mean(axis=0)
    lit = lum[34:42, 26:38].mean()  # road 1.7–6 m ahead, inside the 30° cone around the optical axis
    corners = np.concatenate([lum[:8, :8].ravel(), lum[:8, -8:].ravel(), lum[-6:, :4].ravel()]).mean()
    assert lit > 4 * corners
    day = VisNavEnv(source=FixedSource(world, lighting="day"), width=64, height=64).reset(seed=0)[0]
    assert day["rgb"].mean() > 3 * obs["rgb"].mean()
