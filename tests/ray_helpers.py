"""Helpers for the tests that start a local Ray instance: its processes and sockets, found by its folder."""

from __future__ import annotations

import os
import time
from pathlib import Path

import psutil


def ray_daemons(*folders: Path) -> list[str]:
    """Processes whose command line names one of ``folders`` (a Ray instance's temporary folder is in its
    daemons' and workers' command lines; by name alone, another test's Ray instance would count)."""
    found = []
    for proc in psutil.process_iter(["pid", "name", "cmdline"]):
        try:
            name, cmd = proc.info["name"] or "", " ".join(proc.info["cmdline"] or ())
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if proc.pid != os.getpid() and any(str(f) in cmd for f in folders):
            found.append(f"{proc.pid} {name} {cmd[:120]}")
    return found


def listening(folder: Path) -> list:
    """The listening sockets of the processes whose command line names ``folder``."""
    pids = {int(entry.split()[0]) for entry in ray_daemons(folder)}
    return [c for c in psutil.net_connections("inet") if c.status == psutil.CONN_LISTEN and c.pid in pids]


def wait_gone(*folders: Path, timeout: float = 20.0) -> list[str]:
    """The daemons still there after ``timeout`` seconds (Ray's shutdown ends them asynchronously)."""
    deadline = time.monotonic() + timeout
    while (left := ray_daemons(*folders)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left
