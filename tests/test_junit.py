"""``fxval run --junit-xml FILE`` (and ``fxval sweep``): JUnit XML that CI tools read, from real runs.

One real run (the CLI in a subprocess, real Mitsuba and GL, 64x36) holds a case of each status: fxval's
``blinn_phong`` held to an impossible bound (fail), the example project's ``studio_phong`` (pass), the same
GLSL declared with no thresholds (unjudged) and a variant whose lit pixels are NaN (error). The file is
validated against the JUnit schema of Jenkins' xUnit plugin that pytest's own --junitxml follows
(tests/data/junit-10.xsd, see tests/data/README.md) with xmlschema, and its counts and texts are checked
against the run's results.json.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import xmlschema

from test_case_errors import nan_project

EXAMPLE = Path(__file__).parent / "example_project"
SCHEMA = Path(__file__).parent / "data" / "junit-10.xsd"
FXVAL = [sys.executable, "-m", "fxval.cli"]
IMPOSSIBLE = "shading/blinn_phong:max_relmse=1e-12"
RUN = ["run", "--effects", "shading", "--variants", "blinn_phong,studio_phong,plain_phong,nan_phong",
       "--scene", "calibration", "--res", "64x36", "--quiet", "--threshold", IMPOSSIBLE]


def _fxval(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def schema() -> xmlschema.XMLSchema:
    return xmlschema.XMLSchema(str(SCHEMA))


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """The example project, plus its GLSL declared again with no bounds, plus a NaN variant."""
    root = tmp_path_factory.mktemp("junit")
    nan = nan_project(root / "nan")
    project = root / "project"
    shutil.copytree(EXAMPLE, project)
    shutil.copy(nan / "glsl" / "nan_phong.glsl", project / "glsl")
    plain = (project / "fxval-variants.toml").read_text().replace('name = "studio_phong"', 'name = "plain_phong"')
    nan_declaration = (nan / "fxval-variants.toml").read_text()
    with open(project / "fxval-variants.toml", "a") as f:
        f.write("\n" + plain + "\n" + nan_declaration)
    return project


@pytest.fixture(scope="module")
def junit_run(project) -> tuple[subprocess.CompletedProcess, Path, Path]:
    """(the run, its JUnit file, its report folder); the file is first a JUnit file of an earlier run of
    fxval, which it replaces (only its own: another tool's is refused, see below)."""
    from fxval.junit import junit_xml
    from fxval.results import RunResult

    junit = project / "ci" / "junit.xml"
    junit.parent.mkdir()
    junit.write_bytes(junit_xml(RunResult(environment={}, cases=[])))
    out = project / "report"
    proc = _fxval(*RUN, "--out", out, "--junit-xml", junit, cwd=project)
    return proc, junit, out


def _cases(junit: Path) -> dict[str, ET.Element]:
    root = ET.parse(junit).getroot()
    return {f"{c.get('classname')}::{c.get('name')}": c for c in root.iter("testcase")}


def test_one_testcase_per_case_with_its_verdict(junit_run, schema):
    proc, junit, out = junit_run
    assert proc.returncode == 1, proc.stdout + proc.stderr  # a fail, an error and an unjudged case
    assert f"junit: {junit}" in proc.stdout
    schema.validate(str(junit))  # raises on any departure from the schema
    results = json.loads((out / "results.json").read_text())
    statuses = {f"{c['effect']}.{c['variant']}::{c['scene']}-{c['mode']}-64x36": c["status"] for c in results["cases"]}
    assert sorted(statuses.values()) == ["error", "fail", "pass", "unjudged"]
    cases = _cases(junit)
    assert set(cases) == set(statuses)
    verdicts = {k: [e.tag for e in c if e.tag != "system-out"] for k, c in cases.items()}
    expected = {"pass": [], "fail": ["failure"], "error": ["error"], "unjudged": ["skipped"]}
    assert verdicts == {k: expected[s] for k, s in statuses.items()}
    suite = ET.parse(junit).getroot().find("testsuite")
    counts = {k: int(suite.get(k)) for k in ("tests", "failures", "errors", "skipped")}
    assert counts == {"tests": 4, "failures": 1, "errors": 1, "skipped": 1}
    properties = {p.get("name"): p.get("value") for p in suite.find("properties")}
    assert properties["fxval.report"] == str(out / "index.html") and Path(properties["fxval.report"]).is_file()
    assert properties["fxval.results"] == str(out / "results.json")
    assert properties["gl_renderer"] == results["environment"]["gl_renderer"]
    assert properties["mitsuba_variant"] == results["environment"]["mitsuba_variant"]


def test_a_failure_names_its_bounds_and_an_error_its_reason(junit_run):
    _, junit, out = junit_run
    results = {c["variant"]: c for c in json.loads((out / "results.json").read_text())["cases"]}
    cases = {c.get("classname"): c for c in _cases(junit).values()}
    failure = cases["shading.blinn_phong"].find("failure")
    failing = [c for c in results["blinn_phong"]["checks"] if c["outcome"] == "fail"]
    assert [c["name"] for c in failing] == ["max_relmse"]
    check = failing[0]
    assert failure.get("message") == "; ".join(results["blinn_phong"]["failures"])
    assert (f"metric=relmse value={check['value']:.6g} op=<= bound=1e-12 noise_floor={check['noise_floor']:.6g} "
            'kind=regression source="command line"') in failure.text
    error = cases["shading.nan_phong"].find("error")
    assert error.get("message") == results["nan_phong"]["error"] and "NaN" in error.get("message")
    assert "unjudged" in cases["shading.plain_phong"].find("skipped").get("message")
    out_text = cases["shading.studio_phong"].find("system-out").text
    assert f"reproduce: {results['studio_phong']['command']}" in out_text


def test_the_schema_refuses_what_it_should(junit_run, schema):
    """The validation can fail: the same file with a testcase's name removed, or a count that is not a
    number in the wrong place, is refused by the schema."""
    junit = junit_run[1]
    root = ET.parse(junit).getroot()
    next(root.iter("testcase")).attrib.pop("name")
    assert not schema.is_valid(ET.tostring(root, encoding="unicode"))
    root = ET.parse(junit).getroot()
    root.find("testsuite").attrib.pop("tests")
    assert not schema.is_valid(ET.tostring(root, encoding="unicode"))
    root = ET.parse(junit).getroot()
    ET.SubElement(next(root.iter("testcase")), "unknown")
    assert not schema.is_valid(ET.tostring(root, encoding="unicode"))


def test_any_name_gives_valid_xml(junit_run, schema):
    """A scene may be called anything, control characters included: the file stays XML and valid."""
    import dataclasses

    from fxval.junit import junit_xml
    from fxval.results import CaseResult, RunResult

    doc = json.loads((junit_run[2] / "results.json").read_text())
    cases = [CaseResult(**{k: v for k, v in c.items() if k != "checks"}) for c in doc["cases"]]
    odd = [dataclasses.replace(c, scene="a\x00b\x1b<&>\"\ud800\nc") for c in cases]
    xml = junit_xml(RunResult(environment=doc["environment"], cases=odd), report=None)
    schema.validate(xml.decode())
    names = [c.get("name") for c in ET.fromstring(xml).iter("testcase")]
    assert names and all(n.startswith("a\\x00b\\x1b<&>\"\\ud800\nc-") for n in names)


@pytest.mark.parametrize("what", ["user file", "xml of another kind", "another tool's junit", "folder", "symlink",
                                  "inside --out"])
def test_a_file_that_is_not_junit_is_refused_before_rendering(project, tmp_path, what):
    target = tmp_path / "junit.xml"
    out = tmp_path / "report"
    if what == "user file":
        target.write_text("my notes\n")
    elif what == "another tool's junit":  # as pytest --junitxml writes it: CI's own file, not fxval's to replace
        target.write_text('<?xml version="1.0" encoding="utf-8"?><testsuites name="pytest tests"><testsuite '
                          'name="pytest" errors="0" failures="0" skipped="0" tests="1"><testcase classname="t" '
                          'name="test_nothing"/></testsuite></testsuites>\n')
    elif what == "xml of another kind":
        target.write_text('<?xml version="1.0"?>\n<project name="mine"/>\n')
    elif what == "folder":
        target.mkdir()
    elif what == "symlink":
        (tmp_path / "real.xml").write_text("<testsuites/>\n")
        target.symlink_to(tmp_path / "real.xml")
    else:
        target = out / "junit.xml"
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    proc = _fxval(*RUN, "--out", out, "--junit-xml", target, cwd=project)
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "--junit-xml" in lines[0] and str(target) in lines[0], proc.stderr
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    assert not out.exists()  # nothing rendered, no report


def test_sweep_writes_junit_too(project, tmp_path, schema):
    junit = tmp_path / "sweep.xml"
    proc = _fxval("sweep", "shading", "--variant", "studio_phong", "--param", "light_gain=1,1.5", "--scene",
                  "calibration", "--res", "64x36", "--quiet", "--out", tmp_path / "sweep", "--junit-xml", junit,
                  cwd=project)
    assert proc.returncode == 1, proc.stdout + proc.stderr  # a gain of 1.5 fails the project's bounds
    schema.validate(str(junit))
    cases = _cases(junit)
    assert set(cases) == {f"shading.studio_phong::calibration-end_to_end-64x36[light_gain={g}]" for g in ("1", "1.5")}
    assert [e.tag for e in cases["shading.studio_phong::calibration-end_to_end-64x36[light_gain=1.5]"]] == [
        "failure", "system-out"]
    assert os.path.getsize(junit) > 0
