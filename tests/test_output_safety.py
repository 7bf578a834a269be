"""fxval replaces only folders it made itself, lands them atomically, and cleans up after signals.

Every case runs the real CLI (or pytest with the plugin) in a subprocess against real renders, and
snapshots the folder tree before and after: a refused output folder leaves every file as it was.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fxval.outdir import MARKER

FXVAL = [sys.executable, "-m", "fxval.cli"]
TINY = ["--effects", "shading", "--res", "64x36", "--quiet"]


def _env(tmp_path: Path, **extra) -> dict:
    return {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path / "home"), **extra}


def _run(tmp_path: Path, *args, cwd: Path | None = None, env: dict | None = None, cmd=None,
         timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*(cmd or FXVAL), *map(str, args)], capture_output=True, text=True,
                          env=env or _env(tmp_path), cwd=cwd or tmp_path, timeout=timeout)


def _snapshot(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` with its type, size and modification time (the cache excluded)."""
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if rel == "cache" or rel.startswith("cache/"):
            continue
        st = path.lstat()
        out[rel] = (stat.S_IFMT(st.st_mode), st.st_size, st.st_mtime_ns,
                    os.readlink(path) if path.is_symlink() else None)
    return out


def _assert_refused(proc: subprocess.CompletedProcess, *names: str) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


def _project(tmp_path: Path) -> Path:
    """A user's folder with work in it, as ``--out`` must never delete."""
    proj = tmp_path / "project"
    (proj / "src").mkdir(parents=True)
    (proj / "src" / "main.py").write_text("print('precious')\n")
    (proj / "notes.txt").write_text("do not delete\n")
    (tmp_path / "home").mkdir()
    return proj


@pytest.mark.parametrize("case", ["foreign_folder", "current_folder", "parent_folder", "home_folder", "file",
                                  "link_to_folder", "link_to_file", "report_with_user_file"])
def test_refuses_folders_it_did_not_make(tmp_path, case):
    proj = _project(tmp_path)
    cwd = proj
    if case == "foreign_folder":
        out = proj
        cwd = tmp_path
    elif case == "current_folder":
        out = Path(".")
    elif case == "parent_folder":
        out = Path("..")
        cwd = proj / "src"
    elif case == "home_folder":
        out = tmp_path / "home"
        (out / ".bashrc").write_text("# mine\n")
    elif case == "file":
        out = proj / "notes.txt"
    elif case == "link_to_folder":
        out = tmp_path / "link"
        out.symlink_to(proj)
    elif case == "link_to_file":
        out = tmp_path / "link"
        out.symlink_to(proj / "notes.txt")
    else:  # an fxval report into which the user saved a file of their own
        out = tmp_path / "report"
        first = _run(tmp_path, "run", *TINY, "--out", out)
        assert first.returncode in (0, 1), first.stderr
        (out / "cases" / "my-notes.md").write_text("observations\n")
    before = _snapshot(tmp_path)
    renders = set((tmp_path / "cache").rglob("*.npz"))
    proc = _run(tmp_path, "run", *TINY, "--out", out, cwd=cwd)
    _assert_refused(proc, "--out")
    assert _snapshot(tmp_path) == before, "a refused --out changed files"
    assert set((tmp_path / "cache").rglob("*.npz")) == renders, "rendered before refusing the output folder"


def test_replaces_its_own_report_and_an_empty_folder(tmp_path):
    (tmp_path / "home").mkdir()
    out = tmp_path / "reports" / "latest"
    out.mkdir(parents=True)  # empty: may be used
    sibling = tmp_path / "reports" / "keep-me.txt"
    sibling.write_text("another report's notes\n")
    for _ in range(2):  # the second run replaces the first's report
        proc = _run(tmp_path, "run", *TINY, "--out", out)
        assert proc.returncode in (0, 1), proc.stderr
    marker = json.loads((out / MARKER).read_text())
    present = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {MARKER}
    assert present == set(marker["files"])
    assert sibling.read_text() == "another report's notes\n"
    assert sorted(p.name for p in (tmp_path / "reports").iterdir()) == ["keep-me.txt", "latest"]


def test_a_folder_without_the_marker_is_refused_however_it_looks(tmp_path):
    """Fail closed: a report without the marker (as fxval 0.1 wrote it) cannot be told from a user's folder
    that looks like one at its top level, so it is refused, and the message says what to do."""
    (tmp_path / "home").mkdir()
    out = tmp_path / "old-report"
    assert _run(tmp_path, "run", *TINY, "--out", out).returncode in (0, 1)
    (out / MARKER).unlink()
    before = _snapshot(tmp_path)
    proc = _run(tmp_path, "run", *TINY, "--out", out)
    _assert_refused(proc, "--out", str(out), "no valid", "delete it yourself")
    assert _snapshot(tmp_path) == before


