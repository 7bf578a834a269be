"""The best setting of a variant: the grid point of its parameters closest to ground truth.

``fxval sweep EFFECT --variant V --param NAME=v1,v2,... --best [--refine N]`` evaluates the grid (and the
variant's declared setting, the paper's, wherever it lies), then ``N`` rounds of refinement, each a grid of
at most three values per parameter around the best so far: the best value and the midpoints between it and
its neighbours (geometric where both are positive, so that 100 and 400 give 200; rounded for integer
parameters). A search costs at most ``grid + 1 + N * 3^k`` cases (``k`` parameters); every point shares the
one reference and its noise-floor twin (cached), and each realtime output is cached by content.

The criterion: the lowest relMSE against the reference; points within the reference's own noise floor of
the lowest relMSE (two independent references differ by that much) are tied, and the highest SSIM among
them wins (then the lower relMSE). A point that could not be computed, or whose relMSE or SSIM is not a
finite number, is never the best; when no point is measurable there is no best (fail closed).

The report then holds the declared setting and the best one as cases, and a section that shows the
declared setting, the best setting and the ground truth side by side: their images (the one tonemap of
:func:`fxval.compare.tonemap`) and their metrics, figures and realtime ms; the ground truth's column holds
its noise floor (the reference against its independent twin).
"""

from __future__ import annotations

import html
import itertools
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from fxval.errors import CaseError, InputError

MAX_REFINE = 4  # rounds of refinement one search may ask for: each is up to 3^k further cases
CRITERION = ("lowest relMSE; points within the reference's noise floor of the lowest relMSE are tied, the "
             "highest SSIM among them wins")
PICTURES = (("paper", "declared setting"), ("best", "best setting"), ("reference", "ground truth"))


@dataclass(frozen=True)
class Point:
    """One evaluated setting of the variant's parameters (all of them, resolved) and what it measured."""

    params: dict
    mode: str
    status: str
    metrics: dict
    noise_floor: dict
    figures: dict
    timings: dict
    source: str  # "grid", "declared" (the variant's own setting, off the grid) or "refine N"

    @classmethod
    def of(cls, case, source: str) -> "Point":
        return cls(dict(case.params), case.mode, case.status or ("pass" if case.passed else "fail"),
                   dict(case.metrics or {}), dict(case.noise_floor or {}), dict(case.figures or {}),
                   dict(case.timings or {}), source)

    def measurable(self) -> bool:
        """Computed, with a finite relMSE and SSIM: the only points the criterion may choose."""
        values = (self.metrics.get("relmse"), self.metrics.get("ssim"))
        return self.status != "error" and all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


@dataclass(frozen=True)
class BestSearch:
    """A finished search: every point evaluated, the declared setting's point and the best one."""

    effect: str
    variant: str
    mode: str
    points: list[Point]
    declared: Point
    best: Point
    grids: list[dict] = field(default_factory=list)  # the grid of each round, the user's first

    def summary(self) -> dict:
        """The search as plain data (``results.json``'s ``sweep.best``)."""
        return {"criterion": CRITERION, "mode": self.mode, "declared_params": self.declared.params,
                "best_params": self.best.params, "grids": self.grids,
                "points": [asdict(p) for p in self.points]}


def choose_best(points: list[Point]) -> Point:
    """The point the criterion picks (see the module docstring); a CaseError when none is measurable.

    Parameters
    ----------
    points : list of Point
        The evaluated settings, in the order they were evaluated (the first of equals wins).

    Returns
    -------
    Point
        The lowest relMSE, ties within the noise floor broken by the highest SSIM.
    """
    measured = [p for p in points if p.measurable()]
    if not measured:
        raise CaseError("no setting of the search could be measured (every point is an error or not finite)")
    lowest = min(p.metrics["relmse"] for p in measured)
    floor = min((p.noise_floor.get("relmse") for p in measured), key=_or_zero)
    tied = [p for p in measured if p.metrics["relmse"] <= lowest + _or_zero(floor)]
    return max(tied, key=lambda p: (p.metrics["ssim"], -p.metrics["relmse"]))


def _or_zero(value) -> float:
    """A noise floor that is not a finite non-negative number counts as none (no tie but exact equality)."""
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) and value > 0 else 0.0


