"""``visnav bench ros2``: the drive node's latency, from the last input message to the published ``Twist``.

Two processes on this machine, over loopback DDS: ``visnav ros2 sim --lockstep`` plays the first scenarios of
the ``sim`` test split, and ``visnav ros2 drive --pretrained`` answers every frame. The node measures, per
decision, the time from the source timestamp of the newest input message (the colour frame) to the ``Twist``
being written: DDS delivery, decoding, the observation, the policy and the supervisor. Both processes read
the same clock, so the figure is exact. The first decisions (the policy's first calls) are left out.
One row per camera resolution of the simulator; the policy's own is 64x64, so 160x120 adds the resize.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

WARMUP = 15
"""Decisions left out at the start of each run."""

CAMERAS = ((64, 64), (160, 120))


def _one(width: int, height: int, episodes: int, folder: Path) -> dict[str, Any]:
    domain = str(random.SystemRandom().randint(100, 230))
    visnav = [sys.executable, "-m", "visnav.cli", "ros2"]
    common = ["--loopback", "--domain-id", domain]
    stats = folder / f"drive-{width}x{height}.json"
    drive = subprocess.Popen([*visnav, "drive", "--pretrained", "--stamped-topic", "/cmd_vel_stamped",
                              "--stats", str(stats), *common], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)
    try:
        sim = subprocess.run([*visnav, "sim", "--episodes", str(episodes), "--lockstep", "--width", str(width),
                              "--height", str(height), "--json", *common], capture_output=True, text=True)
    finally:
        drive.send_signal(signal.SIGTERM)
        _, err = drive.communicate(timeout=60)
    if sim.returncode != 0 or drive.returncode != 0:
        raise RuntimeError(f"the sim/drive pair failed: {(sim.stderr or err).strip().splitlines()[-1:]}")
    measured = json.loads(stats.read_text())
    latency = np.asarray(measured["latency_ms_all"][WARMUP:])
    return {"camera": f"{width}x{height}", "decisions": int(latency.size),
            "median_ms": float(np.median(latency)), "p95_ms": float(np.percentile(latency, 95)),
            "nsr": json.loads(sim.stdout)["nsr"]}


def run(episodes: int = 3, json_output: bool = False) -> list[dict[str, Any]]:
    """Measures each of :data:`CAMERAS` on ``episodes`` scenarios; prints a Markdown table unless ``json_output``."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    rows = []
    with tempfile.TemporaryDirectory(prefix="visnav-bench-ros2-") as tmp:
        for width, height in CAMERAS:
            rows.append(_one(width, height, episodes, Path(tmp)))
    if not json_output:
        print(to_markdown(rows))
    return rows


def to_markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    lines = ["| sim camera | decisions | median (ms) | p95 (ms) | success (%) |", "|---|---:|---:|---:|---:|"]
    lines += [f"| {r['camera']} | {r['decisions']} | {r['median_ms']:.2f} | {r['p95_ms']:.2f} | {r['nsr']:.0f} |"
              for r in rows]
    return "\n".join(lines)
