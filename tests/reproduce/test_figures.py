"""The main job's learning-curve figure: its legends hide no point and no reference line."""

from __future__ import annotations

import matplotlib.pyplot as plt

from visnav.reproduce.figures import main_learning_curve, main_learning_curve_figure


def test_learning_curve_legends_sit_outside_the_data(tmp_path):
    # points low on the right, where the legend once sat ("lower right"), and two reference lines
    success = [(1_000, 5.0), (2_000, 12.0), (3_000, 20.0), (4_000, 40.0)]
    returns = [(s, float(s) / 100) for s in range(100, 4_100, 100)]
    fig = main_learning_curve_figure(success, {4_000: 150.0}, returns, {"planner": 98.5, "pretrained": 81.0}, 40)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    figure_box = fig.get_window_extent(renderer)
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None
        box = legend.get_window_extent(renderer)
        assert not box.overlaps(ax.get_window_extent(renderer)), ax.get_title()  # below the plotting area
        assert figure_box.x0 <= box.x0 and box.x1 <= figure_box.x1 and figure_box.y0 <= box.y0  # not cut off
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts == ["short training (first 40 test scenarios)", "planner 98.5 %", "pretrained 81.0 %"]
    # the success points are drawn in percent as given
    assert list(fig.axes[0].get_lines()[0].get_ydata()) == [5.0, 12.0, 20.0, 40.0]
    plt.close(fig)
    path = main_learning_curve(success, {}, returns, {"planner": 98.5}, 40, tmp_path / "curve.png")
    assert path.stat().st_size > 5_000
