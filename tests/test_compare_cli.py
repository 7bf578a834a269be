"""Tests for ``fxval compare`` (fxval.compare_cli), run through a small argparse harness of their own."""

from __future__ import annotations

import argparse
import json
import math

import imageio.v3 as iio
import numpy as np
import pytest

from fxval import compare_cli
from fxval.compare import compute_metrics, tonemap
from fxval.errors import InputError
from fxval.imageio import read_image, write_exr, write_png
from fxval.compare_cli import OUTPUT_FILES
from fxval.outdir import MARKER

METRICS = ("ssim", "psnr", "rmse", "relmse", "flip")


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="fxval")
    sub = parser.add_subparsers(dest="command", required=True)
    returned = compare_cli.add_parser(sub)
    assert isinstance(returned, argparse.ArgumentParser)
    return parser.parse_args(["compare", *map(str, argv)])


def compare(argv, capsys) -> tuple[int, str]:
    args = _parse(argv)
    assert args.func is compare_cli.run
    rc = args.func(args)
    return rc, capsys.readouterr().out


def compare_json(argv, capsys) -> dict:
    rc, out = compare([*argv, "--json"], capsys)
    assert rc == 0
    return json.loads(out)


def gradient(h: int = 32, w: int = 48) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return (np.stack([x / (w - 1), y / (h - 1), np.full(x.shape, 0.5)], axis=-1) * 0.8).astype(np.float32)


@pytest.fixture
def pair(tmp_path):
    """A reference EXR and a test EXR with an 8x8 square 1.5x brighter at rows 8-15, cols 30-37."""
    ref = gradient()
    test = ref.copy()
    test[8:16, 30:38] *= 1.5
    write_exr(tmp_path / "ref.exr", ref)
    write_exr(tmp_path / "test.exr", test)
    return tmp_path / "ref.exr", tmp_path / "test.exr", ref, test


def test_identical_images(pair, capsys):
    ref_path, _, _, _ = pair
    doc = compare_json([ref_path, ref_path], capsys)
    m = doc["metrics"]
    assert m["ssim"] == pytest.approx(1.0)
    assert m["flip"] == 0.0
    assert m["relmse"] == 0.0
    assert m["rmse"] == 0.0
    assert m["psnr"] is None  # infinite, written as null


def test_known_pair_matches_compute_metrics(pair, capsys):
    ref_path, test_path, ref, test = pair
    expected, _ = compute_metrics(ref, test)
    doc = compare_json([ref_path, test_path], capsys)
    assert doc["metrics"] == pytest.approx(expected.as_dict(), rel=1e-12)
    assert doc["metrics"]["flip"] > 0 and doc["metrics"]["relmse"] > 0
    assert doc["reference"] == str(ref_path.resolve()) and doc["test"] == str(test_path.resolve())
    assert doc["mask"] is None and doc["exposure"] == 0.0 and doc["pixels"] == 32 * 48
    assert doc["domains"]["psnr"] == "linear HDR" and doc["domains"]["flip"] == "display values"


def test_exposure_is_passed_on(pair, capsys):
    ref_path, test_path, ref, test = pair
    expected, _ = compute_metrics(ref, test, exposure=-1.5)
    doc = compare_json([ref_path, test_path, "--exposure", "-1.5"], capsys)
    assert doc["metrics"] == pytest.approx(expected.as_dict(), rel=1e-12)
    assert doc["exposure"] == -1.5


def test_png_input_is_decoded_to_linear(pair, tmp_path, capsys):
    _, test_path, _, test = pair
    write_png(tmp_path / "ref.png", tonemap(gradient()))
    expected, _ = compute_metrics(read_image(tmp_path / "ref.png"), test)
    doc = compare_json([tmp_path / "ref.png", test_path], capsys)
    assert doc["metrics"] == pytest.approx(expected.as_dict(), rel=1e-12)


