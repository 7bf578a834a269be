"""Every command and option that writes follows the one rule of :mod:`fxval.outdir`.

:data:`fxval.outdir.WRITERS` is the table of writers. One test walks the command line (fxval's argparse
parser and the pytest plugin's options) and fails when an option that takes a value is in neither that
table nor :data:`fxval.outdir.READS_ONLY`, so a new option that writes cannot skip the rule. The others
run every entry of the table, as a user would (the real CLI, or pytest with the plugin, in a
subprocess), against a user's file, a link to one and a folder of the user's at the path it writes, and
check that each is refused with one line (exit status 2; pytest's usage error) and that every file is as
it was. The refusals happen before anything renders, so these are quick.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.cli import build_parser, main
from fxval.errors import InputError
from fxval.imageio import write_png
from fxval.outdir import READS_ONLY, WRITERS, Writer
from fxval.pytest_plugin import OPTIONS as PYTEST_OPTIONS
from scene_texts import scene_toml

FXVAL = [sys.executable, "-m", "fxval.cli"]
PYTEST = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]


def _value_options() -> set[tuple[str, str]]:
    """(command, option) of every argument of ``fxval`` that takes a text value (a positional by its name)."""
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = set()
    for name, sub in commands.choices.items():
        for action in sub._actions:
            if action.nargs == 0 or action.choices is not None or action.type not in (None, str):
                continue  # flags, choices and numbers cannot name a path
            found.add((name, action.option_strings[0] if action.option_strings else action.dest))
    for flag, kind, _ in PYTEST_OPTIONS.values():
        if kind in ("string", "linelist"):
            found.add(("pytest", flag))
    return found


def test_every_option_that_takes_a_value_is_a_writer_or_only_reads():
    writers = {(w.command, w.option) for w in WRITERS}
    reads = set(READS_ONLY)
    options = _value_options()
    unclassified = sorted(options - writers - reads)
    assert not unclassified, f"options in neither fxval.outdir.WRITERS nor READS_ONLY: {unclassified}"
    assert not writers & reads
    stale = sorted((writers | reads) - options)
    assert not stale, f"entries of fxval.outdir's tables that are no option: {stale}"
    for must in [("run", "--out"), ("scene", "--preview"), ("compare", "--out"), ("approve", "--baselines"),
                 ("run", "--junit-xml"), ("sweep", "--junit-xml"), ("pytest", "--fxval-report")]:
        assert must in writers


def _snapshot(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` with its type, size, modification time and link target (the cache that
    the environment names excluded)."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if rel.split("/")[0] == "env-cache":
            continue
        st = path.lstat()
        out[rel] = (stat.S_IFMT(st.st_mode), st.st_size, st.st_mtime_ns,
                    os.readlink(path) if path.is_symlink() else None)
    return out


@pytest.fixture
def invoke(tmp_path, monkeypatch, capsys):
    """Run a writer's invocation: ``fxval`` in this process (its exit status and stderr are what
    :func:`fxval.cli.main` gives a user), pytest with the plugin in a subprocess."""
    env = {"FXVAL_CACHE_DIR": str(tmp_path / "env-cache"), "HOME": str(tmp_path / "home")}
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    monkeypatch.chdir(tmp_path)

    def run(writer: Writer) -> subprocess.CompletedProcess:
        argv = [a.replace("{tmp}", str(tmp_path)) for a in writer.argv]
        if writer.command == "pytest":
            return subprocess.run([*PYTEST, *argv], capture_output=True, text=True, env={**os.environ, **env},
                                  cwd=tmp_path, timeout=300)
        capsys.readouterr()
        status = main(argv)
        captured = capsys.readouterr()
        return subprocess.CompletedProcess(argv, status, captured.out, captured.err)

    return run


def _assert_refused(writer: Writer, proc: subprocess.CompletedProcess) -> None:
    if writer.command == "pytest":
        assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout[-2000:] + proc.stderr[-2000:]
        lines = [line for line in proc.stderr.splitlines() if "fxval" in line]
        assert len(lines) == 1 and writer.option in lines[0], proc.stderr
        return
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert writer.option in lines[0], lines[0]


def _user_things(tmp_path: Path, writer: Writer) -> Path:
    """A user's own files beside the test, as a link may point at, and the inputs ``writer`` reads."""
    for need in writer.needs:
        path = tmp_path / need
        if path.suffix == ".png":
            write_png(path, np.linspace(0, 1, 16 * 16 * 3).reshape(16, 16, 3))
        else:
            path.write_text("def test_nothing():\n    pass\n")
    mine = tmp_path / "mine"
    (mine / "deep").mkdir(parents=True)
    (mine / "notes.txt").write_text("precious\n")
    (mine / "deep" / "case1.txt").write_text("more\n")
    (tmp_path / "home").mkdir()
    return mine


