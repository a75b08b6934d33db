"""Checkpoints: tensors in safetensors, everything else in a JSON sidecar, both written atomically.

A checkpoint ``step_000012345`` is two files in the run's ``checkpoints/`` folder:
``step_000012345.safetensors`` (model weights, optimizer moments, torch RNG state) and
``step_000012345.json`` (step, config, optimizer hyperparameters, NumPy/Python RNG states, the
SHA-256 and size of the tensor file). Each is written to a temporary file, flushed and renamed
with ``os.replace``, the JSON last, so a crash leaves either a complete checkpoint or none: a
checkpoint counts only once its JSON exists. Loading never unpickles anything and checks the
tensor file against the recorded hash, so a truncated or corrupt file raises
:class:`CheckpointError` with a one-line message.
"""

from __future__ import annotations

import hashlib
import json
import random
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from visnav.util import atomic_write_bytes

FORMAT = "visnav-checkpoint/1"
_NAME = re.compile(r"^step_(\d+)\.json$")


class CheckpointError(ValueError):
    """A checkpoint is missing, truncated, corrupt or does not fit the run (one-line message)."""


def save_checkpoint(directory: str | Path, step: int, tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                    keep: int = 3) -> Path:
    """Writes checkpoint ``step`` atomically and prunes all but the newest ``keep``.

    Args:
        directory: the run's checkpoint folder (created if needed).
        step: env steps done; names the files.
        tensors: flat name → tensor map (see :func:`module_tensors`, :func:`optimizer_state`).
        meta: JSON-serialisable metadata (config, RNG states, counters).
        keep: how many checkpoints to keep.

    Returns:
        The path of the ``.safetensors`` file.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    blob = st_save({k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()})
    stem = f"step_{step:09d}"
    tensor_path = directory / f"{stem}.safetensors"
    atomic_write_bytes(tensor_path, blob)
    sidecar = {"format": FORMAT, "step": int(step), "tensors_file": tensor_path.name,
               "tensors_bytes": len(blob), "tensors_sha256": hashlib.sha256(blob).hexdigest(), **meta}
    atomic_write_bytes(directory / f"{stem}.json", json.dumps(sidecar, indent=1, default=_json_default).encode())
    for old in list_checkpoints(directory)[:-keep]:
        for suffix in (".json", ".safetensors"):
            old.with_suffix(suffix).unlink(missing_ok=True)
    return tensor_path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (tuple, set)):
        return list(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def list_checkpoints(directory: str | Path) -> list[Path]:
    """Complete checkpoints (those with a JSON sidecar) in ``directory``, oldest first, as ``.json`` paths."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def latest_checkpoint(directory: str | Path) -> Path | None:
    """The newest complete checkpoint's ``.json`` path, or ``None``."""
    found = list_checkpoints(directory)
    return found[-1] if found else None


def load_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Reads and verifies a checkpoint.

    Args:
        path: the ``.json`` or ``.safetensors`` file of a checkpoint, a ``checkpoints/`` folder or a run
            folder (then its newest checkpoint).

    Returns:
        ``(tensors, meta)``.

    Raises:
        CheckpointError: missing, truncated or corrupt files (one line).
    """
    path = Path(path)
    if path.is_dir():
        folder = path / "checkpoints" if (path / "checkpoints").is_dir() else path
        found = latest_checkpoint(folder)
        if found is None:
            raise CheckpointError(f"no checkpoint in {path}")
        path = found
    if not path.exists():
        raise CheckpointError(f"checkpoint not found: {path}")
    json_path = path.with_suffix(".json")
    if path.suffix == ".safetensors" and not json_path.exists():
        return _read_tensors(path, None), {}
    try:
        meta = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {json_path} is corrupt or truncated (bad JSON: {exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{json_path} is not a visnav checkpoint")
    return _read_tensors(json_path.with_name(meta["tensors_file"]), meta), meta


def _read_tensors(path: Path, meta: dict[str, Any] | None) -> dict[str, torch.Tensor]:
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc.strerror}") from exc
    if meta is not None:
        if len(blob) != meta["tensors_bytes"]:
            raise CheckpointError(f"checkpoint {path} is truncated ({len(blob)} of {meta['tensors_bytes']} bytes)")
        if hashlib.sha256(blob).hexdigest() != meta["tensors_sha256"]:
            raise CheckpointError(f"checkpoint {path} is corrupt (SHA-256 mismatch)")
    try:
        return st_load(blob)
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated ({str(exc).splitlines()[0]})") from exc


# --- packing helpers -------------------------------------------------------------------------------

def module_tensors(prefix: str, state_dict: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``state_dict`` with every key prefixed by ``prefix/``."""
    return {f"{prefix}/{k}": v for k, v in state_dict.items()}


def module_state(prefix: str, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Inverse of :func:`module_tensors`."""
    cut = len(prefix) + 1
    return {k[cut:]: v for k, v in tensors.items() if k.startswith(prefix + "/")}


def optimizer_state(prefix: str, state_dict: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Flattens ``optimizer.state_dict()`` into tensors (moments) and JSON (param groups, scalars)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, per_param in state_dict["state"].items():
        for name, value in per_param.items():
            if torch.is_tensor(value):
                tensors[f"{prefix}/{idx}/{name}"] = value
            else:
                scalars.setdefault(str(idx), {})[name] = value
    return tensors, {"param_groups": state_dict["param_groups"], "scalars": scalars}


def optimizer_from(prefix: str, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`optimizer_state`: a dict for ``optimizer.load_state_dict``."""
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        if key.startswith(prefix + "/"):
            idx, name = key[len(prefix) + 1:].split("/", 1)
            state.setdefault(int(idx), {})[name] = value
    for idx, values in meta["scalars"].items():
        state.setdefault(int(idx), {}).update(values)
    return {"state": state, "param_groups": meta["param_groups"]}


def rng_state(generator: np.random.Generator | None = None) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """torch, NumPy (global and ``generator``) and Python RNG states, as tensors and JSON."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()  # noqa: NPY002  (SB3 draws from it)
    meta = {"numpy_global": [kind, int(pos), int(has_gauss), float(gauss)], "python": _py_state()}
    if generator is not None:
        meta["generator"] = generator.bit_generator.state
    return {"rng/torch": torch.get_rng_state(), "rng/numpy_keys": torch.from_numpy(keys.astype(np.int64))}, meta


def _py_state() -> list[Any]:
    version, internal, gauss = random.getstate()
    return [version, list(internal), gauss]


def restore_rng(tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                generator: np.random.Generator | None = None) -> None:
    """Inverse of :func:`rng_state`."""
    torch.set_rng_state(tensors["rng/torch"])
    kind, pos, has_gauss, gauss = meta["numpy_global"]
    keys = tensors["rng/numpy_keys"].numpy().astype(np.uint32)
    np.random.set_state((kind, keys, pos, has_gauss, gauss))  # noqa: NPY002
    version, internal, g = meta["python"]
    random.setstate((version, tuple(internal), g))
    if generator is not None and "generator" in meta:
        generator.bit_generator.state = meta["generator"]
