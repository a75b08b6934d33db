"""Checkpoints: tensors in safetensors, everything else in a JSON sidecar, both written atomically.

A checkpoint ``step_000012345`` is two files in the run's ``checkpoints/`` folder:
``step_000012345.safetensors`` (model weights, optimizer moments, torch RNG state) and
``step_000012345.json`` (step, config, optimizer hyperparameters, NumPy/Python RNG states, the
SHA-256 and size of the tensor file). Each is written to a temporary file, flushed and renamed
with ``os.replace``, the JSON last, so a crash leaves either a complete checkpoint or none: a
checkpoint counts only once its JSON exists.

Loading never unpickles anything and verifies both files: the tensor file against the size and
SHA-256 in the sidecar, and the sidecar against the SHA-256 of its content that the tensor file's
safetensors header carries (format ``visnav-checkpoint/2``; the sidecar of a ``/1`` checkpoint,
written before, is checked for its shape only). A checkpoint is both files; a missing, truncated,
corrupt or edited one raises :class:`CheckpointError` with a one-line message. A checkpoint whose
config names an env ``module:EnvId`` of a module outside visnav is refused unless the caller trusts
it (``trust_env_module``): building its env would import, that is run, that module.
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

from visnav.util import atomic_temporaries, atomic_write_bytes

FORMAT = "visnav-checkpoint/2"
LEGACY_FORMATS = ("visnav-checkpoint/1",)
"""Formats read without the sidecar hash (the shipped pretrained policy and runs trained before it)."""
_NAME = re.compile(r"^step_(\d+)\.json$")
# temporary files of atomic_write_bytes (".NAME.RANDOM.tmp") a killed writer leaves behind
_SIDECAR_HASH = "visnav_sidecar_sha256"  # key of the safetensors header metadata
_TENSOR_KEYS = ("tensors_file", "tensors_bytes", "tensors_sha256")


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
    clash = sorted(set(meta) & {"format", "step", *_TENSOR_KEYS})
    if clash:
        raise ValueError(f"meta keys {clash} are the checkpoint's own")
    # normalised through JSON first, so that the hash covers exactly what a reader parses back
    core = json.loads(json.dumps({"format": FORMAT, "step": int(step), **meta}, default=_json_default))
    blob = st_save({k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()},
                   metadata={_SIDECAR_HASH: _sidecar_digest(core)})
    stem = f"step_{step:09d}"
    tensor_path = directory / f"{stem}.safetensors"
    atomic_write_bytes(tensor_path, blob)
    sidecar = {**core, "tensors_file": tensor_path.name, "tensors_bytes": len(blob),
               "tensors_sha256": hashlib.sha256(blob).hexdigest()}
    atomic_write_bytes(directory / f"{stem}.json", json.dumps(sidecar, indent=1).encode())
    for old in list_checkpoints(directory)[:-keep]:
        for suffix in (".json", ".safetensors"):
            old.with_suffix(suffix).unlink(missing_ok=True)
    return tensor_path


def _sidecar_digest(sidecar: dict[str, Any]) -> str:
    """SHA-256 of a sidecar's content without the tensor file's fields, in a canonical JSON form."""
    core = {k: v for k, v in sidecar.items() if k not in _TENSOR_KEYS}
    return hashlib.sha256(json.dumps(core, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def remove_stale_temporaries(directory: str | Path) -> list[Path]:
    """Deletes the temporary files of checkpoint writes that never finished (a writer killed mid-way).

    Only call it while no other process writes checkpoints into ``directory`` (one run per folder).

    Returns:
        The files removed.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    stale = [p for name in ("step_*.json", "step_*.safetensors") for p in atomic_temporaries(directory, name)]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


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