VARIANTS = ["user_file", "link_to_user_file", "link_to_user_folder", "user_folder"]


def _ids(writer: Writer) -> str:
    return f"{writer.command} {writer.option} {Path(writer.target).name}"


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("writer", WRITERS, ids=_ids)
def test_each_writer_refuses_what_it_did_not_write(writer, variant, tmp_path, invoke):
    """A user's file, a link to one (or to a user's folder), or a user's folder holding a look-alike of an
    old report at the path a writer writes: refused, nothing changed, nothing written anywhere."""
    mine = _user_things(tmp_path, writer)
    target = Path(writer.target.replace("{tmp}", str(tmp_path)))
    target.parent.mkdir(parents=True, exist_ok=True)
    if variant == "user_file":
        target.write_text("my own file\n")
    elif variant == "link_to_user_file":
        target.symlink_to(mine / "notes.txt")
    elif variant == "link_to_user_folder":
        target.symlink_to(mine)
    else:  # a folder with an old-schema results.json at its top and the user's files below it
        target.mkdir()
        (target / "results.json").write_text(json.dumps({"schema_version": 1, "cases": []}))
        (target / "cases").mkdir()
        (target / "cases" / "case1.txt").write_text("note\n")
    before = _snapshot(tmp_path)
    proc = invoke(writer)
    if writer.shape == "store" and variant == "link_to_user_folder":
        # A cache folder may be a link (to a bigger disk): fxval only adds its own entries there.
        assert proc.returncode in (0, 1, 2), proc.stderr
        assert (mine / "notes.txt").read_text() == "precious\n"
        assert (mine / "deep" / "case1.txt").read_text() == "more\n"
        return
    if writer.shape == "store" and variant == "user_folder":
        # A cache folder is given to fxval to add its own entries (renders/, claims/) to: what was there
        # before stays, byte for byte (fxval.store refuses only a folder whose own entries are not folders).
        assert proc.returncode in (0, 1, 2), proc.stderr
        after = _snapshot(tmp_path)
        files = {k: v for k, v in before.items() if not stat.S_ISDIR(v[0])}  # folders gain fxval's entries
        assert {k: after.get(k) for k in files} == files, "the cache changed a user's file"
        return
    _assert_refused(writer, proc)
    assert _snapshot(tmp_path) == before, "a refused writer changed files"
    assert not list((tmp_path / "env-cache").rglob("*.npz")), "rendered before refusing"


@pytest.mark.parametrize("writer", [w for w in WRITERS if w.shape == "folder"], ids=_ids)
def test_a_folder_writer_refuses_a_marker_that_lists_names_outside_it(writer, tmp_path, invoke):
    """A marker (forged, or damaged) whose names leave the folder is no marker of fxval's."""
    from fxval.outdir import MARKER

    _user_things(tmp_path, writer)
    target = Path(writer.target.replace("{tmp}", str(tmp_path)))
    target.mkdir(parents=True)
    kind = "compare" if writer.command == "compare" else "report"
    (target / "x").mkdir()
    (target / "x" / "f.txt").write_text("mine\n")
    for names in (["../mine/notes.txt", "x/f.txt"], ["/etc/passwd", "x/f.txt"], ["x/../x/f.txt"]):
        (target / MARKER).write_text(json.dumps({"fxval_output": 1, "kind": kind, "files": names}))
        before = _snapshot(tmp_path)
        proc = invoke(writer)
        _assert_refused(writer, proc)
        assert _snapshot(tmp_path) == before


def test_a_marked_report_with_a_link_below_it_is_refused(tmp_path, invoke):
    """fxval never writes a link, so a link anywhere in a folder (listed in its marker or not) is refused."""
    from fxval.outdir import MARKER

    writer = next(w for w in WRITERS if (w.command, w.option) == ("run", "--out"))
    mine = _user_things(tmp_path, writer)
    out = tmp_path / "out"
    (out / "cases").mkdir(parents=True)
    (out / "cases" / "view.js").symlink_to(mine / "notes.txt")
    (out / MARKER).write_text(json.dumps({"fxval_output": 1, "kind": "report", "files": ["cases/view.js"]}))
    before = _snapshot(tmp_path)
    proc = invoke(writer)
    _assert_refused(writer, proc)
    assert "links or special files" in proc.stderr
    assert _snapshot(tmp_path) == before


# --------------------------------------------------------------------------
# The examples of each writer, as a user meets them (the CLI in a subprocess)
# --------------------------------------------------------------------------

TINY = ["--effects", "shading", "--res", "64x36", "--quiet"]


