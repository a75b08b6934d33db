"""The scenario suite: mix, OOD split, manifest, named suites, SuiteSource."""

from __future__ import annotations

import collections
import warnings

import gymnasium as gym
import numpy as np
import pytest

import visnav  # noqa: F401  (registers the env IDs)
from visnav.config import ConfigError
from visnav.envs.preview import render_instance_png
from visnav.envs.suite_source import SuiteSource, suite_env_kwargs
from visnav.sim import suite as S
from visnav.sim import world as W
from visnav.sim.scenarios import generate


@pytest.fixture(scope="module")
def main_suite() -> list[S.SuiteInstance]:
    return S.load_suite("train_test")


def test_mix_proportions_are_exact(main_suite):
    assert len(main_suite) == 1000
    kinds = collections.Counter(s.layout_kind for s in main_suite)
    assert kinds == {"straight": 300, "curve": 400, "dense": 300}
    # the 30/40/30 mix holds in each split too
    per_split = collections.Counter((s.split, s.layout_kind) for s in main_suite)
    assert per_split == {("train", "straight"): 240, ("train", "curve"): 320, ("train", "dense"): 240,
                         ("test", "straight"): 60, ("test", "curve"): 80, ("test", "dense"): 60}


def test_split_is_800_200(main_suite):
    assert collections.Counter(s.split for s in main_suite) == {"train": 800, "test": 200}
    assert len(S.get_suite("sim", "train")) == 800
    assert len(S.get_suite("train_test", "test")) == 200
    assert len(S.get_suite("sim", "all")) == 1000


@pytest.mark.parametrize("name", S.SUITE_NAMES)
def test_no_test_combination_in_train(name):
    instances = S.load_suite(name)
    train = {s.combination for s in instances if s.split == "train"}
    test = {s.combination for s in instances if s.split == "test"}
    assert test and train
    assert not train & test
    # finer label too: layout determines layout_kind, so it cannot leak either
    train_fine = {(s.layout, s.obstacle_type, s.lighting) for s in instances if s.split == "train"}
    assert not train_fine & {(s.layout, s.obstacle_type, s.lighting) for s in instances if s.split == "test"}
    # the test combinations are exactly the documented held-out ones
    assert test <= S.HELD_OUT
    assert not train & S.HELD_OUT


def test_main_test_split_uses_every_held_out_combination(main_suite):
    test = {s.combination for s in main_suite if s.split == "test"}
    assert test == {c for c in S.HELD_OUT if c[0] != "urban"}
    # every obstacle type and lighting of a held-out combination is still seen in training
    train = [s for s in main_suite if s.split == "train"]
    for kind, obstacle_type, lighting in test:
        assert any(s.layout_kind == kind and s.obstacle_type == obstacle_type for s in train)
        assert any(s.layout_kind == kind and s.lighting == lighting for s in train)


def test_parameter_ranges_and_balance(main_suite):
    assert {s.lighting for s in main_suite} == {"day", "night", "tunnel"}
    assert {s.weather for s in main_suite} == {"sunny", "rain", "fog"}
    assert {s.n_dynamic for s in main_suite} == set(range(6))
    per_combo = collections.defaultdict(collections.Counter)
    for s in main_suite:
        per_combo[s.combination][s.weather] += 1
        per_combo[s.combination + ("n_dynamic",)][s.n_dynamic] += 1
    for counts in per_combo.values():  # weather and n_dynamic balanced within every combination
        assert max(counts.values()) - min(counts.values()) <= 1
        assert len(counts) in (3, 6)
    curves = [s for s in main_suite if s.layout_kind == "curve"]
    radii = [s.curve_radius for s in curves]
    assert min(radii) >= 2.0 and max(radii) <= 10.0 and max(radii) - min(radii) > 7.0
    assert 0.25 < np.mean([s.s_bend for s in curves]) < 0.45
    assert all(s.layout.startswith("s_bend_r" if s.s_bend else "curve_r") for s in curves)
    assert all(s.curve_radius is None and not s.s_bend for s in main_suite if s.layout_kind != "curve")
    dense = [s for s in main_suite if s.layout_kind == "dense"]
    assert {s.obstacle_type for s in dense} == {"box", "cone", "barrier", "wall", "parked_vehicle", "mixed"}
    assert all(s.tunnel == (s.lighting == "tunnel") for s in main_suite)
    assert all(20.0 <= s.route_length <= 60.0 for s in main_suite)


def test_seeds_unique_over_distinct_worlds():
    worlds = [s for name in ("sim", "extreme", "urban") for s in S.load_suite(name)]
    seeds = [s.seed for s in worlds]
    assert len(set(seeds)) == len(seeds)
    ids = [s.id for name in S.SUITE_NAMES for s in S.load_suite(name)]
    assert len(set(ids)) == len(ids)


def test_manifest_round_trips_and_matches_the_generator():
    m = S.manifest()
    assert m.version == S.MANIFEST_VERSION == "visnav-suite/1"
    text = S.dump_manifest(m)
    assert S.load_manifest(text) == m
    assert S.manifest_path().read_text(encoding="utf-8") == text  # committed file is canonical
    assert S.build_manifest() == m  # and the deterministic generator reproduces it
    assert len(text.encode()) < 300_000
    with pytest.raises(ValueError, match="version"):
        S.load_manifest(text.replace("visnav-suite/1", "visnav-suite/0", 1))


