"""JUnit XML of a run (``fxval run --junit-xml FILE``, ``fxval sweep --junit-xml FILE``), for CI systems.

The file follows the JUnit schema that Jenkins' xUnit plugin defines and pytest's own ``--junitxml``
(family xunit2) writes, ``junit-10.xsd`` (tests/data holds it; tests validate against it)::

    <testsuites name="fxval" tests= failures= errors= skipped= time=>
      <testsuite name="fxval" tests= failures= errors= skipped= time= timestamp= hostname=>
        <properties>  fxval.writer (fxval's mark), fxval.report (the report's index.html), fxval.results (its results.json),
                      fxval.command, gl_renderer, mitsuba_variant, libllvm,
                      fxval.accuracy, fxval.regression, fxval.quality: the three questions' counts apart
                      (fxval.questions: fxval's accuracy bounds, changes since approved, skill),
                      fxval.skill.CLASSNAME.NAME per case (the schema has no properties of a test case): its skill
                      against doing nothing (fxval.skill), "grade=... ssim=... rmse=... relmse=... flip=...
                      noise_ssim=... ... identity=VARIANT", each "nan" where not measurable  </properties>
        <testcase classname="EFFECT.VARIANT" name="SCENE-MODE-WxH[overrides]">
          <failure type="fxval.bounds" message="the failing checks">one line per failing check: its
              readable line, then metric=... value=... op=... bound=... noise_floor=... kind=... source=...
          </failure>                              (status "fail")
          <error type="fxval.case_error" message="why it could not be computed"/>   (status "error")
          <skipped type="fxval.unjudged" message="no bound applies ..."/>            (status "unjudged")
          <system-out>the case id, its skill in words, the command that reproduces it, the report</system-out>
        </testcase>

An unjudged case is "skipped" there because CI tools have no other word for it; fxval's exit status
still counts it as no pass (1), so a pipeline does not go green on nothing judged.

Which FILE fxval writes (the rule of :mod:`fxval.outdir`, :func:`fxval.outdir.check_output_file`): a new
path, or a JUnit file fxval wrote itself (root ``testsuites name="fxval"`` with the property
``fxval.writer``, :func:`written_by_fxval`). Anything else (a user's file, another tool's JUnit file, a
folder, a symbolic link, a path inside the ``--out`` folder, which fxval replaces whole, compared by real
path; a folder that cannot be written) is refused before anything renders: one line, exit 2. The file is
written atomically (:func:`fxval.files.atomic_write_bytes`: a temporary file beside it, then renamed), so
a reader never sees half of it; nothing else is written.
"""

from __future__ import annotations

import os
import re
import socket
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path

from fxval.errors import InputError
from fxval.questions import answers
from fxval.skill import SKILL_METRICS, describe, skill_names

__all__ = ["check_target", "junit_xml", "write_junit", "written_by_fxval"]

WRITER_PROPERTY = "fxval.writer"  # the property that marks a JUnit file as fxval's own
MARK_READ_LIMIT = 64 * 1024  # the mark is in the first lines: no more of a file is read to find it
# Characters XML 1.0 cannot hold at all (most C0 controls, surrogates, U+FFFE/U+FFFF): a scene or variant
# may be named anything, so such characters are written escaped, as Python shows them.
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _text(value) -> str:
    return _NOT_XML.sub(lambda m: repr(m.group())[1:-1], str(value))


def written_by_fxval(path: Path) -> bool:
    """Whether ``path`` is a JUnit file fxval wrote: its root is ``testsuites name="fxval"`` and a
    ``fxval.writer`` property follows within the first :data:`MARK_READ_LIMIT` bytes."""
    parser = ET.XMLPullParser(events=("start",))
    try:
        with open(path, "rb") as f:
            parser.feed(f.read(MARK_READ_LIMIT))
        root = None
        for _, element in parser.read_events():
            if root is None:
                root = element
                if element.tag != "testsuites" or element.get("name") != "fxval":
                    return False
            elif element.tag == "property" and element.get("name") == WRITER_PROPERTY:
                return True
    except (ET.ParseError, OSError):
        return False
    return False


def _rule(option: str, out: Path | None) -> dict:
    return {"option": option, "what": "JUnit file", "written_by_fxval": written_by_fxval,
            "folders": [("--out", out)] if out is not None else []}


def check_target(path: Path, *, option: str = "--junit-xml", out: Path | None = None) -> Path:
    """The absolute path fxval may write the JUnit file to (see the module docstring); InputError else.
    ``out`` is the report folder, which fxval replaces whole: the file must not be inside it."""
    from fxval.outdir import check_output_file

    return check_output_file(path, **_rule(option, out))


def _name(case) -> str:
    w, h = case.resolution
    name = f"{case.scene}-{case.mode}-{w}x{h}"
    return _text(f"{name}[{case.overrides}]" if case.overrides else name)