def _fxval(tmp_path: Path, *args, cwd: Path | None = None, cache: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(cache or tmp_path / "env-cache"), "HOME": str(tmp_path / "home")}
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd or tmp_path,
                          timeout=300)


def _one_error(proc: subprocess.CompletedProcess, *names: str) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("fxval: error: ") and "Traceback" not in proc.stderr, proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def test_the_preview_is_never_the_scene_file_and_replaces_only_its_own(tmp_path):
    (tmp_path / "home").mkdir()
    scene = tmp_path / "s.toml"
    scene.write_text('name = "mine"\n')
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "scene", scene, "--preview", scene), "--preview", "is an input")
    assert _snapshot(tmp_path) == before
    # A PNG of the user's own (a real image, without fxval's mark) is not replaced either.
    write_png(tmp_path / "scene-preview.png", np.zeros((8, 8, 3)))
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "scene", "calibration", "--res", "64x36"), "--preview", "scene-preview.png")
    assert _snapshot(tmp_path) == before
    (tmp_path / "scene-preview.png").unlink()
    for _ in range(2):  # the second replaces the preview the first wrote
        proc = _fxval(tmp_path, "scene", "calibration", "--res", "64x36")
        assert proc.returncode == 0, proc.stderr
    from fxval.outdir import png_written_by_fxval

    assert png_written_by_fxval(tmp_path / "scene-preview.png", "scene-preview")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "env-cache") == ["home", "s.toml", "scene-preview.png"]


def test_compare_never_writes_into_the_current_folder(tmp_path):
    (tmp_path / "home").mkdir()
    for name in ("reference.png", "test.png"):
        write_png(tmp_path / name, np.linspace(0, 1, 16 * 16 * 3).reshape(16, 16, 3))
    (tmp_path / "metrics.json").write_text("{}\n")
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "compare", "reference.png", "test.png", "--out", "."), "--out", "current folder")
    assert _snapshot(tmp_path) == before


def test_junit_through_a_link_to_the_reports_parent_is_inside_the_report(tmp_path):
    (tmp_path / "home").mkdir()
    (tmp_path / "lnk").symlink_to(tmp_path)
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "run", *TINY, "--out", "o", "--junit-xml", "lnk/o/j.xml"), "--junit-xml", "inside")
    assert _snapshot(tmp_path) == before and not (tmp_path / "o").exists()


def test_junit_replaces_only_a_file_fxval_wrote(tmp_path):
    from fxval.junit import check_target, junit_xml
    from fxval.results import RunResult

    ours, theirs = tmp_path / "ours.xml", tmp_path / "theirs.xml"
    ours.write_bytes(junit_xml(RunResult(environment={}, cases=[])))
    theirs.write_text('<?xml version="1.0"?>\n<testsuites name="pytest tests"><testsuite name="pytest" '
                      'tests="0"/></testsuites>\n')
    assert check_target(ours) == ours
    with pytest.raises(InputError, match="not a JUnit file fxval wrote"):
        check_target(theirs)


def _file_under_a_file(tmp_path: Path) -> Path:
    blocker = tmp_path / "afile"
    blocker.write_text("a file where a folder would be\n")
    return blocker


UNWRITABLE = {
    "approve --metrics --baselines FILE": lambda d: ["approve", "--metrics", "shading", "blinn_phong", "--res", "64x36",
                                                   "--quiet", "--baselines", d / "afile"],
    "approve --metrics --baselines FILE/sub": lambda d: ["approve", "--metrics", "shading", "blinn_phong", "--res",
                                                       "64x36", "--quiet", "--baselines", d / "afile" / "sub"],
    "approve --baselines FILE/sub": lambda d: ["approve", "shading", "blinn_phong", "--res", "64x36",
                                             "--baselines", d / "afile" / "sub"],
    "run --junit-xml FILE/j.xml": lambda d: ["run", *TINY, "--out", d / "o", "--junit-xml", d / "afile" / "j.xml"],
    "run --out FILE/o": lambda d: ["run", *TINY, "--out", d / "afile" / "o"],
    "scene --preview FILE/p.png": lambda d: ["scene", "calibration", "--res", "64x36", "--preview",
                                             d / "afile" / "p.png"],
    "compare --out FILE/o": lambda d: ["compare", d / "x.png", d / "x.png", "--out", d / "afile" / "o"],
}


