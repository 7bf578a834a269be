"""``fxval run --jobs N`` (fxval.pool): references and metrics on worker processes, realtime frames here.

Nothing a pooled run computes may differ from the in-process run (issue 16): the references are the same
passes added up in the same order, the metrics the same function on the same arrays, so results.json's
metrics, noise floors and figures are identical, not merely close.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fxval.errors import InputError
from fxval.farm import open_engine

FXVAL = [sys.executable, "-m", "fxval.cli"]
# Every kind of case: an effect with figures that render more references (dof), one with a mask (ssao),
# one whose references feed more than one case per scene (bloom), and the failure-case scenes of each.
EFFECTS = "dof,ssao,bloom"
RES = "96x54"


def _run(tmp_path: Path, name: str, *options: str, cache: Path | None = None) -> dict:
    out = tmp_path / name
    env = {**os.environ, "FXVAL_CACHE_DIR": str(cache or tmp_path / f"{name}-cache")}
    proc = subprocess.run([*FXVAL, "run", "--effects", EFFECTS, "--res", RES, "--out", str(out), *options],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def _measured(doc: dict) -> dict:
    return {(c["effect"], c["variant"], c["scene"], c["mode"]): (c["metrics"], c["noise_floor"], c["figures"],
                                                                 c["status"])
            for c in doc["cases"]}


def test_a_pooled_cold_run_measures_exactly_what_the_in_process_run_measures(tmp_path):
    alone = _run(tmp_path, "alone")
    pooled = _run(tmp_path, "pooled", "--jobs", "2")
    assert alone["environment"]["jobs"] == 1 and pooled["environment"]["jobs"] == 2
    assert len(alone["cases"]) >= 30
    assert not any(c["timings"]["reference_cached"] for c in pooled["cases"][:1])  # its cache was cold
    assert _measured(pooled) == _measured(alone)
    assert [c["images"] for c in pooled["cases"]] == [c["images"] for c in alone["cases"]]  # the same files
    # A warm run on the pooled run's cache computes nothing: the workers' renders and metrics were stored.
    warm = _run(tmp_path, "warm", "--jobs", "2", cache=tmp_path / "pooled-cache")
    assert all(c["timings"]["reference_cached"] and c["timings"]["realtime_cached"] for c in warm["cases"])
    assert _measured(warm) == _measured(alone)


@pytest.mark.parametrize("options, message", [
    ({"jobs": 0}, "--jobs 0: expected a positive number of processes"),
    ({"jobs": "two"}, "--jobs 'two': expected a positive number of processes"),
    ({"jobs": True}, "--jobs True: expected a positive number of processes"),
    ({"workers": 2, "jobs": 2}, "--workers 2 and --jobs 2: give one of them"),
    ({"cluster": "tcp://127.0.0.1:1", "jobs": 3}, "--cluster tcp://127.0.0.1:1 and --jobs 3: give one of them"),
])
def test_bad_job_counts_are_bad_input(options, message):
    with pytest.raises(InputError, match=message):
        open_engine(**options)


def test_one_job_is_the_in_process_path_and_starts_no_worker():
    from fxval.references import InProcess

    assert isinstance(open_engine(jobs=1), InProcess) and isinstance(open_engine(), InProcess)


@pytest.mark.parametrize("table, expected", [
    ("jobs = 2", 2),
    ("jobs = 0", "'jobs' must be a positive integer, got 0"),
    ('jobs = "2"', "'jobs' must be a positive integer, got '2'"),
    ("workers = 2\njobs = 2", "'workers' and 'jobs' both given"),
])
def test_jobs_in_tool_fxval(tmp_path, table, expected):
    from fxval.config import load_project

    (tmp_path / "pyproject.toml").write_text(f"[tool.fxval]\n{table}\n")
    if isinstance(expected, str):
        with pytest.raises(InputError, match=expected):
            load_project(tmp_path)
    else:
        assert load_project(tmp_path).jobs == expected


def test_a_bad_job_count_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run([*FXVAL, "run", "--effects", "ssao", "--res", RES, "--jobs", "0", "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path,
                          env={**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["fxval: error: --jobs 0: expected a positive number of processes"]
    assert not (tmp_path / "out").exists()
    assert not list((tmp_path / "cache").rglob("*.npz"))  # nothing rendered


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


def test_ctrl_c_stops_the_workers_and_leaves_no_output(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([*FXVAL, "run", "--effects", "dof", "--res", "320x180", "--quiet", "--jobs", "2",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=tmp_path, start_new_session=True)  # its own process group, as in a terminal
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (len(_children(proc.pid)) >= 2 and
                                               any(p.name.startswith(".") for p in tmp_path.iterdir())):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    workers = _children(proc.pid)
    assert len(workers) >= 2, "the workers never started"
    time.sleep(1.0)  # the workers are rendering
    t = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group, workers too
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert time.monotonic() - t < 30  # the workers are stopped, not waited for
    assert err.strip().splitlines()[-1] == "fxval: interrupted"
    assert "Traceback" not in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    deadline = time.monotonic() + 10  # gone with the run (multiprocessing's resource tracker a moment later)
    while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.1)
    assert not [pid for pid in workers if _alive(pid)]


def _alive(pid: int) -> bool:
    try:
        return "\nState:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
