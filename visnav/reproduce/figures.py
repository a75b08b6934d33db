"""The figures mirroring the paper's Figs 8–12, as PNG (matplotlib, Agg backend).

Each function takes plain data (DataFrames) and an output path and returns the path. Learning
curves are drawn per algorithm as the mean over seeds with a min–max band; the paper's stated
end values are drawn as dotted reference lines where it states one.

* Fig 8: decision accuracy (a) and macro recall (b) against the expert over training.
* Fig 9: success rate (a, our reading of the paper's "convergence rate") and cumulative training
  wall-clock time (b) over training.
* Fig 10: critic RMSE (a) and MAE (b), normalised by the return range, over training.
* Fig 11: value-function accuracy (a) and policy accuracy (b) over training.
* Fig 12: episode rewards with a sliding average: training episodes (a) and held-out test episodes (b).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from visnav.reproduce import paper_figures as P  # noqa: E402
from visnav.reproduce.presets import OURS as P_OURS  # noqa: E402
from visnav.reproduce.tables import label  # noqa: E402

STEP_LABEL = "training env steps"


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path


def _curve(ax: plt.Axes, frame: pd.DataFrame, column: str, scale: float = 1.0) -> bool:
    """Mean over seeds with a min–max band, one line per agent; False when nothing was drawn."""
    drawn = False
    if frame is None or not len(frame) or column not in frame:
        return False
    for agent, part in frame.groupby("agent", sort=False):
        stats = part.groupby("step")[column].agg(["mean", "min", "max"]).dropna()
        if stats.empty:
            continue
        steps = stats.index.to_numpy(dtype=float)
        line, = ax.plot(steps, stats["mean"] * scale, marker="o", label=label(str(agent)))
        if (part.groupby("step")[column].count() > 1).any():
            ax.fill_between(steps, stats["min"] * scale, stats["max"] * scale, alpha=0.2, color=line.get_color())
        drawn = True
    return drawn


def _finish(ax: plt.Axes, title: str, ylabel: str, drawn: bool, paper: float | None = None,
            paper_label: str = "paper (ours, stated)") -> None:
    ax.set_title(title)
    ax.set_xlabel(STEP_LABEL)
    ax.set_ylabel(ylabel)
    if paper is not None:
        ax.axhline(paper, color="grey", linestyle=":", label=paper_label)
    if not drawn:
        ax.text(0.5, 0.5, "no data in this run", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


def _pair(curves: pd.DataFrame, path: Path, suptitle: str,
          panels: Sequence[tuple[str, str, str, float, float | None]]) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (column, title, ylabel, scale, paper) in zip(axes, panels, strict=True):
        _finish(ax, title, ylabel, _curve(ax, curves, column, scale), paper)
    fig.suptitle(suptitle)
    return _save(fig, path)


def fig8(curves: pd.DataFrame, path: Path) -> Path:
    """Fig 8: decision accuracy and macro recall against the planner's labels (sim test instances)."""
    return _pair(curves, path, "Fig 8: decision accuracy and recall against the expert over training", [
        ("accuracy", "(a) decision accuracy", "accuracy (%)", 1.0, 100 * P.FIG8["accuracy"]),
        ("macro_recall", "(b) macro recall over the 6 actions", "recall (%)", 1.0, 100 * P.FIG8["recall"]),
    ])