def test_table(pair, capsys):
    ref_path, test_path, _, _ = pair
    rc, out = compare([ref_path, test_path], capsys)
    assert rc == 0
    lines = out.splitlines()
    for name in METRICS:
        row = next(line for line in lines if line.split()[:1] == [name])
        assert ("linear HDR" in row) == (name in ("psnr", "rmse", "relmse"))
        assert ("display values" in row) == (name in ("ssim", "flip"))
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_mask_changes_the_result(pair, tmp_path, capsys):
    ref_path, test_path, ref, test = pair
    # The left 16 columns: the brighter square (cols 30-37) is outside it.
    mask = np.zeros((32, 48, 3), dtype=np.float32)
    mask[:, :16, 1] = 1.0  # one channel is enough
    write_png(tmp_path / "mask.png", mask)
    whole = compare_json([ref_path, test_path], capsys)["metrics"]
    doc = compare_json([ref_path, test_path, "--mask", tmp_path / "mask.png"], capsys)
    masked = doc["metrics"]
    assert masked != whole
    assert masked["relmse"] == pytest.approx(0.0, abs=1e-12) and whole["relmse"] > 0
    boolean = np.zeros((32, 48), dtype=bool)
    boolean[:, :16] = True
    expected, _ = compute_metrics(ref, test, mask=boolean)
    expected = expected.as_dict()
    assert masked.pop("psnr") is None and expected.pop("psnr") == math.inf  # identical inside the mask
    assert masked == pytest.approx(expected, rel=1e-12)
    assert doc["mask"] == str((tmp_path / "mask.png").resolve()) and doc["pixels"] == 32 * 16


def test_mask_threshold_is_after_srgb_decode(pair, tmp_path, capsys):
    ref_path, test_path, _, _ = pair
    mask = np.zeros((32, 48), dtype=np.uint8)
    mask[:, :16] = 255
    mask[:, 16:] = 128  # sRGB 128 decodes to ~0.22 linear: not counted
    iio.imwrite(tmp_path / "mask.png", mask)
    doc = compare_json([ref_path, test_path, "--mask", tmp_path / "mask.png"], capsys)
    assert doc["pixels"] == 32 * 16


def test_out_writes_four_files(pair, tmp_path, capsys):
    ref_path, test_path, ref, test = pair
    out = tmp_path / "new" / "report"
    rc, printed = compare([ref_path, test_path, "--out", out, "--exposure", "0.5"], capsys)
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "error.png", "metrics.json", "reference.png", "test.png"]
    assert json.loads((out / MARKER).read_text())["files"] == sorted(OUTPUT_FILES.values())
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no staging folder left
    doc = json.loads((out / "metrics.json").read_text())
    expected, _ = compute_metrics(ref, test, exposure=0.5)
    assert doc["metrics"] == pytest.approx(expected.as_dict(), rel=1e-12)
    assert doc["reference"] == str(ref_path.resolve()) and doc["test"] == str(test_path.resolve())
    assert doc["mask"] is None and doc["exposure"] == 0.5
    assert set(doc["files"]) == {"metrics", "error_map", "reference", "test"}
    error = iio.imread(out / "error.png")
    assert error.shape[1] == 48 and error.shape[0] > 32  # the map plus its colour scale
    shown = iio.imread(out / "reference.png")
    assert shown.shape == (32, 48, 3)
    assert np.abs(shown.astype(int) - np.round(tonemap(ref, exposure=0.5) * 255).astype(int)).max() <= 1
    assert str(out.resolve()) in printed


def test_out_into_a_folder_of_the_users_is_refused_and_its_own_is_replaced(pair, tmp_path, capsys):
    ref_path, test_path, _, _ = pair
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    (out / "metrics.json").write_text("old")
    with pytest.raises(InputError, match="no valid"):
        compare([ref_path, test_path, "--out", out], capsys)
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "notes.txt"]
    assert (out / "notes.txt").read_text() == "keep me" and (out / "metrics.json").read_text() == "old"
    mine = tmp_path / "mine"
    for _ in range(2):  # the second replaces the folder the first wrote
        compare_json([ref_path, test_path, "--out", mine], capsys)
    assert json.loads((mine / "metrics.json").read_text())["metrics"]["ssim"] < 1


def test_mismatched_sizes_name_both_files(pair, tmp_path, capsys):
    ref_path, _, _, _ = pair
    write_png(tmp_path / "small.png", np.zeros((18, 32, 3)))
    with pytest.raises(InputError) as err:
        compare([ref_path, tmp_path / "small.png"], capsys)
    msg = str(err.value)
    assert str(ref_path) in msg and str(tmp_path / "small.png") in msg
    assert "48x32" in msg and "32x18" in msg and "\n" not in msg


