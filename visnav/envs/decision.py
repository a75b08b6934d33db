"""Decision rules: how a discrete actor's action distribution becomes the command the env executes.

* ``argmax`` — the most probable of the 6 discrete actions (greedy).
* ``interpolation`` — the paper's action interpolation: the wheel command is the probability-weighted
  mean of the 6 actions' wheel commands, exponentially smoothed over decisions. It runs in the env's
  ``action.mode: interpolation`` (:class:`visnav.envs.action.InterpolatedActions`), whose Box action
  holds one score per discrete action in [−1, 1] and applies ``softmax(temperature · score)``; the rule
  hands it ``log π(a | s) / SCORE_TEMPERATURE`` with the env's temperature set to the same value, so
  the env's softmax gives back the policy's own probabilities (exactly, for every action likelier than
  e^−30).

Why a rule beyond arg-max: where the planner's first-action costs nearly tie (straight against a slight
turn, a few hundredths of a cost unit apart), the imitating policy splits its probability between
them, and the arg-max then drives straight every time while the planner drifts aside for a dozen
decisions in a row; the weighted mean keeps part of that drift (docs/research-log.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from visnav.config import ConfigError

DECISION_RULES = ("argmax", "interpolation")

SCORE_TEMPERATURE = 30.0
"""Softmax temperature of the interpolation env and divisor of the log-probabilities handed to it."""


@dataclass(frozen=True)
class DecisionRule:
    """A decision rule for a 6-action softmax policy.

    Attributes:
        name: ``argmax`` or ``interpolation``.
        smoothing: interpolation only: weight of the previous wheel command in the exponential smoothing
            (0 = none; the env's ``interpolation_smoothing``).
    """

    name: str = "argmax"
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        if self.name not in DECISION_RULES:
            raise ConfigError(f"decision rule {self.name!r} is not one of {', '.join(DECISION_RULES)}")
        if not 0.0 <= self.smoothing < 1.0:
            raise ConfigError(f"interpolation smoothing {self.smoothing} must be in [0, 1)")

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> DecisionRule:
        """The rule a run's config names (``decision_rule``, ``interpolation_smoothing``); arg-max if absent."""
        name = config.get("decision_rule", "argmax")
        return cls(name, float(config.get("interpolation_smoothing", 0.0)) if name == "interpolation" else 0.0)

    @property
    def continuous(self) -> bool:
        """True when the command is the interpolation env's score vector rather than an action index."""
        return self.name == "interpolation"

    def env_kwargs(self, base: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """``base`` env options with the action mode this rule's commands need (a copy)."""
        merged = dict(base or {})
        if not self.continuous:
            return merged
        merged.pop("action_mode", None)
        merged["action"] = {**dict(merged.get("action") or {}), "mode": "interpolation",
                            "interpolation_temperature": SCORE_TEMPERATURE,
                            "interpolation_smoothing": self.smoothing}
        return merged

    def commands(self, logits: np.ndarray) -> np.ndarray:
        """Commands for a batch of actor logits (B, 6): action indices (B,) or float32 scores (B, 6)."""
        logits = np.asarray(logits, dtype=np.float64)
        if not self.continuous:
            return logits.argmax(axis=-1)
        shifted = logits - logits.max(axis=-1, keepdims=True)
        log_probs = shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))
        return np.clip(log_probs / SCORE_TEMPERATURE, -1.0, 1.0).astype(np.float32)

    def command(self, logits: np.ndarray) -> int | np.ndarray:
        """The command for one observation's logits (6,): an ``int`` action, or the float32 scores (6,)."""
        command = self.commands(np.asarray(logits)[None])[0]
        return command if self.continuous else int(command)

    @staticmethod
    def discrete_action(command: np.ndarray) -> int:
        """The discrete action a command stands for in the metrics: its most probable action."""
        arr = np.asarray(command).reshape(-1)
        return int(arr[0]) if arr.size == 1 else int(np.argmax(arr))
