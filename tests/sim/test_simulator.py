"""BatchSimulator and WorldBatch state across resets: cached condition tables, reloaded tracks."""

from __future__ import annotations

import numpy as np

from visnav.envs.reward import RewardConfig
from visnav.sim import simulator as SIM
from visnav.sim import world as W
from visnav.sim.camera import CameraConfig
from visnav.sim.conditions import LIGHTING_PRESETS, WEATHER_PRESETS
from visnav.sim.robot import RobotConfig
from visnav.sim.scenarios import ScenarioSpec, generate


def _sim(n: int = 2) -> SIM.BatchSimulator:
    return SIM.BatchSimulator(n, CameraConfig(width=32, height=24), RobotConfig(), RewardConfig().vector())


def _tables(sim: SIM.BatchSimulator, i: int) -> list[np.ndarray]:
    return [sim.cond[i].copy(), sim.floor_fog[i].copy(), sim.floor_head[i].copy(), sim.sky[i].copy()]


def test_cached_condition_tables_equal_freshly_computed_ones():
    pairs = [(WEATHER_PRESETS[w], LIGHTING_PRESETS[li]) for w in ("fog", "sunny", "rain") for li in ("night", "day")]
    fresh = []
    for weather, lighting in pairs:
        sim = _sim(1)
        sim.set_conditions(0, weather, lighting)
        fresh.append(_tables(sim, 0))
    sim = _sim()
    # every pair twice, alternating slots, so the second round is served from the cache
    for round_ in range(2):
        for k, (weather, lighting) in enumerate(pairs):
            i = (k + round_) % 2
            sim.set_conditions(i, weather, lighting)
            for got, want in zip(_tables(sim, i), fresh[k], strict=True):
                np.testing.assert_array_equal(got, want)
            sim.floor_fog[i] *= 0.5  # a slot's tables are its own copy: the cache stays intact
    assert fresh[0][1].min() < 0.5 < fresh[2][1].min()  # fog attenuates the floor, a sunny day does not
    assert len(sim._condition_tables) == len(pairs)


def test_condition_cache_is_bounded():
    sim = _sim(1)
    base = WEATHER_PRESETS["fog"]
    for k in range(SIM.CONDITION_CACHE + 5):
        sim.set_conditions(0, type(base)(**{**base.__dict__, "fog_density": 10.0 + k}), LIGHTING_PRESETS["day"])
    assert len(sim._condition_tables) == SIM.CONDITION_CACHE


def test_reloading_a_slot_leaves_no_stale_track_points():
    busy = generate(ScenarioSpec(layout_kind="urban", seed=1, n_dynamic=6))
    quiet = generate(ScenarioSpec(layout_kind="straight", seed=2, n_dynamic=1))
    assert len(busy.tracks) > len(quiet.tracks) >= 1
    batch = W.WorldBatch(1)
    batch.load(0, busy)
    batch.load(0, quiet)
    fresh = W.WorldBatch(1)
    fresh.load(0, quiet)
    np.testing.assert_array_equal(batch.tracks, fresh.tracks)
    np.testing.assert_array_equal(batch.track_n, fresh.track_n)
    assert batch.track_n[0, : len(quiet.tracks)].tolist() == [len(t) for t in quiet.tracks]
