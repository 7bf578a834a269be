"""Tests for fxval.report (the self-contained HTML report)."""

from __future__ import annotations

import dataclasses
import html
import json
import math
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from fxval.imageio import exr_precision, read_image, write_png
from fxval.report import (
    NOISE_FLOOR_WARNING,
    SINCE_COLUMN,
    format_metric,
    format_threshold,
    noise_floor_too_high,
    write_report,
)
from fxval.results import CaseResult, RunResult
from fxval.viewdata import decode, read_view, write_view


def _images(out_dir: Path, case_dir: str) -> dict[str, str]:
    rel = {
        "reference_view": f"{case_dir}/reference.view.js",
        "realtime_view": f"{case_dir}/realtime.view.js",
        "error_view": f"{case_dir}/flip.view.js",
        "error": f"{case_dir}/error.png",
        "plot_profile": f"{case_dir}/profile.png",
    }
    (out_dir / case_dir).mkdir(parents=True)
    img = np.linspace(0.0, 1.0, 4 * 4 * 3, dtype=np.float32).reshape(4, 4, 3)
    for key in ("error", "plot_profile"):
        write_png(out_dir / rel[key], img)
    write_view(out_dir / rel["reference_view"], rel["reference_view"], img)
    write_view(out_dir / rel["realtime_view"], rel["realtime_view"], img * 0.5)
    write_view(out_dir / rel["error_view"], rel["error_view"], img[..., 0], encoding="unorm8")
    return rel


def _case(out_dir: Path, **overrides) -> CaseResult:
    fields = dict(
        effect="ssao",
        variant="hbao",
        scene="cornell",
        mode="end_to_end",
        resolution=(64, 48),
        quality="draft",
        params={"radius": 0.5},
        mask=None,
        mask_fraction=1.0,
        metrics={"ssim": 0.9987, "psnr": 48.123, "rmse": 1.2345e-3, "relmse": 3.21e-5, "flip": 0.01234},
        noise_floor={"ssim": 0.9999, "psnr": 60.0, "rmse": 1e-4, "relmse": 1.0e-6, "flip": 0.001},
        thresholds={"max_relmse": 1e-4, "min_ssim": 0.995},
        failures=[],
        passed=True,
        figures={"energy_ratio": 0.998},
        timings={
            "realtime_ms": {"gbuffer": 0.4, "ao": 1.234, "total": 1.634},
            "reference_s": 12.5,
            "reference_spp": 256,
            "reference_cached": True,
        },
        exposure=1.5,
        command="fxval run --effects ssao --variants hbao --scene cornell",
    )
    fields.update(overrides)
    case = CaseResult(**fields)
    if not case.images:
        case.images = _images(out_dir, case.case_id)
    return case


@pytest.fixture
def report(tmp_path):
    passing = _case(tmp_path)
    failing = _case(
        tmp_path,
        effect="bloom",
        variant="dual_kawase",
        scene="emissive_spheres",
        mode="isolated",
        mask="emitters",
        mask_fraction=0.125,
        # a noisy reference: the noise floor is as large as the measured error
        metrics={"ssim": 0.91, "psnr": None, "rmse": 2.5e-2, "relmse": 2.1e-4, "flip": 0.2},
        noise_floor={"ssim": 0.90, "psnr": 30.0, "rmse": 2e-2, "relmse": 1.9e-4, "flip": 0.19},
        failures=["relmse 2.1e-4 > max_relmse 1e-4", "<script>alert('x')</script> & more"],
        passed=False,
        timings={"realtime_ms": {"blur": 0.5, "total": 0.75}, "reference_s": 3.0, "reference_spp": 64},
    )
    run = RunResult(
        environment={"gl_renderer": "llvmpipe <LLVM 17>", "mitsuba_variant": "scalar_rgb", "python": "3.12"},
        cases=[passing, failing],
        command="fxval run --effect ssao --effect bloom --out 'report dir'",
    )
    path = write_report(tmp_path, run)
    return path, path.read_text(encoding="utf-8"), run


