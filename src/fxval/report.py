"""A self-contained HTML report (``index.html``) of a validation run.

The page has no external resources (no network, no CDN, no JavaScript): inline CSS only, and images
referenced by the relative paths recorded in each :class:`~fxval.results.CaseResult` (``case.images``), so
the output folder can be copied or archived as a whole and opened from disk.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path
from urllib.parse import quote

from fxval.cache import atomic_write_bytes
from fxval.results import CaseResult, RunResult

__all__ = ["write_report", "noise_floor_too_high", "NOISE_FLOOR_WARNING"]

METRICS = ("ssim", "psnr", "rmse", "relmse", "flip")

NOISE_FLOOR_WARNING = (
    "reference noise floor is comparable to the measured error: "
    "render the reference with more samples (--quality final)"
)

DASH = "\u2014"
INF = "\u221e"

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.5em; color: #222; }
h1 { margin-bottom: 0.3em; }
code, pre { font-family: ui-monospace, Menlo, Consolas, monospace; background: #f4f4f4; }
pre.command { padding: 0.6em; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
.banner { padding: 0.7em 1em; font-size: 1.3em; font-weight: bold; color: #fff; border-radius: 4px; }
.banner.pass { background: #2e7d32; }
.banner.fail { background: #c62828; }
table { border-collapse: collapse; margin: 0.8em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.pass { background: #c8e6c9; color: #1b5e20; font-weight: bold; }
td.fail { background: #ffcdd2; color: #b71c1c; font-weight: bold; }
.floor { display: block; font-size: 0.8em; color: #888; }
.warning { background: #fff59d; border: 1px solid #f9a825; color: #5d4500; padding: 0.3em 0.6em; }
div.warning { margin: 0.5em 0; }
td.failures { max-width: 28em; }
section.case { border-top: 2px solid #ccc; margin-top: 2em; padding-top: 0.5em; }
.images { display: grid; grid-template-columns: repeat(3, minmax(0, 1fr)); gap: 0.8em; }
@media (max-width: 900px) { .images { grid-template-columns: minmax(0, 1fr); } }
figure { margin: 0; }
figure img { max-width: 100%; height: auto; display: block; border: 1px solid #ccc; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.2em; }
.tables { display: flex; flex-wrap: wrap; gap: 2em; }
"""


# --------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------


def _esc(value) -> str:
    return html.escape(str(value), quote=True)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _sci(value) -> str:
    """3 significant digits in scientific notation: 1.23e-4."""
    if not _is_number(value):
        return DASH
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return INF if value > 0 else "-" + INF
    return _short_exponent(f"{value:.2e}")


def _short_exponent(text: str) -> str:
    # '1.23e-04' -> '1.23e-4', '1e+05' -> '1e5'
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m.group(1) == "-" else "") + m.group(2), text)


def _fixed(value, digits: int) -> str:
    if not _is_number(value):
        return DASH
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return INF if value > 0 else "-" + INF
    return f"{value:.{digits}f}"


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


def _href(path: str) -> str:
    """A relative path as an attribute value: URL-quoted (spaces, '#', '%') and HTML-escaped."""
    return _esc(quote(str(path).replace("\\", "/"), safe="/-._~"))


# --------------------------------------------------------------------------
# Noise floor
# --------------------------------------------------------------------------


def _finite(value) -> bool:
    return _is_number(value) and math.isfinite(value)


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


def _summary_row(case: CaseResult, anchor: str) -> str:
    metrics = case.metrics or {}
    floor = case.noise_floor or {}
    rt, _, _, _ = _timings(case)
    cells = [
        f'<td><a href="#{_href(anchor)}">{_esc(case.case_id)}</a></td>',
        f"<td>{_esc(case.effect)}</td>",
        f"<td>{_esc(case.variant)}</td>",
        f"<td>{_esc(case.scene)}</td>",
        f"<td>{_esc(case.mode)}</td>",
        f"<td>{_esc(_resolution(case))}</td>",
        f"<td>{_mask(case)}</td>",
    ]
    for name in METRICS:
        value = _esc(format_metric(name, metrics.get(name)))
        if name in floor:
            nf = _esc(format_metric(name, floor.get(name)))
            floor_html = f'<span class="floor" title="noise floor">floor {nf}</span>'
            cells.append(f'<td class="num">{value}{floor_html}</td>')
        else:
            cells.append(f'<td class="num">{value}</td>')
    thresholds = ", ".join(format_threshold(k, v) for k, v in (case.thresholds or {}).items())
    cells.append(f"<td>{_esc(thresholds) if thresholds else DASH}</td>")
    status = "PASS" if case.passed else "FAIL"
    cells.append(f'<td class="{status.lower()}">{status}</td>')
    notes = [_esc(f) for f in (case.failures or [])]
    if noise_floor_too_high(case):
        notes.append(f'<span class="warning">{_esc(NOISE_FLOOR_WARNING)}</span>')
    cells.append(f'<td class="failures">{"<br>".join(notes) if notes else ""}</td>')
    cached_rt = " (cached)" if (case.timings or {}).get("realtime_cached") else ""
    cells.append(f'<td class="num">{_esc(_ms(rt.get("total")) + cached_rt)}</td>')
    cells.append(f"<td>{_reference_cell(case)}</td>")
    return "<tr>" + "".join(cells) + "</tr>"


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


