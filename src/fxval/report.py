"""The HTML report (``index.html``) of a validation run, interactive and self-contained.

The page needs no network: its CSS and script (``report_assets/``) are inlined, and everything else it
shows lies beside it, by the relative paths of each :class:`~fxval.results.CaseResult` (``case.images``):
the viewer's data (:mod:`fxval.viewdata`, compact images in scripts, so that it works from ``file://``),
the FLIP maps, the charts and, with ``--exr``, the obtained images as files. The output folder can be copied or archived as a
whole and opened from disk.

Sections, failures first (:func:`failures_first`): the summary matrix (sortable, filterable, its state in
the page's query string), per effect a quality-against-cost chart with its Pareto front and the effect's
own plots, a sweep's charts, the cases (failed and error ones open, unjudged and passed ones collapsed),
the environment. Each case has a viewer after tev (swipe, flip, side by side, zoom and pan in step;
exposure, offset and tonemap on the linear data; error modes beside FLIP; a rectangle's statistics and
histograms; pixel values printed when zoomed far in; the values under the cursor) and the command that
reproduces it. With ``compare_to`` (``fxval run --compare-to OLD``, :func:`since_run`) the matrix has a
"since OLD" column and each viewer OLD's realtime image beside this run's and the reference.
"""

from __future__ import annotations

import html
import json
import math
import re
import shutil
import sys
from collections import Counter
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from fxval.errors import one_line
from fxval.files import atomic_write_bytes
from fxval.questions import answers
from fxval.results import CaseResult, RunResult
from fxval.skill import describe, headline, no_better, skill_names

if TYPE_CHECKING:
    from fxval.diff import RunDiff

__all__ = ["write_report", "noise_floor_too_high", "NOISE_FLOOR_WARNING", "failures_first", "Since", "since_run"]

METRICS = ("ssim", "psnr", "rmse", "relmse", "flip")

NOISE_FLOOR_WARNING = (
    "reference noise floor is comparable to the measured error: "
    "render the reference with more samples (--quality final)"
)

DASH = "\u2014"
# How the report names the realtime products that effects read (fxval.effects.RealtimeProduct).
PRODUCT_LABELS = {"lit": "lit frame", "gbuffer": "G-buffer"}
INF = "\u221e"



# --------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------


_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")  # no HTML may hold these (NUL in a scene name)


def _esc(value) -> str:
    return _CONTROL.sub("\ufffd", html.escape(str(value), quote=True))


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _not_finite(value) -> str | None:
    """How a value that is not a finite number reads ('-', 'NaN', the infinity sign); None for a finite one."""
    if not _is_number(value):
        return DASH
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return INF if value > 0 else "-" + INF
    return None


def _sci(value) -> str:
    """3 significant digits in scientific notation: 1.23e-4."""
    return _not_finite(value) or _short_exponent(f"{value:.2e}")


def _short_exponent(text: str) -> str:
    # '1.23e-04' -> '1.23e-4', '1e+05' -> '1e5'
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m.group(1) == "-" else "") + m.group(2), text)


def _fixed(value, digits: int) -> str:
    return _not_finite(value) or f"{value:.{digits}f}"


def _psnr(value) -> str:
    # JSON has no inf: PSNR of identical images is stored as null, which means infinity.
    if value is None or (_is_number(value) and math.isinf(value) and value > 0):
        return INF
    return _fixed(value, 2)


def format_metric(name: str, value) -> str:
    if name in ("relmse", "rmse"):
        return _sci(value)
    if name == "ssim":
        return _fixed(value, 4)
    if name == "psnr":
        return _psnr(value)
    if name == "flip":
        return _fixed(value, 4)
    return _general(value)


def _general(value) -> str:
    if value is None:
        return DASH
    if isinstance(value, bool):
        return str(value)
    if _is_number(value):
        if isinstance(value, int):
            return str(value)
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return INF if value > 0 else "-" + INF
        return _short_exponent(f"{value:.4g}")
    return str(value)


def _bound(value) -> str:
    if not _is_number(value):
        return _general(value)
    if value != 0 and math.isfinite(value) and not 1e-3 <= abs(value) < 1e5:
        mantissa, exponent = f"{value:.2e}".split("e")
        mantissa = mantissa.rstrip("0").rstrip(".")
        return _short_exponent(f"{mantissa}e{exponent}")
    return _short_exponent(f"{value:.3g}")


def format_threshold(name: str, bound) -> str:
    """'max_relmse', 1e-4 -> 'relmse <= 1e-4'; 'min_ssim', 0.995 -> 'ssim >= 0.995'."""
    for prefix, op in (("max_", "<="), ("min_", ">=")):
        if name.startswith(prefix):
            return f"{name[len(prefix):]} {op} {_bound(bound)}"
    return f"{name} {_bound(bound)}"


def _ms(value) -> str:
    return _fixed(value, 2)


def _url(path: str) -> str:
    """A relative path as a URL: forward slashes, URL-quoted (spaces, '#', '%')."""
    return quote(str(path).replace("\\", "/"), safe="/-._~")


def _href(path: str) -> str:
    """A relative path as an attribute value: URL-quoted and HTML-escaped."""
    return _esc(_url(path))


# --------------------------------------------------------------------------
# Noise floor
# --------------------------------------------------------------------------


def _finite(value) -> bool:
    return _not_finite(value) is None


def noise_floor_too_high(case: CaseResult) -> bool:
    """Whether two references differ from each other about as much as the realtime image differs from one.

    True when noise-floor relmse > 0.5 * measured relmse, or noise-floor SSIM < measured SSIM: the reference
    is not converged enough for the comparison to tell anything.
    """
    metrics = case.metrics or {}
    floor = case.noise_floor or {}
    m_rel, f_rel = metrics.get("relmse"), floor.get("relmse")
    if _finite(m_rel) and _finite(f_rel) and f_rel > 0.5 * m_rel:
        return True
    m_ssim, f_ssim = metrics.get("ssim"), floor.get("ssim")
    if _finite(m_ssim) and _finite(f_ssim) and f_ssim < m_ssim:
        return True
    return False


