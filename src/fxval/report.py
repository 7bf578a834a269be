"""The HTML report (``index.html``) of a validation run, interactive and self-contained.

The page needs no network: its CSS and script (``report_assets/``) are inlined, and everything else it
shows lies beside it, by the relative paths of each :class:`~fxval.results.CaseResult` (``case.images``):
the viewer's HDR data (:mod:`fxval.viewdata`, scripts, so that it works from ``file://``), the FLIP maps
and the charts. The output folder can be copied or archived as a whole and opened from disk.

Sections: the summary matrix (sortable, filterable), per effect a quality-against-cost chart with its
Pareto front and the effect's own plots, a sweep's charts, the environment, and per case a viewer
(swipe, flip, side by side, zoom and pan in step, exposure on the HDR data, the FLIP map in false colour
with its scale, the values under the cursor) with the command that reproduces the case.
"""

from __future__ import annotations

import html
import json
import math
import re
from importlib import resources
from pathlib import Path
from urllib.parse import quote

from fxval.files import atomic_write_bytes
from fxval.results import CaseResult, RunResult

__all__ = ["write_report", "noise_floor_too_high", "NOISE_FLOOR_WARNING"]

METRICS = ("ssim", "psnr", "rmse", "relmse", "flip")

NOISE_FLOOR_WARNING = (
    "reference noise floor is comparable to the measured error: "
    "render the reference with more samples (--quality final)"
)

DASH = "\u2014"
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


def _summary_row(case: CaseResult, anchor: str) -> str:
    status = _status(case)
    metrics = case.metrics or {}
    floor = case.noise_floor or {}
    rt, seconds, _, _ = _timings(case)
    res = case.resolution if isinstance(case.resolution, (list, tuple)) else (0, 0)
    pixels = res[0] * res[1] if len(res) == 2 and all(_is_number(v) for v in res) else None
    error_png = (case.images or {}).get("error")
    thumb = (f'<a href="#{_href(anchor)}"><img class="thumb" src="{_href(error_png)}" alt="FLIP map"></a>'
             if error_png else "")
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
    thresholds = ", ".join(format_threshold(b.name, b.value) for b in case.bounds)
    origins = "; ".join(f"{b.name}: {b.kind}, {b.source}" for b in case.bounds)
    cells.append(f'<td title="{_esc(origins)}">{_esc(thresholds) if thresholds else DASH}</td>')
    cells.append(f'<td class="{status.lower()}">{status}</td>')
    notes = [f'<span class="error">{_esc(_error_line(case))}</span>'] if status == "ERROR" else []
    if status == "UNJUDGED":
        notes.append(f'<span class="warning">{_esc(UNJUDGED_NOTE)}</span>')
    notes += [_esc(c.line()) for c in case.checks if c.outcome in ("improved", "not_measurable")]
    notes += [_esc(f) for f in (case.failures or [])]
    if noise_floor_too_high(case):
        notes.append(f'<span class="warning">{_esc(NOISE_FLOOR_WARNING)}</span>')
    cells.append(f'<td class="failures">{"<br>".join(notes) if notes else ""}</td>')
    cached_rt = " (cached)" if (case.timings or {}).get("realtime_cached") else ""
    total = rt.get("total")
    ms = DASH if status == "ERROR" and not _finite(total) else _esc(_ms(total) + cached_rt)  # not rendered
    cells.append(f'<td class="num" data-v="{_sort_value(total)}">{ms}</td>')
    cells.append(f'<td data-v="{_sort_value(seconds)}">{_reference_cell(case)}</td>')
    return f'<tr data-passed="{"true" if case.passed else "false"}">' + "".join(cells) + "</tr>"


def _status(case: CaseResult) -> str:
    """PASS, FAIL, UNJUDGED (no bound applies: never a pass), or ERROR for a case that could not be computed."""
    status = getattr(case, "status", None)
    if status == "error":
        return "ERROR"
    if status == "unjudged":
        return "UNJUDGED"
    return "PASS" if case.passed else "FAIL"


UNJUDGED_NOTE = "no bounds apply to this case: add thresholds or approve a baseline (fxval approve --metrics)"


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


VIEW_KEYS = {"reference": "reference_view", "realtime": "realtime_view", "error": "error_view",
             "mask": "mask_view"}


