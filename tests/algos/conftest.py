"""Helpers for the training tests: fast env settings and CLI runs."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
import torch

#: a small, fast visnav setting for tests
FAST_ENV = {"width": 32, "height": 32}


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def metric(out: Path, name: str) -> list[tuple[int, float]]:
    """``(step, value)`` rows of one metric in a run's ``metrics.csv``."""
    with (out / "metrics.csv").open() as fh:
        return [(int(r["step"]), float(r["value"])) for r in csv.DictReader(fh) if r["name"] == name]


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Runs ``visnav ARGS`` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "visnav.cli", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)