def test_two_runs_into_one_folder_at_once_both_finish_whole(tmp_path):
    (tmp_path / "home").mkdir()
    out = tmp_path / "shared"
    env = _env(tmp_path)
    procs = [subprocess.Popen([*FXVAL, "run", *TINY, "--out", str(out)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode in (0, 1), err
        assert "Traceback" not in err
    marker = json.loads((out / MARKER).read_text())
    for rel in marker["files"]:
        assert (out / rel).is_file(), rel
    json.loads((out / "results.json").read_text())
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging left


def _wait_for_staging(parent: Path, proc: subprocess.Popen, timeout: float = 120) -> Path:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = [p for p in parent.iterdir() if p.name.startswith(".fxval-stage-")]
        if found:
            return found[0]
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.05)
    raise AssertionError("no staging folder appeared")


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_remove_the_staging_folder(tmp_path, signum, status):
    (tmp_path / "home").mkdir()
    out = tmp_path / "out"
    # A cold cache and DoF's thin-lens references: seconds of rendering after the staging folder appears.
    proc = subprocess.Popen([*FXVAL, "run", "--effects", "dof", "--res", "320x180", "--quiet", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp_path),
                            cwd=tmp_path)
    _wait_for_staging(tmp_path, proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert err.strip().splitlines()[-1] == "fxval: interrupted"
    assert "Traceback" not in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_killed_runs_staging_folder_is_cleaned_by_the_next_run(tmp_path):
    (tmp_path / "home").mkdir()
    out = tmp_path / "out"
    proc = subprocess.Popen([*FXVAL, "run", "--effects", "dof", "--res", "320x180", "--quiet", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env(tmp_path), cwd=tmp_path)
    left = _wait_for_staging(tmp_path, proc)
    proc.kill()
    proc.wait(timeout=60)
    assert left.exists()
    # A user's hidden folder that merely looks alike is not fxval's and stays.
    lookalike = tmp_path / (left.name.rsplit("-", 2)[0] + "-1-mine")
    lookalike.mkdir()
    (lookalike / "data").write_text("mine\n")
    proc = _run(tmp_path, "run", *TINY, "--out", out)
    assert proc.returncode in (0, 1), proc.stderr
    assert not left.exists()
    assert (lookalike / "data").read_text() == "mine\n"
    assert (out / "index.html").is_file()


def test_files_follow_the_users_umask(tmp_path):
    (tmp_path / "home").mkdir()
    out = tmp_path / "out"
    cache = tmp_path / "cache"
    proc = subprocess.run(["sh", "-c", "umask 027 && exec \"$@\"", "sh", *FXVAL, "run", *TINY, "--exr",
                           "--out", str(out)], capture_output=True, text=True, env=_env(tmp_path), cwd=tmp_path,
                          timeout=300)
    assert proc.returncode in (0, 1), proc.stderr
    paths = [out, *out.rglob("*"), *cache.rglob("*")]
    assert len(paths) > 10
    for path in paths:
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode == (0o750 if path.is_dir() else 0o640), (path, oct(mode))


def test_the_run_command_is_shell_quoted(tmp_path):
    (tmp_path / "home").mkdir()
    scene_dir = tmp_path / "my scenes"
    scene_dir.mkdir()
    scene = scene_dir / "it's here.toml"
    scene.write_text((Path(__file__).parent / "example_project" / "studio.toml").read_text())
    out = tmp_path / "out"
    fxval = Path(sys.executable).with_name("fxval")  # the installed command: its argv is what gets quoted
    proc = _run(tmp_path, "run", "--scene", scene, *TINY, "--out", out, cmd=[str(fxval)])
    assert proc.returncode in (0, 1), proc.stderr
    doc = json.loads((out / "results.json").read_text())
    argv = shlex.split(doc["command"])
    assert argv[:4] == ["fxval", "run", "--scene", str(scene)]
    for case in doc["cases"]:
        assert shlex.split(case["command"])[shlex.split(case["command"]).index("--scene") + 1] == str(scene)


def test_pytest_report_folder_is_checked_before_any_test(tmp_path):
    proj = _project(tmp_path)
    (proj / "test_one.py").write_text("def test_nothing():\n    assert True\n")
    before = _snapshot(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--fxval-report", ".",
                           "test_one.py"], capture_output=True, text=True, env=_env(tmp_path), cwd=proj, timeout=120)
    assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout + proc.stderr
    assert "--fxval-report" in proc.stderr and "current folder" in proc.stderr
    assert _snapshot(tmp_path) == before


def test_approve_never_replaces_a_users_file(tmp_path):
    proj = _project(tmp_path)
    folder = proj / "baselines"
    folder.mkdir()
    stem = "shading-blinn_phong-calibration-64x36"
    (folder / f"{stem}.exr").write_bytes(b"my own picture")
    before = _snapshot(tmp_path)
    proc = _run(tmp_path, "approve", "shading", "blinn_phong", "--scene", "calibration", "--res", "64x36",
                "--baselines", folder, cwd=proj)
    _assert_refused(proc, "--baselines", f"{stem}.exr")
    assert _snapshot(tmp_path) == before


def test_ctrl_c_during_the_import_of_mitsuba_waits_for_it(tmp_path):
    """SIGINT arriving while Dr.Jit is half imported (here: as drjit.ast is looked up) is held until Mitsuba
    is whole, then raised. Before, the import was cut short, and the next one failed ("partially initialized
    module 'drjit'") or nanobind aborted the process: an interrupted run exited -6, not 130 (seen in
    test_signals_remove_the_staging_folder once warm runs stopped importing Mitsuba before the staging
    folder appeared)."""
    code = """
import os, signal, sys
from fxval import mitsuba_env

class Trip:
    def find_spec(self, name, path=None, target=None):
        if name == "drjit.ast":  # imported by drjit/__init__ after its extension registered its types
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, Trip())
try:
    mitsuba_env.mitsuba()
    print("not interrupted")
except KeyboardInterrupt:
    print("interrupted")
print("variant", mitsuba_env.mitsuba().variant())
"""
    from fxval.mitsuba_env import chosen

    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=_env(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:2] == ["interrupted", f"variant {chosen().variant}"], proc.stdout
