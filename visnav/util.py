"""Small helpers every layer may use: atomic file writes, OS errors that name the file, the library versions
of a run.

This is the bottom layer of the package: it imports nothing from visnav, so any module can use it
without creating an import cycle.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import platform
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

# distributions reported by :func:`versions` (key → distribution name)
_LIBRARIES = {"visnav": "visnav", "torch": "torch", "numpy": "numpy", "gymnasium": "gymnasium",
              "stable_baselines3": "stable-baselines3", "onnxruntime": "onnxruntime", "numba": "numba",
              "ray": "ray"}  # ray: the rollout workers, reproduce --ray and sweep (optional: None without it)


@contextlib.contextmanager
def errors_name(path: str | Path) -> Iterator[None]:
    """Makes an OS error raised inside name ``path`` as its file.

    A failed write or fsync (a full disk) names no file, and an error on a temporary file names that one;
    with ``path`` as its ``filename`` the caller can say which of its files could not be written (and
    :func:`visnav.commands.writing_to`, which of the user's paths it was).

    Args:
        path: the file being written.

    Raises:
        OSError: the error raised inside, with ``filename`` ``path`` and no ``filename2``.
    """
    try:
        yield
    except OSError as exc:
        if exc.errno is not None:  # without an errno, str(exc) would become "[Errno None] None: path"
            exc.filename, exc.filename2 = str(path), None
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Writes ``data`` to ``path`` all or nothing.

    The bytes go to a temporary file in the same folder (so the rename stays on one file system),
    which is flushed to disk and then renamed over ``path`` with :func:`os.replace`. A crash leaves
    either the old file or the new one, never a truncated file; on error the temporary file is removed.
    Missing parent folders are created.

    Args:
        path: the file to write.
        data: its new content.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OSError: the folder or the file cannot be written (a full disk, a file where a folder should be). Its
            ``filename`` is the folder when that cannot be made, otherwise ``path`` (not the temporary file).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with errors_name(path):  # not the temporary file's name: the one the caller asked for
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_temporaries(folder: str | Path, name: str) -> list[Path]:
    """The temporary files that :func:`atomic_write_bytes` left in ``folder`` for the files named ``name`` (a glob
    pattern such as ``step_*.json``): what a writer killed before its rename leaves behind."""
    return sorted(p for p in Path(folder).glob(f".{name}.*.tmp") if p.is_file())


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Writes ``text`` (UTF-8) to ``path`` all or nothing, as :func:`atomic_write_bytes` does.

    Args:
        path: the file to write.
        text: its new content.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    return atomic_write_bytes(path, text.encode("utf-8"))


def versions() -> dict[str, Any]:
    """Versions of Python, the platform, visnav and its main libraries, and visnav's git commit.

    Library versions come from the installed distributions' metadata, so nothing heavy is
    imported; a library that is not installed is reported as ``None``. ``git_commit`` is the
    ``HEAD`` of the checkout the package was imported from, or ``None`` outside a git checkout
    (an installed wheel) or without git.

    Returns:
        ``{"python", "platform", "visnav", "torch", "numpy", "gymnasium", "stable_baselines3",
        "onnxruntime", "numba", "ray", "git_commit"}`` → version strings (or ``None``).
    """
    out: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform()}
    for key, dist in _LIBRARIES.items():
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = None
    out["git_commit"] = None
    try:
        res = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5, check=False)
        if res.returncode == 0:
            out["git_commit"] = res.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return out
