"""Helpers of the ROS 2 tests: a DDS domain of their own per test, so tests running at once never hear each other."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds")

_NEXT = itertools.count()


@pytest.fixture
def dds_domain() -> int:
    """A DDS domain no other test of this run uses at the same time (pytest-xdist workers get their own range)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 10 + (index * 50 + next(_NEXT)) % 200


TOPICS = ("/camera/color/image_raw", "/camera/depth/image_raw", "/odom", "/tf", "/battery_state", "/cmd_vel")
"""The topics an episode's MCAP file holds once per decision."""


def read_mcap(path: Path):
    """Every message of an MCAP file, decoded by mcap-ros2-support from the file's own ROS 2 schemas."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as f:
        yield from make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
