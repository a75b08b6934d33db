"""Scenario generation: the free-space grid and the solvability test against their definition."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import cv2
import numpy as np
import pytest

from visnav.sim import scenarios as S
from visnav.sim import world as W


def _reference_free(world: W.World, robot_radius: float = 0.25, obstacle_clearance: float = 0.52,
                    cell: float = 0.1) -> np.ndarray:
    """The definition of free space: thresholded 5×5 chamfer distance transforms of the
    drivable area and of the static obstacles (the implementation erodes instead)."""
    scale = world.cell / cell
    h = max(1, int(round(world.raster.shape[0] * scale)))
    w = max(1, int(round(world.raster.shape[1] * scale)))
    drivable = cv2.LUT(cv2.resize(world.raster, (w, h), interpolation=cv2.INTER_NEAREST), S._DRIVABLE_LUT)
    kerb_dist = cv2.distanceTransform(drivable, cv2.DIST_L2, 5) * cell
    open_mask = np.ones((h, w), dtype=np.uint8)
    for o, motion in zip(world.obstacles, world.dynamics, strict=True):
        if o[W.OBS_COLLIDES] == 0 or motion[W.DYN_MODE] != W.MODE_STATIC:
            continue
        if o[W.OBS_SHAPE] == 0:
            c = S._to_px(np.array([[o[W.OBS_X], o[W.OBS_Y]]]), world.raster_origin, cell)[0, 0]
            cv2.circle(open_mask, (int(c[0]), int(c[1])), int(round(o[W.OBS_HL] / cell * 8)), 0, -1, shift=3)
        else:
            cs, sn = math.cos(o[W.OBS_YAW]), math.sin(o[W.OBS_YAW])
            corners = np.array([(o[W.OBS_X] + cs * a * o[W.OBS_HL] - sn * b * o[W.OBS_HW],
                                 o[W.OBS_Y] + sn * a * o[W.OBS_HL] + cs * b * o[W.OBS_HW])
                                for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            cv2.fillConvexPoly(open_mask, S._to_px(corners, world.raster_origin, cell), 0, shift=3)
    obstacle_dist = cv2.distanceTransform(open_mask, cv2.DIST_L2, 5) * cell
    return (kerb_dist > robot_radius + 0.5 * cell) & (obstacle_dist > obstacle_clearance + 0.5 * cell)


def _reference_solvable(world: W.World) -> bool:
    free = _reference_free(world)
    _, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=8)

    def label(x: float, y: float) -> int:
        ix, iy = int((x - world.raster_origin[0]) / 0.1), int((y - world.raster_origin[1]) / 0.1)
        return int(labels[iy, ix]) if 0 <= iy < labels.shape[0] and 0 <= ix < labels.shape[1] else 0

    a, b = label(*world.start[:2]), label(*world.goal)
    return a != 0 and a == b


def _with_blocks(world: W.World, rng: np.random.Generator, k: int) -> W.World:
    """``world`` plus ``k`` random static boxes and discs on and beside the route (some block it)."""
    rows = np.zeros((k, W.OBS_COLS))
    idx = rng.integers(0, len(world.path), size=k)
    rows[:, W.OBS_X] = world.path[idx, 0] + rng.uniform(-1.5, 1.5, k)
    rows[:, W.OBS_Y] = world.path[idx, 1] + rng.uniform(-1.5, 1.5, k)
    rows[:, W.OBS_YAW] = rng.uniform(-math.pi, math.pi, k)
    rows[:, W.OBS_SHAPE] = rng.integers(0, 2, k)
    rows[:, W.OBS_HL] = rng.uniform(0.1, 1.6, k)
    rows[:, W.OBS_HW] = rng.uniform(0.1, 1.6, k)
    rows[:, W.OBS_COLLIDES] = 1.0
    dynamics = np.zeros((k, W.DYN_COLS))  # mode 0: static
    return dataclasses.replace(world, obstacles=np.concatenate([world.obstacles, rows]),
                               dynamics=np.concatenate([world.dynamics, dynamics]))


@pytest.mark.parametrize("kind", ["straight", "curve", "dense", "urban"])
def test_free_space_and_solvability_match_the_distance_transform_definition(kind):
    rng = np.random.default_rng(7)
    verdicts = []
    for seed in range(12):
        base = S.generate(S.ScenarioSpec(layout_kind=kind, seed=seed, tunnel=kind == "straight" and seed % 2 == 1,
                                         obstacle_type="box" if kind == "dense" else "none"))
        for world in (base, _with_blocks(base, rng, 2 + seed % 5)):
            free, origin, cell = S.free_space(world)
            assert (origin, cell) == (world.raster_origin, 0.1)
            np.testing.assert_array_equal(free, _reference_free(world))
            verdict = S.is_solvable(world)
            assert verdict == _reference_solvable(world)
            verdicts.append(verdict)
    # the added blocks close some routes and leave others open: both branches were compared
    assert 0 < sum(verdicts) < len(verdicts)


def test_clearance_kernel_is_the_thresholded_chamfer_ball():
    kernel = S._clearance_kernel(0.3, 0.1)
    # the 5×5 chamfer metric (1, 1.4, 2.1969 cells): 3 straight steps reach 0.3 m exactly (not
    # beyond it, so still blocked), a diagonal pair 0.28 m, a knight's move plus one step 0.32 m
    r = kernel.shape[0] // 2
    assert kernel[r, r + 3] == 1 and kernel[r, r + 4] == 0
    assert kernel[r + 2, r + 2] == 1 and kernel[r + 3, r + 3] == 0
    assert kernel[r + 1, r + 3] == 0 and kernel[r + 1, r + 2] == 1
    assert kernel.sum() == 29


def test_generated_worlds_are_unchanged_by_the_faster_generation():
    # sha256 prefixes of raster, path, obstacles, agents and tracks as generated before the
    # rasterisation and the solvability check were made cheaper (commit fb0d7a2), and retry counts
    fingerprints = {}
    for kind in ("straight", "curve", "dense", "urban"):
        for seed in (0, 5):
            world = S.generate(S.ScenarioSpec(layout_kind=kind, seed=seed, n_dynamic=3 if seed else 0,
                                              obstacle_type="cone" if kind == "dense" else "none"))
            digest = hashlib.sha256()
            for part in (world.raster, world.path, world.obstacles, world.dynamics, *world.tracks):
                digest.update(np.ascontiguousarray(part).tobytes())
            fingerprints[f"{kind}{seed}"] = (digest.hexdigest()[:16], world.meta["attempt"])
    assert fingerprints == {
        "straight0": ("96a37b6f26bc2560", 0), "straight5": ("5aa654cc9bb2ac73", 0),
        "curve0": ("8a9967d3acfa541e", 0), "curve5": ("142e76ba618bb78f", 0),
        "dense0": ("a1f479ae709671c2", 0), "dense5": ("aa27e3bbdb4bd185", 0),
        "urban0": ("dd8c5aec8a67faf6", 0), "urban5": ("07e6fc38a26e0bca", 0),
    }
