"""A case that cannot be computed does not sink the run (issue 12).

A render with NaN pixels, a mask that selects no pixels, a figure that cannot be measured or any exception
inside one case is that case's error: status "error" and the reason in results.json, ERROR in the summary
and the report, the other cases still judged and reported, exit 1. results.json is strict JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.errors import CaseError, InputError
from fxval.results import SCHEMA_VERSION, CaseResult, RunResult, write_results

EXAMPLE = Path(__file__).parent / "example_project"
FXVAL = [sys.executable, "-m", "fxval.cli"]


def _no_constant(name):
    raise AssertionError(f"results.json holds {name}: not strict JSON")


def _load(path: Path) -> dict:
    return json.loads(path.read_text(), parse_constant=_no_constant)


def _cli(cwd: Path, tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    return subprocess.run([*FXVAL, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def nan_project(root: Path) -> Path:
    """A user's project with one variant of shading whose every lit pixel is NaN (sqrt of -1)."""
    root.mkdir(parents=True)
    (root / "glsl").mkdir()
    source = (EXAMPLE / "glsl" / "studio_phong.glsl").read_text()
    assert "return light_gain * f" in source
    (root / "glsl" / "nan_phong.glsl").write_text(source.replace("return light_gain * f",
                                                                 "return sqrt(-light_gain) * f"))
    (root / "pyproject.toml").write_text('[project]\nname = "nan-project"\nversion = "0"\n\n'
                                         '[tool.fxval]\nvariants = ["fxval-variants.toml"]\n')
    (root / "fxval-variants.toml").write_text(
        '[[variants]]\neffect = "shading"\nname = "nan_phong"\nglsl = "glsl/nan_phong.glsl"\n'
        'summary = "NaN wherever a light shines"\n\n'
        '[variants.params.light_gain]\ndefault = 1.0\nminimum = 0.0\ndoc = "scales every spotlight"\n')
    return root


def test_a_nan_variant_is_that_cases_error_and_the_good_case_is_judged(tmp_path):
    project = nan_project(tmp_path / "project")
    r = _cli(project, tmp_path, "run", "--effects", "shading", "--variants", "blinn_phong,nan_phong",
             "--res", "320x180", "--out", "out", "--quiet")
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    out = project / "out"
    results = _load(out / "results.json")
    assert results["schema_version"] == SCHEMA_VERSION == 5
    good, bad = results["cases"]
    assert (good["variant"], good["status"], good["passed"], good["error"]) == ("blinn_phong", "pass", True, None)
    assert (bad["variant"], bad["status"], bad["passed"]) == ("nan_phong", "error", False)
    assert "realtime image of shading/nan_phong" in bad["error"] and "non-finite" in bad["error"]
    assert set(bad["metrics"]) == set(good["metrics"]) and all(v is None for v in bad["metrics"].values())
    # What was rendered is still there to look at; the good case has its whole report.
    assert (out / bad["images"]["realtime_view"]).is_file() and (out / bad["images"]["reference_view"]).is_file()
    for rel in good["images"].values():
        assert (out / rel).is_file()
    page = (out / "index.html").read_text()
    assert '<td class="error">ERROR</td>' in page and '<td class="pass">PASS</td>' in page
    assert "could not be computed: realtime image of shading/nan_phong" in page
    assert "fxval run exits 1 (2 cases): 1 could not be computed (error)" in page
    # The summary names the case and why, on one line below the table.
    line = next(l for l in r.stdout.splitlines() if l.startswith("error:"))
    assert "shading-nan_phong-calibration-end_to_end could not be computed" in line and "non-finite" in line


def test_a_mask_that_selects_no_pixels_is_an_error_not_a_crash(tmp_path):
    scene = (EXAMPLE / "studio.toml").read_text()
    assert "target = [0.0, 0.8, 0.0]" in scene
    work = tmp_path / "work"
    work.mkdir()
    (work / "away.toml").write_text(scene.replace("target = [0.0, 0.8, 0.0]", "target = [0.0, 1.0, 8.0]", 1))
    r = _cli(work, tmp_path, "run", "--scene", "away.toml", "--effects", "shading", "--res", "64x36",
             "--out", "out", "--quiet")
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    [case] = _load(work / "out" / "results.json")["cases"]
    assert case["status"] == "error" and not case["passed"]
    assert "mask 'interior' selects no pixels" in case["error"]
    assert case["mask_fraction"] == 0.0
    assert "could not be computed: mask &#x27;interior&#x27; selects no pixels" in (work / "out" / "index.html").read_text()


