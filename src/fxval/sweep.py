"""Parameter sweeps: one variant over a grid of parameter values, with charts of metric and cost.

``fxval sweep ssao --variant gtao --param slices=2,4,8 --param steps=4,8`` runs the 6 grid points; the
references are shared (a variant's parameters do not change the ground truth) and cached, so nothing is
rendered twice. The report adds, per metric and for the realtime cost, a chart against the first
parameter, one line per combination of the others. With ``--best`` (:mod:`fxval.best`) the grid is searched
for the setting closest to ground truth, and the report holds the declared and the best setting side by side
with the ground truth; its charts are those of the grid's points.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from fxval.errors import InputError
from fxval.inputfiles import plain_number

MAX_GRID_POINTS = 1000  # a sweep's grid points at most: each is a case in the report, with its images
CHARTED = (("ssim", "SSIM"), ("relmse", "relMSE"), ("flip", "FLIP"), ("ms", "realtime ms per frame"))


def parse_param(text: str) -> tuple[str, list[float]]:
    """'radius=0.5,1,2' -> ('radius', [0.5, 1.0, 2.0]). An empty value ('1,,2', '1,') is refused rather than
    skipped: it is a typo, and the grid would silently lack a point."""
    name, sep, values = text.partition("=")
    items = [v.strip() for v in values.split(",")]
    try:
        if not sep or not name.strip() or not all(items):
            raise ValueError
        plain = [v for v in items if plain_number(v) is None and math.isfinite(float(v))]
        if plain:  # '1_0' is 10 to float(), and digits of other scripts are digits to it
            raise InputError(f"--param '{text}': value {plain[0]!r} is not a number (a plain decimal or scientific one, e.g. 0.5 or 2e-4)")
        parsed = [float(v) for v in items]
    except ValueError:
        raise InputError(f"--param '{text}': expected NAME=VALUE[,VALUE...], e.g. radius=0.5,1,2") from None
    bad = [v for v in items if not math.isfinite(float(v))]
    if bad:
        raise InputError(f"--param '{text}': value '{bad[0]}' of '{name.strip()}' is not a finite number")
    twice = [v for i, v in enumerate(items) if float(v) in parsed[:i]]
    if twice:  # one point twice would be two identical cases writing the same folder of the report
        raise InputError(f"--param '{text}': value '{twice[0]}' of '{name.strip()}' is given twice")
    return name.strip(), parsed


def parse_grid(texts: list[str]) -> dict[str, list[float]]:
    """The grid of ``--param`` options, by parameter name; a name given twice is refused (the later one
    would silently replace the earlier)."""
    grid: dict[str, list[float]] = {}
    for text in texts:
        name, values = parse_param(text)
        if name in grid:
            raise InputError(f"--param '{text}': parameter '{name}' given twice")
        grid[name] = values
    points = math.prod(len(v) for v in grid.values())
    if points > MAX_GRID_POINTS:
        raise InputError(f"--param: a grid of {points} points ({' x '.join(str(len(v)) for v in grid.values())}); "
                         f"a sweep takes at most {MAX_GRID_POINTS}")
    return grid


def grid_specs(effect_name: str, variant: str, grid: dict[str, list[float]], *, scene: str | None,
               resolution, quality: str, mode: str | None):
    """One checked case (:func:`fxval.case.make_case`) per grid point and mode (default: the effect's first)."""
    from fxval.case import check_resolution, make_case
    from fxval.effects import effect

    check_resolution(resolution)
    eff = effect(effect_name)
    eff.variant(variant)
    modes = [mode] if mode else list(eff.modes[:1])
    for m in modes:  # a mode the effect lacks is named before any grid point is
        make_case(effect_name, variant, scene, mode=m, resolution=resolution, quality=quality)
    names = list(grid)
    return [make_case(effect_name, variant, scene, mode=m, resolution=resolution, quality=quality,
                      params=dict(zip(names, values)))
            for values in itertools.product(*(grid[n] for n in names)) for m in modes]


def write_charts(folder: Path, cases, grid: dict[str, list[float]]) -> list[str]:
    """PNG charts of each metric and the realtime ms against the first parameter; returns file names."""
    from fxval.plots import pyplot, save_png

    plt = pyplot()
    names = list(grid)
    x_name, others = names[0], names[1:]
    files = []
    for key, label in CHARTED:
        fig, ax = plt.subplots(figsize=(5.6, 3.4), dpi=100)
        for mode in sorted({c.mode for c in cases}):
            for combo in itertools.product(*(grid[n] for n in others)):
                chosen = [c for c in cases if c.mode == mode
                          and all(c.params[n] == v for n, v in zip(others, combo))]
                chosen.sort(key=lambda c: c.params[x_name])
                xs = [c.params[x_name] for c in chosen]
                ys = [c.timings["realtime_ms"]["total"] if key == "ms" else c.metrics[key] for c in chosen]
                tag = ", ".join(f"{n}={v:g}" for n, v in zip(others, combo))
                ax.plot(xs, ys, marker="o", label=" ".join(t for t in (mode, tag) if t))
        ax.set_xlabel(x_name)
        ax.set_ylabel(label)
        if key == "relmse":
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        name = f"{key}_vs_{x_name}.png"
        save_png(fig, folder / name)
        files.append(name)
    return files


def write_sweep(target: Path, cases, sweep: dict) -> dict:
    """The sweep's files in the report folder ``target`` (its charts; a best search's pictures); returns
    ``sweep`` with their paths, as ``results.json`` holds it."""
    from fxval.best import Point, columns

    best = sweep.get("best")
    charted = [Point(**p) for p in best["points"] if p["source"] == "grid"] if best else cases
    charts = write_charts(target / "sweep", charted, sweep["params"])
    out = {**sweep, "charts": [f"sweep/{name}" for name in charts]}
    if best:
        out["best"] = {**best, "columns": columns(target, cases, best)}
    return out