def _section(page: str, case_id: str) -> str:
    m = re.search(rf'<section class="case" id="{re.escape(case_id)}"[^>]*>(.*?)</section>', page, re.S)
    assert m, f"no section for {case_id}"
    return m.group(1)


def _summary_row(page: str, case_id: str) -> str:
    m = re.search(rf'<tr data-passed="\w+"><td><a href="#{re.escape(case_id)}">.*?</tr>', page, re.S)
    assert m, f"no summary row for {case_id}"
    return m.group(0)


def test_writes_index_html(report, tmp_path):
    path, page, _ = report
    assert path == tmp_path / "index.html"
    assert page.startswith("<!DOCTYPE html>")
    assert "<title>fxval validation report</title>" in page
    assert not list(tmp_path.glob(".index.html.*"))  # no temporary left behind


def test_banner_and_command(report):
    _, page, _ = report
    banner = re.search(r'<div class="banner (\w+)">(.*?)</div>', page).groups()
    assert banner[0] == "fail"
    # The three questions side by side, never one PASS or FAIL; the exit status says why it is 1.
    assert not re.search(r"\b(PASS|FAIL)\b", banner[1])
    assert "1 of 2 unchanged since approved (0 improved, 1 regressed)" in banner[1], banner[1]
    assert banner[1].startswith("no accuracy bound applies; ") and "; quality: " in banner[1]
    assert '<p class="exit-status">fxval run exits 1 (2 cases): 1 failed a bound</p>' in page
    assert "<code>fxval run --effect ssao --effect bloom --out &#x27;report dir&#x27;</code>" in page


def test_banner_pass(tmp_path):
    run = RunResult(environment={}, cases=[_case(tmp_path)], command="fxval run")
    page = write_report(tmp_path, run).read_text()
    assert re.search(r'<div class="banner pass">no accuracy bound applies; 1 of 1 unchanged since approved; '
                     r'quality: 0 of 1 remove more than half of doing nothing&#x27;s error, 0 no better than '
                     r'nothing</div>', page)
    assert "fxval run exits 0: every one of the 1 cases holds its bounds" in page


def test_environment_table(report):
    _, page, run = report
    for key in run.environment:
        assert f"<td>{key}</td>" in page
    assert "llvmpipe &lt;LLVM 17&gt;" in page


def test_anchors_and_rows(report):
    _, page, run = report
    for case in run.cases:
        assert f'id="{case.case_id}"' in page
        assert f'href="#{case.case_id}"' in page
    row = _summary_row(page, run.cases[0].case_id)
    assert "64\u00d748" in row
    assert "3.21e-5" in row and "1.00e-6" in row  # relmse and its noise floor
    assert "0.9987" in row and "0.9999" in row
    assert "48.12" in row and "1.23e-3" in row and "0.0123" in row
    assert "relmse &lt;= 1e-4, ssim &gt;= 0.995" in row
    assert '<td class="pass">PASS</td>' in row
    assert "1.63" in row  # realtime total ms
    assert "12.50 s, 256 spp (cached)" in row
    assert "none" in row and "100.0% of pixels" in row

    row = _summary_row(page, run.cases[1].case_id)
    assert '<td class="fail">FAIL</td>' in row
    assert "emitters" in row and "12.5% of pixels" in row
    assert "\u221e" in row  # psnr None
    assert "relmse 2.1e-4 &gt; max_relmse 1e-4" in row
    assert "3.00 s, 64 spp" in row and "(cached)" not in row


def test_viewer_data_and_files_are_relative_and_exist(report, tmp_path):
    path, page, run = report
    for case in run.cases:
        section = _section(page, case.case_id)
        viewer = re.search(r'<div class="viewer" data-images="([^"]+)" data-exposure="([^"]+)"', section)
        assert viewer, "no viewer"
        paths = json.loads(html.unescape(viewer.group(1)))
        assert paths == {"reference": case.images["reference_view"], "realtime": case.images["realtime_view"],
                         "error": case.images["error_view"]}
        assert float(viewer.group(2)) == case.exposure  # the viewer starts at the metrics' exposure
        assert f'<a href="{case.images["error"]}">' in section
        assert f"<code>{case.command}</code>" in section
        for rel in paths.values():
            assert not Path(rel).is_absolute() and (path.parent / rel).is_file()
    srcs = re.findall(r'<img src="([^"]+)"', page)
    assert srcs and all((path.parent / src).is_file() and not Path(src).is_absolute() for src in srcs)