def fig9(curves: pd.DataFrame, runtime: pd.DataFrame, path: Path) -> Path:
    """Fig 9: success rate of the checkpoints (a) and cumulative training wall-clock time (b, integrated from
    each run's ``charts/SPS``, see :func:`visnav.reproduce.stages.training_time`)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    _finish(axes[0], "(a) success rate of the greedy policy (sim test instances)", "success rate (%)",
            _curve(axes[0], curves, "nsr"), 100 * P.FIG9["convergence"][P_OURS][0])
    _finish(axes[1], "(b) cumulative training time", "training wall-clock (s)", _curve(axes[1], runtime, "value"))
    fig.suptitle("Fig 9: convergence and runtime")
    return _save(fig, path)


def fig10(curves: pd.DataFrame, path: Path) -> Path:
    """Fig 10: critic RMSE / MAE against the realised return, normalised by the return range."""
    return _pair(curves, path, "Fig 10: value errors over training (normalised by the return range)", [
        ("value_rmse", "(a) value RMSE", "RMSE (fraction of return range)", 1.0, P.FIG10["rmse"]),
        ("value_mae", "(b) value MAE", "MAE (fraction of return range)", 1.0, P.FIG10["mae"]),
    ])


def fig11(curves: pd.DataFrame, path: Path) -> Path:
    """Fig 11: value-function accuracy (|V − G| within 10 % of the return range) and policy accuracy."""
    return _pair(curves, path, "Fig 11: value-function and policy accuracy over training", [
        ("value_accuracy", "(a) value function: |V - G| <= 10 % of range", "share of steps (%)", 100.0,
         100 * P.FIG11["value_accuracy"]),
        ("accuracy", "(b) policy: greedy action = expert action", "accuracy (%)", 1.0,
         100 * P.FIG11["policy_accuracy"]),
    ])


def sliding_average(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return x
    window = max(1, int(window))
    csum = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def _rewards(ax: plt.Axes, series: Mapping[str, np.ndarray], xlabel: str, title: str, ylabel: str) -> None:
    drawn = False
    for name, values in series.items():
        if len(values) == 0:
            continue
        x = np.arange(len(values))
        window = max(2, len(values) // 10)
        raw, = ax.plot(x, values, alpha=0.35, linewidth=0.8, label=f"{name}: actual")
        ax.plot(x, sliding_average(values, window), color=raw.get_color(), linewidth=2,
                label=f"{name}: sliding average ({window})")
        drawn = True
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if not drawn:
        ax.text(0.5, 0.5, "no data in this run", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=8)


def fig12(train_returns: Mapping[str, np.ndarray], test_returns: Mapping[str, np.ndarray], path: Path) -> Path:
    """Fig 12: rewards with a sliding average, training (a) and held-out test episodes (b)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    _rewards(axes[0], train_returns, "data point (logging window, in training order)",
             "(a) training episodes (simulator, train split)", "mean episode return")
    _rewards(axes[1], test_returns, "data point (test episode, in evaluation order)",
             "(b) held-out test episodes (simulator, test split)", "episode return")
    fig.suptitle("Fig 12: reward with sliding average")
    return _save(fig, path)


FIGURES = ("fig8", "fig9", "fig10", "fig11", "fig12")


def main_learning_curve_figure(success: Sequence[tuple[int, float]], wall_s: Mapping[int, float],
                               returns: Sequence[tuple[int, float]], references: Mapping[str, float],
                               curve_episodes: int) -> plt.Figure:
    """The figure of :func:`main_learning_curve` (not saved). Both legends sit below their axes, so no
    legend hides a point or a reference line."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    steps = [s for s, _ in success]
    nsr = [v for _, v in success]
    ax1.plot(steps, nsr, "o-", label=f"short training (first {curve_episodes} test scenarios)")
    for (name, value), (color, style) in zip(references.items(), [("grey", "--"), ("green", ":"), ("black", "-.")],
                                             strict=False):
        ax1.axhline(value, color=color, ls=style, label=f"{name} {value:.1f} %")
    ax1.set_xlabel("environment steps")
    ax1.set_ylabel("navigation success rate on the test split (%)")
    ax1.set_ylim(0, 105)
    ax1.set_title("Learning curve (greedy evaluation)")
    for s, v in zip(steps, nsr, strict=True):
        if s in wall_s:
            ax1.annotate(f"{wall_s[s] / 60:.1f} min", (s, v), textcoords="offset points", xytext=(0, 6), fontsize=8,
                         ha="center")
    ax1.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8, frameon=False)
    if returns:
        x = [s for s, _ in returns]
        y = [v for _, v in returns]
        ax2.plot(x, y, alpha=0.3, label="episode return (training)")
        ax2.plot(x, sliding_average(y, 10), label="sliding average (10)")
    ax2.set_xlabel("environment steps")
    ax2.set_ylabel("episode return")
    ax2.set_title("Training episode returns")
    if returns:
        ax2.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def main_learning_curve(success: Sequence[tuple[int, float]], wall_s: Mapping[int, float],
                        returns: Sequence[tuple[int, float]], references: Mapping[str, float], curve_episodes: int,
                        path: Path) -> Path:
    """The main job's learning curve: test-split success against steps beside the training episode returns.

    Args:
        success: ``(step, success rate in %)`` of the training-time greedy evaluations.
        wall_s: training wall-clock seconds at those steps (annotated on the points).
        returns: ``(step, episode return)`` of the training episodes (drawn with a sliding average of 10).
        references: ``{label: success rate in %}`` drawn as horizontal lines (the planner, the pretrained policy).
        curve_episodes: test scenarios per evaluation (in the legend).
        path: output PNG.
    """
    return _save(main_learning_curve_figure(success, wall_s, returns, references, curve_episodes), path)