def refined_grid(grid: dict[str, list[float]], centre: dict, declared: dict) -> dict[str, list[float]]:
    """At most three values per parameter: ``centre``'s and the midpoints to its neighbours in ``grid``.

    Parameters
    ----------
    grid : dict
        The previous round's values of each parameter.
    centre : dict
        The best setting so far (every parameter's value).
    declared : dict
        The variant's :class:`fxval.effects.Param` by name: an integer parameter's midpoints are rounded.

    Returns
    -------
    dict
        The next round's values of each parameter, sorted, without duplicates.
    """
    out = {}
    for name, values in grid.items():
        ordered = sorted(set(float(v) for v in values) | {float(centre[name])})
        i = ordered.index(float(centre[name]))
        near = [ordered[j] for j in (i - 1, i + 1) if 0 <= j < len(ordered)]
        mids = [_midpoint(ordered[i], other) for other in near]
        if isinstance(declared[name].default, int):
            mids = [float(round(m)) for m in mids]
        out[name] = sorted({ordered[i], *mids})
    return out


def _midpoint(a: float, b: float) -> float:
    return math.sqrt(a * b) if a > 0 and b > 0 else 0.5 * (a + b)


def search(effect_name: str, variant: str, grid: dict[str, list[float]], *, scene: str | None, resolution,
           quality: str, mode: str | None, refine: int, evaluate: Callable[[list], list]) -> BestSearch:
    """Evaluate ``grid``, the variant's declared setting and ``refine`` rounds around the best.

    Parameters
    ----------
    effect_name, variant : str
        The variant whose parameters are searched.
    grid : dict
        The first round's values of each parameter (``--param``), checked by :func:`fxval.case.make_case`.
    scene, resolution, quality, mode
        As for :func:`fxval.sweep.grid_specs` (one mode: ``mode``, else the effect's first).
    refine : int
        Rounds of refinement, 0 to :data:`MAX_REFINE`.
    evaluate : callable
        ``(list of Case) -> list of CaseResult``, in order: :func:`fxval.run.run` without an output folder.

    Returns
    -------
    BestSearch
    """
    from fxval.case import make_case
    from fxval.effects import effect
    from fxval.sweep import grid_specs

    check_refine(refine)
    specs = grid_specs(effect_name, variant, grid, scene=scene, resolution=resolution, quality=quality, mode=mode)
    declared_spec = make_case(effect_name, variant, scene, mode=specs[0].mode, resolution=resolution,
                              quality=quality)
    params = {p.name: p for p in effect(effect_name).variant(variant).params}
    points = _evaluate(specs, evaluate, "grid", [], params)
    points += _evaluate([declared_spec], evaluate, "declared", points, params)
    grids, current = [dict(grid)], dict(grid)
    for n in range(1, refine + 1):
        current = refined_grid(current, choose_best(points).params, params)
        grids.append(current)
        more = grid_specs(effect_name, variant, current, scene=scene, resolution=resolution, quality=quality,
                          mode=specs[0].mode)
        points += _evaluate(more, evaluate, f"refine {n}", points, params)
    declared = next(p for p in points if p.params == _full(declared_spec, params))
    return BestSearch(effect_name, variant, specs[0].mode, points, declared, choose_best(points), grids)


def _full(spec, params: dict) -> dict:
    """Every parameter of ``spec`` (its overrides over the declared defaults)."""
    return {**{name: p.default for name, p in params.items()}, **dict(spec.params)}


def _evaluate(specs: list, evaluate, source: str, seen: list[Point], params: dict) -> list[Point]:
    """The points of ``specs`` not evaluated before (a refined grid repeats the best so far; the declared
    setting may lie on the grid)."""
    known = [p.params for p in seen]
    fresh = [s for s in specs if _full(s, params) not in known]
    return [Point.of(case, source) for case in evaluate(fresh)] if fresh else []


def check_refine(refine) -> int:
    if isinstance(refine, bool) or not isinstance(refine, int) or not 0 <= refine <= MAX_REFINE:
        raise InputError(f"--refine {refine!r}: expected a whole number of rounds from 0 to {MAX_REFINE}")
    return refine


def settings_of(best: dict) -> list[dict]:
    """The overrides of the two cases the report holds: the declared setting and the best one (once if equal)."""
    declared, chosen = best["declared_params"], best["best_params"]
    return [{}] if chosen == declared else [{}, {k: v for k, v in chosen.items() if declared.get(k) != v}]


