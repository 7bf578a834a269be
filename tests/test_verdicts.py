"""One case pipeline, one judge, and verdicts that fail closed (issues 13 and 14).

* A case is checked in one place (fxval.case.make_case) for the CLI, sweeps, baselines and the pytest
  fixture: a mode the effect lacks, or quality "best", is one line naming the value.
* One judge (fxval.judge) returns structured checks; results.json, fxval.testing and the report use them,
  and a NaN metric fails everywhere.
* A case no bound applies to is "unjudged", never a pass: summary, report, results.json, exit status 1.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from fxval.errors import InputError

EXAMPLE = Path(__file__).parent / "example_project"


# ---- one case, checked in one place ---------------------------------------------------------------


@pytest.mark.parametrize("kwargs, needles", [
    (dict(mode="isolated"), ("effect 'shading' has no mode 'isolated'", "end_to_end")),
    (dict(mode="sideways"), ("mode 'sideways'", "end_to_end, isolated")),
    (dict(quality="best"), ("quality 'best'", "draft, final")),
    (dict(resolution=(320.5, 180)), ("resolution (320.5, 180)", "integers")),
    (dict(resolution=(8, 8)), ("resolution 8x8", "at least 16x16")),
    (dict(params={"exponnent": 2}), ("unknown parameter 'exponnent'",)),
])
def test_make_case_names_the_bad_value(kwargs, needles):
    from fxval.case import make_case

    with pytest.raises(InputError) as info:
        make_case("shading", "blinn_phong", **kwargs)
    message = str(info.value)
    assert "\n" not in message and all(n in message for n in needles), message


def test_plan_sweep_and_fixture_share_the_case():
    from fxval.case import Case, make_case
    from fxval.run import plan
    from fxval.sweep import grid_specs

    [planned] = plan(["shading"], resolution=(320, 180))
    assert planned == make_case("shading", "blinn_phong", resolution=(320, 180))
    assert isinstance(planned, Case)
    with pytest.raises(InputError, match="effect 'shading' has no mode 'isolated'"):
        plan(["shading"], mode="isolated")
    with pytest.raises(InputError, match="effect 'shading' has no mode 'isolated'"):
        grid_specs("shading", "blinn_phong", {"exponent": [1.0]}, scene=None, resolution=(64, 36),
                   quality="draft", mode="isolated")


BAD_CASE_TEST = """
def test_mode(fxval_case):
    fxval_case("shading", "blinn_phong", mode="isolated", resolution=(64, 36))

def test_quality(fxval_case):
    fxval_case("shading", "blinn_phong", quality="best", resolution=(64, 36))