def load_checkpoint(path: str | Path,
                    trust_env_module: bool = False) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Reads and verifies a checkpoint.

    Args:
        path: the ``.json`` or ``.safetensors`` file of a checkpoint, a ``checkpoints/`` folder or a run
            folder (then its newest checkpoint).
        trust_env_module: accept a config whose ``env_id`` is ``module:EnvId`` with a module outside
            visnav (whoever then builds the env imports that module, running its code).

    Returns:
        ``(tensors, meta)``.

    Raises:
        CheckpointError: not a checkpoint; missing, truncated, corrupt or edited files; an untrusted env
            module (one line).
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
    if path.suffix not in (".json", ".safetensors"):
        raise CheckpointError(f"{path} is not a checkpoint: expected a step_*.json sidecar, its .safetensors file "
                              "or a run folder")
    json_path = path.with_suffix(".json")
    if not json_path.exists():
        raise CheckpointError(f"checkpoint {path} has no sidecar {json_path.name} (a checkpoint is both files: the "
                              "sidecar holds its config and the tensor file's hash)")
    try:
        meta = json.loads(json_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {json_path} is corrupt or truncated (bad JSON: {exc})") from exc
    _check_sidecar(json_path, meta)
    tensor_path = json_path.with_name(meta["tensors_file"])
    blob = _read_verified(tensor_path, meta)
    if meta["format"] == FORMAT and _header_metadata(tensor_path, blob).get(_SIDECAR_HASH) != _sidecar_digest(meta):
        raise CheckpointError(f"checkpoint {json_path} was changed after it was written (its content does not match "
                              f"the hash in {tensor_path.name})")
    check_env_module(meta, json_path, trust_env_module)
    try:
        return st_load(blob), meta
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {tensor_path} is corrupt or truncated ({str(exc).splitlines()[0]})") from exc


def _check_sidecar(json_path: Path, meta: Any) -> None:
    """The sidecar's own fields exist and have their types (a half-written or edited one fails here)."""
    if not isinstance(meta, dict) or (meta.get("format") != FORMAT and meta.get("format") not in LEGACY_FORMATS):
        raise CheckpointError(f"{json_path} is not a visnav checkpoint")
    for key, kind in (("step", int), ("tensors_file", str), ("tensors_bytes", int), ("tensors_sha256", str)):
        if not isinstance(meta.get(key), kind) or isinstance(meta.get(key), bool):
            raise CheckpointError(f"checkpoint {json_path} is corrupt: {key!r} is missing or not a {kind.__name__}")
    name = meta["tensors_file"]
    if Path(name).name != name or not name.endswith(".safetensors"):  # never a file elsewhere
        raise CheckpointError(f"checkpoint {json_path} is corrupt: tensors_file {name!r} is not a file beside it")
    if "config" in meta and not isinstance(meta["config"], dict):
        raise CheckpointError(f"checkpoint {json_path} is corrupt: 'config' is not a mapping")


def _read_verified(path: Path, meta: dict[str, Any]) -> bytes:
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc.strerror}") from exc
    if len(blob) != meta["tensors_bytes"]:
        raise CheckpointError(f"checkpoint {path} is truncated ({len(blob)} of {meta['tensors_bytes']} bytes)")
    if hashlib.sha256(blob).hexdigest() != meta["tensors_sha256"]:
        raise CheckpointError(f"checkpoint {path} is corrupt (SHA-256 mismatch)")
    return blob


def _header_metadata(path: Path, blob: bytes) -> dict[str, Any]:
    """The ``__metadata__`` of a safetensors file: an 8-byte little-endian header size, then a JSON header."""
    try:
        size = int.from_bytes(blob[:8], "little")
        header = json.loads(blob[8:8 + size])
        return dict(header.get("__metadata__") or {})
    except (ValueError, TypeError, AttributeError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt (unreadable safetensors header)") from exc


def check_env_module(meta: dict[str, Any], where: str | Path, trust_env_module: bool = False) -> None:
    """Refuses a checkpoint whose ``config.env_id`` would import a module outside visnav, unless trusted.

    ``module:EnvId`` makes :func:`visnav.algos.envs.resolve_env_id` import ``module``; for a file that
    came from elsewhere that is running its author's code, so only visnav's own modules pass by default.

    Raises:
        CheckpointError: ``env_id`` is not a string, or names a foreign module and ``trust_env_module`` is off.
    """
    config = meta.get("config")
    if not isinstance(config, dict) or "env_id" not in config:
        return
    env_id = config["env_id"]
    if not isinstance(env_id, str):
        raise CheckpointError(f"checkpoint {where} is corrupt: config.env_id is not a string")
    module = env_id.split(":", 1)[0] if ":" in env_id else None
    if module is not None and module.split(".")[0] != "visnav" and not trust_env_module:
        raise CheckpointError(f"checkpoint {where} names env {env_id!r}: building it would import module {module!r}, "
                              "which runs its code; only if you trust where the checkpoint came from, load it with "
                              "trust_env_module=True (visnav evaluate / export: --trust-env-module)")


def require_config(meta: dict[str, Any], where: str | Path, keys: tuple[str, ...]) -> dict[str, Any]:
    """The checkpoint's ``config`` mapping, checked to hold ``keys``.

    Raises:
        CheckpointError: no config, or one without some of ``keys`` (named).
    """
    config = meta.get("config")
    if not isinstance(config, dict):
        raise CheckpointError(f"checkpoint {where} has no config (not written by visnav train)")
    missing = [k for k in keys if k not in config]
    if missing:
        raise CheckpointError(f"checkpoint {where} is incomplete: its config lacks {', '.join(missing)}")
    return config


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
