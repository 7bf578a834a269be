"""``fxval diff OLD NEW`` and :func:`fxval.diff.diff_runs`: what moved between two real runs.

The two runs are real (the CLI in a subprocess, real Mitsuba and GL): a user's project (a copy of
tests/example_project) before and after a change of its variant (the light gain's default 1.0 -> 1.1,
as a pull request might make it). Added, removed and status cases are made from the real run's
results.json by editing it, as CI would see a run with one case more or less.
"""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.diff import case_key, diff_runs, load_run

EXAMPLE = Path(__file__).parent / "example_project"
FXVAL = [sys.executable, "-m", "fxval.cli"]
CASE = ["--effects", "shading", "--variants", "studio_phong", "--scene", "studio.toml", "--res", "160x90", "--quiet"]
KEY = "shading/studio_phong/studio/end_to_end/160x90/draft"


def _fxval(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    """(OLD, NEW) report folders: the example project's variant as it is, and with a 10% light gain."""
    root = tmp_path_factory.mktemp("diff")
    project = root / "project"
    shutil.copytree(EXAMPLE, project)
    assert _fxval("run", *CASE, "--out", root / "old", cwd=project).returncode == 0
    declaration = project / "fxval-variants.toml"
    text = declaration.read_text()
    assert "default = 1.0" in text
    declaration.write_text(text.replace("default = 1.0", "default = 1.1"))
    assert _fxval("run", *CASE, "--out", root / "new", cwd=project).returncode == 1  # fails its bounds
    return root / "old", root / "new"


def test_a_change_for_the_worse_and_back(runs, tmp_path):
    old, new = runs
    result = diff_runs(old, new)
    assert list(result.by_case) == [KEY]
    case = result.by_case[KEY]
    assert (case.change, case.old_status, case.new_status, case.worse, case.better) == ("kept", "pass", "fail", True, False)
    moves = {m.metric: m for m in case.moves if not m.metric.startswith("figures.")}
    assert set(moves) == {"relmse", "rmse", "flip", "ssim"}
    assert all(m.direction == "worse" for m in moves.values())
    # The per-pixel test's figures moved too; with no bound on them, a move says "changed", neither way.
    figures = {m.metric: m.direction for m in case.moves if m.metric.startswith("figures.")}
    assert set(figures) <= {"figures.pixel_test_statistic", "figures.pixel_test_p_value",
                            "figures.pixel_test_fail_fraction"} and set(figures.values()) <= {"changed"}, figures
    old_case, new_case = (json.loads((p / "results.json").read_text())["cases"][0] for p in runs)
    relmse = moves["relmse"]
    assert (relmse.old, relmse.new) == (old_case["metrics"]["relmse"], new_case["metrics"]["relmse"])
    assert relmse.noise_floor == max(old_case["noise_floor"]["relmse"], new_case["noise_floor"]["relmse"])
    assert result.old_root == old.resolve() and case.new_case["metrics"] == new_case["metrics"]
    proc = _fxval("diff", old, new, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert f"worse   {KEY}: pass -> fail" in proc.stdout
    assert "relmse" in proc.stdout and "1 worse, 0 better, 0 added, 0 removed, of 1 cases" in proc.stdout
    # Each run's three answers apart: the regression question is the one that changed.
    assert "\nold: no accuracy bound applies; 1 of 1 unchanged since approved; quality: " in proc.stdout
    assert "\nnew: no accuracy bound applies; 0 of 1 unchanged since approved (0 improved, 1 regressed); " in proc.stdout
    # The other way round everything got better: exit 0. A run against itself moved nothing.
    back = _fxval("diff", new / "results.json", old, cwd=tmp_path)
    assert back.returncode == 0 and f"better  {KEY}: fail -> pass" in back.stdout
    assert all(m.direction == "better" for m in diff_runs(new, old).by_case[KEY].moves
               if not m.metric.startswith("figures."))
    same = _fxval("diff", old, old / "results.json", cwd=tmp_path)
    assert same.returncode == 0 and "0 worse, 0 better, 0 added, 0 removed, of 1 cases" in same.stdout
    assert diff_runs(old, old).changed == []


def _edited(old: Path, tmp_path: Path, name: str, edit) -> Path:
    doc = json.loads((old / "results.json").read_text())
    edit(doc)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_move_within_its_tolerance_is_no_move(runs, tmp_path):
    """The tolerance is the one an approved baseline of OLD would allow (fxval.approved.tolerance)."""
    from fxval.approved import tolerance

    old = runs[0]
    case = load_run(old)["cases"][0]
    a, floor = case["metrics"]["relmse"], case["noise_floor"]["relmse"]
    tol = tolerance("relmse", a, floor)

    def nudged(by: float) -> Path:
        return _edited(old, tmp_path, f"by{by}", lambda d: d["cases"][0]["metrics"].update(relmse=a + by))

    assert diff_runs(old, nudged(0.9 * tol)).changed == []
    moved = diff_runs(old, nudged(1.1 * tol)).by_case[KEY]
    assert [(m.metric, m.direction) for m in moved.moves] == [("relmse", "worse")] and moved.worse
    assert moved.moves[0].tolerance == pytest.approx(tol)
    assert not diff_runs(nudged(1.1 * tol), old).by_case[KEY].worse  # back down: better
    lost = _edited(old, tmp_path, "lost", lambda d: d["cases"][0]["metrics"].update(relmse=None))
    assert [m.direction for m in diff_runs(old, lost).by_case[KEY].moves] == ["worse"]  # not measured: worse


def test_added_removed_and_status_changes(runs, tmp_path):
    old = runs[0]

    def with_another(status: str):
        def edit(doc):
            other = copy.deepcopy(doc["cases"][0])
            other.update(resolution=[320, 180], status=status, passed=status == "pass")
            doc["cases"].append(other)
        return edit

    passing, failing = (_edited(old, tmp_path, s, with_another(s)) for s in ("pass", "fail"))
    added = diff_runs(old, passing).by_case[KEY.replace("160x90", "320x180")]
    assert (added.change, added.new_status, added.worse) == ("added", "pass", False)
    assert diff_runs(old, failing).got_worse  # a new case that does not pass
    removed = diff_runs(passing, old)
    assert [(c.case_id, c.change) for c in removed.worse] == [(KEY.replace("160x90", "320x180"), "removed")]
    proc = _fxval("diff", passing, old, cwd=tmp_path)
    assert proc.returncode == 1 and "removed (pass)" in proc.stdout and "1 removed" in proc.stdout
    assert _fxval("diff", old, passing, cwd=tmp_path).returncode == 0
    for status, worse in (("error", True), ("unjudged", True)):
        changed = _edited(old, tmp_path, f"s-{status}", lambda d: d["cases"][0].update(status=status))
        assert diff_runs(old, changed).by_case[KEY].worse is worse
    errored = _edited(old, tmp_path, "error", lambda d: d["cases"][0].update(status="error"))
    failed = _edited(old, tmp_path, "fail", lambda d: d["cases"][0].update(status="fail"))
    assert not diff_runs(errored, failed).by_case[KEY].worse  # error -> fail is progress
    assert diff_runs(failed, errored).by_case[KEY].worse


def test_a_figures_direction_comes_from_its_bounds(runs, tmp_path):
    old = runs[0]

    def with_figure(value: float, bounds: dict):
        def edit(doc):
            doc["cases"][0]["figures"] = {"energy_ratio": value}
            doc["cases"][0]["thresholds"] = {**doc["cases"][0]["thresholds"], **bounds}
        return edit

    def direction(a: float, b: float, bounds: dict) -> list[str]:
        before = _edited(old, tmp_path, f"a{a}", with_figure(a, bounds))
        after = _edited(old, tmp_path, f"b{b}", with_figure(b, bounds))
        return [m.direction for m in diff_runs(before, after).by_case[KEY].moves if m.metric.startswith("figures.")]

    both = {"min_figures.energy_ratio": 0.99, "max_figures.energy_ratio": 1.01}
    assert direction(1.0, 1.2, both) == ["worse"] and direction(1.2, 1.0, both) == ["better"]
    assert direction(1.0, 0.8, {"min_figures.energy_ratio": 0.5}) == ["worse"]
    assert direction(1.0, 0.8, {"max_figures.energy_ratio": 2.0}) == ["better"]
    assert direction(1.0, 0.8, {}) == ["changed"]  # no bound, no direction: neither better nor worse
    assert direction(1.0, 1.0005, both) == []  # within 5% + 0.001


def test_a_run_in_memory_and_a_case_result_look_up(runs):
    old, new = runs
    doc = json.loads((new / "results.json").read_text())
    result = diff_runs(old, doc)
    assert result.new == "(given)" and result.new_root is None
    assert result.for_case(doc["cases"][0]) is result.by_case[KEY] and case_key(doc["cases"][0]) == KEY


@pytest.mark.parametrize("content, needle", [
    (None, "no such file or folder"),
    ("folder", "no results.json in this folder"),
    ("{not json", "not a results.json of fxval"),
    ("[1, 2]", "no schema_version and cases"),
    ('{"schema_version": 99, "cases": []}', "schema_version 99 is newer"),
    ('{"schema_version": 4, "cases": [{"variant": "v"}]}', "cases[0].effect: missing"),
    ('{"schema_version": 4, "cases": [{"effect": "e", "variant": "v", "scene": "s", "mode": "m", '
     '"resolution": [1]}]}', "cases[0].resolution[1]: missing"),
    ('{"schema_version": 4, "cases": [{"effect": "e", "variant": "v", "scene": "s", "mode": "m", '
     '"resolution": [1, 1], "status": "great"}]}',
     "cases[0].status: Input should be 'pass', 'fail', 'unjudged' or 'error' (got \"great\")"),
])
def test_bad_input_is_one_line_and_exit_2(runs, tmp_path, content, needle):
    bad = tmp_path / "bad.json"
    if content == "folder":
        bad.mkdir()
    elif content is not None:
        bad.write_text(content)
    for args in ((runs[0], bad), (bad, runs[0])):
        proc = _fxval("diff", *args, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stdout == ""
        lines = proc.stderr.splitlines()
        assert len(lines) == 1 and str(bad) in lines[0] and needle in lines[0], proc.stderr