# --------------------------------------------------------------------------
# Page
# --------------------------------------------------------------------------

LUT_COLORMAP = "magma"  # the colormap of error.png (fxval.compare.error_map_png)
ERROR_SCALES = (1.0, 0.5, 0.25, 0.1)


def _asset(name: str) -> str:
    return resources.files("fxval").joinpath("report_assets", name).read_text(encoding="utf-8")


def _lut_json() -> str:
    import numpy as np
    from matplotlib import colormaps

    rgb = np.round(colormaps[LUT_COLORMAP](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(int)
    return json.dumps(rgb.tolist(), separators=(",", ":"))


def _case_ids(cases: list[CaseResult]) -> list[str]:
    """Anchors: case.case_id, with a numeric suffix should two cases share one."""
    seen: dict[str, int] = {}
    ids = []
    for case in cases:
        cid = case.case_id
        n = seen.get(cid, 0)
        seen[cid] = n + 1
        ids.append(cid if n == 0 else f"{cid}-{n + 1}")
    return ids


def _timings(case: CaseResult) -> tuple[dict, object, object, bool]:
    t = case.timings or {}
    rt = t.get("realtime_ms") or {}
    if not isinstance(rt, dict):
        rt = {}
    return rt, t.get("reference_s"), t.get("reference_spp"), bool(t.get("reference_cached"))


def _resolution(case: CaseResult) -> str:
    res = case.resolution
    try:
        w, h = res
        return f"{w}\u00d7{h}"
    except (TypeError, ValueError):
        return _general(res)


def _mask(case: CaseResult) -> str:
    name = _esc(case.mask) if case.mask else "none"
    frac = case.mask_fraction
    pct = f"{frac * 100:.1f}%" if _finite(frac) else DASH
    return f"{name}<span class=\"floor\">{_esc(pct)} of pixels</span>"


def _reference_cell(case: CaseResult) -> str:
    _, seconds, spp, cached = _timings(case)
    text = f"{_fixed(seconds, 2)} s" if _is_number(seconds) else DASH
    if spp is not None:
        text += f", {_general(spp)} spp"
    if cached:
        text += " (cached)"
    return _esc(text)


def _sort_value(value) -> str:
    """A numeric cell's data-v: the number, or empty (sorted last) when missing."""
    if _finite(value):
        return repr(float(value))
    if _is_number(value) and math.isinf(value):
        return "Infinity" if value > 0 else "-Infinity"
    return ""


def _summary_row(case: CaseResult, anchor: str, extra: str = "") -> str:
    status = _status(case)
    metrics = case.metrics or {}
    floor = case.noise_floor or {}
    rt, seconds, _, _ = _timings(case)
    res = case.resolution if isinstance(case.resolution, (list, tuple)) else (0, 0)
    pixels = res[0] * res[1] if len(res) == 2 and all(_is_number(v) for v in res) else None
    picture = (case.images or {}).get("thumbnail") or (case.images or {}).get("error")
    thumb = (f'<a href="#{_href(anchor)}"><img class="thumb" src="{_href(picture)}" alt="FLIP map"></a>'
             if picture else "")
    cells = [
        f'<td><a href="#{_href(anchor)}">{_esc(case.case_id)}</a></td>',
        f"<td>{thumb}</td>",
        f"<td>{_esc(case.effect)}</td>",
        f"<td>{_esc(case.variant)}</td>",
        f"<td>{_esc(case.scene)}</td>",
        f"<td>{_esc(case.mode)}</td>",
        f'<td data-v="{_sort_value(pixels)}">{_esc(_resolution(case))}</td>',
        f'<td data-v="{_sort_value(case.mask_fraction)}">{_mask(case)}</td>',
    ]
    for name in METRICS:
        raw = metrics.get(name)
        unmeasured = name not in metrics or (status == "ERROR" and not _finite(raw))  # an error case's
        value = DASH if unmeasured else _esc(format_metric(name, raw))
        sort = "Infinity" if name == "psnr" and raw is None and not unmeasured else _sort_value(raw)
        if name in floor:
            nf_raw = floor.get(name)
            nf = DASH if status == "ERROR" and not _finite(nf_raw) else _esc(format_metric(name, nf_raw))
            floor_html = f'<span class="floor" title="noise floor">floor {nf}</span>'
            cells.append(f'<td class="num" data-v="{sort}">{value}{floor_html}</td>')
        else:
            cells.append(f'<td class="num" data-v="{sort}">{value}</td>')
    cells.append(skill_cell(case))
    thresholds = ", ".join(format_threshold(b.name, b.value) for b in case.bounds)
    origins = "; ".join(f"{b.name}: {b.kind}, {b.source}" for b in case.bounds)
    cells.append(f'<td title="{_esc(origins)}">{_esc(thresholds) if thresholds else DASH}</td>')
    cells.append(f'<td class="{status.lower()}">{status}</td>')
    notes = [f'<span class="error">{_esc(_error_line(case))}</span>'] if status == "ERROR" else []
    if status == "UNJUDGED":
        notes.append(f'<span class="warning">{_esc(UNJUDGED_NOTE)}</span>')
    if case.approval_note:
        notes.append(f'<span class="warning">{_esc(APPROVAL_NOTE + case.approval_note)}</span>')
    notes += [_esc(c.line()) for c in case.checks if c.outcome in ("improved", "not_measurable")]
    notes += [_esc(f) for f in (case.failures or [])]
    if no_better(case.skill_grade):
        notes.append(f'<span class="no-better">{_esc(skill_flag(case))}</span>')
    if noise_floor_too_high(case):
        notes.append(f'<span class="warning">{_esc(NOISE_FLOOR_WARNING)}</span>')
    cells.append(f'<td class="failures">{"<br>".join(notes) if notes else ""}</td>')
    cached_rt = " (cached)" if (case.timings or {}).get("realtime_cached") else ""
    total = rt.get("total")
    ms = DASH if status == "ERROR" and not _finite(total) else _esc(_ms(total) + cached_rt)  # not rendered
    cells.append(f'<td class="num" data-v="{_sort_value(total)}">{ms}</td>')
    cells.append(f'<td data-v="{_sort_value(seconds)}">{_reference_cell(case)}</td>')
    return f'<tr data-passed="{"true" if case.passed else "false"}">' + "".join(cells) + extra + "</tr>"


SKILL_NOTE = ("Skill: how much of doing nothing's error (the effect's identity variant, on the same scene, mode, "
              "resolution and mask) the variant removes, 1 - error / doing nothing's error, on SSIM (as 1 - SSIM), "
              "RMSE, relMSE and FLIP; the column shows their median and is coloured by the grade (green better than "
              "doing nothing, red worse, grey no difference, blue doing nothing itself); 1 is the ground truth, 0 "
              "doing nothing, below 0 worse than nothing. Grey: each metric's skill \u00b1 its noise share (the noise "
              "floor's error over doing nothing's): a skill within it of 0 is no difference from doing nothing. "
              "Skill is a grade, never a pass or a failure.")


def questions_block(cases: list[CaseResult]) -> str:
    """Under the banner, the three questions apart (:mod:`fxval.questions`): whether fxval's accuracy bounds
    hold, what changed since approved, and skill against doing nothing (how many cases are better, how many
    no better, each flagged in the matrix)."""
    found = answers(cases)
    return (f'<div class="questions"><p class="question-accuracy">{_esc(found.accuracy_line())}</p>'
            f'<p class="question-regression">{_esc(found.regression_line())}</p>'
            f'<p class="skill-summary{" no-better" if found.no_better else ""}">{_esc(found.skill_text() + found.quality_bounds_text())}</p></div>')


def skill_flag(case: CaseResult) -> str:
    """The plain line of a variant no better than doing nothing on its case's scene."""
    return f"{case.variant} on {case.scene}: {describe(case.skill_grade, case.origin)}"


def skill_cell(case: CaseResult) -> str:
    """The matrix's skill cell: the median skill (its sort value), coloured by grade, each metric's skill
    and the noise share under it; "not measurable" with the reason where there is none."""
    grade = case.skill_grade or "not_measurable"
    value = headline(case.skill)
    title = describe(grade, case.origin) + (f": {case.skill_reason}" if case.skill_reason else "")
    if not _finite(value):
        return (f'<td class="num skill skill-not_measurable" data-v="" title="{_esc(title)}">not measurable'
                f'<span class="floor">{_esc(case.skill_reason or "")}</span></td>')
    shares = case.skill_noise_share or {}
    per = ", ".join(f"{m} {case.skill[m]:.3f}" + (f" \u00b1{shares[m]:.2g}" if _finite(shares.get(m)) else "")
                    for m in skill_names(case.skill) if _finite(case.skill.get(m)))
    return (f'<td class="num skill skill-{_esc(grade)}" data-v="{_sort_value(value)}" title="{_esc(title)}">'
            f'{value:.3f}<span class="floor">{_esc(per)}</span></td>')


def skill_table(case: CaseResult) -> str:
    """The case view's skill table: per metric its skill and noise share, the grade in words."""
    grade = case.skill_grade or "not_measurable"
    rows = "".join(
        f"<tr><td>{_esc(m)}</td><td class=\"num\">{_esc(_fixed(case.skill.get(m), 4))}</td>"
        f"<td class=\"num\">{_esc(_fixed(case.skill_noise_share.get(m), 4))}</td></tr>"
        for m in skill_names(case.skill))
    against = (f"against {_esc(case.skill_identity)} (doing nothing)" if case.skill_identity
               else "no identity variant")
    line = describe(grade, case.origin) + (f": {case.skill_reason}" if case.skill_reason else "")
    table = (f'<table class="kv"><thead><tr><th>Metric</th><th>Skill</th><th>Noise share</th></tr></thead>'
             f"<tbody>{rows}</tbody></table>") if rows else ""
    return (f'<div><h3>Skill</h3><p class="skill-{_esc(grade)}">{_esc(line)}</p>{table}'
            f'<p class="floor">{against}</p></div>')


def _status(case: CaseResult) -> str:
    """PASS, FAIL, UNJUDGED (no bound applies: never a pass), or ERROR for a case that could not be computed."""
    status = getattr(case, "status", None)
    if status == "error":
        return "ERROR"
    if status == "unjudged":
        return "UNJUDGED"
    return "PASS" if case.passed else "FAIL"


UNJUDGED_NOTE = "no bounds apply to this case: add thresholds or approve a baseline (fxval approve --metrics)"
APPROVAL_NOTE = "its approval does not apply: "


def _margin(check) -> str:
    """The distance to the bound, inside (+) or beyond (-) it, and relative to the bound."""
    if check.margin is None:
        return DASH
    text = _general(check.margin)
    if check.bound:
        text += f" ({check.margin / abs(check.bound) * 100:+.1f}%)"
    return text


def _bounds_table(case: CaseResult) -> str:
    """Each bound of the case: its kind, its source, the value, the margin to it and the outcome."""
    checks = case.checks
    if not checks:
        return f"<p>{_esc(UNJUDGED_NOTE if _status(case) == 'UNJUDGED' else 'No bounds judged.')}</p>"
    rows = []
    for c in checks:
        value = DASH if c.value is None else format_metric(c.metric, c.value)
        approved = "" if c.approved is None else f"approved {_general(c.approved)}"
        rows.append(
            f'<tr class="{_esc(c.outcome)}"><td>{_esc(format_threshold(c.name, c.bound))}</td>'
            f"<td>{_esc(c.kind)}</td><td title=\"{_esc(c.where)}\">{_esc(c.source)}</td>"
            f'<td class="num">{_esc(value)}</td><td class="num">{_esc(_margin(c))}</td>'
            f"<td>{_esc(approved)}</td><td>{_esc(c.outcome)}</td></tr>")
    head = "".join(f"<th>{h}</th>" for h in ("bound", "kind", "source", "value", "margin", "baseline", "outcome"))
    return f'<table class="bounds"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def _error_line(case: CaseResult) -> str:
    return f"could not be computed: {case.error or 'unknown error'}"


def _kv_table(rows: dict, value_fmt, headers: tuple[str, str], numeric: bool = False) -> str:
    if not rows:
        return f"<p>No {_esc(headers[0].lower())}s.</p>"
    cls = ' class="num"' if numeric else ""
    body = "".join(
        f"<tr><td>{_esc(k)}</td><td{cls}>{_esc(value_fmt(v))}</td></tr>" for k, v in rows.items()
    )
    return (
        f"<table><thead><tr><th>{_esc(headers[0])}</th><th>{_esc(headers[1])}</th></tr></thead>"
        f"<tbody>{body}</tbody></table>"
    )


def _figure(src: str | None, caption: str, cls: str = "") -> str:
    img = (f'<img src="{_href(src)}" alt="{_esc(caption)}">' if src
           else f"<p>({_esc(caption)}: no image)</p>")
    attr = f' class="{cls}"' if cls else ""
    return f"<figure{attr}>{img}<figcaption>{_esc(caption)}</figcaption></figure>"


PIXEL_TEST_CAPTION = ("where the per-pixel test of realtime = the reference's expectation fails (alpha 0.01, "
                      "Sidak-corrected over the mask's pixels): 1 and above. Reported, not a bound: two references "
                      "of different seeds still fail it, so its p-value is not yet a false-alarm rate")
VIEW_KEYS = {"reference": "reference_view", "realtime": "realtime_view", "error": "error_view",
             "mask": "mask_view"}
ERROR_MODES = (("flip", "FLIP"), ("absolute", "absolute"), ("squared", "squared"),
               ("relative_absolute", "relative absolute"), ("relative_squared", "relative squared"),
               ("signed", "signed (red +, blue \u2212)"))
TONEMAPS = (("srgb", "sRGB"), ("gamma", "gamma 2.2"), ("false", "false colour"))


def _options(pairs) -> str:
    return "".join(f'<option value="{_esc(value)}">{_esc(label)}</option>' for value, label in pairs)


def _viewer(case: CaseResult, old_view: str | None = None) -> str:
    """The case's viewer; ``old_view``: the viewer data of an earlier run's realtime image (the two-run view)."""
    images = case.images or {}
    paths = {role: images[key] for role, key in VIEW_KEYS.items() if images.get(key)}
    if not all(k in paths for k in ("reference", "realtime", "error")):
        return "<p>(no viewer data for this case)</p>"
    if old_view:
        paths["old"] = old_view
    # The paths as written: each view script registers its data under its own path (fxval.viewdata), and
    # the viewer URL-encodes a path only where it loads the script (report.js).
    data = _esc(json.dumps(paths))
    exposure = case.exposure if _finite(case.exposure) else 0.0
    return (
        f'<div class="viewer" data-images="{data}" data-exposure="{exposure:g}" data-mode="swipe" '
        'data-state="idle">'
        f"{_viewer_toolbar(case, exposure, 'mask' in paths, bool(old_view))}"
        f'<div class="stage">{_panes()}</div>'
        '<input type="range" class="swipe" min="0" max="1000" value="500" aria-label="swipe position">'
        '<div class="readout">Point at an image for the values of its pixel in every image.</div>'
        '<div class="statistics" hidden><span class="selection-size"></span> '
        '<button type="button" class="clear-selection">Clear (Esc)</button>'
        '<table><thead><tr><th>image</th><th>mean</th><th>min</th><th>max</th><th>histogram</th></tr></thead>'
        "<tbody></tbody></table></div>"
        '<div class="status">Loading the images\u2026</div>'
        '<p class="hint">Wheel: zoom (all images together; far in, each pixel shows its values) \u00b7 drag: pan '
        "(or move the swipe line) \u00b7 Shift+drag: a rectangle's mean, min, max and histograms \u00b7 "
        "F: flip between reference and realtime \u00b7 E / Shift+E: exposure \u00b1 half a stop \u00b7 "
        "O / Shift+O: offset \u00b1 0.1 \u00b7 R: reset both \u00b7 values are linear radiance as "
        "rendered, before exposure</p>"
        "</div>"
    )


def _panes() -> str:
    panes = "".join(
        f'<figure class="pane {role}"><canvas data-role="{role}" width="2" height="2" '
        f'aria-label="{label}"></canvas></figure>'
        for role, label in (("main", "reference and realtime"), ("reference", "reference"),
                            ("realtime", "realtime"), ("old", "realtime of the OLD run"))
    )
    return panes + (
        '<figure class="pane error"><canvas data-role="error" width="2" height="2" aria-label="error image">'
        '</canvas><div class="scale">0 <canvas class="bar" width="160" height="12"></canvas>'
        '<span class="bar-mid"></span> <span class="bar-max"></span> FLIP</div></figure>'
    )


def _viewer_toolbar(case: CaseResult, exposure: float, has_mask: bool, has_old: bool) -> str:
    scales = "".join(f'<option value="{v:g}">{v:g}</option>' for v in ERROR_SCALES)
    mask = (f'<label title="dim the pixels the metrics leave out"><input type="checkbox" class="mask"> '
            f"dim outside the {_esc(case.mask)} mask</label>" if has_mask else "")
    runs = (' <button type="button" data-mode="runs" aria-pressed="false" title="the OLD run\'s realtime, '
            'this run\'s and the reference">OLD vs new</button>' if has_old else "")
    return (
        '<div class="toolbar">'
        '<span class="modes"><button type="button" data-mode="swipe" aria-pressed="true">Swipe</button> '
        '<button type="button" data-mode="flip" aria-pressed="false">Flip (F)</button> '
        f'<button type="button" data-mode="side" aria-pressed="false">Side by side</button>{runs}</span>'
        '<label>Exposure <input type="range" class="exposure" min="-10" max="10" step="0.25" '
        f'value="{exposure:g}"> <output class="exposure-value"></output></label>'
        '<label>Offset <input type="range" class="offset" min="-1" max="1" step="0.05" value="0"> '
        '<output class="offset-value"></output></label>'
        f'<label>Tonemap <select class="tonemap">{_options(TONEMAPS)}</select></label>'
        f'<label>Error <select class="error-mode">{_options(ERROR_MODES)}</select></label>'
        f'<label>FLIP scale 0 to <select class="errmax">{scales}</select></label>'
        f"{mask}"
        '<span>Zoom <span class="zoom-value">fit</span></span> '
        '<button type="button" class="fit">Fit</button> <button type="button" class="one">1:1</button>'
        "</div>"
    )


FILE_LINKS = (("realtime", "realtime EXR"), ("reference", "reference EXR"), ("error_exr", "FLIP EXR"),
              ("realtime_png", "realtime PNG"), ("reference_png", "reference PNG"), ("error", "FLIP map (PNG)"))


def _case_section(case: CaseResult, anchor: str, since: "Since | None" = None, shared: dict | None = None) -> str:
    """The case's section: open when it failed or could not be computed, collapsed otherwise. ``shared``:
    the run's realtime product renders by key (:meth:`fxval.results.RunResult.shared_passes`)."""
    status = _status(case)
    opened = " open" if status in ("FAIL", "ERROR") else ""
    parts = [
        f'<section class="case" id="{_esc(anchor)}" data-status="{status.lower()}"><details{opened}>',
        f"<summary><h2>{_esc(case.case_id)} &mdash; {status}</h2></summary>",
        f"<p>{_esc(case.effect)} / {_esc(case.variant)} on {_esc(case.scene)}, {_esc(case.mode)}, "
        f"{_esc(_resolution(case))}, quality {_esc(case.quality)}</p>",
    ]
    if noise_floor_too_high(case):
        parts.append(f'<div class="warning">&#9888; {_esc(NOISE_FLOOR_WARNING)}</div>')
    if status == "ERROR":
        parts.append(f'<p class="case-error">{_esc(_error_line(case))}</p>')
    if status == "UNJUDGED":
        parts.append(f'<p class="warning">{_esc(UNJUDGED_NOTE)}</p>')
    if case.approval_note:
        parts.append(f'<p class="warning">{_esc(APPROVAL_NOTE + case.approval_note)}</p>')
    if case.failures:
        items = "".join(f"<li>{_esc(f)}</li>" for f in case.failures)
        parts.append(f'<ul class="failures">{items}</ul>')
    if no_better(case.skill_grade):
        parts.append(f'<p class="no-better">&#9888; {_esc(skill_flag(case))}</p>')
    if since is not None:
        parts.append(since.case_lines(case))
    if case.command:
        parts.append(f'<pre class="command"><code>{_esc(case.command)}</code></pre>')
    parts.append(_viewer(case, since.old_view(case) if since is not None else None))
    images = case.images or {}
    if images.get("pixel_test"):
        parts.append(_figure(images["pixel_test"], PIXEL_TEST_CAPTION))
    links = [f'<a href="{_href(images[k])}">{_esc(label)}</a>' for k, label in FILE_LINKS if images.get(k)]
    if links:
        parts.append(f"<p>Files: {' &middot; '.join(links)}</p>")
    parts.append(_case_tables(case, status, shared))
    parts.append("</details></section>")
    return "\n".join(parts)


def _case_tables(case: CaseResult, status: str, shared: dict | None = None) -> str:
    rt, _, _, _ = _timings(case)
    parts = ['<div class="tables">']
    if case.params:
        parts.append("<div><h3>Parameters</h3>" + _kv_table(case.params, _general, ("Parameter", "Value"))
                     + "</div>")
    figures = _kv_table(case.figures or {}, _general, ("Figure", "Value"), True)
    parts.append("<div><h3>Figures</h3>" + figures + "</div>")
    parts.append(skill_table(case))
    if status != "ERROR":
        parts.append("<div><h3>Bounds</h3>" + _bounds_table(case) + "</div>")
    if status == "ERROR":  # what was not rendered or measured is not listed
        rt = {k: v for k, v in rt.items() if _finite(v)}
    parts.append("<div><h3>Realtime passes</h3>" + _kv_table(rt, _ms, ("Pass", "GPU ms"), True)
                 + _shared_read(case, shared or {}) + "</div>")
    parts.append("</div>")
    return "\n".join(parts)


def product_label(name: str) -> str:
    """A realtime product's name as the report reads it ("lit" -> "lit frame")."""
    return PRODUCT_LABELS.get(name, name)


def _shared_read(case: CaseResult, shared: dict) -> str:
    """The realtime products the case read, rendered once for every case that reads them and so not in its
    own passes: "lit frame 4100 ms, shared by 16 cases", each a link to the run's table of them."""
    keys = (case.timings or {}).get("shared") or []
    if not isinstance(keys, list) or not keys:
        return ""
    items = []
    for key in keys:
        entry = shared.get(key) if isinstance(key, str) else None
        if entry is None:
            continue
        n = len(entry.get("cases") or [])
        total = (entry.get("ms") or {}).get("total")
        items.append(f'<li><a href="#shared-passes">{_esc(product_label(entry.get("product", key)))}</a> '
                     f"{_esc(_ms(total))} ms, shared by {n} case{'' if n == 1 else 's'}</li>")
    if not items:
        return ""
    return ('<p class="floor">Not in the total above: the shared passes it read, rendered once per run</p>'
            f'<ul class="shared-read">{"".join(items)}</ul>')


def _shared_section(entries: list[dict]) -> str:
    """The run's realtime product renders, each once, with its passes' ms and how many cases read it."""
    if not entries:
        return ""
    rows = []
    for entry in entries:
        ms = entry.get("ms") or {}
        passes = ", ".join(f"{k} {_ms(v)}" for k, v in ms.items() if k != "total")
        res = entry.get("resolution") or []
        frames = entry.get("frames") or []
        cases = entry.get("cases") or []
        rows.append(
            f'<tr><td title="{_esc(entry.get("key", ""))}">{_esc(product_label(entry.get("product", "")))}</td>'
            f'<td>{_esc(entry.get("scene", ""))}</td>'
            f'<td>{_esc(chr(0xd7).join(str(v) for v in res))}</td>'
            f'<td>{_esc(" + ".join(str(v) for v in frames))}</td>'
            f'<td>{_esc(passes)}</td><td class="num">{_esc(_ms(ms.get("total")))}</td>'
            f'<td class="num" title="{_esc(", ".join(cases))}">{len(cases)}</td></tr>')
    return ('<section class="shared" id="shared-passes"><h2>Shared realtime passes</h2>'
            "<p>Rendered once per run for every case that reads them, and so in no case's own realtime ms "
            "(warm-up + timed frames):</p>"
            '<table class="shared-passes"><thead><tr><th>product</th><th>scene</th><th>resolution</th>'
            "<th>frames</th><th>passes (GPU ms)</th><th>total GPU ms</th><th>cases</th></tr></thead>"
            f"<tbody>{''.join(rows)}</tbody></table></section>")


# Failures first: the groups of cases in the page's order (status, heading); the first opens the page.
GROUPS = ((("FAIL", "ERROR"), "Failed or could not be computed"),
          (("UNJUDGED",), "Unjudged: no bounds apply (never a pass)"),
          (("PASS",), "Passed"))


def failures_first(cases: list[CaseResult], ids: list[str]) -> list[tuple[CaseResult, str]]:
    """(case, anchor) in the page's order: failed and error cases, then unjudged, then passed, each group
    in run order."""
    rank = {status: n for n, (statuses, _) in enumerate(GROUPS) for status in statuses}
    return sorted(zip(cases, ids), key=lambda pair: rank[_status(pair[0])])


def _case_groups(ordered: list[tuple[CaseResult, str]], since: "Since | None", shared: dict | None = None) -> str:
    out = []
    for n, (statuses, heading) in enumerate(GROUPS):
        members = [(c, a) for c, a in ordered if _status(c) in statuses]
        if not members:
            continue
        hint = "" if n == 0 else " (collapsed: click a case to open it)"
        out.append(f'<section class="group" id="group-{statuses[0].lower()}" data-count="{len(members)}">'
                   f"<h2>{_esc(heading)}: {len(members)}{hint}</h2>")
        out += [_case_section(c, a, since, shared) for c, a in members]
        out.append("</section>")
    return "\n".join(out)


def _plots(case: CaseResult) -> list[tuple[str, str]]:
    """An effect's own plots of one case: (path, caption)."""
    images = case.images or {}
    return [(images[k], f"{k[len('plot_'):].replace('_', ' ')} \u2014 {case.case_id}")
            for k in sorted(images) if k.startswith("plot_")]


def cost_chart_path(effect: str) -> str:
    return f"effects/{effect}-quality-cost.png"


def _effect_sections(cases: list[CaseResult], ids: dict[int, str], charts: bool) -> str:
    from fxval.costchart import case_label, comparison_groups, front_of

    by_effect: dict[str, list[CaseResult]] = {}
    for case in cases:
        by_effect.setdefault(case.effect, []).append(case)
    out = []
    for name, members in by_effect.items():
        parts = [f'<section class="effect" id="effect-{_esc(name)}"><h2>Effect: {_esc(name)}</h2>',
                 _ground_truth(name)]
        fronts = []
        measured = [c for c in members if _status(c) != "ERROR"]  # an error case has no cost or quality
        for (scene, mode, res), group in sorted(comparison_groups(measured).items()):
            front = ", ".join(
                f'<a href="#{_href(ids[id(c)])}">{_esc(case_label(c))}</a>' for c in front_of(group))
            fronts.append(f"<li>{_esc(scene)}, {_esc(mode)}, {res[0]}\u00d7{res[1]}: {front or DASH}</li>")
        parts.append("<p>Pareto front (no other variant has both lower FLIP and fewer ms), cheapest first:</p>"
                     f"<ul class=\"fronts\">{''.join(fronts)}</ul>")
        figures = [_figure(cost_chart_path(name), f"{name}: FLIP against realtime ms", "wide")] if charts else []
        figures += [_figure(path, caption) for case in members for path, caption in _plots(case)]
        parts.append(f'<div class="images">{"".join(figures)}</div></section>')
        out.append("".join(parts))
    return "\n".join(out)


def _ground_truth(effect_name: str) -> str:
    """What the effect's ground truth is, and what of it is a convention rather than physics."""
    from fxval.effects import effects
    from fxval.references import products

    eff = effects().get(effect_name)
    prod = products().get(eff.reference) if eff is not None else None
    if prod is None:
        return ""
    text = f"<p>Ground truth: {_esc(prod.summary)} (<code>reference/{_esc(prod.name)}</code>)."
    if prod.convention:
        text += f' <span class="convention">A convention, not physics: {_esc(prod.convention)}.</span>'
    return text + "</p>"


def _sweep_section(run: RunResult) -> str:
    from fxval.best import best_html  # a best search's side-by-side (fxval sweep --best)

    sweep = getattr(run, "sweep", None)
    if not sweep:
        return ""
    grid = ", ".join(f"{_esc(k)} = {_esc(', '.join(f'{v:g}' for v in vs))}" for k, vs in sweep["params"].items())
    figures = "".join(_figure(c, Path(c).stem.replace("_", " ")) for c in sweep.get("charts", []))
    return (f'<section class="sweep" id="sweep"><h2>Sweep: {_esc(sweep["effect"])} / {_esc(sweep["variant"])}</h2>'
            f"<p>{grid}</p><div class=\"images\">{figures}</div>{best_html(sweep)}</section>")


def render_report(run: RunResult, *, charts: bool = False, since: "Since | None" = None,
                  notes: list[str] | tuple = ()) -> str:
    """The report page as a string; ``charts``: the quality-against-cost charts were written; ``since``:
    what changed since an earlier run (:func:`since_run`); ``notes``: warnings shown at the top (an
    earlier run given to compare with that could not be read)."""
    cases = list(run.cases)
    ids = _case_ids(cases)
    anchors = {id(c): a for c, a in zip(cases, ids)}
    ordered = failures_first(cases, ids)
    n = len(cases)
    n_warn = sum(1 for c in cases if noise_floor_too_high(c))
    shared_entries = run.shared_passes() if hasattr(run, "shared_passes") else []

    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>fxval validation report</title>",
        f"<style>{_asset('report.css')}</style>",
        "</head>",
        "<body>",
        '<nav class="top"><a href="#summary">Summary</a><a href="#effects">Effects</a>'
        + ('<a href="#shared-passes">Shared passes</a>' if shared_entries else "")
        + ('<a href="#sweep">Sweep</a>' if run.sweep else "")
        + '<a href="#cases">Cases</a><a href="#environment">Environment</a></nav>',
        "<h1>fxval validation report</h1>",
        *_answers_block(run),
    ]
    if n_warn:
        out.append(
            f'<div class="warning">&#9888; {n_warn} of {n} cases: {_esc(NOISE_FLOOR_WARNING)}</div>'
        )
    out += [f'<div class="warning">&#9888; {_esc(note)}</div>' for note in notes]
    out.append("<h2>Command</h2>")
    out.append(f'<pre class="command"><code>{_esc(run.command) if run.command else DASH}</code></pre>')

    if since is not None:
        out.append(since.banner())
    out += _summary(ordered, since)

    out.append('<h2 id="effects">Effects</h2>')
    out.append(_effect_sections(cases, anchors, charts))
    out.append(_shared_section(shared_entries))
    out.append(_sweep_section(run))

    out.append('<h2 id="cases">Cases</h2>')
    out.append(_case_groups(ordered, since, {e["key"]: e for e in shared_entries}))

    out.append('<h2 id="environment">Environment</h2>')
    out.append(_kv_table(run.environment or {}, _general, ("Key", "Value")))

    out.append(f'<script type="application/json" id="fxval-lut">{_lut_json()}</script>')
    out.append(f"<script>{_asset('report.js')}</script>")
    out.append("</body>")
    out.append("</html>")
    return "\n".join(out) + "\n"


def _answers_block(run: RunResult) -> list[str]:
    """The banner (the three answers), the questions one by one under it, and what the exit status is."""
    ok, banner = _banner(run)
    return [f'<div class="banner {"pass" if ok else "fail"}">{_esc(banner)}</div>', questions_block(list(run.cases)),
            f'<p class="exit-status">{_esc(exit_line(run))}</p>']


def _banner(run: RunResult) -> tuple[bool, str]:
    """(whether the run exits 0, the banner line): the three questions' answers side by side
    (:meth:`fxval.questions.Answers.banner`), never folded into one PASS."""
    cases = list(run.cases)
    return run.passed and bool(cases), answers(cases).banner()


def exit_line(run: RunResult) -> str:
    """What the run's exit status says: 0 when every case holds its bounds, else 1 and why (cases that
    failed a bound, that no bound judged, that could not be computed)."""
    cases = list(run.cases)
    if run.passed and cases:
        return f"fxval run exits 0: every one of the {len(cases)} cases holds its bounds"
    counts = Counter(_status(c) for c in cases)
    why = [f"{counts[s]} {what}" for s, what in (("FAIL", "failed a bound"), ("UNJUDGED", "unjudged (no bounds apply)"),
                                                  ("ERROR", "could not be computed (error)")) if counts[s]]
    return f"fxval run exits 1 ({len(cases)} cases): " + (", ".join(why) if why else "no case ran")


def _summary(ordered: list[tuple[CaseResult, str]], since: "Since | None") -> list[str]:
    """The summary matrix, failures first; with ``since``, its "since OLD" column."""
    n = len(ordered)
    out = ['<h2 id="summary">Summary</h2>']
    out.append('<div class="matrix-tools"><input type="search" class="filter" data-table="matrix" '
               'placeholder="filter: words that a row must contain, e.g. ssao isolated" aria-label="filter cases">'
               '<label><input type="checkbox" class="only-failing" data-table="matrix"> failing only</label>'
               f'<span class="shown" data-table="matrix">{n} of {n} cases shown</span>'
               "<span class=\"floor\">click a column to sort</span></div>")
    header = ["case", "FLIP map", "effect", "variant", "scene", "mode", "resolution", "mask", *METRICS, "skill",
              "thresholds", "result", "failures", "realtime GPU ms", "reference"]
    since_head = f'<th title="{_esc(since.old)}">{SINCE_COLUMN}</th>' if since is not None else ""
    out.append('<table class="summary matrix" id="matrix"><thead><tr>'
               + "".join(f"<th>{_esc(h)}</th>" for h in header) + since_head + "</tr></thead><tbody>")
    for case, anchor in ordered:
        out.append(_summary_row(case, anchor, since.cell(case) if since is not None else ""))
    out.append("</tbody></table>")
    out.append('<p class="floor">Grey values under each metric: the noise floor, the same metric between '
               "two references rendered with independent seeds. Each case's bounds, with their kind "
               "(accuracy or regression), source and margin, are listed in its section. Realtime GPU ms are the "
               "variant's own passes: what several cases read from one render (a lit frame) is timed apart, "
               "under Shared realtime passes.</p>")
    out.append(f'<p class="floor">{_esc(SKILL_NOTE)}</p>')
    return out


def write_report(out_dir: Path, run: RunResult, *, compare_to: Path | None = None, cache=None,
                 notes: list[str] | tuple = ()) -> Path:
    """Write ``out_dir/index.html`` (and its quality-against-cost charts) and return its path.

    Parameters
    ----------
    out_dir : Path
        The report folder (results.json and the cases' files are in it).
    run : RunResult
        The run.
    compare_to : Path, optional
        An earlier report folder or its results.json (only read): the page gets a "since OLD" column
        and, per case, OLD's realtime image beside this run's and the reference (:func:`since_run`).
    cache : fxval.cache.RenderCache, optional
        Where the charts are cached by content (:mod:`fxval.derived`); None draws them.
    notes : list of str, optional
        Warnings for the top of the page. An OLD that cannot be compared with adds one (and says so on
        stderr): a broken earlier run never costs this run its report.
    """
    out_dir = Path(out_dir)
    notes = list(notes)
    since = None
    if compare_to is not None:
        try:
            since = since_run(out_dir, run, compare_to)
        except Exception as err:  # noqa: BLE001 - OLD is untrusted input; this run's work must not be lost
            shutil.rmtree(out_dir / "since", ignore_errors=True)
            notes.append(compare_to_warning(compare_to, err))
    by_effect: dict[str, list[CaseResult]] = {}
    for case in run.cases:
        by_effect.setdefault(case.effect, []).append(case)
    for name, members in by_effect.items():
        members = [c for c in members if _status(c) != "ERROR"]
        path = out_dir / cost_chart_path(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_cost_chart(path, name, members, cache)
    path = out_dir / "index.html"
    atomic_write_bytes(path, render_report(run, charts=True, since=since, notes=notes).encode("utf-8"))
    return path


def compare_to_warning(compare_to: Path, err: BaseException) -> str:
    """The one warning (printed on stderr, returned for the report) that ``--compare-to OLD`` could not be
    read and the report shows no changes since it."""
    reason = one_line(str(err)) or type(err).__name__
    text = f"--compare-to {compare_to}: not compared, it cannot be read ({reason})"
    print(f"fxval: warning: {text}", file=sys.stderr)
    return text


def _write_cost_chart(path: Path, effect: str, cases: list[CaseResult], cache) -> None:
    """:func:`fxval.costchart.write_cost_chart`; with a render ``cache``, cached by what it draws of each case
    and the chart's code (:mod:`fxval.derived`: a matplotlib figure per effect is most of a warm run's
    report)."""
    from fxval import costchart

    if cache is None:
        costchart.write_cost_chart(path, effect, cases)
        return
    from fxval import derived

    # Everything cost_chart reads of a case, through its own accessors (not whether it was cached).
    drawn = [(costchart.case_label(c), c.scene, c.mode, list(c.resolution), costchart._cost(c),
              costchart._quality(c)) for c in cases]
    derived.cached_files(cache, "cost chart", inputs={"effect": effect, "cases": drawn},
                         code=derived.code_digest("fxval.costchart"), folder=path.parent,
                         write=lambda scratch: costchart.write_cost_chart(scratch / path.name, effect, cases))


# --------------------------------------------------------------------------
# Since an earlier run (fxval run --compare-to OLD)
# --------------------------------------------------------------------------

SINCE_COLUMN = "since OLD"


@dataclass(frozen=True)
class Since:
    """What changed since an earlier run, for the page: :class:`fxval.diff.RunDiff` and the copies of
    OLD's realtime viewer data inside this report (OLD itself is only read)."""

    old: str  # OLD as given
    diff: "RunDiff"
    old_views: dict[str, str]  # case key -> the copy of OLD's realtime viewer data, relative to the report

    def verdict(self, case: CaseResult) -> str:
        """'worse', 'better', 'changed' (a figure with no direction moved), 'same' or 'new'."""
        found = self.diff.for_case(case)
        if found is None or found.change == "added":
            return "new"
        if found.worse or found.better:
            return "worse" if found.worse else "better"
        return "changed" if found.changed else "same"

    def _why(self, case: CaseResult) -> list[str]:
        found = self.diff.for_case(case)
        if found is None or found.change == "added":
            return ["not in OLD"]
        lines = [f"status {found.old_status} -> {found.new_status}"] if found.status_changed else []
        return lines + [m.line() for m in found.moves]

    def cell(self, case: CaseResult) -> str:
        verdict = self.verdict(case)
        why = "; ".join(self._why(case)) or "nothing moved beyond its noise floor"
        return f'<td class="since-{verdict}" title="{_esc(why)}">{verdict}</td>'

    def case_lines(self, case: CaseResult) -> str:
        items = "".join(f"<li>{_esc(line)}</li>" for line in self._why(case))
        return (f'<div class="since"><p>Since {_esc(self.old)}: <b>{self.verdict(case)}</b></p>'
                f"{f'<ul>{items}</ul>' if items else ''}</div>")

    def old_view(self, case: CaseResult) -> str | None:
        from fxval.diff import case_key

        return self.old_views.get(case_key(case))

    def banner(self) -> str:
        removed = [c.case_id for c in self.diff.by_case.values() if c.change == "removed"]
        worse = sum(1 for c in self.diff.worse if c.change != "removed")
        text = (f"Since {self.old}: {worse} cases worse, {len(self.diff.better)} better, "
                f"{len(removed)} removed (not in this run)")
        listed = f"<ul>{''.join(f'<li>{_esc(r)}</li>' for r in removed)}</ul>" if removed else ""
        tone = "fail" if self.diff.got_worse else "pass"
        return f'<div class="since-banner {tone}">{_esc(text)}</div>{listed}'


def since_run(out_dir: Path, run: RunResult, compare_to: Path) -> Since:
    """The changes since ``compare_to`` (a report folder or its results.json; :func:`fxval.diff.diff_runs`),
    with OLD's realtime viewer data of every case in both runs copied to ``out_dir/since/`` (a report is
    opened and archived as one folder, so it holds what it shows)."""
    from fxval.diff import diff_runs
    from fxval.viewdata import copy_view

    diff = diff_runs(compare_to, run)
    views = {}
    for key, found in diff.by_case.items():
        if found.change != "kept" or diff.old_root is None:
            continue
        source = _old_file(diff.old_root, (found.old_case.get("images") or {}).get("realtime_view"))
        ours = (found.new_case.get("images") or {}).get("realtime_view")
        if source is None or not ours:
            continue
        target = f"since/{ours}"
        (out_dir / target).parent.mkdir(parents=True, exist_ok=True)
        copy_view(source, out_dir / target, target)
        views[key] = target
    return Since(str(compare_to), diff, views)


def _old_file(root: Path, rel) -> Path | None:
    """OLD's file ``rel`` when it is one inside OLD's folder (a results.json's paths are not trusted)."""
    if not isinstance(rel, str) or not rel:
        return None
    path = (root / rel).resolve()
    return path if path.is_relative_to(root.resolve()) and path.is_file() else None
