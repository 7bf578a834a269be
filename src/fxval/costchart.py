"""Quality against cost: each effect's variants on one chart, with the Pareto front marked.

A variant is on the front when no other variant of the same comparison (scene, mode, resolution) is at
least as good on both axes and better on one: lower FLIP (the error a viewer sees) for fewer realtime
milliseconds per frame.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

from fxval.results import CaseResult

__all__ = ["pareto_front", "comparison_groups", "cost_chart", "write_cost_chart", "case_label"]

QUALITY = ("flip", "FLIP (lower is better)")


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points that no other point dominates, both coordinates minimised, in input order.

    A point dominates another when it is no worse in both coordinates and better in at least one.
    Points with a non-finite coordinate are never on the front.
    """
    finite = [i for i, (x, y) in enumerate(points) if math.isfinite(x) and math.isfinite(y)]
    front = []
    for i in finite:
        xi, yi = points[i]
        dominated = any(
            points[j][0] <= xi and points[j][1] <= yi and (points[j][0] < xi or points[j][1] < yi)
            for j in finite if j != i
        )
        if not dominated:
            front.append(i)
    return front


def _cost(case: CaseResult) -> float:
    value = ((case.timings or {}).get("realtime_ms") or {}).get("total")
    return float(value) if isinstance(value, (int, float)) else math.nan


def _quality(case: CaseResult) -> float:
    value = (case.metrics or {}).get(QUALITY[0])
    return float(value) if isinstance(value, (int, float)) else math.nan


def case_label(case: CaseResult) -> str:
    return f"{case.variant} {case.overrides}".strip()


def comparison_groups(cases: list[CaseResult]) -> dict[tuple, list[CaseResult]]:
    """Cases that can be ranked against each other: same scene, mode and resolution."""
    groups: dict[tuple, list[CaseResult]] = defaultdict(list)
    for case in cases:
        groups[(case.scene, case.mode, tuple(case.resolution))].append(case)
    return dict(groups)


def front_of(cases: list[CaseResult]) -> list[CaseResult]:
    """The cases of one comparison group on its Pareto front, cheapest first."""
    front = [cases[i] for i in pareto_front([(_cost(c), _quality(c)) for c in cases])]
    return sorted(front, key=_cost)


def cost_chart(effect: str, cases: list[CaseResult]):
    """The figure of FLIP against realtime ms for ``cases`` (one effect): one colour per comparison
    group (:func:`fxval.plots.distinct_colours`), its Pareto front as a staircase, the legend outside."""
    from fxval.plots import distinct_colours, legend_outside, pyplot

    fig, ax = pyplot().subplots(figsize=(6.4, 3.8), dpi=100)
    groups = sorted(comparison_groups(cases).items())
    for colour, ((scene, mode, res), members) in zip(distinct_colours(len(groups)), groups):
        front = front_of(members)
        tag = f"{scene}, {mode.replace('_', ' ')}, {res[0]}x{res[1]}"
        for case in members:
            on = case in front
            ax.scatter([_cost(case)], [_quality(case)], s=46, color=colour, zorder=3,
                       facecolors=colour if on else "white", linewidths=1.5)
            ax.annotate(case_label(case), (_cost(case), _quality(case)), textcoords="offset points",
                        xytext=(5, 4), fontsize=8)
        if front:
            xs, ys = [_cost(c) for c in front], [_quality(c) for c in front]
            # The front as a staircase: what the best variant achieves for a given budget.
            ax.step(xs, ys, where="post", color=colour, linewidth=1.2, label=f"Pareto front: {tag}")
    ax.set_xlabel("realtime ms per frame")
    ax.set_ylabel(QUALITY[1])
    ax.set_title(f"{effect}: quality against cost (filled: on the front)", fontsize=10)
    ax.grid(True, alpha=0.3)
    legend_outside(ax)
    ax.margins(0.15)
    return fig


def write_cost_chart(path: Path, effect: str, cases: list[CaseResult]) -> None:
    """A PNG chart of FLIP against realtime ms for ``cases`` (one effect), front marked per group."""
    from fxval.plots import save_png

    save_png(cost_chart(effect, cases), path)