def test_every_instance_is_solvable():
    for name in ("sim", "extreme", "urban"):
        for s in S.load_suite(name):
            world = generate(s.to_spec())  # raises UnsolvableScenario otherwise
            assert abs(world.route_length - s.route_length) < 0.2
            assert bool(world.tunnels) == s.tunnel


def test_named_suites():
    assert S.SUITE_NAMES == ("sim", "extreme", "robustness", "urban")
    for name in S.SUITE_NAMES:
        groups = {g.name for g in S.suite_groups(name)}
        for split in ("train", "test"):
            got = S.get_suite(name, split)
            assert got and {s.group for s in got} == groups
            assert all(s.suite == name and s.split == split for s in got)
    extreme = S.load_suite("extreme")
    by_group = collections.defaultdict(list)
    for s in extreme:
        by_group[s.group].append(s)
    assert {s.weather for s in by_group["heavy_rain"]} == {"rain"}
    assert {s.weather for s in by_group["thick_fog"]} == {"fog"}
    assert {s.layout_kind for s in by_group["dense_static"]} == {"dense"}
    assert all(s.env_kwargs == {"noise": S.EXTREME_NOISE} for s in extreme)
    for s in by_group["dynamic_lane_change"]:
        d = generate(s.to_spec()).dynamics
        assert np.any((d[:, W.DYN_MODE] == W.MODE_VEHICLE) & (d[:, W.DYN_CHANGE_DUR] > 0))
    assert {s.layout_kind for s in S.load_suite("urban")} == {"urban"}
    assert {s.lighting for s in S.load_suite("urban")} == {"day", "night"}


def test_robustness_groups():
    rob = S.load_suite("robustness")
    sim = {s.id: s for s in S.load_suite("sim")}
    groups = collections.defaultdict(list)
    for s in rob:
        base = sim[s.base_id]
        assert s.split == base.split and s.to_spec() == base.to_spec()
        groups[s.group].append(s)
    lo_hi = {"speed_0.5-2": (0.5, 2.0), "speed_2-4": (2.0, 4.0)}
    for g, (lo, hi) in lo_hi.items():
        v = [s.env_kwargs["robot"]["v_ref"] for s in groups[g]]
        assert lo <= min(v) and max(v) <= hi and max(v) - min(v) > 0.5 * (hi - lo)
    assert all(s.layout_kind == "straight" for s in groups["motion_straight"])
    assert all(s.layout_kind == "curve" and s.s_bend for s in groups["motion_turning"])
    assert all(s.n_dynamic >= 3 for s in groups["motion_start_stop"])
    assert all(s.env_kwargs == {"noise": {"rgb_snr_db": 20.0}} for s in groups["gaussian_snr20"])
    assert all(s.env_kwargs == {"noise": {"salt_pepper_density": 0.03}} for s in groups["salt_pepper_0.03"])
    assert len(S.get_suite("robustness/gaussian_snr30", "test")) == 40


def test_rows_are_fast_and_complete():
    import time

    t = time.perf_counter()
    rows = S.suite_rows()
    assert time.perf_counter() - t < 2.0
    assert len(rows) == 1000
    for key in ("id", "split", "layout_kind", "layout", "obstacle_type", "lighting", "weather", "n_dynamic", "seed",
                "route_length"):
        assert key in rows[0]


def test_unknown_names_raise():
    with pytest.raises(KeyError):
        S.get_suite("nope", "test")
    with pytest.raises(KeyError):
        S.get_suite("robustness/nope", "test")
    with pytest.raises(ValueError):
        S.get_suite("sim", "val")
    with pytest.raises(ConfigError):
        gym.make("VisNav-Suite-v0", suite="nope")


def test_suite_source_draw_and_iteration():
    env = gym.make("VisNav-Suite-v0", split="test")
    src = env.unwrapped.source
    assert isinstance(src, SuiteSource) and len(src) == 200
    test_ids = {s.id for s in S.get_suite("sim", "test")}
    rng = np.random.default_rng(0)
    drawn = [src.draw(rng).instance_id for _ in range(30)]
    assert set(drawn) <= test_ids and len(set(drawn)) > 20
    inst = src.instance(3)
    si = src.instances[3]
    assert inst.instance_id == si.id and inst.spec == si.to_spec()
    assert inst.weather == si.conditions()[0] and inst.lighting == si.conditions()[1]
    obs, info = env.reset(seed=5)
    assert info["scenario"]["id"] in test_ids
    env.close()


def test_suite_env_passes_check_env_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("VisNav-Suite-v0", split="test")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_single_instance_and_group_selection():
    kwargs = suite_env_kwargs("rob-0000")
    env = gym.make("VisNav-Suite-v0", **kwargs)
    obs, info = env.reset(seed=0)
    assert info["scenario"]["id"] == "rob-0000"
    env.close()
    env = gym.make("VisNav-Suite-v0", suite="extreme/thick_fog", split="train", noise=S.EXTREME_NOISE)
    assert len(env.unwrapped.source) == 80
    env.close()


def test_render_instance_png(tmp_path):
    import cv2

    path = render_instance_png("sim-0950", tmp_path / "x.png", width=64, height=64)
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 512 and img.shape[1] == 512 + 512
