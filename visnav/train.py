"""``visnav train`` in Python: resolve the config, prepare the run folder, dispatch to an algorithm.

Usage::

    from visnav.train import train
    result = train("improved-reinforce", "runs/ir", env_id="VisNav-Straight-v0", total_steps=200_000)
    result["eval"]["success_rate"]

Each algorithm is a module in :mod:`visnav.algos` with a ``Config`` dataclass (a
:class:`~visnav.algos.config.CommonConfig`) and ``train(cfg, run)``. The run folder holds
``config.yaml`` (the resolved config), ``versions.json``, ``metrics.csv``, ``tb/`` (TensorBoard)
and ``checkpoints/``.
"""

from __future__ import annotations

import importlib
import json
import random
import shutil
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from visnav.algos import ALGORITHMS, available_algorithms
from visnav.algos.checkpoint import CheckpointError, latest_checkpoint
from visnav.algos.config import CommonConfig, field_docs
from visnav.algos.envs import resolve_env_id
from visnav.algos.run import Run
from visnav.config import ConfigError, from_dict, load_yaml, to_dict
from visnav.eval.runner import training_evaluator
from visnav.util import atomic_temporaries, atomic_write_bytes, atomic_write_text, versions


def config_class(algo: str) -> type[CommonConfig]:
    """The config dataclass of ``algo``."""
    if algo not in available_algorithms():
        raise ConfigError(f"algo: {algo!r} is not one of {', '.join(available_algorithms())}")
    return importlib.import_module(ALGORITHMS[algo]).Config


def _merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(dict(out[key]), value)
        else:
            out[key] = value
    return out


def resolve_config(algo: str, *layers: Mapping[str, Any] | None) -> CommonConfig:
    """Builds ``algo``'s config from the defaults overlaid with ``layers`` (later wins; dicts merge).

    Raises:
        ConfigError: an unknown key (named) or a bad value.
    """
    merged: dict[str, Any] = {}
    for layer in layers:
        if layer:
            merged = _merge(merged, layer)
    merged.pop("algo", None)
    return from_dict(config_class(algo), merged)


def default_config_yaml(algo: str, header: str = "") -> str:
    """``algo``'s default config as commented YAML (each key preceded by its field docstring)."""
    cls = config_class(algo)
    docs = field_docs(cls)
    lines = [f"# visnav train --algo {algo}: {header}".rstrip(": "),
             "# Every key is optional; an unknown key is an error. Generated from the config dataclass defaults.", ""]
    for key, value in to_dict(cls()).items():
        lines += [f"# {c}" for c in textwrap.wrap(docs.get(key, ""), 110)]
        lines.append(yaml.safe_dump({key: value}, default_flow_style=True, width=1000).strip()[1:-1])
    return "\n".join(lines) + "\n"


def seed_everything(seed: int) -> None:
    """Seeds Python's ``random``, NumPy's global RNG and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002  (SB3 and legacy code draw from the global RNG)
    torch.manual_seed(seed)


def train(algo: str, out: str | Path, config: Mapping[str, Any] | str | Path | None = None, resume: bool = False,
          resume_from: str | Path | None = None, **overrides: Any) -> dict[str, Any]:
    """Trains ``algo`` into the run folder ``out``.

    A run that fails on its config or checkpoint (:class:`ConfigError`, :class:`CheckpointError`) before
    writing its first checkpoint leaves ``out`` as it found it: a fresh run's folder and files are
    removed, a resumed run's ``config.yaml`` keeps its old content.

    Args:
        algo: one of :func:`available_algorithms`.
        out: run folder (created).
        config: a YAML file or a mapping of config fields.
        resume: continue from the newest checkpoint in ``out`` (the saved ``config.yaml`` is the base,
            ``config`` and ``overrides`` apply on top, e.g. a larger ``total_steps``).
        resume_from: continue from this checkpoint of ``out`` (e.g. the newest valid one when the newest is
            corrupt); implies ``resume``. See :class:`visnav.algos.run.Run`.
        **overrides: config fields (highest precedence).

    Returns:
        The algorithm's summary: ``step``, ``eval`` (last greedy evaluation), ``checkpoint``.

    Raises:
        ConfigError: bad config; a non-empty run folder without ``resume``.
        CheckpointError: the checkpoint to resume from is truncated or corrupt (naming the newest valid one).
    """
    out = Path(out)
    resume = resume or resume_from is not None
    layers: list[Mapping[str, Any] | None] = []
    saved = out / "config.yaml"
    if resume and saved.exists():
        base = load_yaml(saved)
        if base.get("algo", algo) != algo:
            raise ConfigError(f"algo: {out} was trained with {base['algo']!r}, not {algo!r}")
        layers.append(base)
    elif not resume and latest_checkpoint(out / "checkpoints") is not None:
        raise ConfigError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    layers.append(load_yaml(config) if isinstance(config, (str, Path)) else config)
    layers.append(overrides)
    cfg = resolve_config(algo, *layers)
    resolve_env_id(cfg.env_id)  # an unknown env fails before the run folder is touched

    before = _Before(out)
    run: Run | None = None
    bad_input = False
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name in _RUN_FILES:  # temporaries of an earlier process killed while writing them
            for stale in atomic_temporaries(out, name):
                stale.unlink(missing_ok=True)
        run = Run(algo, cfg, out, resume=resume, evaluator=training_evaluator(cfg), resume_from=resume_from)
        atomic_write_text(saved, yaml.safe_dump({"algo": algo, **to_dict(cfg)}, sort_keys=False))
        atomic_write_text(out / "versions.json", json.dumps({**versions(), "seed": cfg.seed}, indent=2))
        seed_everything(cfg.seed)
        result = importlib.import_module(ALGORITHMS[algo]).train(cfg, run)
    except (ConfigError, CheckpointError):
        bad_input = True
        raise
    finally:
        if run is not None:
            run.close()
        if bad_input and (run is None or not run.saved):
            before.restore()
    summary = {"algo": algo, "out": str(out), "resumed_from": run.start_step if run.restored else None,
               **(result or {})}
    atomic_write_text(out / "result.json", json.dumps(summary, indent=2, default=float))
    return summary


_RUN_FILES = ("config.yaml", "versions.json", "result.json", "metrics.csv")


class _Before:
    """What a run folder held before a run started, to put back when the run fails on its input."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.existed = out.is_dir()
        self.names = {p.name for p in out.iterdir()} if self.existed else set()
        self.tb = {p.name for p in (out / "tb").iterdir()} if (out / "tb").is_dir() else set()
        config = out / "config.yaml"
        self.config = config.read_bytes() if config.is_file() else None

    def restore(self) -> None:
        """Removes what the run added (the whole folder if it made it) and puts the old ``config.yaml`` back."""
        if not self.existed:
            shutil.rmtree(self.out, ignore_errors=True)
            return
        if (self.out / "tb").is_dir():
            for path in (self.out / "tb").iterdir():
                if path.name not in self.tb:
                    _remove(path)
        for path in self.out.iterdir():
            if path.name not in self.names:
                _remove(path)
        if self.config is not None:
            atomic_write_bytes(self.out / "config.yaml", self.config)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
