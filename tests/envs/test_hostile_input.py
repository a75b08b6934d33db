"""Hostile input (issue #28): malformed or non-finite actions and config values get a clear error at
the env's boundary and never reach the simulator's state; the world cache stays within its byte bound."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import visnav  # noqa: F401  (registers the env IDs)
from visnav.config import ConfigError
from visnav.envs.config import EnvConfig
from visnav.envs.registration import ENV_IDS
from visnav.envs.reward import RewardConfig
from visnav.envs.scenario_source import WORLD_CACHE, WORLD_CACHE_BYTES, _WorldCache
from visnav.sim.robot import RobotConfig
from visnav.sim.scenarios import ScenarioSpec
from visnav.sim.suite import select_instances
from visnav.sim.topdown import top_down

SMALL = {"width": 32, "height": 32}
NAN, INF = float("nan"), float("inf")
HYPOTHESIS = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def make(env_id: str = "VisNav-Dense-v0", mode: str = "discrete", **kwargs):
    env = gym.make(env_id, action_mode=mode, **SMALL, **kwargs)
    env.reset(seed=0)
    return env


def make_vec(n: int = 3, mode: str = "discrete", env_id: str = "VisNav-Dense-v0"):
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", action_mode=mode, **SMALL)
    env.reset(seed=0)
    return env


def assert_finite_state(env) -> None:
    sim = env.unwrapped.sim
    for name in ("robot", "quant", "terms"):
        assert np.isfinite(getattr(sim, name)).all(), f"non-finite simulator {name}"


def assert_refused(env, action, space) -> None:
    """The step raises a TypeError/ValueError naming the space, and the simulator's state is unchanged."""
    sim = env.unwrapped.sim
    before = sim.robot.copy()
    with pytest.raises((TypeError, ValueError)) as err:
        env.step(action)
    assert str(space) in str(err.value), err.value
    np.testing.assert_array_equal(sim.robot, before)
    assert_finite_state(env)


# --------------------------------------------------------------------------------------------
# NaN and malformed actions: the cases
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("mode", "action"), [
    ("continuous", [0.0, NAN]),  # was: a NaN pose, reported as a collision with reward -51
    ("continuous", [NAN, 0.5]),  # was: drove straight
    ("continuous", np.array([0.0, INF], dtype=np.float32)),
    ("continuous", [0.0, 0.5, 1.0]),  # wrong length: was a NumPy reshape error
    ("continuous", None),
    ("interpolation", np.full(6, NAN)),
    ("interpolation", np.zeros(5)),
    ("discrete", 2.5),  # was: accepted as 2
    ("discrete", "1"),  # was: accepted as 1
    ("discrete", np.array([1, 2])),  # was: an IndexError-like NumPy failure
    ("discrete", None),
    ("discrete", True),
    ("discrete", 6),
])
def test_a_bad_action_is_refused_at_the_boundary_naming_the_action_and_the_space(mode, action):
    env = make(mode=mode)
    assert_refused(env, action, env.action_space)
    # the env is still usable afterwards
    _, reward, *_ = env.step(env.action_space.sample())
    assert math.isfinite(reward)
    assert_finite_state(env)


def test_a_bad_discrete_action_error_shows_the_action():
    env = make()
    with pytest.raises(TypeError, match=r"action 2\.5 for Discrete\(6\)"):
        env.step(2.5)


@pytest.mark.parametrize(("mode", "actions"), [
    ("discrete", np.array([1, 2])),  # 2 actions for 3 instances
    ("discrete", np.array([[1], [2], [3]])),
    ("discrete", np.array([1.0, 2.0, 3.0])),
    ("discrete", np.array([0, 1, 9])),
    ("continuous", np.zeros(3)),
    ("continuous", np.zeros((3, 6))),
    ("continuous", np.array([[0.0, 0.0], [0.0, NAN], [0.0, 0.0]])),
    ("interpolation", np.full((3, 6), -INF)),
    ("continuous", np.array([["a", "b"]] * 3)),
])
def test_the_vector_env_refuses_bad_batches(mode, actions):
    env = make_vec(mode=mode)
    assert_refused(env, actions, env.single_action_space)
    env.step(env.action_space.sample())
    assert_finite_state(env)


def test_the_vector_env_names_the_instance_with_the_non_finite_action():
    env = make_vec(mode="continuous")
    with pytest.raises(ValueError, match=r"action \[0\.0, nan\] of instance 1"):
        env.step(np.array([[0.0, 0.0], [0.0, NAN], [0.0, 0.0]]))


