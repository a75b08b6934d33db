"""The run a learner trains in: folder, logger, schedules, evaluation and checkpoints.

:func:`visnav.train.train` creates a :class:`Run` and hands it to the algorithm's
``train(cfg, run)``. The algorithm only decides *what* to save (its tensors and counters); the
run decides where, when and how (atomically, with the resolved config and RNG states).

The evaluation itself is injected (``evaluator``): the evaluation loop lives in a higher layer
(:class:`visnav.eval.runner.Evaluator`, wired in by :func:`visnav.train.train`), so a learner
and every other evaluation of its checkpoints share one loop and one figure.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from visnav.algos.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_checkpoint,
    remove_stale_temporaries,
    rng_state,
    save_checkpoint,
)
from visnav.algos.config import CommonConfig
from visnav.algos.envs import eval_env_kwargs
from visnav.algos.logger import RunLogger
from visnav.algos.torch_base import ActFn
from visnav.config import to_dict


class Evaluator(Protocol):
    """A greedy evaluation of an action function on the run's held-out scenarios."""

    def __call__(self, act: ActFn) -> dict[str, float]:
        """``success_rate`` (NaN when the env reports none), ``episodic_return``, ``episodic_length``."""
        ...

    def close(self) -> None: ...


EvaluatorFactory = Callable[[dict[str, Any]], Evaluator]
"""Builds the run's evaluator from the evaluation env's options."""