def test_mismatched_mask_names_it(pair, tmp_path, capsys):
    ref_path, test_path, _, _ = pair
    write_png(tmp_path / "mask.png", np.ones((18, 32, 3)))
    with pytest.raises(InputError, match="mask.png is 32x18"):
        compare([ref_path, test_path, "--mask", tmp_path / "mask.png"], capsys)


def test_empty_mask(pair, tmp_path, capsys):
    ref_path, test_path, _, _ = pair
    write_png(tmp_path / "mask.png", np.zeros((32, 48, 3)))
    with pytest.raises(InputError, match="selects no pixels"):
        compare([ref_path, test_path, "--mask", tmp_path / "mask.png"], capsys)


def test_missing_file_is_named(pair, tmp_path, capsys):
    ref_path, _, _, _ = pair
    missing = tmp_path / "nope.exr"
    with pytest.raises(InputError) as err:
        compare([ref_path, missing], capsys)
    assert str(missing) in str(err.value)


def test_nan_pixel(pair, tmp_path, capsys):
    ref_path, _, _, test = pair
    bad = test.copy()
    bad[3, 5, 1] = np.nan
    write_exr(tmp_path / "nan.exr", bad)
    with pytest.raises(InputError) as err:
        compare([ref_path, tmp_path / "nan.exr"], capsys)
    msg = str(err.value)
    assert str(tmp_path / "nan.exr") in msg and "non-finite" in msg and "x=5, y=3" in msg


def test_too_small_names_the_files(tmp_path, capsys):
    write_exr(tmp_path / "a.exr", np.full((4, 4, 3), 0.5))
    with pytest.raises(InputError) as err:
        compare([tmp_path / "a.exr", tmp_path / "a.exr"], capsys)
    assert str(tmp_path / "a.exr") in str(err.value) and "7x7" in str(err.value)


@pytest.mark.parametrize("case", ["size", "missing", "nan", "mask"])
def test_bad_input_writes_nothing(case, pair, tmp_path, capsys):
    ref_path, test_path, _, test = pair
    argv = [ref_path, test_path]
    if case == "size":
        write_exr(tmp_path / "small.exr", np.zeros((16, 16, 3)))
        argv = [ref_path, tmp_path / "small.exr"]
    elif case == "missing":
        argv = [ref_path, tmp_path / "nope.png"]
    elif case == "nan":
        bad = test.copy()
        bad[0, 0] = np.inf
        write_exr(tmp_path / "bad.exr", bad)
        argv = [tmp_path / "bad.exr", test_path]
    else:
        argv += ["--mask", tmp_path / "nope.png"]
    out = tmp_path / "sub" / "out"
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(InputError):
        compare([*argv, "--out", out], capsys)
    assert not out.exists() and not out.parent.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert capsys.readouterr().out == ""


def test_out_must_not_overwrite_an_input(tmp_path, capsys):
    write_png(tmp_path / "reference.png", tonemap(gradient()))
    write_png(tmp_path / "other.png", tonemap(gradient() * 0.5))
    with pytest.raises(InputError, match="holds the input"):
        compare([tmp_path / "reference.png", tmp_path / "other.png", "--out", tmp_path], capsys)


def test_out_that_is_a_file(pair, tmp_path, capsys):
    ref_path, test_path, _, _ = pair
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        compare([ref_path, test_path, "--out", tmp_path / "file"], capsys)


@pytest.mark.parametrize("value", ["nan", "inf", "bright"])
def test_bad_exposure_is_a_usage_error(value, pair, capsys):
    ref_path, test_path, _, _ = pair
    with pytest.raises(SystemExit) as exc:
        _parse([ref_path, test_path, "--exposure", value])
    assert exc.value.code == 2


def test_through_the_fxval_command(tmp_path):
    """`fxval compare` as a user types it: a table and exit 0, or one line and exit 2."""
    import subprocess
    import sys

    from fxval.imageio import write_exr

    a, b, c = tmp_path / "a.exr", tmp_path / "b.exr", tmp_path / "c.exr"
    rng = np.random.default_rng(1)
    img = rng.random((36, 64, 3)).astype(np.float32)
    write_exr(a, img)
    write_exr(b, img * 1.01)
    write_exr(c, img[:18, :32])
    ok = subprocess.run([sys.executable, "-m", "fxval.cli", "compare", str(a), str(b)], capture_output=True, text=True)
    assert ok.returncode == 0 and "relmse" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "fxval.cli", "compare", str(a), str(c), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "differ in size" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "o").exists()