def _viewer(case: CaseResult) -> str:
    images = case.images or {}
    paths = {role: images[key] for role, key in VIEW_KEYS.items() if images.get(key)}
    if not all(k in paths for k in ("reference", "realtime", "error")):
        return "<p>(no viewer data for this case)</p>"
    # The paths as written: each view script registers its data under its own path (fxval.viewdata), and
    # the viewer URL-encodes a path only where it loads the script (report.js).
    data = _esc(json.dumps(paths))
    scales = "".join(f'<option value="{v:g}">{v:g}</option>' for v in ERROR_SCALES)
    mask = (f'<label title="dim the pixels the metrics leave out"><input type="checkbox" class="mask"> '
            f"dim outside the {_esc(case.mask)} mask</label>" if "mask" in paths else "")
    exposure = case.exposure if _finite(case.exposure) else 0.0
    panes = "".join(
        f'<figure class="pane {role}"><canvas data-role="{role}" width="2" height="2" '
        f'aria-label="{label}"></canvas></figure>'
        for role, label in (("main", "reference and realtime"), ("reference", "reference"),
                            ("realtime", "realtime"))
    )
    error_pane = (
        '<figure class="pane error"><canvas data-role="error" width="2" height="2" aria-label="FLIP map">'
        '</canvas><div class="scale">0 <canvas class="bar" width="160" height="12"></canvas>'
        '<span class="bar-mid"></span> <span class="bar-max"></span> FLIP</div></figure>'
    )
    return (
        f'<div class="viewer" data-images="{data}" data-exposure="{exposure:g}" data-mode="swipe" '
        'data-state="idle">'
        '<div class="toolbar">'
        '<span class="modes"><button type="button" data-mode="swipe" aria-pressed="true">Swipe</button> '
        '<button type="button" data-mode="flip" aria-pressed="false">Flip (F)</button> '
        '<button type="button" data-mode="side" aria-pressed="false">Side by side</button></span>'
        '<label>Exposure <input type="range" class="exposure" min="-10" max="10" step="0.25" '
        f'value="{exposure:g}"> <output class="exposure-value"></output></label>'
        f'<label>FLIP scale 0 to <select class="errmax">{scales}</select></label>'
        f"{mask}"
        '<span>Zoom <span class="zoom-value">fit</span></span> '
        '<button type="button" class="fit">Fit</button> <button type="button" class="one">1:1</button>'
        "</div>"
        f'<div class="stage">{panes}{error_pane}</div>'
        '<input type="range" class="swipe" min="0" max="1000" value="500" aria-label="swipe position">'
        '<div class="readout">Point at an image for the values of its pixel in every image.</div>'
        '<div class="status">Loading the images\u2026</div>'
        '<p class="hint">Wheel: zoom (all images together) \u00b7 drag: pan (or move the swipe line) \u00b7 F: flip between reference and '
        "realtime \u00b7 values are linear radiance as rendered, before exposure</p>"
        "</div>"
    )


def _case_section(case: CaseResult, anchor: str) -> str:
    rt, _, _, _ = _timings(case)
    images = case.images or {}
    status = _status(case)
    parts = [
        f'<section class="case" id="{_esc(anchor)}">',
        f"<h2>{_esc(case.case_id)} &mdash; {status}</h2>",
        f"<p>{_esc(case.effect)} / {_esc(case.variant)} on {_esc(case.scene)}, {_esc(case.mode)}, "
        f"{_esc(_resolution(case))}, quality {_esc(case.quality)}</p>",
    ]
    if noise_floor_too_high(case):
        parts.append(f'<div class="warning">&#9888; {_esc(NOISE_FLOOR_WARNING)}</div>')
    if status == "ERROR":
        parts.append(f'<p class="case-error">{_esc(_error_line(case))}</p>')
    if status == "UNJUDGED":
        parts.append(f'<p class="warning">{_esc(UNJUDGED_NOTE)}</p>')
    if case.failures:
        items = "".join(f"<li>{_esc(f)}</li>" for f in case.failures)
        parts.append(f'<ul class="failures">{items}</ul>')
    if case.command:
        parts.append(f'<pre class="command"><code>{_esc(case.command)}</code></pre>')
    parts.append(_viewer(case))
    links = [f'<a href="{_href(images[k])}">{_esc(label)}</a>'
             for k, label in (("error", "FLIP map (PNG)"), ("reference", "reference EXR"),
                              ("realtime", "realtime EXR")) if images.get(k)]
    if links:
        parts.append(f"<p>Files: {' &middot; '.join(links)}</p>")
    parts.append('<div class="tables">')
    if case.params:
        parts.append("<div><h3>Parameters</h3>" + _kv_table(case.params, _general, ("Parameter", "Value"))
                     + "</div>")
    figures = _kv_table(case.figures or {}, _general, ("Figure", "Value"), True)
    parts.append("<div><h3>Figures</h3>" + figures + "</div>")
    if status != "ERROR":
        parts.append("<div><h3>Bounds</h3>" + _bounds_table(case) + "</div>")
    if status == "ERROR":  # what was not rendered or measured is not listed
        rt = {k: v for k, v in rt.items() if _finite(v)}
    parts.append("<div><h3>Realtime passes</h3>" + _kv_table(rt, _ms, ("Pass", "GPU ms"), True) + "</div>")
    parts.append("</div>")
    parts.append("</section>")
    return "\n".join(parts)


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
        parts = [f'<section class="effect" id="effect-{_esc(name)}"><h2>Effect: {_esc(name)}</h2>']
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


