"""Typos never fail open: a misspelt name on the command line is refused as the project file refuses it
(one line, exit 2, before anything renders), never a run that judges nothing or everything.

Each run here stops at its checks: nothing renders, and no report folder is made.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fxval.config import check_threshold_options, load_project, register_project_variants
from fxval.effects import effects, registered_variant, unregister_variant
from fxval.errors import InputError
from fxval.sweep import parse_grid, parse_param

EXAMPLE = Path(__file__).parent / "example_project"
FXVAL = [sys.executable, "-m", "fxval.cli"]
RUN = ["run", "--res", "64x36", "--quiet", "--out", "out"]


def _fxval(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120)


def _refused(proc: subprocess.CompletedProcess, cwd: Path, *needles: str) -> str:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert all(n in lines[0] for n in needles), lines[0]
    assert not (cwd / "out").exists()  # refused before anything rendered or was written
    return lines[0]


@pytest.mark.parametrize("threshold, needles", [
    ("shadnig/blinn_phong:max_relmse=1", ("names no effect 'shadnig'",)),
    ("shading/blinn_phongg:max_relmse=1", ("has no variant 'blinn_phongg'",)),
    ("shading/blinn_phong/nosuchscene:max_relmse=1", ("names no scene 'nosuchscene'",)),
    ("shading/blinn_phong:max_relmsee=1", ("unknown threshold 'max_relmsee'",)),
    ("shading/blinn_phong:max_figures=1", ("unknown threshold 'max_figures'",)),
])
def test_a_misspelt_threshold_option_is_refused(tmp_path, threshold, needles):
    proc = _fxval(*RUN, "--effects", "shading", "--threshold", threshold, cwd=tmp_path)
    assert f"threshold '{threshold}'" in _refused(proc, tmp_path, *needles)


def test_the_project_file_and_the_command_line_refuse_the_same_typos(tmp_path):
    """The same misspelt effect or variant, in [tool.fxval] thresholds and as --threshold."""
    for target in ("shadnig.blinn_phong", "shading.blinn_phongg"):
        (tmp_path / "pyproject.toml").write_text(f"[tool.fxval.thresholds.{target}]\nmax_relmse = 1\n")
        project = _refused(_fxval(*RUN, "--effects", "shading", cwd=tmp_path), tmp_path)
        (tmp_path / "pyproject.toml").unlink()
        option = _fxval(*RUN, "--effects", "shading", "--threshold", f"{target.replace('.', '/')}:max_relmse=1",
                        cwd=tmp_path)
        line = _refused(option, tmp_path)
        assert project.endswith(line.split("': ", 1)[1])  # one check, one message


def test_a_scene_a_case_runs_on_is_a_known_scene_key():
    # Embedded scenes and the scene of the case (a --scene file's name) are known; nothing else is.
    assert len(check_threshold_options(["shading/blinn_phong/atrium:max_relmse=1"], "calibration")) == 1
    assert len(check_threshold_options(["shading/blinn_phong/studio:max_relmse=1"], "studio")) == 1
    with pytest.raises(InputError, match="names no scene 'studo'"):
        check_threshold_options(["shading/blinn_phong/studo:max_relmse=1"], "studio")


def test_one_bound_given_twice_is_refused(tmp_path):
    first, second = "shading/blinn_phong:max_relmse=1", "shading/blinn_phong:max_relmse=2"
    proc = _fxval(*RUN, "--effects", "shading", "--threshold", first, "--threshold", second, cwd=tmp_path)
    _refused(proc, tmp_path, "given twice", first, second)
    # A scene's own bound and the variant's are two bounds, not one given twice.
    assert len(check_threshold_options([first, "shading/blinn_phong/calibration:max_relmse=2"])) == 2


@pytest.mark.parametrize("option, value", [
    ("--effects", ""), ("--effects", ","), ("--effects", " , "), ("--effects", "shading,,bloom"),
    ("--effects", "shading,"), ("--variants", ""), ("--variants", ","), ("--effects", "shading,shading"),
])
def test_an_empty_or_repeated_name_in_a_list_is_refused(tmp_path, option, value):
    line = _refused(_fxval(*RUN, f"{option}={value}", cwd=tmp_path), tmp_path, option)
    assert ("given twice" if value == "shading,shading" else "an empty name") in line


@pytest.mark.parametrize("args, needle", [
    (["--effects", "shadnig"], "unknown effect 'shadnig'"),
    (["--effects", "shading", "--variants", "blinn_phongg"], "unknown variant 'blinn_phongg'"),
    (["--effects", "shading", "--mode", "isolatd"], "invalid choice: 'isolatd'"),
    (["--effects", "shading", "--quality", "fnal"], "invalid choice: 'fnal'"),
])
def test_an_unknown_name_of_a_run_is_refused(tmp_path, args, needle):
    _refused(_fxval(*RUN, *args, cwd=tmp_path), tmp_path, needle)


def test_a_sweep_refuses_an_empty_value_a_parameter_twice_and_an_unknown_one(tmp_path):
    for text in ("light_gain=1,,2", "light_gain=1,", "light_gain=,1"):
        with pytest.raises(InputError, match="expected NAME=VALUE"):
            parse_param(text)
    with pytest.raises(InputError, match="'light_gain' given twice"):
        parse_grid(["light_gain=1", "light_gain=2"])
    assert parse_grid(["a=1,2", "b=3"]) == {"a": [1.0, 2.0], "b": [3.0]}
    sweep = ["sweep", "shading", "--variant", "blinn_phong", "--res", "64x36", "--quiet", "--out", "out"]
    _refused(_fxval(*sweep, "--param", "nosuch=1,2", cwd=tmp_path), tmp_path, "unknown parameter 'nosuch'")
    _refused(_fxval(*sweep, "--param", "x=1", "--param", "x=2", cwd=tmp_path), tmp_path, "given twice")
    _refused(_fxval(*sweep, "--param", "x=1,,2", cwd=tmp_path), tmp_path, "x=1,,2")
    shadows = ["sweep", "shadows", "--variant", "hard", "--param", "depth_bias=1,2", "--res", "64x36", "--out", "out"]
    _refused(_fxval(*shadows, "--threshold", "shadows/hard/nosuch:max_relmse=1", cwd=tmp_path), tmp_path,
             "names no scene 'nosuch'")
    _refused(_fxval(*shadows, "--threshold", "shadows/hardd:max_relmse=1", cwd=tmp_path), tmp_path,
             "has no variant 'hardd'")


def _project(tmp_path: Path, *names: str) -> Path:
    """A copy of the example project whose variant file declares ``names`` (one [[variants]] each)."""
    root = tmp_path / "project"
    shutil.copytree(EXAMPLE, root)
    (root / "fxval-thresholds.toml").write_text("")
    entry = ('[[variants]]\neffect = "shading"\nname = "{}"\nglsl = "glsl/studio_phong.glsl"\n'
             '[variants.params.light_gain]\ndefault = 1.0\n')
    (root / "fxval-variants.toml").write_text("".join(entry.format(n) for n in names))
    return root


def test_a_project_variant_of_a_built_in_name_is_refused(tmp_path):
    root = _project(tmp_path, "blinn_phong")
    before = effects()["shading"].variants["blinn_phong"]
    line = _refused(_fxval(*RUN, "--effects", "shading", cwd=root), root, "fxval-variants.toml", "variants[0]",
                    "already has a variant 'blinn_phong'")
    assert "another name" in line
    with pytest.raises(InputError, match="already has a variant 'blinn_phong'"):
        register_project_variants(load_project(root))
    assert effects()["shading"].variants["blinn_phong"] is before  # the built-in one is left as it was


def test_a_project_variant_declared_twice_is_refused_but_may_be_read_again(tmp_path):
    with pytest.raises(InputError, match="variants\\[1\\]: variant 'mine' of effect 'shading' is declared twice"):
        register_project_variants(load_project(_project(tmp_path / "twice", "mine", "mine")))
    unregister_variant("shading", "mine")
    root = _project(tmp_path / "once", "mine")
    try:
        for _ in range(2):  # one project read twice in one process (a pytest session, a test) is no clash
            assert register_project_variants(load_project(root)) == [("shading", "mine")]
        assert registered_variant("shading", "mine") is effects()["shading"].variants["mine"]
    finally:
        unregister_variant("shading", "mine")


def test_a_misspelt_threshold_option_is_a_usage_error_under_pytest(pytester):
    pytester.makepyfile(test_nothing="def test_nothing():\n    pass\n")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--fxval-threshold", "shadnig/blinn_phong:max_relmse=1")
    assert r.ret == pytest.ExitCode.USAGE_ERROR
    assert "names no effect 'shadnig'" in r.stderr.str()


def test_an_entry_points_variant_of_a_built_in_name_is_refused(tmp_path):
    """A package's variant (the ``fxval.variants`` entry-point group) named like a built-in one."""
    import os
    import textwrap

    pkg = tmp_path / "site" / "warm_shading"
    pkg.mkdir(parents=True)
    shutil.copy(EXAMPLE / "glsl" / "studio_phong.glsl", pkg / "warm.glsl")
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        from pathlib import Path
        from fxval.effects import Param, Variant

        def variants():
            return [("shading", Variant("blinn_phong", Path(__file__).parent / "warm.glsl",
                                        (Param("light_gain", 1.0),)))]
    """))
    dist = tmp_path / "site" / "warm_shading-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: warm-shading\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[fxval.variants]\nwarm = warm_shading:variants\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")} | {"PYTHONPATH": str(tmp_path / "site")}
    proc = subprocess.run([*FXVAL, *RUN, "--effects", "shading"], capture_output=True, text=True, cwd=tmp_path,
                          env=env, timeout=120)
    _refused(proc, tmp_path, "entry points", "variant 'blinn_phong'", "built-in")
