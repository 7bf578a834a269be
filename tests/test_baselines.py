"""Approved realtime baselines: approve, check, drift, and the refusals (other renderer, no baseline).

Real GL renders (the process's EGL context), at a small resolution to stay fast.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from fxval import baselines
from fxval.baselines import (
    BaselineCheck, approve, baseline_name, check, format_check, read_baseline_image, write_baseline_image,
)
from fxval.effects import Variant, register_variant, unregister_variant
from fxval.errors import InputError
from fxval.gl import renderer_info

EFFECT, VARIANT, SCENE, RES = "shading", "blinn_phong", "calibration", (160, 90)
NAME = "shading-blinn_phong-calibration-160x90"
REALTIME = Path(__file__).parent.parent / "realtime"


@pytest.fixture()
def approved(tmp_path) -> Path:
    folder = tmp_path / "baselines"
    approve(folder, EFFECT, VARIANT, SCENE, RES)
    return folder


def test_name():
    assert baseline_name("shading", "blinn_phong", "calibration", (320, 180)) == \
        "shading-blinn_phong-calibration-320x180"


def test_render_realtime_is_an_image():
    image, timings = baselines.render_realtime(EFFECT, VARIANT, SCENE, RES)
    assert image.shape == (90, 160, 3) and image.dtype == np.float32
    assert np.isfinite(image).all() and image.max() > 0
    assert "total" in timings


def test_approve_writes_small_files_and_records_the_renderer(tmp_path):
    folder = tmp_path / "b"
    path = approve(folder, EFFECT, VARIANT, SCENE, RES)
    assert path == folder / f"{NAME}.exr"
    assert path.stat().st_size < 200_000
    record = json.loads((folder / f"{NAME}.json").read_text())
    info = renderer_info()
    assert record["gl_renderer"] == info["gl_renderer"]
    assert record["gl_vendor"] == info["gl_vendor"] and record["gl_version"] == info["gl_version"]
    assert record["effect"] == EFFECT and record["variant"] == VARIANT and record["scene"] == SCENE
    assert record["resolution"] == list(RES) and record["params"] == {}
    assert record["fxval_version"] and record["approved_at"].endswith("+00:00")
    image, precision = read_baseline_image(path)
    assert precision is np.float16 and image.shape == (90, 160, 3)
    assert sorted(p.name for p in folder.iterdir()) == [f"{NAME}.exr", f"{NAME}.json"]  # no temporaries left


def test_check_right_after_approval_passes(approved, tmp_path):
    c = check(approved, EFFECT, VARIANT, SCENE, RES, out_dir=tmp_path / "out")
    assert isinstance(c, BaselineCheck)
    assert c.passed, c.message
    assert c.metrics["relmse"] < 1e-8
    assert set(c.metrics) >= {"relmse", "ssim", "flip"}
    assert c.baseline_renderer == c.current_renderer == renderer_info()["gl_renderer"]
    assert c.error_map is not None and c.error_map.exists()
    assert format_check(c).startswith(f"PASS {NAME}")


def test_modified_baseline_fails(approved, tmp_path):
    exr = approved / f"{NAME}.exr"
    image, _ = read_baseline_image(exr)
    write_baseline_image(exr, image * 1.1)
    c = check(approved, EFFECT, VARIANT, SCENE, RES, out_dir=tmp_path / "out")
    assert not c.passed
    assert c.metrics["relmse"] > 1e-4
    assert "relmse" in c.message and "bound 0.0001" in c.message
    assert str(exr) in c.message and str(c.error_map) in c.message
    assert format_check(c).startswith(f"FAIL {NAME}")
    # without out_dir no error map is written, and the message says so
    c = check(approved, EFFECT, VARIANT, SCENE, RES)
    assert not c.passed and c.error_map is None and "not written" in c.message
    # a looser bound lets the same drift pass
    assert check(approved, EFFECT, VARIANT, SCENE, RES, max_relmse=1.0).passed


def test_other_renderer_is_refused(approved):
    json_path = approved / f"{NAME}.json"
    record = json.loads(json_path.read_text())
    record["gl_renderer"] = "SomeOtherGPU"
    json_path.write_text(json.dumps(record))
    with pytest.raises(InputError) as err:
        check(approved, EFFECT, VARIANT, SCENE, RES)
    text = str(err.value)
    assert "SomeOtherGPU" in text and renderer_info()["gl_renderer"] in text
    assert "approve it again" in text and "\n" not in text


def test_missing_baseline_is_refused(tmp_path):
    with pytest.raises(InputError) as err:
        check(tmp_path / "none", EFFECT, VARIANT, SCENE, RES)
    text = str(err.value)
    assert f"no baseline {tmp_path / 'none' / NAME}.exr" in text and "fxval approve" in text


def test_incomplete_baseline_is_refused(approved):
    (approved / f"{NAME}.json").unlink()
    with pytest.raises(InputError, match="incomplete"):
        check(approved, EFFECT, VARIANT, SCENE, RES)


def test_other_parameters_are_refused(approved):
    json_path = approved / f"{NAME}.json"
    record = json.loads(json_path.read_text())
    record["params"] = {"exponent": 32.0}
    json_path.write_text(json.dumps(record))
    with pytest.raises(InputError, match="parameters"):
        check(approved, EFFECT, VARIANT, SCENE, RES)
    with pytest.raises(InputError, match="unknown parameter 'nope'"):
        check(approved, EFFECT, VARIANT, SCENE, RES, params={"nope": 1})


def test_size_mismatch_is_refused(approved):
    exr = approved / f"{NAME}.exr"
    image, _ = read_baseline_image(exr)
    write_baseline_image(exr, image[:-2])
    with pytest.raises(InputError, match="expected 160x90"):
        check(approved, EFFECT, VARIANT, SCENE, RES)


def test_drifted_variant_fails(approved, tmp_path):
    source = (REALTIME / "deferred" / "blinn_phong.glsl").read_text()
    drifted = source.replace("s.albedo / 3.14159265358979", "s.albedo / 3.0")
    assert drifted != source
    path = tmp_path / "blinn_phong_drifted.glsl"
    path.write_text(drifted)
    register_variant(EFFECT, Variant(VARIANT, path))
    try:
        c = check(approved, EFFECT, VARIANT, SCENE, RES)
    finally:
        unregister_variant(EFFECT, VARIANT)
    assert not c.passed, c.message
    assert c.metrics["relmse"] > 1e-4
    # and the real variant is back
    assert check(approved, EFFECT, VARIANT, SCENE, RES).passed


def test_check_folder(approved):
    results = baselines.check_folder(approved)
    assert [c.name for c in results] == [NAME] and results[0].passed


def _harness(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="fxval")
    sub = parser.add_subparsers(dest="command", required=True)
    baselines.add_approve_parser(sub)
    return parser.parse_args(argv)


def test_run_approve(tmp_path, capsys):
    folder = tmp_path / "cli"
    args = _harness(["approve", EFFECT, VARIANT, "--res", "160x90", "--baselines", str(folder)])
    assert args.scene is None and args.param == []
    assert baselines.run_approve(args) == 0
    assert capsys.readouterr().out.strip() == str(folder / f"{NAME}.exr")
    assert (folder / f"{NAME}.exr").exists() and (folder / f"{NAME}.json").exists()


def test_run_approve_bad_input(tmp_path):
    args = _harness(["approve", EFFECT, VARIANT, "--res", "160x90", "--baselines", str(tmp_path),
                     "--param", "nope=1"])
    with pytest.raises(InputError, match="unknown parameter 'nope'"):
        baselines.run_approve(args)
    args = _harness(["approve", EFFECT, VARIANT, "--baselines", str(tmp_path), "--param", "exponent=abc"])
    with pytest.raises(InputError, match="not a number"):
        baselines.run_approve(args)
    args = _harness(["approve", EFFECT, VARIANT, "--baselines", str(tmp_path), "--res", "10x10"])
    with pytest.raises(InputError, match="too small"):
        baselines.run_approve(args)
    assert list(tmp_path.iterdir()) == []


def test_parse_param():
    assert baselines.parse_param("exponent=32") == ("exponent", 32)
    assert baselines.parse_param("k = 0.5") == ("k", 0.5)
    with pytest.raises(InputError, match="NAME=VALUE"):
        baselines.parse_param("exponent")