def test_effect_sections_have_chart_front_and_plots(report, tmp_path):
    _, page, run = report
    for effect_name in {c.effect for c in run.cases}:
        section = re.search(rf'<section class="effect" id="effect-{effect_name}">(.*?)</section>', page, re.S)
        assert section, effect_name
        assert f'<img src="effects/{effect_name}-quality-cost.png"' in section.group(1)
        assert (tmp_path / "effects" / f"{effect_name}-quality-cost.png").is_file()
        assert "profile.png" in section.group(1)  # the effect's own plot
        assert "Pareto front" in section.group(1)


def test_case_sections_have_tables(report):
    _, page, run = report
    section = _section(page, run.cases[0].case_id)
    assert "<td>energy_ratio</td>" in section and "0.998" in section
    assert "<td>gbuffer</td>" in section and "0.40" in section
    assert "<td>ao</td>" in section and "1.23" in section


def test_noise_floor_warning_only_where_due(report):
    _, page, run = report
    good, noisy = run.cases
    assert not noise_floor_too_high(good)
    assert noise_floor_too_high(noisy)
    assert NOISE_FLOOR_WARNING in _section(page, noisy.case_id)
    assert NOISE_FLOOR_WARNING in _summary_row(page, noisy.case_id)
    assert NOISE_FLOOR_WARNING not in _section(page, good.case_id)
    assert NOISE_FLOOR_WARNING not in _summary_row(page, good.case_id)


def test_noise_floor_rules(tmp_path):
    def case(metrics, floor):
        return CaseResult(
            "e", "v", "s", "isolated", (1, 1), "draft", {}, None, 1.0, metrics, floor, {}, [], True
        )

    assert noise_floor_too_high(case({"relmse": 1e-4}, {"relmse": 0.6e-4}))
    assert not noise_floor_too_high(case({"relmse": 1e-4}, {"relmse": 0.4e-4}))
    assert noise_floor_too_high(case({"ssim": 0.99}, {"ssim": 0.98}))
    assert not noise_floor_too_high(case({"ssim": 0.98}, {"ssim": 0.99}))
    assert not noise_floor_too_high(case({"relmse": None, "ssim": None}, {"relmse": 1.0, "ssim": 0.0}))


def test_strings_are_escaped(report):
    _, page, _ = report
    assert "<script>alert" not in page  # the page's own two scripts are the only ones
    assert page.count("<script") == 2
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt; &amp; more" in page


def test_self_contained(report):
    _, page, _ = report
    assert "http://" not in page and "https://" not in page
    assert "<link" not in page.lower()
    assert not re.search(r"<script[^>]*\bsrc=", page)  # the page's own script is inline; data loads beside it
    assert not re.search(r"\b(fetch|XMLHttpRequest|import\()", page)


def test_matrix_cells_sort_by_number(report):
    _, page, run = report
    row = _summary_row(page, run.cases[0].case_id)
    assert 'data-v="3.21e-05"' in row  # relmse, sortable as a number however it is shown
    assert 'data-v="1.634"' in row  # GPU ms
    noisy = _summary_row(page, run.cases[1].case_id)
    assert 'data-v="Infinity"' in noisy  # psnr of None: identical images sort above every finite PSNR
    assert '<tr data-passed="false">' in noisy


def test_formatting():
    assert format_metric("relmse", 0.000123456) == "1.23e-4"
    assert format_metric("rmse", 12345.0) == "1.23e4"
    assert format_metric("ssim", 0.99876) == "0.9988"
    assert format_metric("psnr", 41.2345) == "41.23"
    assert format_metric("psnr", None) == "\u221e"
    assert format_metric("psnr", math.inf) == "\u221e"
    assert format_metric("flip", 0.123456) == "0.1235"
    assert format_metric("ssim", None) == "\u2014"
    assert format_metric("relmse", None) == "\u2014"
    assert format_threshold("max_relmse", 1e-4) == "relmse <= 1e-4"
    assert format_threshold("min_ssim", 0.995) == "ssim >= 0.995"
    assert format_threshold("max_figures.energy_ratio", 1.05) == "figures.energy_ratio <= 1.05"
    assert format_threshold("max_rmse", 2.5e-3) == "rmse <= 0.0025"
    assert format_threshold("max_relmse", 2.5e-5) == "relmse <= 2.5e-5"