def check_details(check) -> str:
    """'metric=relmse value=0.00021 op=<= bound=0.0001 noise_floor=1.9e-06 kind=... source="..."' of a
    :class:`fxval.judge.Check`."""
    def number(v):
        return "none" if v is None else f"{v:.6g}"

    fields = [f"metric={check.metric}", f"value={number(check.value)}", f"op={check.op}",
              f"bound={number(check.bound)}", f"noise_floor={number(check.noise_floor)}",
              f"kind={check.kind}", f'source="{check.source}"']
    if check.approved is not None:
        fields.append(f"approved={number(check.approved)}")
    return " ".join(fields)


def _verdict_element(case) -> ET.Element | None:
    """The <failure>, <error> or <skipped> of a case; None for a pass."""
    if case.status == "error":
        return ET.Element("error", type="fxval.case_error", message=_text(case.error or "could not be computed"))
    if case.status == "unjudged":
        return ET.Element("skipped", type="fxval.unjudged", message="unjudged: no bound applies to this case "
                          "(add thresholds or approve a baseline: fxval approve --metrics); not a pass")
    if case.status != "fail":
        return None
    failed = [c for c in case.checks if c.outcome == "fail"]
    lines = [line for c in failed for line in (c.line(), "  " + check_details(c))] or list(case.failures)
    element = ET.Element("failure", type="fxval.bounds",
                         message=_text("; ".join(case.failures) or "failed its bounds"))
    element.text = _text("\n".join(lines or ["failed its bounds"]))
    return element


def _testcase(case, report: Path | None) -> ET.Element:
    element = ET.Element("testcase", classname=_text(f"{case.effect}.{case.variant}"), name=_name(case))
    verdict = _verdict_element(case)
    if verdict is not None:
        element.append(verdict)
    out = ET.SubElement(element, "system-out")
    why = f" ({case.skill_reason})" if case.skill_reason else ""
    lines = [f"case: {case.case_id}", f"status: {case.status}",
             f"skill: {describe(case.skill_grade, case.origin)}{why}", f"reproduce: {case.command}"]
    if case.approval_note:
        lines.append(f"approval not applied: {case.approval_note}")
    if report is not None:
        lines.append(f"report: {report / 'index.html'}")
    out.text = _text("\n".join(lines))
    return element


SKILL_PROPERTY = "fxval.skill"


def skill_property(case) -> tuple[str, str]:
    """(name, value) of a case's skill property (see the module docstring)."""
    def number(v):
        return f"{v:.6g}" if isinstance(v, (int, float)) and v == v else "nan"

    skill, share = case.skill or {}, case.skill_noise_share or {}
    fields = [f"grade={case.skill_grade or 'not_measurable'}"]
    names = [*SKILL_METRICS, *(m for m in skill_names(skill) if m not in SKILL_METRICS)]  # figures' after
    fields += [f"{m}={number(skill.get(m))}" for m in names]
    fields += [f"noise_{m}={number(share.get(m))}" for m in names]
    fields.append(f"identity={case.skill_identity or 'none declared'}")
    return f"{SKILL_PROPERTY}.{case.effect}.{case.variant}.{_name(case)}", " ".join(fields)


def _properties(result, report: Path | None) -> ET.Element:
    properties = ET.Element("properties")
    env = result.environment or {}
    from fxval import __version__

    found = answers(result.cases)
    values = {WRITER_PROPERTY: f"fxval {__version__}", "fxval.report": report and report / "index.html", "fxval.results": report and report / "results.json",
              "fxval.command": result.command, **{k: env.get(k) for k in ("gl_renderer", "mitsuba_variant", "libllvm")},
              "fxval.accuracy": found.accuracy_line(), "fxval.regression": found.regression_line(),
              "fxval.quality": found.quality_line()}
    for name, value in values.items():
        if value:
            ET.SubElement(properties, "property", name=name, value=_text(value))
    for case in result.cases:
        name, value = skill_property(case)
        ET.SubElement(properties, "property", name=_text(name), value=_text(value))
    return properties


def junit_xml(result, *, report: Path | None = None) -> bytes:
    """The JUnit XML document of ``result`` (a :class:`fxval.results.RunResult`); ``report`` is the report
    folder it was written to, named in the properties."""
    report = Path(os.path.abspath(report)) if report is not None else None
    counts = {s: sum(1 for c in result.cases if c.status == s) for s in ("fail", "error", "unjudged")}
    totals = {"tests": str(len(result.cases)), "failures": str(counts["fail"]), "errors": str(counts["error"]),
              "skipped": str(counts["unjudged"]), "time": f"{sum((result.stages_s or {}).values()):.3f}"}
    root = ET.Element("testsuites", name="fxval", **{k: v for k, v in totals.items() if k != "skipped"})
    suite = ET.SubElement(root, "testsuite", name="fxval", **totals,
                          timestamp=datetime.now().astimezone().isoformat(timespec="seconds"),
                          hostname=_text(socket.gethostname() or "localhost"))
    suite.append(_properties(result, report))
    for case in result.cases:
        suite.append(_testcase(case, report))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write_junit(path: Path, result, *, report: Path | None = None, option: str = "--junit-xml") -> Path:
    """Write ``result``'s JUnit XML to ``path`` atomically, after :func:`check_target` (again: the file may
    have changed while the run rendered); returns the path written."""
    from fxval.outdir import write_output_file

    return write_output_file(path, junit_xml(result, report=report), **_rule(option, report))