def columns(target: Path, cases, best: dict) -> dict:
    """The report's three columns: the declared setting's case, the best setting's, and the ground truth.

    Parameters
    ----------
    target : Path
        The report folder being written (the cases' EXRs are relative to it).
    cases : list of CaseResult
        The report's cases: the declared setting's and the best setting's (one case when they are equal).
    best : dict
        :meth:`BestSearch.summary`.

    Returns
    -------
    dict
        ``paper``, ``best``, ``reference`` -> ``params``, ``metrics``, ``figures``, ``ms``, ``case``,
        ``picture`` (a PNG in ``sweep/``, None where the case has no image).
    """
    by_setting = {(c.mode, _key(c.params)): c for c in cases}
    paper, chosen = (by_setting.get((best["mode"], _key(best[k]))) for k in ("declared_params", "best_params"))
    out = {name: _column(target, case, name, "realtime") for name, case in (("paper", paper), ("best", chosen))}
    ground = _column(target, paper or chosen, "reference", "reference")
    ground.update(params={}, figures={}, ms=None,  # the reference against its independent twin
                  metrics=dict(((paper or chosen).noise_floor or {}) if (paper or chosen) else {}))
    out["reference"] = ground
    return out


def _key(params: dict) -> tuple:
    return tuple(sorted((k, float(v)) for k, v in params.items()))


def _column(target: Path, case, name: str, side: str) -> dict:
    """One column's data, and its picture tonemapped from the case's EXR of ``side`` (with ``--exr``), else
    from the viewer's data of it."""
    from fxval.compare import tonemap
    from fxval.imageio import read_image, write_png
    from fxval.viewdata import decode, read_view

    if case is None:
        return {"params": {}, "metrics": {}, "figures": {}, "ms": None, "case": None, "picture": None}
    picture, images = None, case.images or {}
    exr, view = images.get(side), images.get(f"{side}_view")
    if exr and (target / exr).is_file():
        image = read_image(target / exr)
    elif view and (target / view).is_file():
        image = decode(read_view(target / view)[1])
    else:
        image = None
    if image is not None:
        picture = f"sweep/best-{name}.png"
        write_png(target / picture, tonemap(image, exposure=case.exposure))
    return {"params": dict(case.params), "metrics": dict(case.metrics or {}), "figures": dict(case.figures or {}),
            "ms": (case.timings.get("realtime_ms") or {}).get("total"), "case": case.case_id, "picture": picture}


def best_html(sweep: dict | None) -> str:
    """The report's side-by-side of a best search (``sweep.best``); empty for a plain sweep."""
    best = (sweep or {}).get("best")
    if not best or "columns" not in best:
        return ""
    cols = [best["columns"][name] for name, _ in PICTURES]
    esc = html.escape
    figures = "".join(
        f'<figure><img src="{esc(col["picture"])}" alt="{esc(label)}"><figcaption>{esc(label)}</figcaption></figure>'
        if col["picture"] else f"<figure><p>({esc(label)}: no image)</p></figure>"
        for col, (_, label) in zip(cols, PICTURES))
    head = "".join(f"<th>{esc(label)}</th>" for _, label in PICTURES)
    body = "".join(f"<tr><th>{esc(label)}</th>{''.join(f'<td>{esc(cell)}</td>' for cell in cells)}</tr>"
                   for label, cells in _rows(cols))
    return (f'<div class="best" id="best"><h3>Best setting ({esc(best["mode"])})</h3><p>{esc(best["criterion"])}; '
            f'the ground truth\'s column is its noise floor (the reference against an independent twin).</p>'
            f'<div class="images">{figures}</div><table class="best"><thead><tr><th></th>{head}</tr></thead>'
            f"<tbody>{body}</tbody></table></div>")


def _rows(cols: list[dict]):
    """(label, three cells) per parameter, metric, figure and the realtime ms."""
    dash = "\u2014"

    def cell(value, spec: str = ".4g") -> str:
        return f"{value:{spec}}" if isinstance(value, (int, float)) and math.isfinite(value) else dash

    params = sorted(set(itertools.chain(cols[0]["params"], cols[1]["params"])))
    figures = sorted(set(itertools.chain(cols[0]["figures"], cols[1]["figures"])))
    yield from ((name, [cell(c["params"].get(name), "g") for c in cols]) for name in params)
    yield from ((label, [cell(c["metrics"].get(key)) for c in cols])
                for key, label in (("ssim", "SSIM"), ("relmse", "relMSE"), ("flip", "FLIP")))
    yield from ((name, [cell(c["figures"].get(name)) for c in cols]) for name in figures)
    yield "realtime ms", [cell(c["ms"], ".1f") for c in cols]
