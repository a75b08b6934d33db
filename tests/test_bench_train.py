"""``visnav bench train --workers``: the table judges the target on the synchronous mode's ratio only."""

from __future__ import annotations

from visnav.bench.train import workers_markdown


def results(sync_two: float) -> dict:
    return {"recipe": "recipe.yaml", "env": "VisNav-Suite-v0 {}", "machine": "m", "date": "d", "steps": 100,
            "repeats": 3, "rows": [
                {"workers": 0, "mode": "in-process", "sps": 300.0},
                {"workers": 1, "mode": "sync", "sps": 200.0},
                {"workers": 2, "mode": "sync", "sps": 200.0 * sync_two, "ratio_to_one_worker": sync_two,
                 "ratio_range": [sync_two - 0.1, sync_two + 0.1]},
                {"workers": 1, "mode": "async", "sps": 500.0},
                {"workers": 2, "mode": "async", "sps": 500.0, "ratio_to_one_worker": 1.0, "ratio_range": [0.9, 1.1]}]}


def test_the_target_is_judged_on_the_sync_ratio():
    met = workers_markdown(results(1.7)).splitlines()
    assert "| 2 | sync | 340 | 1.70× (1.60–1.80) | ≥ 1.6× (met) |" in met
    assert "| 2 | async | 500 | 1.00× (0.90–1.10) | — |" in met
    assert "| — (in-process) | in-process | 300 | — | — |" in met
    assert "≥ 1.6× (missed)" in workers_markdown(results(1.5))