@dataclass
class Every:
    """Fires when the step counter crosses the next multiple of ``every`` (``every = 0``: never)."""

    every: int
    next_at: int = 0

    def __post_init__(self) -> None:
        self.next_at = self.every

    def start_at(self, step: int) -> Every:
        """Sets the next firing to the first multiple of ``every`` after ``step`` (for resume)."""
        if self.every:
            self.next_at = (step // self.every + 1) * self.every
        return self

    def __call__(self, step: int) -> bool:
        if not self.every or step < self.next_at:
            return False
        self.next_at = (step // self.every + 1) * self.every
        return True


ABANDONED = "abandoned"
"""Folder in ``checkpoints/`` that receives the checkpoints newer than the one a run resumes from."""


def resume_point(ckpt_dir: str | Path, resume_from: str | Path | None = None
                 ) -> tuple[dict[str, torch.Tensor], dict[str, Any]] | None:
    """The checkpoint a resumed run continues from: ``resume_from``, else the newest one; ``None`` if none.

    The run's own checkpoints are trusted as its config is (their env module may be imported): resuming
    is training, which builds that env anyway.

    Args:
        ckpt_dir: the run's ``checkpoints/`` folder.
        resume_from: a checkpoint of this run (its path, or its file name in ``ckpt_dir``).

    Raises:
        CheckpointError: ``resume_from`` is not a valid checkpoint of this run; or the newest checkpoint is
            not valid, naming the newest valid older one (to pass as ``resume_from``) if there is one.
    """
    ckpt_dir = Path(ckpt_dir)
    if resume_from is not None:
        path = Path(resume_from)
        if not path.exists() and (ckpt_dir / path).exists():
            path = ckpt_dir / path
        if not path.exists() or path.resolve().parent != ckpt_dir.resolve():
            raise CheckpointError(f"resume from {resume_from}: not a checkpoint in {ckpt_dir}")
        return load_checkpoint(path, trust_env_module=True)
    found = list_checkpoints(ckpt_dir)
    if not found:
        return None
    try:
        return load_checkpoint(found[-1], trust_env_module=True)
    except CheckpointError as exc:
        for older in reversed(found[:-1]):
            try:
                load_checkpoint(older, trust_env_module=True)
            except CheckpointError:
                continue
            raise CheckpointError(f"{exc}; the newest valid checkpoint is {older}: resume from it with "
                                  f"--resume-from {older}") from exc
        raise CheckpointError(f"{exc}; no older checkpoint of this run is valid") from exc


class Run:
    """One training run.

    A resumed run continues from :func:`resume_point`'s checkpoint at step ``S``: the checkpoints newer than
    ``S`` move to ``checkpoints/abandoned/`` and ``metrics.csv`` keeps the rows up to ``S`` (those after it
    belong to the segment that is trained again). Temporary files of checkpoint writes killed mid-way are
    deleted when the run starts.

    Args:
        algo: algorithm name (``improved-reinforce``, ...).
        cfg: the resolved config.
        out: the run folder.
        resume: continue from the newest checkpoint in ``out/checkpoints``.
        evaluator: builds the evaluator (at the first :meth:`evaluate`) from the evaluation env's options;
            ``None``: the run cannot evaluate.
        resume_from: continue from this checkpoint of the run instead (implies ``resume``).

    Raises:
        CheckpointError: the checkpoint to resume from is not valid (before anything in ``out`` is written).

    Attributes:
        start_step: env steps already done (0 for a fresh run).
        restored: ``(tensors, meta)`` of the checkpoint resumed from, else ``None``.
        saved: checkpoints this run has written.
    """

    def __init__(self, algo: str, cfg: CommonConfig, out: str | Path, resume: bool = False,
                 evaluator: EvaluatorFactory | None = None, resume_from: str | Path | None = None) -> None:
        self.algo, self.cfg, self.out = algo, cfg, Path(out)
        self.ckpt_dir = self.out / "checkpoints"
        self.restored: tuple[dict[str, torch.Tensor], dict[str, Any]] | None = None
        self.start_step = 0
        self.saved = 0
        if resume or resume_from is not None:
            self.restored = resume_point(self.ckpt_dir, resume_from)
        if self.restored is not None:
            self.start_step = int(self.restored[1]["step"])
            self._set_aside_newer(self.start_step)
        remove_stale_temporaries(self.ckpt_dir)
        self.logger = RunLogger(self.out, cfg.total_steps, self.start_step, cfg.progress)
        self.eval_due = Every(cfg.eval_every).start_at(self.start_step)
        self.ckpt_due = Every(cfg.checkpoint_every).start_at(self.start_step)
        self.log_due = Every(cfg.log_every).start_at(self.start_step)
        self._make_evaluator = evaluator
        self._evaluator: Evaluator | None = None
        self.last_eval: dict[str, float] = {}
        self._last_eval_step = -1
        self._clock_start = time.perf_counter()
        self._eval_seconds = 0.0
        self._wall_before = float(self.restored[1].get("train_wall_s", 0.0)) if self.restored else 0.0

    def _set_aside_newer(self, step: int) -> None:
        """Moves the checkpoints after ``step`` to ``checkpoints/abandoned/`` (pruning would keep them over
        the new ones, and a later resume would pick them)."""
        newer = [p for p in list_checkpoints(self.ckpt_dir) if int(p.stem.split("_")[1]) > step]
        if not newer:
            return
        aside = self.ckpt_dir / ABANDONED
        aside.mkdir(exist_ok=True)
        for sidecar in newer:  # the sidecar first: a half-moved checkpoint is no checkpoint
            for suffix in (".json", ".safetensors"):
                path = sidecar.with_suffix(suffix)
                if path.exists():
                    os.replace(path, aside / path.name)

    @property
    def train_wall_s(self) -> float:
        """Wall-clock seconds spent training so far (over resumes), evaluations excluded."""
        return self._wall_before + time.perf_counter() - self._clock_start - self._eval_seconds

    @property
    def env_seed(self) -> int:
        """Seed for the training envs' reset: ``seed`` for a fresh run, shifted on resume so that a
        resumed run does not replay the scenes it already trained on."""
        return self.cfg.seed + self.start_step

    def evaluate(self, step: int, act: ActFn,
                 env_options: Callable[[dict[str, Any]], dict[str, Any]] | None = None) -> dict[str, float]:
        """Deterministic evaluation on the held-out seeds; logs ``eval/...`` (with ``eval/train_wall_s``, the
        training wall-clock so far without evaluations) and returns the figures.

        ``env_options`` maps the evaluation env's options to those ``act``'s commands need (e.g. a decision
        rule's action mode, :meth:`visnav.envs.decision.DecisionRule.env_kwargs`); used at the first call only.
        """
        if self._evaluator is None:
            if self._make_evaluator is None:
                raise RuntimeError("this run was created without an evaluator")
            kwargs = eval_env_kwargs(self.cfg.env_id, self.cfg.env_kwargs, self.cfg.eval_env_kwargs)
            self._evaluator = self._make_evaluator(kwargs if env_options is None else env_options(kwargs))
        if step == self._last_eval_step:  # e.g. the final evaluation right after a periodic one
            return self.last_eval
        trained = self.train_wall_s  # read before the evaluation, which is not training time
        started = time.perf_counter()
        result = {**self._evaluator(act), "train_wall_s": trained}
        self._eval_seconds += time.perf_counter() - started
        self._last_eval_step = step
        self.logger.scalars({f"eval/{k}": v for k, v in result.items() if np.isfinite(v)}, step)
        self.last_eval = result
        return result

    def save(self, step: int, tensors: dict[str, torch.Tensor], meta: dict[str, Any] | None = None,
             generator: np.random.Generator | None = None) -> Path:
        """Checkpoints ``tensors`` plus the config, RNG states and ``meta`` at ``step``."""
        self.logger.flush()  # the rows up to ``step`` are on disk before the checkpoint that a resume keeps them for
        rng_tensors, rng_meta = rng_state(generator)
        full_meta = {"algo": self.algo, "config": to_dict(self.cfg), "rng": rng_meta,
                     "train_wall_s": self.train_wall_s, **(meta or {})}
        path = save_checkpoint(self.ckpt_dir, step, {**tensors, **rng_tensors}, full_meta, self.cfg.keep_checkpoints)
        self.saved += 1
        return path

    def close(self) -> None:
        """Closes the logger and the evaluation env."""
        self.logger.close()
        if self._evaluator is not None:
            self._evaluator.close()