class _Balance(HTMLParser):
    TRACKED = {"html", "head", "body", "table", "thead", "tbody", "tr", "td", "th", "section", "div",
               "figure", "figcaption", "ul", "li", "pre", "code", "a", "span", "h1", "h2", "h3", "p"}

    def __init__(self):
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag in self.TRACKED:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag not in self.TRACKED:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()


def test_well_formed(report):
    _, page, run = report
    parser = _Balance()
    parser.feed(page)
    parser.close()
    assert parser.errors == []
    assert parser.stack == []
    assert page.count("<section") == page.count("</section>")
    assert page.count('<section class="case"') == len(run.cases)
    assert page.count('<section class="effect"') == len({c.effect for c in run.cases})
    assert page.count("<tr") == page.count("</tr>")
    assert page.count("<td") == page.count("</td>")


def test_failures_open_the_page(report):
    path, page, run = report
    passing, failing = run.cases  # run order: the passing case first
    rows = re.findall(r'<tr data-passed="(true|false)">', page)
    assert rows == ["false", "true"]  # the matrix lists the failing case first
    sections = re.findall(r'<section class="case" id="([^"]+)" data-status="(\w+)"><details( open)?>', page)
    assert sections == [(failing.case_id, "fail", " open"), (passing.case_id, "pass", "")]
    assert page.index("Failed or could not be computed: 1") < page.index("Passed: 1")


def test_obtained_images_are_linked(report, tmp_path):
    path, page, run = report
    case = run.cases[0]
    for key, name in (("realtime", "realtime.exr"), ("error_exr", "error.exr"), ("realtime_png", "realtime.png")):
        case.images[key] = f"{case.case_id}/{name}"
    html_text = write_report(tmp_path, run).read_text(encoding="utf-8")
    links = re.findall(r'<a href="([^"]+)">([^<]+)</a>', _section(html_text, case.case_id))
    assert (f"{case.case_id}/realtime.exr", "realtime EXR") in links
    assert (f"{case.case_id}/error.exr", "FLIP EXR") in links and (f"{case.case_id}/realtime.png", "realtime PNG") in links


def _old_run(folder: Path, run: RunResult) -> Path:
    """An earlier report of the same cases, written as fxval writes one: the ssao case's FLIP was worse
    then (0.05), the bloom case passed (its noise floor is too high for its metrics to move), and it had
    a case this run has not."""
    from fxval.results import write_results

    folder.mkdir()
    ssao = dataclasses.replace(run.cases[0], images={}, metrics={**run.cases[0].metrics, "flip": 0.05})
    bloom = dataclasses.replace(run.cases[1], images={}, passed=True, failures=[])
    gone = dataclasses.replace(ssao, variant="retired", images={})
    cases = [ssao, bloom, gone]
    for case in cases:
        case.images = _images(folder, case.case_id)
    old = RunResult(environment=run.environment, cases=cases, command="fxval run (OLD)")
    write_results(folder / "results.json", old)
    write_report(folder, old)
    return folder