# --------------------------------------------------------------------------
# In process: any exception of one case, and what still propagates
# --------------------------------------------------------------------------


@pytest.fixture()
def two_variants(broken_variant):
    """shading/blinn_phong and a copy of it called 'boom'."""
    from fxval.effects import Variant, effect

    declared = effect("shading").variant("blinn_phong")
    broken_variant("shading", Variant("boom", declared.glsl, declared.params))
    return ["blinn_phong", "boom"]


def _raising_realtime(exc):
    """A stand-in for Runner.realtime_later (where a case's realtime stage starts) raising ``exc`` for the
    variant named boom."""
    from fxval.run import Runner

    original = Runner.realtime_later

    def realtime(self, eff, variant, *args, **kwargs):
        if variant.name == "boom":
            raise exc
        return original(self, eff, variant, *args, **kwargs)

    return realtime


def test_an_unexpected_exception_in_one_case_is_recorded(tmp_path, monkeypatch, two_variants):
    from fxval.cache import RenderCache
    from fxval.run import Runner, plan, run

    monkeypatch.setattr(Runner, "realtime_later", _raising_realtime(RuntimeError("GPU on fire\nsecond line")))
    specs = plan(["shading"], variants=two_variants, resolution=(64, 36))
    result = run(specs, tmp_path / "out", cache=RenderCache(tmp_path / "cache"), quiet=True)
    ok, boom = result.cases
    assert ok.status in ("pass", "fail") and ok.metrics["relmse"] > 0
    assert (boom.status, boom.passed, boom.error) == ("error", False, "RuntimeError: GPU on fire second line")
    assert boom.timings["reference_s"] >= 0 and math.isnan(boom.timings["realtime_ms"]["total"])
    assert not result.passed and result.errors == [boom]
    cases = _load(tmp_path / "out" / "results.json")["cases"]
    assert [c["status"] for c in cases] == [ok.status, "error"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), InputError("a shader that does not compile")])
def test_interrupts_and_bad_input_still_propagate(tmp_path, monkeypatch, two_variants, exc):
    from fxval.cache import RenderCache
    from fxval.run import Progress, Runner, plan

    monkeypatch.setattr(Runner, "realtime_later", _raising_realtime(exc))
    [_, spec] = plan(["shading"], variants=two_variants, resolution=(64, 36))
    runner = Runner(cache=RenderCache(tmp_path / "cache"))
    with pytest.raises(type(exc)), Progress(quiet=True) as progress:
        runner.run_case(spec, tmp_path / "out", progress)


def test_a_figure_that_cannot_be_measured_is_an_error(tmp_path, monkeypatch):
    from fxval.cache import RenderCache
    from fxval.effects import effect
    from fxval.run import Progress, Runner, plan

    eff = effect("ssao")
    assert eff.figures is not None
    measured = eff.figures

    def figures(inputs):
        return {**measured(inputs), "mean_bias": float("nan")}

    object.__setattr__(eff, "figures", figures)  # Effect is frozen; put back below
    try:
        [spec] = plan(["ssao"], variants=["flat"], mode="isolated", resolution=(64, 36))
        runner = Runner(cache=RenderCache(tmp_path / "cache"))
        with Progress(quiet=True) as progress:
            case = runner.run_case(spec, tmp_path / "out", progress)
    finally:
        object.__setattr__(eff, "figures", measured)
    assert case.status == "error" and "figure cannot be measured: mean_bias = nan" in case.error
    assert case.metrics["ssim"] > 0  # measured before the figures: kept
    assert (tmp_path / "out" / case.images["realtime_view"]).is_file()


# --------------------------------------------------------------------------
# compare's refusals, CaseResult's status, strict JSON
# --------------------------------------------------------------------------


def test_compare_raises_case_errors_that_are_still_input_errors():
    from fxval import compare

    img = np.full((16, 16, 3), 0.5, np.float32)
    nan = img.copy()
    nan[3, 4] = np.nan
    with pytest.raises(CaseError, match="test image has 1 non-finite pixel"):
        compare.compute_metrics(img, nan)
    with pytest.raises(CaseError, match="mask selects no pixels"):
        compare.compute_metrics(img, img, mask=np.zeros((16, 16), bool))
    with pytest.raises(CaseError, match="no positive value"):
        compare.compute_metrics(img * 0, img)
    assert issubclass(CaseError, InputError)  # fxval compare on a user's own images: exit 2, one line


