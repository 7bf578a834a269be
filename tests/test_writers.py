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
from fxval.imageio import write_png
from fxval.outdir import READS_ONLY, WRITERS, Writer
from fxval.pytest_plugin import OPTIONS as PYTEST_OPTIONS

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
        pytest.skip("a cache of a structure that is not fxval's is the render cache's rule (fxval.store)")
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
