"""pytest-xdist: ``pytest -n 2 --fxval-report DIR`` gives one report of every worker's cases, references
are rendered once however many workers need them, the header names the renderers and the cache, and
``--fxval-approve`` reports what it approved as skipped ("approved").

Real xdist workers (pytester in a subprocess, ``-n 2``), real renders, a fresh render cache per test.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import xdist  # noqa: F401  (in the test extras: a missing one is a broken set-up, never a skip)

TESTS = """
def test_shading(fxval_case):
    fxval_case("shading", "blinn_phong", "calibration", resolution=(96, 54))

def test_phong(fxval_case):
    fxval_case("phong", "phong", "calibration", resolution=(96, 54))
"""


@pytest.fixture()
def fresh_cache(tmp_path, monkeypatch) -> Path:
    cache = tmp_path / "cache"
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(cache))
    return cache


def _run(pytester, *args):
    return pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "2", "-rs", *args, timeout=600)


def test_two_workers_one_report_and_each_reference_rendered_once(pytester, fresh_cache):
    """Every worker runs every test (``--dist each``): two workers need each reference at the same moment,
    and one renders it while the other waits for its claim and reads it from the cache."""
    pytester.makepyfile(test_cases=TESTS)
    report = pytester.path / "report"
    r = _run(pytester, "--dist", "each", "--fxval-report", str(report))
    r.assert_outcomes(passed=4)
    results = json.loads((report / "results.json").read_text())
    cases = results["cases"]
    assert len(cases) == 4  # both tests, from both workers
    assert sorted((c["effect"], c["variant"]) for c in cases) == [("phong", "phong")] * 2 + [("shading", "blinn_phong")] * 2
    # Each test's reference (shading's and phong's differ: their materials) was rendered by one worker.
    rendered = sorted(c["effect"] for c in cases if not c["timings"]["reference_cached"])
    assert rendered == ["phong", "shading"], [(c["effect"], c["timings"]) for c in cases]
    assert list(fresh_cache.glob("claims/*/*.lock"))  # the claims were taken
    for case in cases:  # each worker's files are in the one report, under its own names
        for path in case["images"].values():
            assert (report / path).is_file(), path
    workers = {c["images"]["realtime_view"].split("/")[1].split("-")[0] for c in cases}
    assert workers == {"gw0", "gw1"}
    assert (report / "index.html").is_file()
    assert not list(pytester.path.glob(".fxval-stage-*"))  # the staging folder was landed


def test_header_properties_and_approvals_across_workers(pytester, fresh_cache):
    pytester.makepyfile(test_cases=TESTS)
    baselines = pytester.path / "approved"
    junit = pytester.path / "junit.xml"
    r = _run(pytester, "--fxval-approve", "--fxval-baselines", str(baselines), f"--junitxml={junit}",
             "-o", "junit_family=xunit1")
    r.assert_outcomes(skipped=2)
    r.stdout.fnmatch_lines(["fxval: GL renderer *", "fxval: Mitsuba variant *, libLLVM *",
                            f"fxval: render cache {fresh_cache}", "*SKIPPED*approved*"])
    approved = json.loads((baselines / "approved-metrics.json").read_text())["cases"]
    assert sorted(e["effect"] for e in approved.values()) == ["phong", "shading"]  # both workers' approvals
    cases = {c.get("name"): c for c in ET.parse(junit).getroot().iter("testcase")}
    assert set(cases) == {"test_shading", "test_phong"}
    for name, case in cases.items():
        assert case.find("skipped").get("message") == "approved"
        properties = {p.get("name"): p.get("value") for p in case.iter("property")}
        effect = "shading" if name == "test_shading" else "phong"
        assert properties["fxval.case"].startswith(f"{effect}/") and properties["fxval.status"] == "pass"
    # Judged by what was approved, the same tests pass (and are no longer skipped).
    r = _run(pytester, "--fxval-baselines", str(baselines))
    r.assert_outcomes(passed=2)


def test_a_failing_bound_is_a_property_of_the_testcase(pytester, fresh_cache):
    pytester.makepyfile(test_cases="""
import pytest

@pytest.mark.fxval(max_relmse=1e-12)
def test_shading(fxval_case):
    fxval_case("shading", "blinn_phong", "calibration", resolution=(96, 54))
""")
    junit = pytester.path / "junit.xml"
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", f"--junitxml={junit}", timeout=600)
    r.assert_outcomes(passed=1)  # the test does not assert; the case's verdict is in its properties
    properties = [(p.get("name"), p.get("value")) for p in ET.parse(junit).getroot().iter("property")]
    failures = [v for n, v in properties if n == "fxval.failure"]
    assert len(failures) == 1 and "metric=relmse" in failures[0] and "op=<= bound=1e-12" in failures[0]
    assert ("fxval.status", "fail") in properties