def _sweep_section(run: RunResult) -> str:
    from fxval.best import best_html  # a best search's side-by-side (fxval sweep --best)

    sweep = getattr(run, "sweep", None)
    if not sweep:
        return ""
    grid = ", ".join(f"{_esc(k)} = {_esc(', '.join(f'{v:g}' for v in vs))}" for k, vs in sweep["params"].items())
    figures = "".join(_figure(c, Path(c).stem.replace("_", " ")) for c in sweep.get("charts", []))
    return (f'<section class="sweep" id="sweep"><h2>Sweep: {_esc(sweep["effect"])} / {_esc(sweep["variant"])}</h2>'
            f"<p>{grid}</p><div class=\"images\">{figures}</div>{best_html(sweep)}</section>")


def render_report(run: RunResult, *, charts: bool = False) -> str:
    """The report page as a string; ``charts``: the quality-against-cost charts were written."""
    cases = list(run.cases)
    ids = _case_ids(cases)
    anchors = {id(c): a for c, a in zip(cases, ids)}
    n = len(cases)
    ok, banner = _banner(run)
    n_warn = sum(1 for c in cases if noise_floor_too_high(c))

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
        + ('<a href="#sweep">Sweep</a>' if run.sweep else "")
        + '<a href="#cases">Cases</a><a href="#environment">Environment</a></nav>',
        "<h1>fxval validation report</h1>",
        f'<div class="banner {"pass" if ok else "fail"}">{_esc(banner)}</div>',
    ]
    if n_warn:
        out.append(
            f'<div class="warning">&#9888; {n_warn} of {n} cases: {_esc(NOISE_FLOOR_WARNING)}</div>'
        )
    out.append("<h2>Command</h2>")
    out.append(f'<pre class="command"><code>{_esc(run.command) if run.command else DASH}</code></pre>')

    out += _summary(cases, ids)

    out.append('<h2 id="effects">Effects</h2>')
    out.append(_effect_sections(cases, anchors, charts))
    out.append(_sweep_section(run))

    out.append('<h2 id="cases">Cases</h2>')
    for case, anchor in zip(cases, ids):
        out.append(_case_section(case, anchor))

    out.append('<h2 id="environment">Environment</h2>')
    out.append(_kv_table(run.environment or {}, _general, ("Key", "Value")))

    out.append(f'<script type="application/json" id="fxval-lut">{_lut_json()}</script>')
    out.append(f"<script>{_asset('report.js')}</script>")
    out.append("</body>")
    out.append("</html>")
    return "\n".join(out) + "\n"


def _banner(run: RunResult) -> tuple[bool, str]:
    """(whether every case passed, the banner line): passed, failed, unjudged and error cases counted."""
    cases = list(run.cases)
    n = len(cases)
    n_pass = sum(1 for c in cases if c.passed)
    n_error = sum(1 for c in cases if _status(c) == "ERROR")
    n_unjudged = sum(1 for c in cases if _status(c) == "UNJUDGED")
    n_fail = n - n_pass - n_error - n_unjudged
    ok = run.passed and n > 0
    banner = f"{'PASS' if ok else 'FAIL'}: {n_pass} of {n} cases passed, {n_fail} of {n} failed"
    if n_unjudged:
        banner += f", {n_unjudged} of {n} unjudged (no bounds apply)"
    if n_error:
        banner += f", {n_error} of {n} could not be computed (error)"
    return ok, banner


def _summary(cases: list[CaseResult], ids: list[str]) -> list[str]:
    n = len(cases)
    out = ['<h2 id="summary">Summary</h2>']
    out.append('<div class="matrix-tools"><input type="search" class="filter" data-table="matrix" '
               'placeholder="filter: words that a row must contain, e.g. ssao isolated" aria-label="filter cases">'
               '<label><input type="checkbox" class="only-failing" data-table="matrix"> failing only</label>'
               f'<span class="shown" data-table="matrix">{n} of {n} cases shown</span>'
               "<span class=\"floor\">click a column to sort</span></div>")
    header = ["case", "FLIP map", "effect", "variant", "scene", "mode", "resolution", "mask", *METRICS,
              "thresholds", "result", "failures", "realtime GPU ms", "reference"]
    out.append('<table class="summary matrix" id="matrix"><thead><tr>'
               + "".join(f"<th>{_esc(h)}</th>" for h in header) + "</tr></thead><tbody>")
    for case, anchor in zip(cases, ids):
        out.append(_summary_row(case, anchor))
    out.append("</tbody></table>")
    out.append('<p class="floor">Grey values under each metric: the noise floor, the same metric between '
               "two references rendered with independent seeds. Each case's bounds, with their kind "
               "(accuracy or regression), source and margin, are listed in its section.</p>")
    return out


def write_report(out_dir: Path, run: RunResult) -> Path:
    """Write ``out_dir/index.html`` (and its quality-against-cost charts) and return its path."""
    from fxval.costchart import write_cost_chart

    out_dir = Path(out_dir)
    by_effect: dict[str, list[CaseResult]] = {}
    for case in run.cases:
        by_effect.setdefault(case.effect, []).append(case)
    for name, members in by_effect.items():
        members = [c for c in members if _status(c) != "ERROR"]
        path = out_dir / cost_chart_path(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_cost_chart(path, name, members)
    path = out_dir / "index.html"
    atomic_write_bytes(path, render_report(run, charts=True).encode("utf-8"))
    return path
