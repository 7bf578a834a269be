"""The pytest plugin: options (command line and ini), threshold precedence, user variants, the report.

Run with pytester, as pytest-mpl tests its plugin: each test writes a small project and runs pytest in it,
always in a subprocess: an in-process inner session restores sys.modules afterwards, and Dr.Jit's modules
do not survive that (the outer session then crashes in inspect.getmodule when it reports any failure).
"""

from __future__ import annotations

import json
import shutil
import tempfile
import textwrap
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parent / "example_project"


PRECEDENCE_TEST = """
import pytest

def test_default(fxval_thresholds):
    print("BOUND", fxval_thresholds("shading", "blinn_phong", "calibration")["max_relmse"])

@pytest.mark.fxval(max_relmse=2e-4)
def test_marker(fxval_thresholds):
    print("BOUND", fxval_thresholds("shading", "blinn_phong", "calibration")["max_relmse"])
"""


def _bounds(result) -> list[float]:
    import re

    return [float(m) for m in re.findall(r"BOUND (\S+)", result.stdout.str())]


def test_threshold_precedence(pytester):
    """effect default < project file < command line < marker."""
    pytester.makepyfile(test_bounds=PRECEDENCE_TEST)
    # Effect default only (1e-4 from realtime/shading/thresholds.toml); the marker beats it.
    pytester.makepyprojecttoml("[project]\nname = 'p'\n")
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    r.assert_outcomes(passed=2)
    assert _bounds(r) == [1e-4, 2e-4]
    # Project file beats the effect default.
    pytester.makepyprojecttoml(textwrap.dedent("""
        [tool.fxval.thresholds.shading.blinn_phong]
        max_relmse = 5e-4
    """))
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    assert _bounds(r) == [5e-4, 2e-4]
    # Command line beats the project file; a scene's own bound beats the variant-wide one; marker wins.
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider",
                           "--fxval-threshold", "shading/blinn_phong/calibration:max_relmse=4e-4",
                           "--fxval-threshold", "shading/blinn_phong:max_relmse=3e-4")
    assert _bounds(r) == [4e-4, 2e-4]
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider", "--fxval-threshold", "shading/blinn_phong:max_relmse=3e-4")
    assert _bounds(r) == [3e-4, 2e-4]


def test_threshold_option_in_ini_and_command_line_beats_ini(pytester):
    pytester.makepyfile(test_bounds=PRECEDENCE_TEST)
    pytester.makeini("[pytest]\nfxval_thresholds =\n    shading/blinn_phong:max_relmse=6e-4\n")
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    assert _bounds(r) == [6e-4, 2e-4]
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider", "--fxval-threshold", "shading/blinn_phong:max_relmse=7e-4")
    assert _bounds(r) == [7e-4, 2e-4]


def test_project_thresholds_file_by_name(pytester):
    pytester.makepyfile(test_bounds=PRECEDENCE_TEST)
    (pytester.path / "bounds.toml").write_text("[shading.blinn_phong.calibration]\nmax_relmse = 8e-4\n")
    pytester.makepyprojecttoml("[tool.fxval]\nthresholds = 'bounds.toml'\n")
    r = pytester.runpytest_subprocess("-s", "-p", "no:cacheprovider")
    assert _bounds(r) == [8e-4, 2e-4]


def test_bad_threshold_names_fail_loudly(pytester):
    pytester.makepyfile(test_bounds=PRECEDENCE_TEST)
    pytester.makepyprojecttoml("[tool.fxval.thresholds.shading.blinn_phong]\nmax_relmsee = 5e-4\n")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    assert r.ret == pytest.ExitCode.USAGE_ERROR
    assert "unknown threshold 'max_relmsee'" in r.stderr.str()
    assert "Traceback" not in r.stderr.str() + r.stdout.str()
    pytester.makepyprojecttoml("[project]\nname = 'p'\n")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-threshold", "shading:max_relmse=1")
    assert r.ret == pytest.ExitCode.USAGE_ERROR
    assert "expected EFFECT/VARIANT[/SCENE]:NAME=BOUND" in r.stderr.str()


CASE_TEST = """
import pytest
from fxval.testing import assert_passes

def test_passes(fxval_case):
    assert_passes(fxval_case("shading", "blinn_phong", resolution=(640, 360)))

@pytest.mark.fxval(min_ssim=1.0, max_relmse=0.0)
def test_impossible_bound(fxval_case):
    assert_passes(fxval_case("shading", "blinn_phong", resolution=(640, 360)))
"""