def _figure(images: dict, key: str, caption: str, exr_key: str | None) -> str:
    src = images.get(key)
    if src:
        img = f'<img src="{_href(src)}" alt="{_esc(caption)}" loading="lazy">'
    else:
        img = f"<p>({_esc(caption)}: no image)</p>"
    cap = _esc(caption)
    exr = images.get(exr_key) if exr_key else None
    if exr:
        cap += f' &middot; <a href="{_href(exr)}">{_esc(Path(str(exr)).name)}</a>'
    return f"<figure>{img}<figcaption>{cap}</figcaption></figure>"


def _case_section(case: CaseResult, anchor: str) -> str:
    rt, _, _, _ = _timings(case)
    images = case.images or {}
    status = "PASS" if case.passed else "FAIL"
    parts = [
        f'<section class="case" id="{_esc(anchor)}">',
        f"<h2>{_esc(case.case_id)} &mdash; {status}</h2>",
        f"<p>{_esc(case.effect)} / {_esc(case.variant)} on {_esc(case.scene)}, {_esc(case.mode)}, "
        f"{_esc(_resolution(case))}, quality {_esc(case.quality)}</p>",
    ]
    if noise_floor_too_high(case):
        parts.append(f'<div class="warning">&#9888; {_esc(NOISE_FLOOR_WARNING)}</div>')
    if case.failures:
        items = "".join(f"<li>{_esc(f)}</li>" for f in case.failures)
        parts.append(f'<ul class="failures">{items}</ul>')
    if case.params:
        parts.append("<h3>Parameters</h3>" + _kv_table(case.params, _general, ("Parameter", "Value")))
    parts.append('<div class="tables">')
    figures = _kv_table(case.figures or {}, _general, ("Figure", "Value"), True)
    parts.append("<div><h3>Figures</h3>" + figures + "</div>")
    parts.append("<div><h3>Realtime passes</h3>" + _kv_table(rt, _ms, ("Pass", "GPU ms"), True) + "</div>")
    parts.append("</div>")
    parts.append('<div class="images">')
    parts.append(_figure(images, "reference_png", "Reference (Mitsuba)", "reference"))
    parts.append(_figure(images, "realtime_png", "Realtime", "realtime"))
    parts.append(_figure(images, "error", "Error map", None))
    parts.append("</div>")
    plots = sorted(k for k in images if k.startswith("plot_"))
    if plots:  # an effect's own plots (e.g. bloom's radial profile against its PSF)
        parts.append('<div class="images">')
        for key in plots:
            parts.append(_figure(images, key, key[len("plot_"):].replace("_", " "), None))
        parts.append("</div>")
    parts.append("</section>")
    return "\n".join(parts)


def _sweep_section(run: RunResult) -> str:
    sweep = getattr(run, "sweep", None)
    if not sweep:
        return ""
    grid = ", ".join(f"{_esc(k)} = {_esc(', '.join(f'{v:g}' for v in vs))}" for k, vs in sweep["params"].items())
    figures = "".join(_figure({"c": c}, "c", Path(c).stem.replace("_", " "), None) for c in sweep.get("charts", []))
    return (f'<section class="sweep"><h2>Sweep: {_esc(sweep["effect"])} / {_esc(sweep["variant"])}</h2>'
            f"<p>{grid}</p><div class=\"images\">{figures}</div></section>")


def render_report(run: RunResult) -> str:
    """The report page as a string."""
    cases = list(run.cases)
    ids = _case_ids(cases)
    n = len(cases)
    n_pass = sum(1 for c in cases if c.passed)
    n_fail = n - n_pass
    ok = run.passed
    banner = f"{'PASS' if ok else 'FAIL'}: {n_pass} of {n} cases passed, {n_fail} of {n} failed"
    n_warn = sum(1 for c in cases if noise_floor_too_high(c))

    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        "<title>fxval validation report</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
        "<h1>fxval validation report</h1>",
        f'<div class="banner {"pass" if ok else "fail"}">{_esc(banner)}</div>',
    ]
    if n_warn:
        out.append(
            f'<div class="warning">&#9888; {n_warn} of {n} cases: {_esc(NOISE_FLOOR_WARNING)}</div>'
        )
    out.append("<h2>Command</h2>")
    out.append(f'<pre class="command"><code>{_esc(run.command) if run.command else DASH}</code></pre>')

    out.append("<h2>Environment</h2>")
    out.append(_kv_table(run.environment or {}, _general, ("Key", "Value")))

    out.append("<h2>Summary</h2>")
    header = ["case", "effect", "variant", "scene", "mode", "resolution", "mask", *METRICS,
              "thresholds", "result", "failures", "realtime GPU ms", "reference"]
    out.append('<table class="summary"><thead><tr>' + "".join(f"<th>{_esc(h)}</th>" for h in header)
               + "</tr></thead><tbody>")
    for case, anchor in zip(cases, ids):
        out.append(_summary_row(case, anchor))
    out.append("</tbody></table>")
    out.append('<p class="floor">Grey values under each metric: the noise floor, the same metric between '
               "two references rendered with independent seeds.</p>")
    out.append(_sweep_section(run))

    for case, anchor in zip(cases, ids):
        out.append(_case_section(case, anchor))

    out.append("</body>")
    out.append("</html>")
    return "\n".join(out) + "\n"


def write_report(out_dir: Path, run: RunResult) -> Path:
    """Write ``out_dir/index.html`` atomically and return its path."""
    path = Path(out_dir) / "index.html"
    atomic_write_bytes(path, render_report(run).encode("utf-8"))
    return path
