"""Shared test helpers: hand-built worlds on a straight empty road."""

from __future__ import annotations

import os
from pathlib import Path

# Two pytest workers share two cores: thread pools that spin-wait (OpenMP in torch, BLAS) would
# steal each other's core and slow both by an order of magnitude, so every pool gets one
# thread and waits passively. Set before torch/numpy/numba are imported.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# No packet may leave the machine: every DDS participant of the tests (and of the processes they start,
# which inherit this) runs on the loopback interface with multicast off and the one peer 127.0.0.1, by
# visnav's own Cyclone DDS file; a user's CYCLONEDDS_URI is overridden. Set before cyclonedds loads.
LOOPBACK_DDS = Path(__file__).resolve().parents[1] / "visnav" / "assets" / "cyclonedds-loopback.xml"
os.environ["CYCLONEDDS_URI"] = f"file://{LOOPBACK_DDS}"
os.environ.pop("ROS_DOMAIN_ID", None)

import copy  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run, so CI cannot go red on a draw that no change
# caused; `pytest --hypothesis-profile=explore` draws fresh ones (and keeps failures in the database)
# when hunting for edge cases.
settings.register_profile("ci", derandomize=True, database=None, deadline=None)  # no timed asserts on a shared machine
settings.register_profile("explore", max_examples=1000)
settings.load_profile("ci")

import visnav  # noqa: E402, F401
from visnav.envs.nav_env import VisNavEnv  # noqa: E402
from visnav.envs.scenario_source import FixedSource  # noqa: E402
from visnav.sim import world as W  # noqa: E402
from visnav.sim.scenarios import ScenarioSpec, generate  # noqa: E402


def obstacle_row(shape: int, x: float, y: float, hl: float, hw: float, yaw: float = 0.0,
                 kind: int = W.KIND_BOX, height: float = 0.5) -> np.ndarray:
    row = np.zeros(W.OBS_COLS)
    row[W.OBS_SHAPE] = shape
    row[W.OBS_X], row[W.OBS_Y], row[W.OBS_YAW] = x, y, yaw
    row[W.OBS_HL], row[W.OBS_HW] = hl, hw
    row[W.OBS_HEIGHT] = height
    row[W.OBS_KIND] = kind
    row[W.OBS_R:W.OBS_B + 1] = (0.6, 0.4, 0.2)
    row[W.OBS_COLLIDES] = 1.0
    row[W.OBS_ACTIVE] = 1.0
    return row


def straight_world(route_length: float = 30.0, obstacles: list[np.ndarray] | None = None) -> W.World:
    """A straight empty road along +x, start at the origin heading east; optional obstacles."""
    world = copy.deepcopy(generate(ScenarioSpec(layout_kind="straight", seed=0, route_length=route_length)))
    rows = obstacles or []
    world.obstacles = np.array(rows).reshape(-1, W.OBS_COLS)
    world.dynamics = np.zeros((len(rows), W.DYN_COLS))
    return world


@pytest.fixture
def make_world_env():
    """Factory: an env that always drives the given world."""
    envs = []

    def factory(world: W.World, **kwargs) -> VisNavEnv:
        env = VisNavEnv(layout="straight", source=FixedSource(world), **kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()


@pytest.fixture(scope="session")
def straight_checkpoint(tmp_path_factory):
    """A run folder of improved-reinforce trained for 512 steps on VisNav-Straight-v0 at 32×32 (shared by the
    tests that need some trained checkpoint, not a good one)."""
    from visnav.cli import main

    out = tmp_path_factory.mktemp("run") / "straight"
    assert main(["train", "--algo", "improved-reinforce", "--env", "VisNav-Straight-v0", "--steps", "512", "--out",
                 str(out), "--set", "env_kwargs.width=32", "--set", "env_kwargs.height=32", "--no-progress"]) == 0
    return out


@pytest.fixture
def short_tmp():
    """A folder with a short path, removed after the test: Ray's sockets lie ~70 characters below its temporary
    folder (at most 107 bytes), too deep under pytest's tmp_path."""
    folder = Path(tempfile.mkdtemp(prefix="vt-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)
