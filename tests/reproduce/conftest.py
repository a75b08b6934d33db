"""Fixtures shared by the reproduce tests."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest


@pytest.fixture
def short_tmp():
    """A folder with a short path, removed after the test: Ray's sockets lie ~70 characters below its temporary
    folder (at most 107 bytes), too deep under pytest's tmp_path."""
    folder = Path(tempfile.mkdtemp(prefix="vt-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)
