"""Nothing of a run is left running after it is killed, and a signal ends a run within seconds.

Each test runs the real CLI in a subprocess, in a session of its own (as a CI job or a terminal would), and
finds the run's processes through /proc by their session id.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w

FXVAL = [sys.executable, "-m", "fxval.cli"]


def _session(sid: int) -> dict[int, str]:
    """pid -> command line of every live (not zombie) process in session ``sid``."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                found[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError, ValueError):
            pass
    return found


def _wait_until(condition, timeout: float, proc: subprocess.Popen | None = None) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc is not None and proc.poll() is not None:
            return False
        time.sleep(0.05)
    return condition()


def _kill_session(sid: int) -> None:
    """What a test started and left behind (a failing test's processes), so that the next test has the cores."""
    for pid in _session(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.parametrize("engine", [["--jobs", "2"], ["--workers", "2"]], ids=["jobs", "dask-workers"])
def test_a_sigkilled_run_leaves_no_process_behind(tmp_path, engine):
    """SIGKILL of the run only (as a CI timeout or the OOM killer does it): its pool workers (or Dask's
    nannies and workers) and multiprocessing's resource tracker go with it, within 5 s."""
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}  # cold: the workers have references to render
    proc = subprocess.Popen([*FXVAL, "run", "--effects", "shading", "--res", "64x36", "--quiet", *engine,
                             "--out", str(tmp_path / "out")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env, cwd=tmp_path, start_new_session=True)
    try:
        def workers() -> list[int]:
            return [pid for pid, cmd in _session(proc.pid).items() if "spawn_main" in cmd]

        assert _wait_until(lambda: len(workers()) >= 2, 120, proc), proc.communicate()[1][-2000:]
        before = _session(proc.pid)
        assert any("resource_tracker" in cmd for cmd in before.values()), before
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        _wait_until(lambda: not _session(proc.pid), 5)
        assert _session(proc.pid) == {}, f"left running 5 s after the run was killed: {_session(proc.pid)}"
    finally:
        proc.kill()
        _kill_session(proc.pid)


def _heavy_scene(folder: Path) -> Path:
    """A 327,680-triangle scanned-looking mesh (binary PLY) under two spotlights: one reference pass at
    1280x720 is one Dr.Jit kernel of many seconds on this kind of machine."""
    from fxval.scenegen import scan_mesh, scan_scene

    scene = scan_scene(folder)
    scan_mesh(7, subdivisions=7, radius=0.5).export(folder / "scan.ply")
    scene["meshes"][1]["file"] = "scan.ply"
    path = folder / "heavy.toml"
    path.write_text(tomli_w.dumps(scene))
    return path


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_a_run_within_seconds_even_inside_a_long_render(tmp_path, signum, status):
    """The signal arrives while the main thread is inside a long call into C (the Dr.Jit kernel of the first
    reference, which starts once the staging folder exists): the run ends within a few seconds, with the
    signal's status, "fxval: interrupted" and no staging folder, instead of when the kernel returns."""
    scene = _heavy_scene(tmp_path)
    out = tmp_path / "out"
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([*FXVAL, "run", "--effects", "shading", "--res", "1280x720", "--quiet", "--scene",
                             str(scene), "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=tmp_path, start_new_session=True)
    try:
        def staged() -> bool:
            return any(p.name.startswith(".fxval-stage-") for p in tmp_path.iterdir())

        assert _wait_until(staged, 180, proc), proc.communicate()[1][-2000:]
        time.sleep(5.0)  # the scene is in Mitsuba and its first kernel runs
        assert proc.poll() is None, "the run ended before the signal: the render was not long enough"
        sent = time.monotonic()
        os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
        assert proc.returncode == status, err[-2000:]
        assert took < 5.0, f"the run took {took:.1f} s to end after the signal"
        assert err.strip().splitlines()[-1] == "fxval: interrupted"
        assert "Traceback" not in err
        assert not out.exists()
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    finally:
        proc.kill()
        _kill_session(proc.pid)


def test_waiting_for_gl_work_leaves_the_other_threads_running():
    """Waiting for a long draw (a software rasterizer does a frame's drawing there) lets the signal watch's
    thread run: moderngl's own ``finish()`` keeps Python's global lock for the whole wait."""
    import threading

    import numpy as np

    from fxval.gl import context, finish

    ctx = context()
    program = ctx.program(vertex_shader="#version 430\nin vec3 p;\nvoid main() { gl_Position = vec4(p, 1.0); }",
                          fragment_shader="#version 430\nout vec4 colour;\nvoid main() {\n  float s = 0.0;\n"
                                          "  for (int i = 0; i < 64; i++) s += sin(s + float(i));\n"
                                          "  colour = vec4(s);\n}")
    triangles = np.random.default_rng(0).uniform(-1.0, 1.0, size=(1500 * 3, 3)).astype("f4")
    vertices = ctx.buffer(triangles.tobytes())
    array = ctx.vertex_array(program, [(vertices, "3f", "p")])
    target = ctx.simple_framebuffer((320, 180))
    gaps: list[float] = []
    done = threading.Event()

    def tick() -> None:
        last = time.monotonic()
        while not done.is_set():
            time.sleep(0.01)
            now = time.monotonic()
            gaps.append(now - last)
            last = now

    try:
        target.use()
        array.render()  # queued: the rasterizer's threads draw it while finish waits
        ticker = threading.Thread(target=tick)
        ticker.start()
        started = time.monotonic()
        finish(ctx)
        took = time.monotonic() - started
        done.set()
        ticker.join()
        if took < 0.5:  # a GPU, not a software rasterizer
            pytest.skip(f"the draw took {took:.2f} s: too short to tell")
        assert max(gaps) < 0.25, f"another thread waited {max(gaps):.2f} s of the {took:.2f} s wait"
    finally:
        done.set()
        for resource in (array, vertices, program, target):
            resource.release()


def test_a_forced_exit_removes_the_staging_folder_and_any_temporary_file(tmp_path):
    """The signal watch's own clean-up, where the main thread never returns from C: a blocking ``read``
    that the kernel restarts after the signal (SA_RESTART), made through ctypes (no global lock held)."""
    code = """
import ctypes, os, signal, sys
from pathlib import Path
from fxval.files import atomic_target
from fxval.processes import SignalWatch, remove_on_forced_exit

staging = Path(sys.argv[1]) / ".fxval-stage-x"
staging.mkdir()
(staging / "results.json").write_text("{}")
remove_on_forced_exit(staging)
with SignalWatch(), atomic_target(Path(sys.argv[1]) / "entry.npz") as tmp:
    signal.siginterrupt(signal.SIGTERM, False)
    read_end, write_end = os.pipe()
    print("waiting", flush=True)
    ctypes.CDLL(None).read(read_end, ctypes.create_string_buffer(1), 1)  # never returns by itself
"""
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout.readline() == "waiting\n", proc.communicate()[1][-2000:]
        assert len(list(tmp_path.iterdir())) == 2, list(tmp_path.iterdir())  # the staging folder, the temporary file
        wchan = Path(f"/proc/{proc.pid}/wchan")  # what the main thread waits on in the kernel
        if not _wait_until(lambda: "pipe" in wchan.read_text(), 3):
            time.sleep(1.0)  # a kernel that does not say: long enough for the script to reach its read
        sent = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 143, err
        assert time.monotonic() - sent < 5.0
        assert err.strip().splitlines() == ["fxval: interrupted"]
        assert list(tmp_path.iterdir()) == []
    finally:
        proc.kill()
        _kill_session(proc.pid)
