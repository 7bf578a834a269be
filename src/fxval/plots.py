"""Writing matplotlib figures for reports (no display; atomic PNG writes).

Every chart of a report (sweeps, quality against cost, an effect's own plots) gets distinct colours
however many lines it has, and its legend outside the axes, where it hides no data: :func:`pyplot` sets
the colour cycle to :func:`distinct_colours`, and :func:`save_png` moves each legend to the right of its
axes and saves the figure with the legend included.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

__all__ = ["pyplot", "save_png", "distinct_colours", "legend_outside", "CYCLE_LENGTH"]

# Colours of the cycle before it repeats: a sweep of a 12 x 4 grid has 48 lines.
CYCLE_LENGTH = 48
LEGEND_ROWS = 20  # legend entries per column before another column is added


def distinct_colours(n: int) -> list[tuple[float, float, float]]:
    """``n`` colours, each as far from the others as can be: colorcet's Glasbey palette, whose first ten
    are matplotlib's own (tab10), then 246 more chosen one by one for distance from those before.

    Parameters
    ----------
    n : int
        How many colours (at most 256).

    Returns
    -------
    list of tuple
        RGB in [0, 1].
    """
    import colorcet

    if not 0 <= n <= len(colorcet.glasbey_category10):
        raise ValueError(f"distinct_colours({n}): 0 to {len(colorcet.glasbey_category10)} colours")
    return [tuple(float(v) for v in rgb) for rgb in colorcet.glasbey_category10[:n]]


def pyplot():
    """matplotlib.pyplot on the Agg backend (headless), with :func:`distinct_colours` as the colour cycle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from cycler import cycler

    plt.rcParams["axes.prop_cycle"] = cycler(color=distinct_colours(CYCLE_LENGTH))
    return plt


def legend_outside(ax, handles=None, labels=None, *, fontsize: float = 7):
    """The legend of ``ax`` to the right of the axes, top-aligned, in as many columns as its length needs.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes.
    handles, labels : list, optional
        The legend's entries (default: the axes' labelled artists).
    fontsize : float
        The entries' font size.

    Returns
    -------
    matplotlib.legend.Legend or None
        The legend; None when nothing is labelled.
    """
    if handles is None or labels is None:
        handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    return ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                     fontsize=fontsize, ncols=math.ceil(len(handles) / LEGEND_ROWS), frameon=False)


def _legends_outside(fig) -> None:
    """Each axes' legend, wherever it was put, moved outside (with its own entries and font size)."""
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        texts = legend.get_texts()
        size = texts[0].get_fontsize() if texts else 7
        legend_outside(ax, list(legend.legend_handles), [t.get_text() for t in texts], fontsize=size)


def save_png(fig, path: Path) -> None:
    """Write ``fig`` as a PNG (atomically), its legends outside the axes and inside the image, and close it."""
    from fxval.files import atomic_write_bytes

    _legends_outside(fig)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    pyplot().close(fig)
    atomic_write_bytes(path, _in_a_palette(buf.getvalue()))


def _in_a_palette(png: bytes) -> bytes:
    """An opaque chart's PNG in 256 colours (median cut, not dithered): its lines, marks and text keep
    their colours, only anti-aliased edges come within a few levels, at a third of the bytes (a report
    holds a chart or two per case). Anything else unchanged."""
    from PIL import Image

    chart = Image.open(io.BytesIO(png))
    if chart.mode == "RGBA" and chart.getextrema()[3][0] < 255:
        return png
    fewer = chart.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    fewer.save(out, format="PNG", optimize=True)
    return out.getvalue()
