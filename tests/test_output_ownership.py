"""What fxval counts as its own in a folder it replaces, and which staging folders it cleans up.

The folders here are made by :class:`fxval.outdir.OutputFolder` itself (stage, write, land), so the
checks run against the real marker and layout without rendering anything.
"""

from __future__ import annotations

import json
import re
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.errors import InputError
from fxval.outdir import MARKER, OutputFolder, check_replaceable

FXVAL = [sys.executable, "-m", "fxval.cli"]


@pytest.fixture(autouse=True)
def _scratch_home(tmp_path, monkeypatch):
    """The per-user state of fxval (its record of staging folders) lives under a scratch home."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv("XDG_STATE_HOME", raising=False)
    monkeypatch.chdir(tmp_path)


def _report(path: Path, files: dict[str, str]) -> Path:
    """A report folder as fxval lands one, holding ``files`` (relative name -> text)."""
    out = OutputFolder(path)
    with out:
        for name, text in files.items():
            (out.staging / name).parent.mkdir(parents=True, exist_ok=True)
            (out.staging / name).write_text(text)
        out.land()
    return path


def _tree(root: Path) -> dict[str, str | None]:
    return {p.relative_to(root).as_posix(): (p.read_text() if p.is_file() else None) for p in sorted(root.rglob("*"))}


def test_a_marker_without_digests_does_not_make_the_files_it_names_fxvals(tmp_path):
    data = tmp_path / "mydata"
    (data / "sub").mkdir(parents=True)
    (data / "sub" / "thesis.txt").write_text("precious\n")
    (data / MARKER).write_text(json.dumps({"fxval_output": 1, "kind": "report", "files": ["sub/thesis.txt"]}))
    with pytest.raises(InputError, match=r"sub/thesis\.txt"):
        check_replaceable(data)
    # A digest for one file does not vouch for another that has none.
    _report(tmp_path / "r", {"a.txt": "a", "b.txt": "b"})
    doc = json.loads((tmp_path / "r" / MARKER).read_text())
    del doc["sha256"]["b.txt"]
    (tmp_path / "r" / MARKER).write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"b\.txt"):
        check_replaceable(tmp_path / "r")


def test_the_cli_refuses_a_forged_marker_and_keeps_the_users_file(tmp_path):
    data = tmp_path / "mydata"
    (data / "sub").mkdir(parents=True)
    (data / "sub" / "thesis.txt").write_text("precious\n")
    (data / MARKER).write_text(json.dumps({"fxval_output": 1, "kind": "report", "files": ["sub/thesis.txt"]}))
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path / "home")}
    proc = subprocess.run([*FXVAL, "run", "--effects", "shading", "--res", "64x36", "--quiet", "--out", str(data)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: --out") and "sub/thesis.txt" in lines[0]
    assert (data / "sub" / "thesis.txt").read_text() == "precious\n"


@pytest.mark.parametrize("folder", ["my_empty_dir", "sub/deeper", "nested/a/b"])
def test_a_folder_holding_no_listed_file_is_not_fxvals(tmp_path, folder):
    out = _report(tmp_path / "r2", {"index.html": "<p>", "sub/page.txt": "x"})
    check_replaceable(out)  # fxval's own report, untouched: replaceable
    (out / folder).mkdir(parents=True)
    before = _tree(tmp_path)
    with pytest.raises(InputError, match=re.escape(folder)):
        check_replaceable(out)
    assert _tree(tmp_path) == before
