#!/usr/bin/env python3
"""The seed paper's variants at their best, and the regression bounds of its failure-case scenes (issue 19).

``scripts/seed_at_best.py best [--effects dof,bloom,ssao] [--res 640x360] [--refine 1] [--out DIR] [--doc FILE]``
runs, per effect, ``fxval sweep EFFECT --variant seed --param ... --best`` over the grid of :data:`SEARCHES`
(isolated mode where the effect has it: only the algorithm differs) and ``fxval run --effects EFFECT --mode
isolated`` (every variant, on the default scene and the effect's failure-case scenes), and writes ``--doc`` (default
``docs/seed-at-best.md``): per effect, the paper's setting, the best setting and the improved variants, with
SSIM, relMSE, FLIP, the effect's figures and realtime ms. The reports land in ``--out`` (default
``reports/seed-at-best``): ``EFFECT/best/index.html`` shows the paper's setting, the best one and the ground
truth side by side.

``scripts/seed_at_best.py fixes RESULTS_JSON [--doc FILE]`` writes the document's first section from a run's
``results.json`` (the default run, ``make report``): per effect, doing nothing's row, then each of the paper's
variants and proposed fixes on each scene and mode, with its skill, its grade and, where it is no better than
doing nothing, the metrics on which it is worse. The other sections are kept.

``scripts/seed_at_best.py bounds APPROVED_JSON`` prints, as ``thresholds.toml`` tables, the regression bounds
of every case of an ``approved-metrics.json`` (from ``fxval approve --metrics ... --baselines DIR``) with
:func:`fxval.approved.tolerance`, rounded outwards to 3 significant digits: the tables of ``atrium_far_focus``
and ``sunlit_window`` in ``realtime/dof`` and ``realtime/bloom`` were made so.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from datetime import datetime, timezone
from pathlib import Path

# Per effect: the seed variant, its free parameters' first grid (coarse, each spanning the declared value),
# each declared parameter it leaves out and why (every one is searched or left out: checked before anything
# runs), the figures its table shows, and its mode (default isolated: only the algorithm differs).
SEARCHES = {
    "dof": {"variant": "seed", "grid": {"blur_scale": [100, 200, 400, 800, 1600, 3200],
                                        "max_radius": [4, 8, 12, 16, 24], "mix_scale": [1, 4, 16, 64]},
            "left_out": {"running_mix": "a switch to another reading of the paper: the variant seed_running_mix, "
                                        "in the table",
                         "linear_depth": "the paper's own proposed fix: the variant seed_linear, in the table"},
            "figures": ["coc_error_px"]},
    "bloom": {"variant": "seed", "grid": {"threshold": [0.02, 0.2, 1, 4], "radius": [4, 8, 16, 32, 64],
                                          "strength": [0.125, 0.25, 0.5, 1]},
              "left_out": {"inner_weighted": "a switch to the paper's other weighting: the variant "
                                             "seed_inner_weighted, in the table"},
              "figures": ["energy_ratio", "hdr_flip"]},
    "ssao": {"variant": "seed", "grid": {"radius": [0.125, 0.25, 0.5, 1, 2], "samples": [8, 16, 32, 64],
                                         "bias": [0.005, 0.02, 0.05, 0.1]},
             "left_out": {"blur_radius": "the seed has no blur (0); a blurred seed is the variant seed_blur, in "
                                         "the table"},
             "figures": ["mean_bias"]},
    # fur has one mode (end to end: its shells are drawn on the realtime pipeline's own frame).
    "fur": {"variant": "seed", "mode": "end_to_end",
            "grid": {"shell_count": [4, 8, 16, 32, 64], "tip_fade": [0, 0.5, 1], "inner_dark": [0, 0.4, 0.8]},
            "left_out": {}, "figures": ["coverage_iou", "coverage_error"]},
}


def unaccounted(name: str) -> str | None:
    """What is wrong with effect ``name``'s search: a declared parameter of its variant neither searched nor
    left out with a reason, or one named that the variant does not declare; None when nothing is."""
    from fxval.effects import effect

    search = SEARCHES[name]
    declared = {p.name for p in effect(name).variant(search["variant"]).params}
    named = set(search["grid"]) | set(search["left_out"])
    if declared - named:
        return (f"{name}: {search['variant']}'s parameter '{sorted(declared - named)[0]}' is neither searched nor "
                "left out with a reason (scripts/seed_at_best.py SEARCHES)")
    if named - declared:
        return f"{name}: '{sorted(named - declared)[0]}' is not a parameter of {search['variant']}"
    return None
# fxval's exit statuses that end the script: bad input, interrupted, terminated (1, a case that fails its bounds,
# is a finding to tabulate).
STOP = (2, 130, 143)
# The figures each variant's regression bounds hold, and on which side (as the `atrium` tables do).
BOUND_FIGURES = {
    "dof": {"physical": [("coc_error_px", "max"), ("focus_relmse", "max")], "*": [("coc_error_px", "max")]},
    "bloom": {"mipchain": [("hdr_flip", "max"), ("energy_ratio", "min"), ("energy_ratio", "max")],
              "*": [("energy_ratio", "max")]},
}


def run_best(effects: list[str], *, res: str, refine: int, out: Path, doc: Path, reuse: bool = False) -> int:
    """Search each effect's seed, run its variants, write ``doc``; returns fxval's status where it is one of
    :data:`STOP`, else 0.
    ``reuse``: a report already in ``out`` (an effect's search, its variants) is kept, not made again."""
    from fxval.cli import main

    for name in effects:
        problem = unaccounted(name)
        if problem is not None:
            print(f"seed_at_best: {problem}", file=sys.stderr)
            return 2
    sections = []
    for name in effects:
        search = SEARCHES[name]
        params = [a for k, vs in search["grid"].items() for a in ("--param", f"{k}={','.join(map(str, vs))}")]
        common = ["--mode", search.get("mode", "isolated"), "--res", res, "--quiet"]
        commands = {"best": ["sweep", name, "--variant", search["variant"], *params, "--best", "--refine",
                             str(refine), *common], "variants": ["run", "--effects", name, *common]}
        for report, command in commands.items():
            if reuse and (out / name / report / "results.json").is_file():
                continue
            status = main([*command, "--out", str(out / name / report)])
            if status in STOP:
                return status
        best_file = out / name / "best" / "results.json"
        best = json.loads(best_file.read_text())
        variants = json.loads((out / name / "variants" / "results.json").read_text())
        measured_on = datetime.fromtimestamp(best_file.stat().st_mtime, tz=timezone.utc).date().isoformat()
        sections.append((name, section(name, search, best, variants, measured_on)))
    write_doc(doc, res, refine, sections, variants["environment"])
    print(f"wrote {doc}")
    return 0


def section(name: str, search: dict, best: dict, variants: dict, measured_on: str) -> str:
    """One effect's markdown: the search (measured on the date ``measured_on``), and per scene the table of
    its settings and variants."""
    found = best["sweep"]["best"]
    cols = found["columns"]
    grid = "; ".join(f"`{k}` = {', '.join(f'{v:g}' for v in vs)}" for k, vs in found["grids"][0].items())
    changed = ", ".join(f"`{k}` = {v:g}" for k, v in found["best_params"].items()
                        if found["declared_params"].get(k) != v) or "none: the paper's setting is the best"
    measured = [p["metrics"]["relmse"] for p in found["points"] if p["status"] != "error"]
    left_out = "; ".join(f"`{k}`: {why}" for k, why in search["left_out"].items())
    lines = [f"## {name}", "", f"Grid: {grid}; {len(found['points'])} settings evaluated "
             f"({len(found['grids']) - 1} refinement round(s)), relMSE from {min(measured):.4g} to "
             f"{max(measured):.4g}. Best setting: {changed}.{_edges(name, search['variant'], found)}", "",
             f"Left out of the search: {left_out}." if left_out else "Every declared parameter is searched.", "",
             f"Measured {measured_on} on {best['environment'].get('gl_renderer', '?')} with Mitsuba "
             f"`{best['environment'].get('mitsuba_variant', '?')}`.", ""]
    figures = search["figures"]
    head = ["variant", "setting", "SSIM", "relMSE", "FLIP", *figures, "skill", "ms"]
    scenes = sorted({c["scene"] for c in variants["cases"]}, key=lambda s: (s != best["cases"][0]["scene"], s))
    for scene in scenes:
        lines += [f"**{scene}**", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        here = [c for c in variants["cases"] if c["scene"] == scene]
        # The noise floor of this scene's reference (each scene has its own), from any case run on it.
        floor = next(c["noise_floor"] for c in here if c.get("noise_floor"))
        # Doing nothing first: the zero of every row's skill (the sweep's rows measured from it here).
        nothing = next((c for c in here if c.get("skill_grade") == "identity"), None)
        zero = nothing["metrics"] if nothing is not None else {}
        for case in sorted(here, key=lambda c: c.get("skill_grade") != "identity"):
            if case is nothing:
                lines.append(_row(f"{case['variant']} (doing nothing)", _as_column(case), {}, figures, zero, floor,
                                  nothing=True))
        if scene == best["cases"][0]["scene"]:
            lines.append(_row(f"{search['variant']} (paper's setting)", cols["paper"], cols["paper"]["params"],
                              figures, zero, floor))
            lines.append(_row(f"{search['variant']} (best setting)", cols["best"], _changed(found), figures, zero,
                              floor))
        searched = scene == best["cases"][0]["scene"]
        for case in here:
            if case is not nothing and not (searched and case["variant"] == search["variant"]):
                lines.append(_row(case["variant"], _as_column(case), {}, figures, zero, floor))
        lines.append(_row("ground truth (noise floor)", {"metrics": floor, "figures": {}, "ms": None}, None, figures,
                          zero, floor))
        lines.append("")
    return "\n".join(lines + readings(name))


def readings(name: str) -> list[str]:
    """The effect's interpretation choices: per variant, each sentence of the paper it reads (quoted) and how."""
    from fxval.effects import effect

    taken: dict[tuple[str, str], list[str]] = {}  # a reading shared by variants is listed once, with all of them
    for vname, variant in effect(name).variants.items():
        for quoted, reading in variant.readings:
            taken.setdefault((quoted, reading), []).append(vname)
    lines = [f"- {', '.join(f'`{v}`' for v in names)}: \"{quoted}\": {reading}"
             for (quoted, reading), names in taken.items()]
    return ([f"Readings of the paper (the variants' declarations, shown by `fxval effects`):", "", *lines, ""]
            if lines else [])


def _edges(name: str, variant: str, found: dict) -> str:
    """A note naming each best value that sits on an edge of every grid searched (the optimum may lie beyond),
    and whether that edge is the parameter's own limit (declared minimum or maximum: nothing lies beyond)."""
    from fxval.effects import effect

    params = {p.name: p for p in effect(name).variant(variant).params}
    seen = {k: [v for g in found["grids"] for v in g.get(k, [])] for k in found["best_params"]}
    edge = []
    for k, v in found["best_params"].items():
        if not seen[k] or len(set(seen[k])) < 2 or v not in (min(seen[k]), max(seen[k])):
            continue
        high = v >= max(seen[k])
        limit = params[k].maximum if high else params[k].minimum
        edge.append(f"`{k}` = {v:g} ({'highest' if high else 'lowest'} searched"
                    + (", the parameter's declared limit" if limit is not None and v == limit else "") + ")")
    return f" On the grid's edge: {', '.join(edge)}." if edge else " Every best value is inside the grid."


def _changed(found: dict) -> dict:
    return {k: v for k, v in found["best_params"].items() if found["declared_params"].get(k) != v}


def _as_column(case: dict) -> dict:
    return {"metrics": case["metrics"], "figures": case["figures"],
            "ms": (case["timings"].get("realtime_ms") or {}).get("total")}


def _row(label: str, col: dict, setting: dict | None, figures: list[str], zero: dict, floor: dict, *,
         nothing: bool = False) -> str:
    """One table row; its skill is fxval.skill's median against doing nothing's metrics ``zero`` on the same
    scene (with its grade; a dash where the scene has no identity case)."""
    from fxval.skill import headline, measure_skill

    def cell(value, spec=".4g"):
        return f"{value:{spec}}" if isinstance(value, (int, float)) and math.isfinite(value) else "\u2014"

    skill = measure_skill(col["metrics"], zero, floor, identity="none", is_identity=nothing)
    grade = "" if skill.grade == "not_measurable" else f" ({skill.grade.replace('_', ' ')})"
    shown = "\u2014" if setting is None else ", ".join(f"{k}={v:g}" for k, v in setting.items()) or "declared"
    cells = [label, shown, cell(col["metrics"].get("ssim")), cell(col["metrics"].get("relmse")),
             cell(col["metrics"].get("flip")), *[cell(col["figures"].get(f)) for f in figures],
             cell(headline(skill.skill), ".3f") + grade, cell(col["ms"], ".0f")]
    return "| " + " | ".join(cells) + " |"


FIXES = "Doing nothing, and whether the paper's fixes help"  # the heading of the section `fixes` writes
PAPER_ORIGINS = ("paper", "paper_fix")


def fixes_section(results: dict, source: str) -> str:
    """The section :data:`FIXES` of a run's ``results`` (its ``results.json``, read from ``source``)."""
    from fxval.skill import SKILL_METRICS, describe, error_of, headline

    cases = [c for c in results["cases"] if c.get("status") != "error"]
    zero = {(c["effect"], c["scene"], c["mode"]): c for c in cases if c.get("origin") == "identity"}
    env = results.get("environment") or {}
    lines = [f"## {FIXES}", "",
             f"Made by `scripts/seed_at_best.py fixes {source}` ({len(results['cases'])} cases, "
             f"{'x'.join(str(v) for v in cases[0]['resolution']) if cases else '?'}, {cases[0]['quality'] if cases else '?'} "
             f"references), measured {_measured_at(results)} on {env.get('gl_renderer', '?')} with Mitsuba "
             f"`{env.get('mitsuba_variant', '?')}`. Each effect's doing nothing first (its identity variant: the zero "
             "of skill), then the paper's own variant and each of its proposed fixes, at their declared settings, "
             "on every scene and mode of the run. skill: the median over SSIM (as 1 - SSIM), RMSE, relMSE and "
             "FLIP of `1 - error / doing nothing's error`; where a variant is no better than doing nothing, the "
             "metrics on which its error is larger are listed with doing nothing's.", ""]
    for effect in sorted({c["effect"] for c in cases}):
        rows = [c for c in cases if c["effect"] == effect and c.get("origin") in PAPER_ORIGINS]
        nothing = sorted((k, c) for k, c in zero.items() if k[0] == effect)
        if not rows and not nothing:
            continue
        lines += [f"**{effect}**", "", "| variant | origin | scene | mode | SSIM | relMSE | FLIP | skill | grade |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for (_, scene, mode), c in nothing:
            lines.append(_fix_row(c, "doing nothing (the zero)"))
        for c in sorted(rows, key=lambda c: (c["origin"] != "paper", c["variant"], c["scene"], c["mode"])):
            grade = c.get("skill_grade") or "not_measurable"
            verdict = describe(grade, c["origin"])
            base = zero.get((c["effect"], c["scene"], c["mode"]))
            if base is not None and grade in ("worse", "no_difference", "mixed"):
                worse = [f"{m} {c['metrics'][m]:.4g} against {base['metrics'][m]:.4g}" for m in SKILL_METRICS
                         if error_of(m, c["metrics"].get(m)) > error_of(m, base["metrics"].get(m))]
                if worse:
                    verdict += " (worse on " + "; ".join(worse) + ")"
            skill = headline(c.get("skill"))
            lines.append(_fix_row(c, verdict, skill=skill))
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def _fix_row(c: dict, verdict: str, *, skill: float | None = None) -> str:
    m = c["metrics"]
    shown = "0 (identity)" if skill is None else ("not measurable" if math.isnan(skill) else f"{skill:.3f}")
    return (f"| {c['variant']} | {c.get('origin') or '-'} | {c['scene']} | {c['mode']} | {m['ssim']:.4f} | "
            f"{m['relmse']:.4g} | {m['flip']:.4g} | {shown} | {verdict} |")


def _measured_at(results: dict) -> str:
    stamps = [(c.get("timings") or {}).get("realtime_measured_at") for c in results["cases"]]
    stamps = sorted(s for s in stamps if isinstance(s, str))
    return stamps[-1][:10] if stamps else "?"


def write_fixes(results_path: Path, doc: Path) -> int:
    """The :data:`FIXES` section of ``doc`` made again from ``results_path``; the other sections kept."""
    from fxval.files import atomic_write_bytes

    try:
        results = json.loads(results_path.read_text())
    except (OSError, ValueError) as err:
        print(f"seed_at_best: {results_path}: cannot read a results.json ({err})", file=sys.stderr)
        return 2
    if not isinstance(results, dict) or not isinstance(results.get("cases"), list):
        print(f"seed_at_best: {results_path}: no 'cases' list: not a results.json of fxval run", file=sys.stderr)
        return 2
    text = doc.read_text() if doc.is_file() else "# The seed at its best\n"
    head, sections = _split_sections(text)
    sections = {FIXES: fixes_section(results, str(results_path)), **{k: v for k, v in sections.items() if k != FIXES}}
    atomic_write_bytes(doc, (head.rstrip("\n") + "\n\n" + "\n".join(sections.values())).encode())
    return 0


def _split_sections(text: str) -> tuple[str, dict[str, str]]:
    """(the text before the first "## " heading, {heading: its section}) of a document this script wrote."""
    head, found, name, lines = [], {}, None, []
    for line in text.splitlines():
        if line.startswith("## "):
            if name is not None:
                found[name] = "\n".join(lines).rstrip("\n") + "\n"
            name, lines = line[3:].strip(), [line]
        elif name is not None:
            lines.append(line)
        else:
            head.append(line)
    if name is not None:
        found[name] = "\n".join(lines).rstrip("\n") + "\n"
    return "\n".join(head), found


def kept_sections(doc: Path, rerun: set[str]) -> dict[str, str]:
    """The sections of ``doc`` (as this script writes them: from one "## EFFECT" heading to the next) of the
    effects in :data:`SEARCHES` not in ``rerun``, and the :data:`FIXES` section: a run of some effects keeps
    the others' as measured."""
    if not doc.is_file():
        return {}
    _, found = _split_sections(doc.read_text())
    return {k: v for k, v in found.items() if (k in SEARCHES and k not in rerun) or k == FIXES}


def write_doc(doc: Path, res: str, refine: int, new_sections: list[tuple[str, str]], env: dict) -> None:
    """``doc`` with the sections of ``new_sections`` (effect, markdown) and, for every other effect of
    :data:`SEARCHES`, the section it had, in the order of :data:`SEARCHES`."""
    from fxval.best import CRITERION
    from fxval.files import atomic_write_bytes

    by_effect = {**kept_sections(doc, {name for name, _ in new_sections}), **dict(new_sections)}
    sections = [by_effect[name] for name in (FIXES, *SEARCHES) if name in by_effect]
    text = "\n".join([
        "# The seed at its best", "",
        "Made by `scripts/seed_at_best.py best` (do not edit by hand: run it again; `--effects` runs some "
        "effects again and keeps the other sections, each of which says when it was measured). Each seed "
        "variant's free "
        "parameters are searched on its effect's default scene by `fxval sweep EFFECT --variant seed --param ... "
        f"--best --refine N --mode isolated --res {res}` (isolated mode: the realtime pass on the "
        "reference's own inputs, so only the algorithm differs; fur has only end_to_end), and set beside the paper's setting (the "
        "variant's declared one) and the improved variants, each at its declared setting. "
        f"Criterion: {CRITERION}. skill: how much of doing nothing's error a row removes (`1 - error / error "
        "of doing nothing`, the identity variant's on the same scene; the median of SSIM as 1 - SSIM, RMSE, "
        "relMSE and FLIP), with its grade against the noise (fxval.skill): 1 is the ground truth, 0 doing "
        "nothing, below 0 worse than nothing.", "",
        f"Measured on {env.get('gl_renderer', '?')} with Mitsuba `{env.get('mitsuba_variant', '?')}`, draft "
        "references. ms: the realtime passes' time per frame; "
        f"{env.get('realtime_timing', '')} timing, on a shared machine (a rough cost, not a benchmark).", "",
        *sections,
    ]) + "\n"
    atomic_write_bytes(doc, text.encode())


def print_bounds(path: Path) -> None:
    """The TOML tables of every approved case of ``path`` (see the module docstring)."""
    from fxval.approved import JUDGED, tolerance

    cases = json.loads(path.read_text())["cases"]
    for entry in sorted(cases.values(), key=lambda e: (e["effect"], e["variant"], e["scene"], e["mode"],
                                                      -e["resolution"][0])):
        w, h = entry["resolution"]
        print(f'[{entry["variant"]}.{entry["scene"]}.{entry["mode"]}."{w}x{h}"]  # {entry["effect"]}')
        for metric, side in JUDGED.items():
            if metric == "rmse":
                continue  # the stock tables bound relMSE, SSIM and FLIP (RMSE has no scale of its own)
            rec = entry["metrics"][metric]
            _print_bound(f"{side}_{metric}", side, rec["value"], tolerance(metric, rec["value"], rec["noise_floor"]),
                         f"measured {rec['value']:.4g}, noise floor {rec['noise_floor']:.4g}")
        table = BOUND_FIGURES.get(entry["effect"], {})
        for figure, side in table.get(entry["variant"], table.get("*", [])):
            a = entry["figures"][figure]
            _print_bound(f'"{side}_figures.{figure}"', side, a, tolerance(f"figures.{figure}", a, None),
                         f"measured {a:.4g}")
        print()


def _print_bound(key: str, side: str, approved: float, tol: float, note: str) -> None:
    value = approved + tol if side == "max" else approved - tol
    print(f"{key} = {_outwards(value, up=side == 'max'):.3g}  # {note}")


def _outwards(value: float, *, up: bool) -> float:
    """``value`` rounded to 3 significant digits away from the approved value (up for a maximum)."""
    if value == 0:
        return 0.0
    step = 10.0 ** (math.floor(math.log10(abs(value))) - 2)
    return (math.ceil if up else math.floor)(value / step - (1e-9 if up else -1e-9)) * step


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("best", help="search each seed variant, write the document")
    b.add_argument("--effects", default=",".join(SEARCHES))
    b.add_argument("--res", default="640x360")
    b.add_argument("--refine", type=int, default=1)
    b.add_argument("--out", type=Path, default=Path("reports/seed-at-best"))
    b.add_argument("--doc", type=Path, default=Path("docs/seed-at-best.md"))
    b.add_argument("--reuse", action="store_true", help="keep the reports already in --out (searches with their "
                   "grids as they were run, variants); make the others and write the document again")
    f = sub.add_parser("fixes", help="the document's first section from a run's results.json")
    f.add_argument("results", type=Path)
    f.add_argument("--doc", type=Path, default=Path("docs/seed-at-best.md"))
    t = sub.add_parser("bounds", help="thresholds.toml tables of an approved-metrics.json")
    t.add_argument("approved", type=Path)
    args = p.parse_args(argv)
    if args.command == "bounds":
        print_bounds(args.approved)
        return 0
    if args.command == "fixes":
        return write_fixes(args.results, args.doc)
    effects = [e.strip() for e in args.effects.split(",") if e.strip()]
    unknown = [e for e in effects if e not in SEARCHES]
    if unknown:
        print(f"seed_at_best: unknown effect '{unknown[0]}' (searched: {', '.join(SEARCHES)})", file=sys.stderr)
        return 2
    return run_best(effects, res=args.res, refine=args.refine, out=args.out, doc=args.doc,
                    reuse=args.reuse)


if __name__ == "__main__":
    sys.exit(main())