def test_integer_box_actions_and_numpy_integer_discrete_actions_still_step():
    for mode, action in (("continuous", [0, 1]), ("discrete", np.int8(3)), ("discrete", np.uint64(0))):
        env = make(mode=mode)
        _, reward, *_ = env.step(action)
        assert math.isfinite(reward)


# --------------------------------------------------------------------------------------------
# Non-finite and out-of-range config values
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"robot": {"v_max": NAN}}, "robot.v_max"),  # was accepted
    ({"robot": {"v_ref": INF}}, "robot.v_ref"),
    ({"robot": {"track_width": 1e-12}}, "robot.track_width"),  # an infinite yaw rate
    ({"robot": {"physics_hz": 1e12}}, "robot.physics_hz"),  # a step that never ends
    ({"robot": {"battery_drain_idle": -1.0}}, "robot.battery_drain_idle"),
    ({"action": {"max_speed": NAN}}, "action.max_speed"),
    ({"action": {"interpolation_temperature": -1.0}}, "action.interpolation_temperature"),
    ({"reward": {"goal": INF}}, "reward.goal"),
    ({"hfov_deg": NAN}, "camera.hfov_deg"),
    ({"k1": INF}, "camera.k1"),
    ({"n_static": -2}, "scenario.n_static"),
])
def test_a_non_finite_or_out_of_range_config_value_is_a_config_error_naming_the_key(kwargs, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        gym.make("VisNav-Dense-v0", **SMALL, **kwargs)


def test_config_sections_built_in_python_are_checked_too():
    with pytest.raises(ConfigError, match=r"robot\.v_max"):
        EnvConfig(robot=RobotConfig(v_max=NAN))
    with pytest.raises(ConfigError, match=r"reward\.collision"):
        EnvConfig(reward=RewardConfig(collision=NAN))


# --------------------------------------------------------------------------------------------
# Property: random actions and random config values at every env ID
# --------------------------------------------------------------------------------------------

_DTYPES = st.one_of(hnp.boolean_dtypes(), hnp.integer_dtypes(), hnp.unsigned_integer_dtypes(),
                    hnp.floating_dtypes(), hnp.complex_number_dtypes(), hnp.unicode_string_dtypes(max_len=2))
_ANY_ARRAY = hnp.arrays(_DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, max_side=7))
_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.floats(), st.text(max_size=2))


def _actions_for(space: gym.Space, batch: tuple[int, ...]) -> st.SearchStrategy:
    """Mostly well-shaped actions (NaN and inf included, so many reach the step), some anything."""
    shape = (*batch, *space.shape)
    if isinstance(space, gym.spaces.Discrete):
        good = hnp.arrays(hnp.integer_dtypes(), shape, elements=st.integers(-2, 8))
    else:
        good = hnp.arrays(st.sampled_from([np.float16, np.float32, np.float64]), shape,
                          elements=st.floats(-3.0, 3.0) | st.sampled_from([NAN, INF, -INF]))
    return st.one_of(good, good, _ANY_ARRAY, _SCALARS)


def _step_or_refuse(env, action, space) -> bool:
    """One step: a clean refusal (and an unchanged state) or a finite step. Returns whether it stepped."""
    sim = env.unwrapped.sim
    before = sim.robot.copy()
    try:
        obs, reward, terminated, truncated, info = env.step(action)
    except (TypeError, ValueError) as e:
        assert str(space) in str(e), f"an unclear error for {action!r}: {e!r}"
        np.testing.assert_array_equal(sim.robot, before)
        return False
    assert np.all(np.isfinite(reward))
    assert_finite_state(env)
    assert np.isfinite(obs["state"]).all()
    if isinstance(info, dict) and "pose" in info:
        assert all(math.isfinite(v) for v in info["pose"])
        assert all(math.isfinite(info[k]) for k in ("cte", "speed", "clearance", "battery"))
    if np.any(terminated) or np.any(truncated):
        if not np.ndim(terminated):
            env.reset()
    return True


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
@pytest.mark.parametrize("mode", ["discrete", "continuous", "interpolation"])
def test_random_actions_give_a_clean_error_or_a_finite_step(env_id, mode):
    env = make(env_id, mode)
    stepped = []

    @HYPOTHESIS
    @given(_actions_for(env.action_space, (1,)).map(lambda a: a[0] if isinstance(a, np.ndarray) and a.ndim else a))
    def throw(action):
        stepped.append(_step_or_refuse(env, action, env.action_space))

    throw()
    assert any(stepped) and not all(stepped)  # the draws reach both outcomes


