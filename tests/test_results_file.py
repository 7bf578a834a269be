"""An earlier run's results.json is untrusted input (:mod:`fxval.resultsfile`): ``fxval diff`` and
``--compare-to`` read it through one reader, which refuses what is not a results.json of fxval with one
line naming the file and the JSON path of the bad value, reads regular files only and at most
:data:`fxval.resultsfile.RESULTS_SIZE_LIMIT` bytes, and never traces back, hangs or fills memory.

The files are written by hand, as a results.json of schema 5 with one case: nothing renders.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fxval.diff import diff_runs, load_run
from fxval.errors import InputError
from fxval.resultsfile import RESULTS_SIZE_LIMIT

FXVAL = [sys.executable, "-m", "fxval.cli"]

CASE = {"effect": "shading", "variant": "blinn_phong", "scene": "sphere", "mode": "end_to_end",
        "resolution": [64, 36], "quality": "draft", "params": {"gain": 1.0},
        "metrics": {"relmse": 0.001, "ssim": 0.99, "rmse": 0.01, "flip": 0.05, "psnr": 40.0},
        "noise_floor": {"relmse": 0.0001}, "figures": {"energy_ratio": 1.0},
        "thresholds": {"max_relmse": 0.01}, "bounds": [{"name": "max_relmse", "value": 0.01}],
        "status": "pass", "passed": True, "images": {"realtime_view": "cases/x/realtime.js"}}
GOOD = {"schema_version": 5, "command": "fxval run", "environment": {"gl_renderer": "llvmpipe", "jobs": 1},
        "stages_s": {"reference": 1.0}, "cases": [CASE]}


def _write(tmp_path: Path, doc, name: str = "results.json") -> Path:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def _with(edit) -> dict:
    doc = copy.deepcopy(GOOD)
    edit(doc)
    return doc


def _fxval(*args, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def _set(path: str, value):
    """An edit that sets the value at ``path`` ('cases.0.status') of a results.json."""
    *parents, last = path.split(".")

    def edit(doc):
        node = doc
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node[part]
        node[int(last) if isinstance(node, list) else last] = value
    return edit


@pytest.mark.parametrize("where, value, named", [
    ("cases.0.status", [1], "cases[0].status"),
    ("cases.0.status", {}, "cases[0].status"),
    ("cases.0.status", "", "cases[0].status"),
    ("environment", [1], "environment"),
    ("cases.0.bounds", 5, "cases[0].bounds"),
    ("cases.0.thresholds", [1], "cases[0].thresholds"),
    ("cases.0.bounds.0.value", "abc", "cases[0].bounds[0].value"),
    ("cases.0.bounds.0", "max_relmse", "cases[0].bounds[0]"),
    ("cases.0.thresholds.max_relmse", "abc", "cases[0].thresholds.max_relmse"),
    ("cases.0.metrics", [0.1], "cases[0].metrics"),
    ("cases.0.metrics.relmse", "0.1", "cases[0].metrics.relmse"),
    ("cases.0.metrics.relmse", True, "cases[0].metrics.relmse"),
    ("cases.0.noise_floor.relmse", {"a": 1}, "cases[0].noise_floor.relmse"),
    ("cases.0.figures", "x", "cases[0].figures"),
    ("cases.0.images", [1], "cases[0].images"),
    ("cases.0.images.realtime_view", 7, "cases[0].images.realtime_view"),
    ("cases.0.resolution", [64, True], "cases[0].resolution[1]"),
    ("cases.0.quality", None, "cases[0].quality"),
    ("cases.0.overrides", 3, "cases[0].overrides"),
    ("cases.0.passed", "yes", "cases[0].passed"),
    ("cases.0.effect", ["shading"], "cases[0].effect"),
    ("cases.0", 1, "cases[0]"),
    ("cases", {"0": CASE}, "cases"),
    ("schema_version", "5", "schema_version"),
    ("schema_version", 0, "schema_version"),
])
def test_a_bad_value_is_one_input_error_naming_its_json_path(tmp_path, where, value, named):
    path = _write(tmp_path, _with(_set(where, value)))
    with pytest.raises(InputError) as err:
        load_run(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {named}:") and "\n" not in message, message
    with pytest.raises(InputError):  # --compare-to reads OLD through the same reader
        diff_runs(path, _write(tmp_path, GOOD, "good.json"))


def test_a_good_file_of_each_schema_age_is_read(tmp_path):
    # Schema 1 and 2 had no status (it follows "passed"), 2 could hold NaN tokens, 3 no structured bounds.
    old = _with(lambda d: (d.update(schema_version=2), [d["cases"][0].pop(k) for k in ("status", "bounds")],
                           d["cases"][0]["metrics"].update(psnr=float("nan"))))
    text = json.dumps(old)
    assert "NaN" in text
    doc = load_run(_write(tmp_path, text))
    assert doc["cases"][0]["status"] == "pass" and doc["cases"][0]["params"] == {"gain": 1.0}
    assert load_run(_write(tmp_path, _with(_set("cases.0.passed", False)) | {"schema_version": 1},
                           "one.json"))["cases"][0]["status"] == "pass"  # a status given wins
    assert load_run(tmp_path / "one.json")["environment"] == GOOD["environment"]
    assert diff_runs(tmp_path / "results.json", tmp_path / "one.json").changed == []
    assert load_run(tmp_path)["schema_version"] == 2  # a folder: its results.json


def test_deep_nesting_is_refused(tmp_path):
    deep = _write(tmp_path, "[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested too deep"):
        load_run(deep)
    inside = _write(tmp_path, _with(_set("environment.x", json.loads("[" * 500 + "]" * 500))), "inside.json")
    with pytest.raises(InputError, match="nested more than"):
        load_run(inside)


def test_a_file_over_the_size_bound_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "results.json"
    with open(big, "wb") as f:  # sparse: costs no disk
        f.truncate(RESULTS_SIZE_LIMIT + 1)
    with pytest.raises(InputError, match=f"more than the {RESULTS_SIZE_LIMIT}"):
        load_run(big)


def _one_line_exit_2(proc: subprocess.CompletedProcess, names: str) -> str:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and proc.stdout == "" and len(lines) == 1, proc.stderr
    assert lines[0].startswith("fxval: error: ") and names in lines[0], lines[0]
    return lines[0]


def test_diff_of_a_device_a_fifo_or_a_folder_without_one_is_one_line_at_once(tmp_path):
    good = _write(tmp_path, GOOD)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "report").mkdir()
    os.mkfifo(tmp_path / "report" / "results.json")
    for bad in ("/dev/zero", fifo, tmp_path / "report"):
        for args in ((bad, good), (good, bad)):
            line = _one_line_exit_2(_fxval("diff", *args, cwd=tmp_path, timeout=30), str(bad))
            assert "not a regular file" in line
    _one_line_exit_2(_fxval("diff", tmp_path / "empty", good, cwd=tmp_path), "no such file")


def test_diff_of_a_hostile_file_is_one_line_and_exit_2(tmp_path):
    good = _write(tmp_path, GOOD)
    for name, doc in (("status.json", _with(_set("cases.0.status", [1]))),
                      ("deep.json", "[" * 100_000 + "]" * 100_000),
                      ("bound.json", _with(_set("cases.0.bounds.0.value", "abc")))):
        bad = _write(tmp_path, doc, name)
        _one_line_exit_2(_fxval("diff", good, bad, cwd=tmp_path), str(bad))


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
                    max_leaves=8)


def _paths(doc, prefix=()):
    yield prefix
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        yield from _paths(value, (*prefix, key))


PATHS = list(_paths(GOOD))[1:]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.sampled_from(PATHS), value=JSON, drop=st.booleans())
def test_any_value_anywhere_is_read_or_refused_in_one_line(tmp_path, where, value, drop):
    """Every field of a good file replaced by any JSON value (or removed): the file is read and diffs, or
    it is one InputError naming the file; never another exception."""
    doc = copy.deepcopy(GOOD)
    node = doc
    for key in where[:-1]:
        node = node[key]
    if drop:
        del node[where[-1]]
    else:
        node[where[-1]] = value
    path = _write(tmp_path, json.dumps(doc))
    try:
        load_run(path)
    except InputError as err:
        assert str(err).startswith(f"{path}: ") and "\n" not in str(err)
        return
    diff_runs(path, _write(tmp_path, GOOD, "good.json")).changed
    diff_runs(_write(tmp_path, GOOD, "good.json"), path).changed
