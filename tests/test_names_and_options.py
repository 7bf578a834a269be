"""Hostile names and option values: each is one line on stderr and exit status 2, before anything runs.

The parser's checks (:class:`fxval.cli._Parser` through :func:`fxval.cli.build_parser`) are walked over
every option of every command, so that an option added later is covered too; the CLI itself runs in a
subprocess only where the behaviour is the CLI's (exit status, one stderr line, no traceback).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.cli import PATH_DESTS, build_parser
from fxval.errors import InputError
from fxval.outdir import WRITERS

FXVAL = [sys.executable, "-m", "fxval.cli"]
LONG_NAME = "x" * 300  # over the 255 bytes a file system takes as one name
DEEP_TOML = "x=" + "[" * 100_000 + "]" * 100_000


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _required(parser: argparse.ArgumentParser, but: argparse.Action) -> list[str]:
    """Arguments that satisfy ``parser``'s required positionals and options, but ``but``."""
    argv = []
    for action in parser._actions:
        if action is but:
            continue
        if not action.option_strings and action.nargs is None:
            argv.append("x")
        elif action.option_strings and action.required:
            argv += [action.option_strings[0], "x=1" if action.dest == "param" else "x"]
    return argv


def _valued_options(*, free_text: bool = False):
    """(command, parser, action) of every option that takes a value; ``free_text``: only those whose value
    is any text (no ``type`` or ``choices`` of argparse's that would refuse a value first)."""
    for name, parser in _commands().items():
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0:
                continue
            if free_text and (action.type is not None or action.choices is not None):
                continue
            yield name, parser, action


def _parse_error(capsys, argv: list[str]) -> str:
    """The one stderr line of the parser refusing ``argv`` with exit status 2."""
    with pytest.raises(SystemExit) as exited:
        build_parser().parse_args(argv)
    assert exited.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), lines
    return lines[0]