@pytest.mark.parametrize("mode", ["discrete", "continuous", "interpolation"])
def test_random_batches_give_the_vector_env_a_clean_error_or_a_finite_step(mode):
    env = make_vec(3, mode)
    stepped = []

    @HYPOTHESIS
    @given(_actions_for(env.single_action_space, (3,)))
    def throw(actions):
        stepped.append(_step_or_refuse(env, actions, env.single_action_space))

    throw()
    assert any(stepped) and not all(stepped)


_HOSTILE_FLOATS = st.one_of(st.floats(), st.sampled_from([NAN, INF, -INF, 0.0, -1.0, 1e300]), st.floats(0.01, 5.0))
_CONFIG_KEYS = {
    "robot": ["radius", "track_width", "v_ref", "v_max", "wheel_tau", "max_accel", "physics_hz", "decision_hz",
              "battery_initial", "battery_drain_idle", "battery_drain_per_mps", "goal_radius", "proximity_time"],
    "action": ["max_speed", "interpolation_temperature", "interpolation_smoothing"],
    "reward": ["goal", "collision", "path_bonus", "speed_low", "gamma"],
    "flat": ["hfov_deg", "mount_height", "depth_range", "k1", "k2", "route_length", "curve_radius"],
}
_CONFIGS = st.lists(
    st.tuples(st.sampled_from([(s, k) for s, keys in _CONFIG_KEYS.items() for k in keys]), _HOSTILE_FLOATS),
    min_size=1, max_size=3,
)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_random_config_values_give_a_config_error_or_finite_steps(env_id):
    outcomes = []

    @HYPOTHESIS
    @given(_CONFIGS, st.sampled_from(["discrete", "continuous", "interpolation"]))
    def build(pairs, mode):
        kwargs: dict = {}
        for (section, key), value in pairs:
            if section == "flat":
                kwargs[key] = value
            else:
                kwargs.setdefault(section, {})[key] = value
        try:
            env = gym.make(env_id, action_mode=mode, **SMALL, **kwargs)
            env.reset(seed=1)
        except ConfigError as e:  # one line naming the key
            assert "\n" not in str(e) and any(key in str(e) for (_, key), _ in pairs), e
            outcomes.append(False)
            return
        for _ in range(3):
            _step_or_refuse(env, env.action_space.sample(), env.action_space)
        outcomes.append(True)

    build()
    assert any(outcomes) and not all(outcomes)


# --------------------------------------------------------------------------------------------
# Memory: the world cache is bounded in bytes
# --------------------------------------------------------------------------------------------


def _held(cache: _WorldCache) -> int:
    return sum(w.nbytes for w in cache._items.values())


def test_the_world_cache_stays_under_its_byte_bound_through_many_procedural_resets(monkeypatch):
    bound = 6 * 2**20  # about 4 urban worlds
    monkeypatch.setattr(WORLD_CACHE, "max_bytes", bound)
    WORLD_CACHE.clear()
    env = gym.make("VisNav-Urban-v0", **SMALL)
    for seed in range(40):  # every reset draws a new procedural world
        env.reset(seed=seed)
        env.step(0)
        assert WORLD_CACHE.nbytes <= bound
    assert WORLD_CACHE.nbytes == _held(WORLD_CACHE) > 0
    assert 1 <= len(WORLD_CACHE) < 10
    WORLD_CACHE.clear()


def test_the_world_cache_counts_a_rendered_map_on_the_next_hit():
    cache = _WorldCache(max_bytes=2**30)
    spec = ScenarioSpec(layout_kind="straight", seed=3)
    world = cache.get(spec)
    stored = cache.nbytes
    top_down(world, world.obstacles)  # caches the ground image in world.meta
    assert cache.get(spec) is world
    assert cache.nbytes == world.nbytes == _held(cache) == stored + 3 * world.raster.nbytes


def test_the_default_bound_holds_the_main_suite_test_split():
    cache = _WorldCache()
    assert cache.max_bytes == WORLD_CACHE_BYTES
    specs = [si.to_spec() for si in select_instances("sim", "test")]
    first = [cache.get(s) for s in specs]
    assert all(cache.get(s) is w for s, w in zip(specs, first, strict=True))  # the second pass only hits
    assert cache.nbytes == _held(cache) <= WORLD_CACHE_BYTES
