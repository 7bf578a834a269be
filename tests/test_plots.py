"""Charts of many lines (fxval.plots): distinct colours, and legends outside the axes where they hide no data."""

from __future__ import annotations

import io
import itertools

import numpy as np
from matplotlib.colors import to_rgb
from PIL import Image

from fxval.costchart import cost_chart
from fxval.plots import CYCLE_LENGTH, distinct_colours, pyplot, save_png
from fxval.results import CaseResult


def _lab(rgb) -> np.ndarray:
    from skimage.color import rgb2lab

    return rgb2lab(np.asarray(rgb, dtype=np.float64).reshape(1, -1, 3))[0]


def _closest_pair(rgb) -> float:
    """The smallest CIE76 distance between two of the colours."""
    lab = _lab(rgb)
    return min(float(np.linalg.norm(a - b)) for a, b in itertools.combinations(lab, 2))


def test_distinct_colours_stay_apart_beyond_ten():
    assert _closest_pair(distinct_colours(12)) > 15  # tab10 wraps at 10: its 11th colour is its 1st
    assert _closest_pair(distinct_colours(CYCLE_LENGTH)) > 8


def _sweep_like(n: int):
    """A chart as fxval.sweep draws one: n lines with markers, the legend where matplotlib puts it."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.6, 3.4), dpi=100)
    x = np.arange(6.0)
    for k in range(n):
        ax.plot(x, 1.0 + 0.02 * k + 0.001 * x, marker="o", label=f"isolated, steps={k}")  # a band of lines
    ax.legend(fontsize=7)
    return fig, ax


def test_twelve_lines_have_twelve_colours_and_the_legend_hides_nothing(tmp_path):
    fig, ax = _sweep_like(12)
    colours = [to_rgb(line.get_color()) for line in ax.get_lines()]
    assert len(set(colours)) == 12 and _closest_pair(colours) > 15
    path = tmp_path / "chart.png"
    save_png(fig, path)
    fig.canvas.draw()  # (closed, but its artists keep the places the saved image has)
    legend = ax.get_legend()
    assert len(legend.get_texts()) == 12
    frame, box, page = ax.get_window_extent(), legend.get_window_extent(), fig.bbox
    assert box.x0 >= frame.x1  # right of the axes: over no data
    assert box.x1 <= page.x1 + 1 and box.y0 >= page.y0 - 1  # inside the image, not cut off
    assert frame.width > 0.4 * page.width  # and the data keeps most of the chart
    assert Image.open(path).width >= box.x1 - frame.x0  # the saved image holds the axes and the legend


def test_a_legend_turned_off_stays_off(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1], label="a line")
    save_png(fig, tmp_path / "none.png")
    assert ax.get_legend() is None


def _case(variant, scene, ms, flip):
    return CaseResult("bloom", variant, scene, "isolated", (64, 36), "draft", {}, None, 1.0,
                      {"flip": flip}, {}, {}, [], True, timings={"realtime_ms": {"total": ms}})


def test_cost_chart_colours_each_comparison_and_keeps_its_legend_outside(tmp_path):
    cases = [_case(v, f"scene{k}", 1.0 + i + k, 0.1 / (1 + i)) for k in range(12) for i, v in enumerate(("a", "b"))]
    fig = cost_chart("bloom", cases)
    ax = fig.axes[0]
    steps = [line.get_color() for line in ax.get_lines()]
    assert len(steps) == 12 and len({tuple(np.round(c, 4)) for c in steps}) == 12
    fig.canvas.draw()
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    pyplot().close(fig)
