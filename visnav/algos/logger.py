"""Run logging: TensorBoard (``SummaryWriter``), a long-format metrics CSV and a tqdm progress bar.

Metric names follow CleanRL: ``charts/SPS``, ``charts/episodic_return``, ``charts/episodic_length``,
``charts/success_rate`` (training episodes), ``eval/success_rate``, ``eval/episodic_return`` (greedy,
held-out seeds), ``losses/...`` and ``charts/learning_rate``, ``charts/epsilon``.
The CSV has one row per value (``step, wall_time, name, value``), so columns never change and a
resumed run appends to the same file. A metric has at most one row per step (a second value at the
same step is dropped), and a run that starts at step ``S`` first removes the rows after ``S``: they
were written by a segment that was killed before its next checkpoint, and are trained again.
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from pathlib import Path

from tqdm import tqdm

from visnav.util import atomic_write_text

_HEADER = ["step", "wall_time", "name", "value"]


class RunLogger:
    """Writes scalars to TensorBoard and ``metrics.csv``, aggregates episodes, drives the progress bar.

    Args:
        out: the run folder (``tb/`` and ``metrics.csv`` are created in it).
        total_steps: env steps of the whole run (for the progress bar).
        start_step: env steps already done (resume): rows and TensorBoard events after it are dropped.
        progress: show a tqdm bar on stderr.
    """

    def __init__(self, out: str | Path, total_steps: int, start_step: int = 0, progress: bool = True) -> None:
        from torch.utils.tensorboard import SummaryWriter

        out = Path(out)
        tb = out / "tb"
        # TensorBoard hides the events of an earlier writer at steps >= purge_step
        self.writer = SummaryWriter(str(tb), purge_step=start_step + 1 if tb.is_dir() else None)
        path = out / "metrics.csv"
        self._written: dict[str, int] = {}  # metric -> the last step it has a row for
        if path.exists():
            self._keep_until(path, start_step)
        new = not path.exists()
        self._csv_file = path.open("a", newline="")
        self._csv = csv.writer(self._csv_file)
        if new:
            self._csv.writerow(_HEADER)
        self._bar_args = {"total": total_steps, "initial": start_step, "unit": "step", "dynamic_ncols": True,
                          "disable": not progress, "smoothing": 0.05}
        self._bar: tqdm | None = None  # created on the first progress() so that early errors print alone
        self._episodes: list[tuple[float, int, bool | None]] = []
        self._last_time = time.perf_counter()
        self._last_step = start_step
        self._bar_step = start_step
        self.latest: dict[str, float] = {}

    def _keep_until(self, path: Path, start_step: int) -> None:
        """Rewrites ``metrics.csv`` (atomically) without the rows after ``start_step`` and a row cut short."""
        with path.open(newline="") as fh:
            text = fh.read()
        rows = list(csv.reader(io.StringIO(text)))[1:]
        kept = []
        for row in rows:
            try:
                step = int(row[0])
            except (IndexError, ValueError):  # cut by a kill mid-write
                continue
            if step <= start_step and len(row) == len(_HEADER):
                kept.append(row)
                self._written[row[2]] = max(step, self._written.get(row[2], step))
        if len(kept) != len(rows) or not text.endswith("\n"):  # rows appended after a cut one would join it
            rewritten = io.StringIO()
            csv.writer(rewritten).writerows([_HEADER, *kept])
            atomic_write_text(path, rewritten.getvalue())

    def scalar(self, name: str, value: float, step: int) -> None:
        """Records one value (TensorBoard + CSV); a metric's second value at the same step is dropped."""
        if self._written.get(name) == step:
            return
        self._written[name] = step
        value = float(value)
        self.latest[name] = value
        self.writer.add_scalar(name, value, step)
        self._csv.writerow([step, f"{time.time():.3f}", name, repr(value)])

    def scalars(self, values: dict[str, float], step: int) -> None:
        """Records several values."""
        for name, value in values.items():
            self.scalar(name, value, step)

    def episode(self, ret: float, length: int, success: bool | None) -> None:
        """Adds one finished training episode (aggregated until the next :meth:`log_window`)."""
        self._episodes.append((ret, length, success))

    def note(self, message: str) -> None:
        """Prints one line on stderr (above the progress bar), e.g. that a rollout worker was replaced."""
        tqdm.write(message, file=sys.stderr)

    def progress(self, step: int) -> None:
        """Moves the progress bar to ``step``."""
        if self._bar is None:
            self._bar = tqdm(**self._bar_args)
        if step > self._bar_step:
            self._bar.update(step - self._bar_step)
            self._bar_step = step

    def log_window(self, step: int) -> dict[str, float]:
        """Writes ``charts/SPS`` and the episode means since the last call; returns what it wrote."""
        now = time.perf_counter()
        values: dict[str, float] = {}
        if step > self._last_step:
            values["charts/SPS"] = (step - self._last_step) / max(now - self._last_time, 1e-9)
        if self._episodes:
            rets, lens, succ = zip(*self._episodes, strict=True)
            values["charts/episodic_return"] = sum(rets) / len(rets)
            values["charts/episodic_length"] = sum(lens) / len(lens)
            known = [s for s in succ if s is not None]
            if known:
                values["charts/success_rate"] = 100.0 * sum(known) / len(known)  # in %, as every visnav rate
            self._episodes.clear()
        self.scalars(values, step)
        self._last_time, self._last_step = now, step
        shown = {k.split("/")[-1]: v for k, v in self.latest.items()
                 if k in ("charts/SPS", "charts/episodic_return", "charts/success_rate", "eval/success_rate")}
        if self._bar is not None:
            self._bar.set_postfix({k: (f"{v:.3g}" if math.isfinite(v) else v) for k, v in shown.items()}, refresh=False)
        self._csv_file.flush()
        return values

    def flush(self) -> None:
        """Writes what is buffered to ``metrics.csv`` and the TensorBoard events."""
        self._csv_file.flush()
        self.writer.flush()

    def close(self) -> None:
        """Flushes and closes the writers and the bar."""
        if self._bar is not None:
            self._bar.close()
        self.writer.close()
        self._csv_file.close()