def test_error_maps_without_a_report_stay_in_pytests_temporary_folder(pytester):
    """Without --fxval-report the error maps go under pytest's --basetemp (pruned by pytest), not into a
    folder of the system's temp directory that nothing ever removes."""
    pytester.makepyfile(test_case=CASE_TEST)
    before = set(Path(tempfile.gettempdir()).glob("fxval-pytest-*"))
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-quality", "draft", "-k", "impossible")
    r.assert_outcomes(failed=1)
    error_map = Path(next(l for l in r.outlines if "error map:" in l).split("error map:")[1].strip())
    assert error_map.is_file()
    assert error_map.resolve().is_relative_to(pytester.path.resolve())
    assert set(Path(tempfile.gettempdir()).glob("fxval-pytest-*")) == before


@pytest.mark.parametrize("where", ["command_line", "ini"])
def test_case_fixture_failure_message_and_report(pytester, where):
    pytester.makepyfile(test_case=CASE_TEST)
    report = pytester.path / "fxval-report"
    if where == "ini":
        pytester.makeini(f"[pytest]\nfxval_report = {report}\nfxval_quality = draft\nfxval_exr = true\n")
        r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    else:
        r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-report", str(report),
                                          "--fxval-quality", "draft", "--fxval-exr")
    r.assert_outcomes(passed=1, failed=1)
    # The message names the metric, its value, the bound, the noise floor and the error map.
    r.stdout.fnmatch_lines(["*relmse = * > max_relmse = 0, noise floor *", "*error map: *error.png"])
    error_map = next(l for l in r.outlines if "error map:" in l).split("error map:")[1].strip()
    assert Path(error_map).is_file()
    results = json.loads((report / "results.json").read_text())
    assert results["schema_version"] == 5
    assert [c["passed"] for c in results["cases"]] == [True, False]
    assert [c["status"] for c in results["cases"]] == ["pass", "fail"]
    assert (report / "index.html").is_file()
    for case in results["cases"]:  # the viewer's data, and the EXRs asked for
        for key in ("reference_view", "realtime_view", "error_view", "reference", "realtime"):
            assert (report / case["images"][key]).is_file(), key


def test_quality_option_is_checked(pytester):
    pytester.makepyfile(test_case=CASE_TEST)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-quality", "best")
    assert r.ret != 0
    r.stdout.fnmatch_lines(["*'best' is not draft or final*"]) if r.outlines else None
    assert "'best' is not draft or final" in (r.stdout.str() + r.stderr.str())


PLOTS_TEST = """
def test_plots(fxval_session, pytestconfig):
    jobs = pytestconfig.getoption("fxval_jobs")
    print("runner:", fxval_session.runner.plots, type(fxval_session.runner.engine).__name__, jobs)
"""


@pytest.mark.parametrize("options, expected", [
    ((), "runner: False InProcess None"),  # no report: no plots; one job, in the test's process
    (("--fxval-report", "REPORT"), "runner: True InProcess None"),
    (("--fxval-jobs", "2"), "runner: False JobPool 2"),
])
def test_plots_only_for_a_report_and_jobs_only_when_asked(pytester, options, expected):
    pytester.makepyfile(test_plots=PLOTS_TEST)
    options = [str(pytester.path / "report") if o == "REPORT" else o for o in options]
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-s", *options)
    r.assert_outcomes(passed=1)
    r.stdout.fnmatch_lines([f"*{expected}*"])


def _copy_example(pytester) -> Path:
    for item in EXAMPLE.iterdir():
        if item.name in ("__pycache__", ".pytest_cache"):
            continue
        target = pytester.path / item.name
        shutil.copytree(item, target) if item.is_dir() else shutil.copy(item, target)
    return pytester.path


def test_example_project_validates_its_own_variant(pytester):
    """A user's variant (own GLSL + declaration, no edit to fxval) passes against the ground truth..."""
    _copy_example(pytester)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(passed=1)


def test_example_project_fails_when_its_glsl_is_broken(pytester):
    """... and fails when its GLSL is broken on purpose (a Lambert term of albedo / 3 instead of / pi)."""
    root = _copy_example(pytester)
    glsl = root / "glsl" / "studio_phong.glsl"
    source = glsl.read_text()
    broken = source.replace("s.albedo / PI", "s.albedo / 3.0")
    assert broken != source
    glsl.write_text(broken)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*relmse = * > max_relmse = 0.0001, noise floor *"])


def test_user_declaration_is_checked_against_the_glsl(pytester):
    root = _copy_example(pytester)
    decl = root / "fxval-variants.toml"
    decl.write_text(decl.read_text().replace("[variants.params.light_gain]", "[variants.params.light_gian]"))
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    text = r.stdout.str()
    assert "parameter 'light_gian' declared in" in text or "uniform 'light_gain'" in text


