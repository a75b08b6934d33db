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
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from visnav.algos import ALGORITHMS, available_algorithms
from visnav.algos.checkpoint import latest_checkpoint
from visnav.algos.config import CommonConfig, field_docs
from visnav.algos.run import Run
from visnav.config import ConfigError, from_dict, load_yaml, to_dict
from visnav.eval.runner import training_evaluator
from visnav.util import versions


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
          **overrides: Any) -> dict[str, Any]:
    """Trains ``algo`` into the run folder ``out``.

    Args:
        algo: one of :func:`available_algorithms`.
        out: run folder (created).
        config: a YAML file or a mapping of config fields.
        resume: continue from the newest checkpoint in ``out`` (the saved ``config.yaml`` is the base,
            ``config`` and ``overrides`` apply on top, e.g. a larger ``total_steps``).
        **overrides: config fields (highest precedence).

    Returns:
        The algorithm's summary: ``step``, ``eval`` (last greedy evaluation), ``checkpoint``.

    Raises:
        ConfigError: bad config; a non-empty run folder without ``resume``.
        CheckpointError: the checkpoint to resume from is truncated or corrupt.
    """
    out = Path(out)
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

    out.mkdir(parents=True, exist_ok=True)
    saved.write_text(yaml.safe_dump({"algo": algo, **to_dict(cfg)}, sort_keys=False))
    (out / "versions.json").write_text(json.dumps({**versions(), "seed": cfg.seed}, indent=2))
    seed_everything(cfg.seed)
    run = Run(algo, cfg, out, resume=resume, evaluator=training_evaluator(cfg))
    try:
        result = importlib.import_module(ALGORITHMS[algo]).train(cfg, run)
    finally:
        run.close()
    summary = {"algo": algo, "out": str(out), "resumed_from": run.start_step if run.restored else None,
               **(result or {})}
    (out / "result.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary
