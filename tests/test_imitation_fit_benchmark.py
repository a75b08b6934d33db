"""The label-noise figures of benchmarks/imitation_fit.py (``noise``), on synthetic target sequences."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

_SPEC = importlib.util.spec_from_file_location(
    "imitation_fit", Path(__file__).parents[1] / "benchmarks" / "imitation_fit.py")
imitation_fit = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(imitation_fit)


def test_steady_targets_have_no_noise_and_flipping_ones_the_most():
    steady = np.tile(np.array([0.95, 0.01, 0.01, 0.01, 0.01, 0.01]), (20, 3, 1))
    row = imitation_fit._noise_row(steady, np.zeros((20, 3), dtype=bool))
    assert row["kl_next"] < 1e-9 and row["tv_next"] < 1e-9 and row["argmax_kept"] == 1.0
    assert abs(row["sure_mass_after_5"] - 0.95) < 1e-9

    a, b = np.array([0.95, 0.01, 0.01, 0.01, 0.01, 0.01]), np.array([0.01, 0.95, 0.01, 0.01, 0.01, 0.01])
    flipping = np.stack([np.tile(a if t % 2 == 0 else b, (3, 1)) for t in range(20)])
    row = imitation_fit._noise_row(flipping, np.zeros((20, 3), dtype=bool))
    assert row["argmax_kept"] == 0.0 and abs(row["tv_next"] - 0.94) < 1e-9
    assert abs(row["sure_mass_after_1"] - 0.01) < 1e-9 and abs(row["sure_mass_after_2"] - 0.95) < 1e-9
    # each target against the mean of its neighbours (which are the same other one-hot-ish target)
    assert abs(row["kl_to_neighbours"] - row["kl_next"]) < 1e-9 and row["kl_next"] > 2.0


def test_pairs_across_an_episode_end_are_left_out():
    a, b = np.array([0.95, 0.01, 0.01, 0.01, 0.01, 0.01]), np.array([0.01, 0.95, 0.01, 0.01, 0.01, 0.01])
    # one instance: episode 1 is a, a, a; episode 2 is b, b, b — steady within each episode
    targets = np.stack([a, a, a, b, b, b])[:, None, :]
    ended = np.array([False, False, True, False, False, False])[:, None]
    row = imitation_fit._noise_row(targets, ended)
    assert row["kl_next"] < 1e-9 and row["argmax_kept"] == 1.0 and row["sure_mass_after_2"] > 0.94