def test_since_old_column_and_two_run_view(report, tmp_path):
    path, page, run = report
    old = _old_run(tmp_path / "old", run)
    files = {f: f.read_bytes() for f in old.rglob("*") if f.is_file()}
    new_folder = tmp_path / "new"
    new_folder.mkdir()
    for case in run.cases:
        case.images = _images(new_folder, case.case_id)
    write_results_and_report = write_report(new_folder, run, compare_to=old)
    text = write_results_and_report.read_text(encoding="utf-8")
    assert {f: f.read_bytes() for f in old.rglob("*") if f.is_file()} == files  # OLD is only read
    ssao, bloom = run.cases
    assert "<th" in text and ">since OLD</th>" in text
    assert re.search(r'<td class="since-better" title="[^"]*flip 0\.05 -&gt; 0\.01234[^"]*">better</td>',
                     _summary_row(text, ssao.case_id))
    assert re.search(r'<td class="since-worse" title="status pass -&gt; fail">worse</td>',
                     _summary_row(text, bloom.case_id))
    assert "1 removed (not in this run)" in text and "ssao/retired/" in text
    for case in run.cases:  # OLD's realtime data, copied into this report under its own name
        images = json.loads(html.unescape(re.search(r'data-images="([^"]+)"', _section(text, case.case_id)).group(1)))
        assert images["old"] == f"since/{case.images['realtime_view']}"
        name, record = read_view(new_folder / images["old"])
        assert name == images["old"]
        assert read_view(old / f"{case.case_id}/realtime.view.js")[1] == record
    assert 'data-mode="runs"' in _section(text, ssao.case_id)


def test_compare_to_what_is_not_a_report_is_one_warning_and_the_run_goes_on(tmp_path):
    """OLD is only read; one that is not a report must not cost this run its report: one warning on
    stderr (said before anything renders) and the same at the top of the report."""
    import subprocess
    import sys

    bad = tmp_path / "notes.json"
    bad.write_text("{}")
    out = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", "shading", "--res", "64x36",
                          "--compare-to", str(bad), "--out", str(tmp_path / "out"), "--quiet"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    warning = (f"--compare-to {bad}: not compared, it cannot be read ({bad}: not a results.json of fxval (no "
               "schema_version and cases))")
    assert out.stderr.strip().splitlines() == [f"fxval: warning: {warning}"]
    page = (tmp_path / "out" / "index.html").read_text()
    assert page.count(html.escape(warning)) == 1 and SINCE_COLUMN not in page


def _shading_run(out: Path, *options: str) -> tuple[Path, dict]:
    """A real run (Mitsuba reference, GL realtime) of the shading case at 64x36; its folder and results."""
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", "shading", "--res", "64x36",
                           "--quiet", "--out", str(out), *options], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def shading_runs(tmp_path_factory):
    """The same case written as the default writes it (the viewer's data) and with ``--exr`` (the obtained
    images as files too)."""
    root = tmp_path_factory.mktemp("obtained")
    return {"default": _shading_run(root / "default"), "exact": _shading_run(root / "exact", "--exr")}


@pytest.mark.parametrize("kind", ["default", "exact"])
def test_a_case_folder_holds_only_the_files_results_json_lists(shading_runs, kind):
    folder, results = shading_runs[kind]
    listed = {Path(p) for case in results["cases"] for p in case["images"].values()}
    assert all((folder / p).is_file() for p in listed)
    for sub in ("cases", "references"):  # the effects' charts are in effects/, listed by none
        on_disk = {p.relative_to(folder) for p in (folder / sub).rglob("*") if p.is_file()}
        assert on_disk == {p for p in listed if p.parts[0] == sub}
    assert all(p.parts[0] in ("cases", "references") for p in listed)


