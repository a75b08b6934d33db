"""Markdown / CSV table writing."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from visnav.eval.tables import format_value, read_csv_table, to_csv, to_markdown, write_table

ROWS = [
    {"algo": "improved-reinforce", "nsr": 92.5, "episodes": 200, "stability": 93.456, "ok": True},
    {"algo": "dqn|v2", "nsr": float("nan"), "episodes": np.int64(200), "stability": -0.0004, "ok": False},
]


@pytest.mark.parametrize(
    ("value", "digits", "text"),
    [
        (92.5, 2, "92.50"),
        (93.456, 1, "93.5"),
        (-0.0004, 2, "0.00"),
        (3, 2, "3"),
        (np.int64(7), 2, "7"),
        (np.float32(0.125), 3, "0.125"),
        (True, 2, "yes"),
        (None, 2, ""),
        (float("nan"), 2, ""),
        (float("inf"), 2, "inf"),
        ("sim", 2, "sim"),
        (1234.5678, 0, "1235"),
    ],
)
def test_format_value(value, digits, text):
    assert format_value(value, digits) == text


def test_markdown_layout():
    text = to_markdown(ROWS, digits={"stability": 1})
    lines = text.splitlines()
    assert lines[0] == "| algo | nsr | episodes | stability | ok |"
    assert lines[1] == "| :--- | ---: | ---: | ---: | :--- |"
    assert lines[2] == "| improved-reinforce | 92.50 | 200 | 93.5 | yes |"
    assert lines[3] == "| dqn\\|v2 | – | 200 | 0.0 | no |"
    assert to_markdown(ROWS, columns=["nsr", "algo"]).splitlines()[0] == "| nsr | algo |"
    with pytest.raises(KeyError):
        to_markdown(ROWS, columns=["missing"])


def test_csv_uses_the_same_format_and_round_trips(tmp_path):
    text = to_csv(ROWS)
    assert text.splitlines()[1] == "improved-reinforce,92.50,200,93.46,yes"
    assert text.splitlines()[2] == "dqn|v2,,200,0.00,no"
    md_path, csv_path = write_table(ROWS, tmp_path / "tables" / "table2.csv", title="Table 2")
    assert md_path.name == "table2.md" and csv_path.name == "table2.csv"
    assert md_path.read_text().startswith("### Table 2\n\n| algo |")
    frame = read_csv_table(csv_path)
    assert frame.loc[0, "nsr"] == pytest.approx(92.5)
    assert math.isnan(frame.loc[1, "nsr"])
    assert frame["episodes"].tolist() == [200, 200]


def test_dataframe_input_matches_rows():
    assert to_markdown(pd.DataFrame(ROWS)) == to_markdown(ROWS)
    assert to_csv(pd.DataFrame(ROWS), digits=3) == to_csv(ROWS, digits=3)
    assert to_markdown([]) == ""


def test_metric_rows_format_counts_as_integers(make_trace):
    from visnav.eval.metrics import aggregate_by

    rows = aggregate_by([make_trace(), make_trace(seed=1)], keys=("algo", "suite"))
    line = to_markdown(rows, columns=["algo", "episodes", "nsr", "value_rmse"]).splitlines()[2]
    assert line == "| improved-reinforce | 2 | 100.00 | – |"
    assert to_csv(rows, columns=["episodes", "nsr"], digits=1).splitlines()[1] == "2,100.0"
    assert to_csv(rows, columns=["episodes"], digits={"episodes": 2}).splitlines()[1] == "2.00"