def _cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path)}
    return subprocess.run([*FXVAL, *args], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    return lines[0]


def test_double_dash_is_no_value_of_any_option(capsys):
    """``--OPTION=--``: argparse of Python 3.11 drops the ``--`` and leaves the option an empty list."""
    checked = 0
    for command, parser, action in _valued_options():
        option = action.option_strings[-1]
        line = _parse_error(capsys, [command, *_required(parser, action), f"{option}=--"])
        assert option in line and "'--' is not a value" in line, line
        checked += 1
    assert checked > 30  # the walk reached every command's options


def test_a_value_that_is_not_utf8_is_refused_for_every_option(capsys):
    bad = os.fsdecode(b"bad\xff")
    for command, parser, action in _valued_options(free_text=True):
        option = action.option_strings[-1]
        line = _parse_error(capsys, [command, *_required(parser, action), option, bad])
        assert option in line and r"b'bad\xff'" in line and "not UTF-8" in line, line


def test_a_positional_path_that_is_not_utf8_is_refused(capsys):
    line = _parse_error(capsys, ["diff", os.fsdecode(b"old\xff.json"), "new.json"])
    assert "old" in line and r"b'old\xff.json'" in line


@pytest.mark.parametrize("argv", [
    ["run", "--out", LONG_NAME], ["run", "--junit-xml", LONG_NAME + ".xml"], ["run", "--cache", LONG_NAME],
    ["run", "--compare-to", f"{LONG_NAME}/results.json"], ["sweep", "shading", "--variant", "v", "--param",
                                                           "x=1", "--out", f"reports/{LONG_NAME}"],
    ["compare", "a.png", "a.png", "--out", LONG_NAME], ["scene", "calibration", "--preview", LONG_NAME + ".png"],
    ["approve", "--metrics", "--baselines", LONG_NAME], ["diff", LONG_NAME, "x"], ["scene", LONG_NAME + ".toml"],
])
def test_a_path_with_a_name_over_255_bytes_is_refused_by_the_parser(capsys, argv):
    line = _parse_error(capsys, argv)
    assert "at most 255" in line and "a file or folder name of 30" in line, line
    assert len(line) < 300  # the name is shown cut, not whole


def test_every_option_that_writes_is_checked_as_a_path():
    for writer in WRITERS:
        if writer.command != "pytest":
            assert writer.option.lstrip("-").replace("-", "_") in PATH_DESTS, writer.option


def test_an_os_error_about_a_name_is_one_line_not_a_traceback(tmp_path):
    """A path whose every name is short but whose whole is longer than the system takes (ENAMETOOLONG from
    the kernel, past the parser's checks)."""
    long_path = "/".join(["y" * 200] * 25)
    line = _one_error_line(_cli(tmp_path, "diff", f"{long_path}/results.json", "new.json"))
    assert "File name too long" in line and "yyyy" in line and "characters)" in line


@pytest.mark.parametrize("option", ["--fxval-report", "--fxval-cache"])
def test_pytest_options_with_a_name_over_255_bytes_are_a_usage_error(pytester, option):
    pytester.makepyfile(test_nothing="def test_nothing():\n    pass\n")
    long_path = "/".join(["y" * 200] * 25)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:xdist", option, long_path)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    assert "INTERNALERROR" not in result.stderr.str() + result.stdout.str()
    assert "File name too long" in result.stderr.str()


def test_toml_nested_too_deep_is_malformed_toml_in_every_file(tmp_path):
    from fxval.config import load_project
    from fxval.scene import load_scene

    deep = tmp_path / "deep.toml"
    deep.write_text(DEEP_TOML)
    with pytest.raises(InputError, match="deep.toml: malformed TOML: .*nested too deep"):
        load_scene(str(deep))
    project = tmp_path / "project"
    project.mkdir()
    (project / "pyproject.toml").write_text("[tool.fxval]\n" + DEEP_TOML.replace("x=", "jobs=", 1))
    with pytest.raises(InputError, match="pyproject.toml: malformed TOML"):
        load_project(project)
    (project / "pyproject.toml").write_text('[tool.fxval]\nthresholds = "../deep.toml"\n')
    with pytest.raises(InputError, match="deep.toml: malformed TOML"):
        load_project(project)


def test_toml_nested_too_deep_is_one_line_from_the_cli(tmp_path):
    (tmp_path / "deep.toml").write_text(DEEP_TOML)
    assert "deep.toml: malformed TOML" in _one_error_line(_cli(tmp_path, "scene", "deep.toml"))


@pytest.mark.parametrize("options, message", [
    ({"jobs": 10 ** 17}, "--jobs 100000000000000000: more than"),
    ({"jobs": "100000000000000000"}, "--jobs 100000000000000000: more than"),
    ({"workers": 1000}, "--workers 1000: more than"),
    ({"workers": "1e20"}, "--workers '1e20': expected a positive number"),
])
def test_worker_processes_are_bounded_by_the_cores(options, message):
    from fxval.farm import engine_for

    with pytest.raises(InputError, match=message) as raised:
        engine_for(cluster=None, workers=options.get("workers"), jobs=options.get("jobs"))
    if "more than" in message:
        assert f"this machine's {os.cpu_count()}" in str(raised.value)


@pytest.mark.parametrize("key", ["jobs", "workers"])
def test_worker_processes_in_tool_fxval_are_bounded(tmp_path, key):
    from fxval.config import load_project

    (tmp_path / "pyproject.toml").write_text(f"[tool.fxval]\n{key} = 100000000000000000\n")
    with pytest.raises(InputError, match=f"'{key}' = 100000000000000000: more than .* processes"):
        load_project(tmp_path)


def test_a_sweep_value_given_twice_is_refused():
    from fxval.sweep import parse_grid

    for text in ("threshold=1,1", "threshold=0.5,1,1.0", "threshold=1e-1,0.1"):
        with pytest.raises(InputError, match="given twice"):
            parse_grid([text])


def test_a_sweep_grid_is_bounded():
    from fxval.sweep import MAX_GRID_POINTS, parse_grid

    values = ",".join(str(v) for v in range(40))
    assert len(parse_grid([f"a={values}", f"b={','.join(str(v) for v in range(25))}"])["a"]) == 40  # 1000
    with pytest.raises(InputError, match=f"1040 points .* at most {MAX_GRID_POINTS}"):
        parse_grid([f"a={values}", f"b={','.join(str(v) for v in range(26))}"])


@pytest.mark.parametrize("text", ["６４x36", " 64x36", "64x36 ", "064x036", "64x0x36", "64 x 36", "+64x36", "6_4x36"])
def test_a_resolution_is_ascii_digits_only(text):
    from fxval.case import parse_resolution

    with pytest.raises(InputError, match="ASCII digits"):
        parse_resolution(text)
    assert parse_resolution("64x36") == parse_resolution("64X36") == (64, 36)


@pytest.mark.parametrize("bound", ["1_0", "１", "1e1_0", " 2e-4", "0x10"])
def test_a_bound_is_a_plain_number(bound):
    from fxval.config import parse_threshold_option

    with pytest.raises(InputError, match="threshold"):
        parse_threshold_option(f"shading/blinn_phong:max_relmse={bound}")
    assert parse_threshold_option("shading/blinn_phong:max_relmse=2.5e-4")[2] == 2.5e-4


@pytest.mark.parametrize("value", ["1_0", "١"])
def test_parameter_values_are_plain_numbers(value):
    from fxval.baselines import parse_param as parse_approve_param
    from fxval.sweep import parse_param as parse_sweep_param

    with pytest.raises(InputError, match="not a number \\(a plain decimal"):
        parse_sweep_param(f"threshold=0.5,{value}")
    with pytest.raises(InputError, match="not a number \\(a plain decimal"):
        parse_approve_param(f"threshold={value}")


def _results(tmp_path: Path, name: str, effect: str, status: str) -> Path:
    import json

    path = tmp_path / name
    case = {"effect": effect, "variant": "v", "scene": "s", "mode": "isolated", "resolution": [64, 36],
            "quality": "draft", "status": status}
    path.write_text(json.dumps({"schema_version": 4, "cases": [case]}))
    return path


@pytest.mark.parametrize("effect", ["a\nworse   forged: injected", "a\x1b[2J\x1b[31mred", "e" * 1_000_000])
def test_diff_prints_case_names_escaped_and_cut(tmp_path, effect):
    from fxval.diff import SHOWN_LIMIT, diff_lines, diff_runs

    old, new = _results(tmp_path, "old.json", effect, "pass"), _results(tmp_path, "new.json", effect, "fail")
    lines = diff_lines(diff_runs(old, new))
    assert any("a" in line or "eeee" in line for line in lines[1:])
    for line in lines:
        assert line.isprintable() and len(line) < SHOWN_LIMIT + 100, line[:200]


def test_a_results_json_of_too_many_containers_is_refused_before_parsing(tmp_path):
    from fxval.resultsfile import RESULTS_CONTAINER_LIMIT, read_results

    flood = tmp_path / "flood.json"
    flood.write_bytes(b'{"schema_version": 4, "cases": [' + b"{}," * RESULTS_CONTAINER_LIMIT + b"{}]}")
    with pytest.raises(InputError, match=f"flood.json: .*objects and arrays, at most {RESULTS_CONTAINER_LIMIT}"):
        read_results(flood)