"""


def test_fixture_refuses_a_mode_the_effect_lacks_and_an_unknown_quality(pytester):
    """Before: the mode was accepted and rendered; quality "best" ended in KeyError: 'best'."""
    pytester.makepyfile(test_bad=BAD_CASE_TEST)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(failed=2)
    out = r.stdout.str()
    assert "fxval: effect 'shading' has no mode 'isolated' (modes: end_to_end)" in out
    assert "fxval: quality 'best': expected one of draft, final" in out
    assert "KeyError" not in out and "Traceback" not in out


# ---- one judge ------------------------------------------------------------------------------------


def _case(**kw):
    from fxval.results import CaseResult

    fields = dict(effect="shading", variant="v", scene="s", mode="end_to_end", resolution=(16, 16),
                  quality="draft", params={}, mask=None, mask_fraction=1.0,
                  metrics={"ssim": 0.99, "relmse": 2e-4, "flip": 0.01, "psnr": 40.0, "rmse": 0.01},
                  noise_floor={"ssim": 0.999, "relmse": 1e-6, "flip": 0.001, "psnr": 60.0, "rmse": 1e-3},
                  thresholds={}, failures=[], passed=True)
    fields.update(kw)
    return CaseResult(**fields)


def test_one_judge_returns_structured_failures_and_fails_nan():
    from fxval.judge import Bound, judge
    from fxval.testing import failure_lines, failures

    bounds = [Bound("max_relmse", 1e-4, kind="accuracy", source="effect default", where="t.toml"),
              Bound("min_ssim", 0.9, source="project"), Bound("max_figures.energy_ratio", 1.1, source="marker")]
    verdict = judge({"relmse": 2e-4, "ssim": 0.95}, {"energy_ratio": math.nan}, {"relmse": 1e-6}, bounds)
    assert verdict.status == "fail"
    [relmse, ratio] = verdict.failures
    assert (relmse.metric, relmse.value, relmse.bound, relmse.op, relmse.noise_floor, relmse.kind,
            relmse.source) == ("relmse", 2e-4, 1e-4, "<=", 1e-6, "accuracy", "effect default")
    assert relmse.margin == pytest.approx(-1e-4)
    assert (ratio.metric, ratio.value, ratio.source) == ("figures.energy_ratio", None, "marker")
    # fxval.testing and the case record judge through the same function.
    case = _case(bounds=bounds, figures={"energy_ratio": math.nan}, metrics={"relmse": 2e-4, "ssim": 0.95},
                 noise_floor={"relmse": 1e-6})
    assert [f.metric for f in failures(case)] == ["relmse", "figures.energy_ratio"]
    assert failure_lines(case) == ["relmse = 0.0002 > max_relmse = 0.0001, noise floor 1e-06",
                                   "figures.energy_ratio: no value, bound max_figures.energy_ratio = 1.1"]
    assert [c.outcome for c in case.checks] == ["fail", "pass", "fail"]


def test_rejudged_cases_carry_the_new_verdict():
    """rejudge and judged_as: status, passed and failures are those of the new bounds, whatever the case's
    own were (a broken variant's case is unjudged: it has no bounds of its own)."""
    from fxval.testing import judged_as, rejudge

    unjudged = _case(status="unjudged", passed=False, metrics={**_case().metrics, "relmse": 2e-4, "ssim": 0.999})
    assert unjudged.status == "unjudged" and not unjudged.bounds
    failed = judged_as(unjudged, "blinn_phong")  # shading's accuracy bounds: relmse <= 1e-4, ssim >= 0.995
    assert (failed.status, failed.passed) == ("fail", False)
    assert failed.failures == ["relmse = 0.0002 > max_relmse = 0.0001, noise floor 1e-06"]
    assert {b.name for b in failed.bounds} == {"max_relmse", "min_ssim"}
    passed = rejudge(unjudged, {"max_relmse": 1e-3, "min_ssim": 0.99})
    assert (passed.status, passed.passed, passed.failures) == ("pass", True, [])
    # and back: a passing case judged by tighter bounds fails, with its lines; no bounds: unjudged again
    tighter = rejudge(passed, {"max_relmse": 1e-4})
    assert (tighter.status, tighter.passed, len(tighter.failures)) == ("fail", False, 1)
    assert rejudge(passed, {}).status == "unjudged" and not rejudge(passed, {}).passed
    error = _case(status="error", error="realtime image has non-finite pixels", passed=False)
    assert judged_as(error, "blinn_phong").status == "error"


def test_results_json_holds_bounds_and_checks(tmp_path):
    from fxval.judge import Bound
    from fxval.results import RunResult, write_results

    case = _case(bounds=[Bound("max_relmse", 1e-4, source="effect default", where="t.toml")], passed=False,
                 failures=["relmse = 0.0002 > max_relmse = 0.0001, noise floor 1e-06"])
    write_results(tmp_path / "results.json", RunResult(environment={}, cases=[case]))
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["schema_version"] == 5
    [c] = doc["cases"]
    assert c["thresholds"] == {"max_relmse": 1e-4}
    assert c["bounds"] == [{"name": "max_relmse", "value": 1e-4, "kind": "regression", "source": "effect default",
                            "where": "t.toml", "approved": None, "subject": "variant"}]
    [check] = c["checks"]
    assert check["outcome"] == "fail" and check["op"] == "<=" and check["value"] == 2e-4
    assert c["failures"] == [check_line for check_line in case.failures]


# ---- fail closed ----------------------------------------------------------------------------------


def test_an_unjudged_case_never_passes():
    from fxval.report import render_report
    from fxval.results import RunResult
    from fxval.testing import assert_passes

    case = _case(status="unjudged", passed=True)
    assert case.status == "unjudged" and case.passed is False
    with pytest.raises(AssertionError, match=r"no bounds apply to shading-v-s-end_to_end .*: add thresholds or "
                                             r"approve a baseline"):
        assert_passes(case)
    with pytest.raises(AssertionError, match="no bounds apply"):
        assert_passes(_case())  # no bounds at all, whatever its status says
    page = render_report(RunResult(environment={}, cases=[case, _case(thresholds={"max_relmse": 1.0})]))
    assert '<div class="banner fail">' in page and "1 unjudged (no bound applies)</div>" in page
    assert "fxval run exits 1 (2 cases): 1 unjudged (no bounds apply)" in page
    assert page.count('<td class="unjudged">UNJUDGED</td>') == 1


def _user_project(root: Path, thresholds: bool) -> Path:
    root.mkdir(parents=True)
    for item in EXAMPLE.iterdir():
        if item.name in ("__pycache__", ".pytest_cache"):
            continue
        target = root / item.name
        shutil.copytree(item, target) if item.is_dir() else shutil.copy(item, target)
    if not thresholds:
        pyproject = root / "pyproject.toml"
        pyproject.write_text(pyproject.read_text().replace('thresholds = "fxval-thresholds.toml"\n', ""))
    # A broken GLSL: whatever it outputs, only its bounds can say so.
    glsl = root / "glsl" / "studio_phong.glsl"
    glsl.write_text(glsl.read_text().replace("s.albedo / PI", "s.albedo * 40.0"))
    return root


def test_a_user_variant_with_no_thresholds_is_unjudged_and_exits_1(tmp_path, monkeypatch, capsys):
    """Before: it passed (exit 0) whatever it output."""
    from fxval.cli import main

    root = _user_project(tmp_path / "project", thresholds=False)
    monkeypatch.chdir(root)
    out = tmp_path / "out"
    status = main(["run", "--effects", "shading", "--variants", "studio_phong", "--scene", "studio.toml",
                   "--res", "64x36", "--quiet", "--out", str(out)])
    text = capsys.readouterr().out
    assert status == 1
    [case] = json.loads((out / "results.json").read_text())["cases"]
    assert (case["status"], case["passed"], case["checks"], case["thresholds"]) == ("unjudged", False, [], {})
    assert "UNJUDGED" in text and "no bounds apply to shading-studio_phong-studio-end_to_end" in text
    assert "0 of 1 cases hold every bound, 0 failed one, 1 unjudged" in text
    assert "unjudged (no bounds apply)" in (out / "index.html").read_text()
    # With its thresholds, the same broken variant is judged, and fails.
    root2 = _user_project(tmp_path / "project2", thresholds=True)
    monkeypatch.chdir(root2)
    status = main(["run", "--effects", "shading", "--variants", "studio_phong", "--scene", "studio.toml",
                   "--res", "64x36", "--quiet", "--out", str(tmp_path / "out2")])
    assert status == 1
    [case] = json.loads((tmp_path / "out2" / "results.json").read_text())["cases"]
    assert case["status"] == "fail" and {c["source"] for c in case["checks"]} == {"project"}


def test_a_command_line_bound_judges_a_case(tmp_path, monkeypatch, capsys):
    from fxval.cli import main

    root = _user_project(tmp_path / "project", thresholds=False)
    monkeypatch.chdir(root)
    args = ["run", "--effects", "shading", "--variants", "studio_phong", "--scene", "studio.toml",
            "--res", "64x36", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a"), "--threshold", "shading/studio_phong:max_relmse=1e9"]) == 0
    [case] = json.loads((tmp_path / "a" / "results.json").read_text())["cases"]
    assert case["status"] == "pass" and case["checks"][0]["source"] == "command line"
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "b"), "--threshold", "shading/studio_phong:max_relmsee=1"]) == 2
    assert "unknown threshold 'max_relmsee'" in capsys.readouterr().err