BASELINE_TEST = """
def test_baseline(fxval_baseline):
    fxval_baseline("shading", "blinn_phong", resolution=(160, 90))
"""


def test_realtime_baselines_approve_check_and_renderer_guard(pytester):
    pytester.makepyfile(test_baseline=BASELINE_TEST)
    folder = pytester.path / "approved"
    # Nothing approved yet: the failure says how to approve.
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-baselines", str(folder))
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*no baseline*fxval approve*"])
    # Approve (command line), then check (folder from ini): passes.
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-baselines", str(folder), "--fxval-approve")
    r.assert_outcomes(skipped=1)  # approved: reported as skipped ("approved"), not as a pass
    [record] = folder.glob("*.json")
    pytester.makeini(f"[pytest]\nfxval_baselines = {folder}\n")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(passed=1)
    # A baseline approved on another GL renderer is never compared with this one's output.
    data = json.loads(record.read_text())
    data["gl_renderer"] = "SomeOtherGPU/PCIe/SSE2"
    record.write_text(json.dumps(data))
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*approved on 'SomeOtherGPU/PCIe/SSE2'*approve it again*"])


REFRESH_TEST = """
def test_case(fxval_case):
    fxval_case("shading", "blinn_phong", resolution=(64, 36))
"""


def _cached(report: Path) -> bool:
    return json.loads((report / "results.json").read_text())["cases"][0]["timings"]["reference_cached"]


def test_cache_and_refresh_options(pytester, tmp_path):
    pytester.makepyfile(test_case=REFRESH_TEST)
    cache, report = tmp_path / "own-cache", pytester.path / "report"
    args = ["-p", "no:cacheprovider", "--fxval-report", str(report)]
    r = pytester.runpytest_subprocess(*args, "--fxval-cache", str(cache))
    r.assert_outcomes(passed=1)
    assert list((cache / "renders").rglob("*.npz")) and not _cached(report)
    r = pytester.runpytest_subprocess(*args, "--fxval-cache", str(cache))
    assert _cached(report)
    r = pytester.runpytest_subprocess(*args, "--fxval-cache", str(cache), "--fxval-refresh")
    assert not _cached(report)
    # The same two options from ini.
    pytester.makeini(f"[pytest]\nfxval_cache = {cache}\nfxval_refresh = true\n")
    r = pytester.runpytest_subprocess(*args)
    r.assert_outcomes(passed=1)
    assert not _cached(report)


def test_variants_from_an_entry_point(tmp_path):
    """A package declares variants through the `fxval.variants` entry-point group; no edit to fxval."""
    import subprocess
    import sys

    pkg = tmp_path / "site" / "warm_shading"
    pkg.mkdir(parents=True)
    shutil.copy(EXAMPLE / "glsl" / "studio_phong.glsl", pkg / "warm.glsl")
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        from pathlib import Path
        from fxval.effects import Param, Variant

        def variants():
            return [("shading", Variant("warm", Path(__file__).parent / "warm.glsl",
                                        (Param("light_gain", 1.0),), summary="from an entry point"))]
    """))
    dist = tmp_path / "site" / "warm_shading-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: warm-shading\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[fxval.variants]\nwarm = warm_shading:variants\n")
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = str(tmp_path / "site")
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "effects"], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "  warm: from an entry point" in proc.stdout
    run = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", "shading", "--variants", "warm",
                          "--res", "64x36", "--quiet", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode in (0, 1), run.stderr  # rendered and judged (it has no thresholds of its own)
    assert json.loads((tmp_path / "out" / "results.json").read_text())["cases"][0]["variant"] == "warm"


SKILL_TEST = """
import pytest
from fxval.testing import assert_passes

@pytest.mark.fxval(min_skill=0.1)
def test_doing_nothing(fxval_case):
    assert_passes(fxval_case("bloom", "none", "atrium", mode="isolated", resolution=(96, 54)))

@pytest.mark.fxval(min_skill=0.1)
def test_mipchain(fxval_case):
    assert_passes(fxval_case("bloom", "mipchain", "atrium", mode="isolated", resolution=(96, 54)))
"""


def test_a_min_skill_marker_fails_doing_nothing_and_passes_a_variant_that_removes_its_error(pytester):
    pytester.makepyfile(test_skill=SKILL_TEST)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-quality", "draft")
    r.assert_outcomes(passed=1, failed=1)
    r.stdout.fnmatch_lines(["*skill = 0 < min_skill = 0.1*"])
    assert "test_doing_nothing FAILED" in r.stdout.str() or "FAILED test_skill.py::test_doing_nothing" in r.stdout.str()