def _case(**kw) -> CaseResult:
    fields = dict(effect="shading", variant="v", scene="s", mode="end_to_end", resolution=(16, 16), quality="draft",
                  params={}, mask=None, mask_fraction=1.0, metrics={}, noise_floor={}, thresholds={}, failures=[],
                  passed=True)
    return CaseResult(**{**fields, **kw})


def test_status_and_passed_agree():
    assert _case().status == "pass" and _case(passed=False, failures=["x"]).status == "fail"
    error = _case(status="error", error="why")
    assert error.passed is False and error.error == "why"
    assert dataclasses.replace(_case(), passed=False).status == "fail"
    assert dataclasses.replace(error, thresholds={"max_relmse": 1.0}).status == "error"
    with pytest.raises(ValueError):
        _case(status="maybe")
    assert RunResult(environment={}, cases=[_case(), error]).passed is False


def test_results_json_is_strict_everywhere(tmp_path):
    nan, inf = float("nan"), float("inf")
    case = _case(params={"radius": nan}, metrics={"psnr": inf, "ssim": np.float32(0.5), "flip": -inf},
                 noise_floor={"relmse": nan}, figures={"ratio": np.float64(inf)}, thresholds={"max_relmse": 1e-4},
                 timings={"realtime_ms": {"total": nan}, "reference_s": inf}, mask_fraction=nan)
    error = _case(status="error", error="realtime image has non-finite pixels", metrics={"ssim": nan})
    run = RunResult(environment={"x": nan}, cases=[case, error], stages_s={"reference": inf},
                    sweep={"effect": "ssao", "variant": "gtao", "params": {"radius": [0.5, nan, inf]}, "charts": []})
    write_results(tmp_path / "results.json", run)
    text = (tmp_path / "results.json").read_text()
    doc = _load(tmp_path / "results.json")
    assert "NaN" not in text and "Infinity" not in text
    assert doc["sweep"]["params"]["radius"] == [0.5, None, None]
    assert doc["environment"]["x"] is None and doc["stages_s"]["reference"] is None
    first, second = doc["cases"]
    assert first["params"]["radius"] is None and first["metrics"] == {"psnr": None, "ssim": 0.5, "flip": None}
    assert first["figures"]["ratio"] is None and first["mask_fraction"] is None
    assert (first["status"], second["status"], second["error"], second["passed"]) == ("pass", "error",
                                                                                      "realtime image has non-finite pixels", False)


def test_the_report_of_an_error_case(tmp_path):
    from fxval.report import render_report

    nan = float("nan")
    error = _case(status="error", error="mask 'interior' selects no pixels", variant="bad",
                  metrics={k: nan for k in ("ssim", "psnr", "rmse", "relmse", "flip")},
                  noise_floor={k: nan for k in ("ssim", "psnr", "rmse", "relmse", "flip")},
                  timings={"realtime_ms": {"total": nan}})
    good = _case(metrics={"ssim": 0.99, "psnr": 40.0, "rmse": 0.01, "relmse": 1e-5, "flip": 0.01},
                 timings={"realtime_ms": {"total": 1.0}, "reference_s": 1.0})
    page = render_report(RunResult(environment={}, cases=[good, error]))
    assert page.count('<td class="error">ERROR</td>') == 1
    assert "shading-bad-s-end_to_end &mdash; ERROR" in page
    assert "; 1 could not be computed</div>" in page
    assert "fxval run exits 1 (2 cases): 1 could not be computed (error)" in page
    assert "NaN" not in page.split('id="environment"')[0].split('id="summary"')[1].split("</table>")[0]


def test_assert_passes_never_passes_an_error_case():
    from fxval.testing import assert_passes, failure_lines

    nan = float("nan")
    error = _case(status="error", error="realtime image has 3 non-finite pixels", thresholds={"max_relmse": 1.0},
                  metrics={"relmse": nan})
    with pytest.raises(AssertionError, match="could not be computed: realtime image has 3 non-finite pixels"):
        assert_passes(error)
    assert failure_lines(error) == ["relmse: no value, bound max_relmse = 1"]