@pytest.mark.parametrize("what", list(UNWRITABLE))
def test_an_unwritable_place_is_refused_before_anything_renders(what, tmp_path):
    """A path under a file can never be written (for root too): refused before rendering, not after."""
    (tmp_path / "home").mkdir()
    _file_under_a_file(tmp_path)
    write_png(tmp_path / "x.png", np.linspace(0, 1, 16 * 16 * 3).reshape(16, 16, 3))
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, *UNWRITABLE[what](tmp_path)), "afile")
    assert _snapshot(tmp_path) == before
    assert not list((tmp_path / "env-cache").rglob("*.npz")), "rendered before refusing"


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder nobody can write in, root included: the immutable attribute (``chattr +i``) where this
    process may set it, else (not root) no write permission; skipped where neither makes one."""
    folder = tmp_path / "locked"
    folder.mkdir()
    immutable = False
    if os.geteuid() == 0:
        made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
        immutable = made.returncode == 0
    else:
        folder.chmod(0o555)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("no read-only folder can be made here (root without chattr): a path under a file is "
                        "tested instead")
        yield folder
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        folder.chmod(0o755)


@pytest.mark.parametrize("what", ["--junit-xml", "--preview", "approve --metrics", "approve"])
def test_a_read_only_folder_is_refused_before_anything_renders(what, tmp_path, read_only_folder):
    (tmp_path / "home").mkdir()
    locked = read_only_folder
    argv = {"--junit-xml": ["run", *TINY, "--out", tmp_path / "o", "--junit-xml", locked / "j.xml"],
            "--preview": ["scene", "calibration", "--res", "64x36", "--preview", locked / "p.png"],
            "approve --metrics": ["approve", "--metrics", "shading", "blinn_phong", "--res", "64x36", "--quiet",
                                  "--baselines", locked],
            "approve": ["approve", "shading", "blinn_phong", "--res", "64x36", "--baselines", locked]}[what]
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, *argv), "locked", "not writable")
    assert _snapshot(tmp_path) == before
    assert not list((tmp_path / "env-cache").rglob("*.npz")), "rendered before refusing"


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("writers-cache")


@pytest.mark.parametrize("old", ["not json", "status [1]", "cases {}", "a folder", "environment [1]", "bounds 5"])
def test_a_broken_compare_to_is_one_warning_and_the_report_is_written(old, tmp_path, shared_cache):
    (tmp_path / "home").mkdir()
    path = tmp_path / "old.json"
    if old == "not json":
        path.write_text("{")
    elif old == "status [1]":
        path.write_text(json.dumps({"schema_version": 2, "cases": [{"status": [1]}]}))
    elif old == "cases {}":
        path.write_text(json.dumps({"schema_version": 2, "cases": {}}))
    elif old == "a folder":
        path = tmp_path / "old-report"
        path.mkdir()
    else:  # a whole results.json of this very run, with one part of the wrong type
        first = _fxval(tmp_path, "run", *TINY, "--out", tmp_path / "first", cache=shared_cache)
        assert first.returncode == 0, first.stderr
        doc = json.loads((tmp_path / "first" / "results.json").read_text())
        if old == "environment [1]":
            doc["environment"] = [1]
        else:
            for case in doc["cases"]:
                case["bounds"] = 5
        path.write_text(json.dumps(doc))
    proc = _fxval(tmp_path, "run", *TINY, "--out", tmp_path / "new", "--compare-to", path, cache=shared_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: warning: --compare-to") and str(path) in lines[0], \
        proc.stderr
    page = (tmp_path / "new" / "index.html").read_text()
    assert page.count("not compared, it cannot be read") == 1
    assert (tmp_path / "new" / "results.json").is_file()


def test_a_report_file_the_user_edited_is_not_replaced(tmp_path, shared_cache):
    """The marker records each file's SHA-256: a listed file the user changed (notes added to index.html)
    is no longer fxval's to replace; an untouched report is."""
    (tmp_path / "home").mkdir()
    out = tmp_path / "report"
    for _ in range(2):
        proc = _fxval(tmp_path, "run", *TINY, "--out", out, cache=shared_cache)
        assert proc.returncode == 0, proc.stderr
    with open(out / "index.html", "a") as f:
        f.write("<!-- my notes on this run -->\n")
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "run", *TINY, "--out", out, cache=shared_cache), "--out", "index.html", "changed")
    assert _snapshot(tmp_path) == before


def test_the_preview_is_never_a_file_the_scene_reads(tmp_path):
    """Even a preview fxval wrote is not replaced while the scene uses it (here as its texture)."""
    (tmp_path / "home").mkdir()
    first = _fxval(tmp_path, "scene", "calibration", "--res", "64x36", "--preview", "tex.png")
    assert first.returncode == 0, first.stderr
    (tmp_path / "s.toml").write_text(SCENE_WITH_TEXTURE)
    before = _snapshot(tmp_path)
    _one_error(_fxval(tmp_path, "scene", "s.toml", "--res", "64x36", "--preview", "tex.png"), "--preview",
               "is an input")
    assert _snapshot(tmp_path) == before


SCENE_WITH_TEXTURE = scene_toml("textured", materials='[materials.red]\nalbedo_texture = "tex.png"\n')
