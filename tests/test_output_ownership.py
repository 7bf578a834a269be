"""What fxval counts as its own in a folder it replaces, and which staging folders it cleans up.

The folders here are made by :class:`fxval.outdir.OutputFolder` itself (stage, write, land), so the
checks run against the real marker and layout without rendering anything.
"""

from __future__ import annotations

import hashlib
import json
import re
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.errors import InputError
from fxval.cache import RenderCache
from fxval.outdir import (MARKER, OutputFolder, check_baselines_folder, check_replaceable, register_stage,
                          remove_stale_stages)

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


def _lookalike_stage(parent: Path, target_name: str, pid: int = 999999) -> Path:
    """A user's folder named and marked like a staging folder of a dead process."""
    digest = hashlib.sha256(target_name.encode()).hexdigest()[:10]
    stage = parent / f".fxval-stage-{digest}-{pid}-mine"
    stage.mkdir()
    (stage / "thesis.txt").write_text("work\n")
    (stage / MARKER).write_text(json.dumps({"fxval_output": 1, "kind": "report", "files": []}))
    return stage


def test_a_folder_that_merely_looks_like_a_stale_stage_is_left_alone(tmp_path):
    stage = _lookalike_stage(tmp_path, "out")
    assert remove_stale_stages(tmp_path / "out") == []
    _report(tmp_path / "out", {"index.html": "<p>"})
    assert (stage / "thesis.txt").read_text() == "work\n"
    # A token copied from a real stage's marker proves nothing without fxval's record of that folder.
    doc = json.loads((tmp_path / "out" / MARKER).read_text())
    (stage / MARKER).write_text(json.dumps({**doc, "files": [], "sha256": {}}))
    assert remove_stale_stages(tmp_path / "out") == []
    assert (stage / "thesis.txt").read_text() == "work\n"


def test_a_recorded_stage_of_a_dead_process_is_removed_and_one_of_a_live_process_is_not(tmp_path):
    stage = _lookalike_stage(tmp_path, "out")
    record = register_stage(stage, "tok")
    doc = json.loads((stage / MARKER).read_text())
    (stage / MARKER).write_text(json.dumps({**doc, "stage_token": "tok"}))
    assert remove_stale_stages(tmp_path / "out") == []  # recorded by this very process, which is alive
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    record.write_text(json.dumps({**json.loads(record.read_text()), "pid": int(dead.stdout)}))
    assert remove_stale_stages(tmp_path / "out") == [stage]
    assert not stage.exists() and not record.exists()


def _cli(tmp_path: Path, *args, cmd=None) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path / "home")}
    return subprocess.run([*(cmd or FXVAL), *map(str, args)], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300)


def _one_line_exit_2(proc: subprocess.CompletedProcess, *names: str) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("fxval: error: ") and "Traceback" not in proc.stderr, proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


def test_baselines_are_never_written_into_an_output_folder_or_the_cache(tmp_path):
    report = _report(tmp_path / "out1", {"index.html": "<p>"})
    cache = tmp_path / "cache"
    cache.mkdir()
    for folder in [report, report / "bl", report / "deeper" / "bl", cache, cache / "bl"]:
        with pytest.raises(InputError, match="keep baselines in a folder of their own"):
            check_baselines_folder(folder, option="--baselines", cache_root=cache)
    with pytest.raises(InputError, match="--fxval-report"):
        check_baselines_folder(tmp_path / "rep2" / "bl", option="--fxval-baselines",
                               output_folders=[("--fxval-report", tmp_path / "rep2")])
    check_baselines_folder(tmp_path / "baselines", option="--baselines", cache_root=cache)


@pytest.mark.parametrize("args", [("--metrics", "shading", "--res", "64x36", "--quiet"),
                                  ("shading", "blinn_phong", "--res", "64x36")])
@pytest.mark.parametrize("where", ["out1", "out1/bl", "cache"])
def test_approve_refuses_a_report_folder_or_the_cache_as_baselines(tmp_path, args, where):
    report = _report(tmp_path / "out1", {"index.html": "<p>"})
    (tmp_path / "cache").mkdir()
    before = _tree(tmp_path)
    proc = _cli(tmp_path, "approve", *args, "--baselines", tmp_path / where)
    _one_line_exit_2(proc, "--baselines", str(tmp_path / where))
    assert _tree(tmp_path) == before
    check_replaceable(report)


def test_pytest_refuses_baselines_inside_the_report_folder_before_any_test(tmp_path):
    (tmp_path / "test_x.py").write_text("def test_a(fxval_case):\n"
                                        "    fxval_case('shading', 'blinn_phong', resolution=(64, 36))\n")
    proc = _cli(tmp_path, "-q", "-p", "no:cacheprovider", "test_x.py", "--fxval-approve",
                "--fxval-baselines=rep2/bl", "--fxval-report=rep2", cmd=[sys.executable, "-m", "pytest"])
    assert proc.returncode == 4, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "--fxval-baselines" in proc.stderr and "--fxval-report" in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout and "passed" not in proc.stdout
    assert not (tmp_path / "rep2").exists()


@pytest.mark.parametrize("existing", [True, False])
def test_a_cache_inside_the_output_folder_is_refused_with_nothing_created(tmp_path, existing):
    if existing:
        _report(tmp_path / "r3", {"index.html": "<p>"})
    before = _tree(tmp_path)
    proc = _cli(tmp_path, "run", "--effects", "shading", "--res", "64x36", "--quiet", "--out", "r3",
                "--cache", "r3/cache")
    _one_line_exit_2(proc, "--out")
    assert _tree(tmp_path) == before


def test_a_cache_inside_an_output_folder_of_fxval_is_refused(tmp_path):
    report = _report(tmp_path / "out1", {"index.html": "<p>"})
    with pytest.raises(InputError, match="output folder of fxval"):
        RenderCache(report / "sub" / "cache")
    assert not (report / "sub").exists()
    check_replaceable(report)
