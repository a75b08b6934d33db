"""Write result tables (lists of row dicts or DataFrames) as Markdown and CSV.

Both formats use the same number format: floats with a fixed number of decimals (per table
or per column; known count columns such as ``episodes`` as integers, see
:data:`COLUMN_DIGITS`), integers as integers, booleans as ``yes`` / ``no``. Missing values (NaN,
None) are written as an empty CSV cell and as ``–`` in Markdown.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from visnav.util import atomic_write_text

Rows = Sequence[Mapping[str, Any]] | pd.DataFrame
Digits = int | Mapping[str, int]

DEFAULT_DIGITS = 2
MARKDOWN_MISSING = "–"

COLUMN_DIGITS: dict[str, int] = {
    "episodes": 0,
    "seed": 0,
    "steering_reversals": 0,
    "response_events": 0,
    "response_events_unanswered": 0,
    "faults": 0,
    "faults_unrecovered": 0,
    "labelled_steps": 0,
    "value_rmse": 3,
    "value_mae": 3,
    "distance_km": 3,
    "p_value": 4,
    "p_adj": 4,
}
"""Built-in decimals for known columns (counts as integers, normalised errors and p-values
with more places); an explicit per-column ``digits`` mapping overrides these."""


def rows_to_frame(rows: Rows, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """A DataFrame from row dicts (or a DataFrame), with ``columns`` selected in that order.

    Columns are the union of the rows' keys in first-seen order unless ``columns`` is given.
    """
    frame = rows.copy() if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    if columns is not None:
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise KeyError(f"columns not in the rows: {missing}")
        frame = frame[list(columns)]
    return frame


def _digits_for(column: str, digits: Digits) -> int:
    if isinstance(digits, Mapping):
        return int(digits.get(column, COLUMN_DIGITS.get(column, DEFAULT_DIGITS)))
    return int(COLUMN_DIGITS.get(column, digits))


def format_value(value: Any, digits: int = DEFAULT_DIGITS, missing: str = "") -> str:
    """Format one cell: fixed decimals for floats, plain integers, yes/no for bools."""
    if value is None:
        return missing
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, Integral):
        return str(int(value))
    if isinstance(value, Real):
        number = float(value)
        if math.isnan(number):
            return missing
        if math.isinf(number):
            return "inf" if number > 0 else "-inf"
        text = f"{number:.{digits}f}"
        return f"{0.0:.{digits}f}" if float(text) == 0 else text  # no "-0.00"
    return str(value)


def format_frame(frame: pd.DataFrame, digits: Digits = DEFAULT_DIGITS, missing: str = "") -> pd.DataFrame:
    """The frame with every cell formatted as a string by :func:`format_value`."""
    out = pd.DataFrame(index=frame.index)
    for column in frame.columns:
        places = _digits_for(str(column), digits)
        out[column] = [format_value(v, places, missing) for v in frame[column].tolist()]
    return out


def _is_numeric_column(values: Sequence[Any]) -> bool:
    present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return bool(present) and all(isinstance(v, Real) and not isinstance(v, (bool, np.bool_)) for v in present)


def _escape_markdown(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(rows: Rows, columns: Sequence[str] | None = None, digits: Digits = DEFAULT_DIGITS) -> str:
    """A GitHub-flavoured Markdown table; numeric columns are right-aligned."""
    frame = rows_to_frame(rows, columns)
    if frame.columns.empty:
        return ""
    cells = format_frame(frame, digits, missing=MARKDOWN_MISSING)
    header = [_escape_markdown(str(c)) for c in frame.columns]
    align = ["---:" if _is_numeric_column(frame[c].tolist()) else ":---" for c in frame.columns]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    for record in cells.itertuples(index=False):
        lines.append("| " + " | ".join(_escape_markdown(str(v)) for v in record) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: Rows, columns: Sequence[str] | None = None, digits: Digits = DEFAULT_DIGITS) -> str:
    """CSV text with the same number format as :func:`to_markdown` (missing = empty cell)."""
    frame = format_frame(rows_to_frame(rows, columns), digits, missing="")
    return frame.to_csv(index=False, lineterminator="\n")


def write_table(
    rows: Rows,
    path: str | Path,
    columns: Sequence[str] | None = None,
    digits: Digits = DEFAULT_DIGITS,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Write ``path.md`` and ``path.csv`` (any suffix of ``path`` is replaced).

    Args:
        rows: Row dicts or a DataFrame.
        path: Output path stem, e.g. ``run/tables/table2``.
        columns: Columns to write, in order (default: all).
        digits: Decimals for floats, one number or ``{column: digits}`` (others use
            :data:`COLUMN_DIGITS`, then 2).
        title: Optional Markdown heading written above the table.

    Returns:
        The Markdown and CSV paths.
    """
    stem = Path(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    markdown_path, csv_path = stem.with_suffix(".md"), stem.with_suffix(".csv")
    markdown = to_markdown(rows, columns, digits)
    if title:
        markdown = f"### {title}\n\n{markdown}"
    # atomic: the pipeline treats an existing table as a finished stage output
    atomic_write_text(markdown_path, markdown)
    atomic_write_text(csv_path, to_csv(rows, columns, digits))
    return markdown_path, csv_path


def read_csv_table(path: str | Path) -> pd.DataFrame:
    """Read a CSV written by :func:`write_table` back into a DataFrame (numbers parsed)."""
    return pd.read_csv(path, keep_default_na=True)