def test_the_obtained_images_are_files_only_with_exr(shading_runs):
    (default_dir, default), (exact_dir, exact) = shading_runs["default"], shading_runs["exact"]
    (default_case,), (exact_case,) = default["cases"], exact["cases"]
    obtained = {"realtime", "reference", "realtime_png", "reference_png", "error_exr"}
    assert not obtained & set(default_case["images"]) and obtained <= set(exact_case["images"])
    assert not list(default_dir.rglob("*.exr")) and {p.name for p in default_dir.rglob("*.png")} <= {
        "thumbnail.png", "shading-quality-cost.png", "pixel_test.png"}  # pixel_test: the pixel test's map
    assert "error" not in default_case["images"] and (exact_dir / exact_case["images"]["error"]).is_file()
    assert (default_dir / default_case["images"]["thumbnail"]).is_file()
    # The metrics are computed before any encoding: the same whatever is written.
    assert json.dumps(default_case["metrics"]) == json.dumps(exact_case["metrics"])
    for side in ("realtime", "reference"):
        # --exr's float32 file is the render itself (fxval.imageio's float32 round trip is exact); the
        # viewer has it in RGBE, each channel to within 1/256 of the pixel's brightest, in both runs alike.
        full = read_image(exact_dir / exact_case["images"][side])
        assert exr_precision(exact_dir / exact_case["images"][side]) == "float"
        shown = decode(read_view(default_dir / default_case["images"][f"{side}_view"])[1])
        assert np.array_equal(shown, decode(read_view(exact_dir / exact_case["images"][f"{side}_view"])[1]))
        peak = np.maximum(full, 0).max(axis=-1, keepdims=True)
        assert np.all(np.abs(shown - np.maximum(full, 0)) <= peak / 256 + 2.0 ** -126)
    # The FLIP map: a float32 EXR with --exr only; the viewer has it to within 1/510.
    flip = read_image(exact_dir / exact_case["images"]["error_exr"])[..., 0]
    assert exr_precision(exact_dir / exact_case["images"]["error_exr"]) == "float"
    shown = decode(read_view(default_dir / default_case["images"]["error_view"])[1])
    assert np.abs(shown - flip).max() <= 1 / 510 + 1e-7


def test_each_effect_says_what_its_ground_truth_is_and_which_is_a_convention(report):
    """The effect's section names its reference product; AO (a definition of occlusion) and bloom (a chosen
    glare PSF) say they are conventions, with what each is."""
    from fxval.references import product

    _, page, _ = report
    for effect_name, reference in (("ssao", "ao"), ("bloom", "bloom")):
        section = re.search(rf'<section class="effect" id="effect-{effect_name}">(.*?)</section>', page, re.S)
        text = html.unescape(section.group(1))
        assert f"Ground truth: {product(reference).summary}" in text and f"reference/{reference}" in text
        assert f"A convention, not physics: {product(reference).convention}." in text
    assert "within the radius (1 m)" in product("ao").convention and "Spencer" in product("bloom").convention
    assert product("direct").convention == ""


def test_the_three_questions_are_answered_apart(tmp_path):
    """Accuracy, regression and skill are counted apart (fxval.questions), from the cases' checks by kind."""
    from fxval.judge import Bound
    from fxval.questions import answers

    def case(bounds, metrics, grade="better", skill=None, **more):
        c = _case(tmp_path, images={"thumbnail": "t.png"}, bounds=bounds, thresholds={b.name: b.value for b in bounds}, metrics=metrics,
                  skill_grade=grade, skill=skill or {"ssim": 0.7, "relmse": 0.6, "flip": 0.2, "rmse": 0.9}, **more)
        return c

    metrics = {"ssim": 0.99, "psnr": 40.0, "rmse": 0.01, "relmse": 1e-4, "flip": 0.02}
    accurate = Bound("max_relmse", 1e-3, kind="accuracy", source="effect default")
    inaccurate = Bound("max_relmse", 1e-5, kind="accuracy", source="effect default")
    held = Bound("max_flip", 0.03, kind="regression", source="approved file", approved=0.02)
    broken = Bound("max_flip", 0.01, kind="regression", source="approved file", approved=0.009)
    better = Bound("max_flip", 0.5, kind="regression", source="approved file", approved=0.4)
    cases = [case([accurate, held], metrics), case([inaccurate], metrics, grade="worse"),
             case([broken], metrics, grade="mixed"), case([better], metrics, grade="not_measurable", skill={}),
             case([held], metrics, grade="identity")]
    found = answers(cases)
    assert (found.accuracy_cases, found.accuracy_hold) == (2, 1)
    assert (found.regression_cases, found.unchanged, found.improved, found.regressed, found.without_regression) \
        == (4, 2, 1, 1, 1)
    assert (found.graded, found.better, found.better_than_half, found.no_better, found.mixed, found.not_measurable) \
        == (4, 1, 1, 1, 1, 1)
    assert found.accuracy_line() == "Is fxval right? accuracy bounds hold on 1 of 2 cases (fail on 1)"
    assert found.regression_line().startswith("Did it change? 2 of 4 cases unchanged since approved, 1 improved, 1 regressed")
