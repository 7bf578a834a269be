"""The viewer's data (fxval.viewdata): half floats, row-filtered and deflated, in a script file (unfiltered
half floats and RGBE in a lossless WebP for reports written before); the obtained images of a case as
files (half-float EXRs, float32 with --exr)."""

from __future__ import annotations

import base64
import zlib

import numpy as np
import pytest
from PIL import Image

from fxval.compare import tonemap
from fxval.imageio import exr_precision, read_image
from fxval.viewdata import (
    HALF_MAX,
    copy_view,
    decode,
    decode_half,
    decode_rgbe,
    encode_half,
    encode_rgbe,
    read_view,
    write_case_obtained,
    write_obtained,
    write_view,
)


def _hdr(shape=(37, 53)) -> np.ndarray:
    rng = np.random.default_rng(7)
    # Eight decades of radiance, and exact zeros: what a lit frame with bloom and shadows holds.
    img = np.exp(rng.uniform(np.log(1e-4), np.log(1e4), (*shape, 3))).astype(np.float32)
    img[:3] = 0.0
    return img


def test_rgbe_keeps_a_third_of_a_percent_of_the_brightest_channel():
    img = _hdr()
    back = decode_rgbe(encode_rgbe(img))
    peak = img.max(axis=-1, keepdims=True)
    assert np.all(np.abs(back - img) <= peak / 256 + 1e-30)
    assert np.all(back[:3] == 0.0)
    # Each channel rounds to the middle of its mantissa step: no bias worse than half a step.
    lit = peak[..., 0] > 0
    assert abs(float(np.mean((back - img)[lit] / peak[lit]))) < 1 / 512


def test_negative_and_non_finite_values_are_black():
    img = np.array([[[-1.0, np.nan, np.inf], [0.5, 0.25, 0.125]]], dtype=np.float32)
    back = decode_rgbe(encode_rgbe(img))
    assert np.all(back[0, 0] == 0.0)
    assert np.allclose(back[0, 1], [0.5, 0.25, 0.125], rtol=0, atol=0.5 / 256)  # half a step of the peak


def test_half_keeps_each_value_to_a_2048th():
    img = _hdr()
    img[5, 5] = [-0.25, -1e3, 0.0]  # a signed difference keeps its sign
    back = decode_half(encode_half(img), img.shape)
    assert back.dtype == np.float32 and back.shape == img.shape
    normal = np.abs(img) >= 2.0 ** -14  # below it, half floats are subnormal: absolute steps of 2**-24
    assert np.all(np.abs(back - img)[normal] <= np.abs(img)[normal] / 2048)
    assert np.all(np.abs(back - img)[~normal] <= 2.0 ** -25)
    assert np.all(back[:3] == 0.0) and np.array_equal(back[5, 5], [-0.25, -1000.0, 0.0])


def test_half_writes_nan_as_zero_and_clamps_to_the_half_range():
    img = np.array([[[np.nan, np.inf, -np.inf], [1e6, -1e6, 65504.0]]], dtype=np.float32)
    back = decode_half(encode_half(img), img.shape)
    assert np.array_equal(back, [[[0.0, HALF_MAX, -HALF_MAX], [HALF_MAX, -HALF_MAX, HALF_MAX]]])


@pytest.mark.parametrize("grey", [False, True])
def test_view_script_round_trip(tmp_path, grey):
    img = _hdr()[..., 0] if grey else _hdr()
    path = tmp_path / "ref.view.js"
    write_view(path, "references/ref.view.js", img)
    text = path.read_text()
    assert text.startswith('fxvalView("references/ref.view.js", {') and '"encoding": "half"' in text
    name, record = read_view(path)
    assert name == "references/ref.view.js"
    assert (record["width"], record["height"], record["channels"]) == (53, 37, 1 if grey else 3)
    back = decode(record)
    assert np.array_equal(back, img.astype(np.float16).astype(np.float32))  # nothing lost but the rounding


def test_rgbe_scripts_of_older_reports_still_decode(tmp_path):
    img = _hdr()
    write_view(tmp_path / "ref.view.js", "ref", img, encoding="rgbe")
    record = read_view(tmp_path / "ref.view.js")[1]
    assert record["encoding"] == "rgbe" and "data:image/webp;base64," in record["image"]
    assert np.array_equal(decode(record), decode_rgbe(encode_rgbe(img)))  # the WebP is lossless


def test_copy_view_registers_the_copy_under_its_own_name(tmp_path):
    source = tmp_path / "old" / "realtime.view.js"
    source.parent.mkdir()
    write_view(source, "cases/a/realtime.view.js", _hdr())
    before = source.read_bytes()
    copy_view(source, tmp_path / "copy.view.js", "since/cases/a/realtime.view.js")
    name, record = read_view(tmp_path / "copy.view.js")
    assert name == "since/cases/a/realtime.view.js"
    assert np.array_equal(decode(record), decode(read_view(source)[1]))
    assert source.read_bytes() == before


def _within_half(back: np.ndarray, exact: np.ndarray) -> bool:
    """Each value to a 2048th of itself (half's 11 significant bits), or 2**-25 where half is subnormal."""
    normal = np.abs(exact) >= 2.0 ** -14
    return bool(np.all(np.abs(back - exact)[normal] <= np.abs(exact)[normal] / 2048)
                and np.all(np.abs(back - exact)[~normal] <= 2.0 ** -25))


def test_obtained_images_are_half_float_exrs_and_display_pngs(tmp_path):
    realtime = _hdr()
    names = write_obtained(tmp_path, side="realtime", stem="realtime", image=realtime)
    assert names == {"realtime": "realtime.exr", "realtime_png": "realtime.png"}
    back = read_image(tmp_path / names["realtime"])
    assert exr_precision(tmp_path / names["realtime"]) == "half"
    assert np.array_equal(back, realtime.astype(np.float16).astype(np.float32)) and _within_half(back, realtime)
    shown = np.asarray(Image.open(tmp_path / names["realtime_png"]).convert("RGB")) / 255.0  # display values
    assert np.abs(shown - tonemap(realtime)).max() <= 0.5 / 255 + 1e-6


def test_exact_obtained_images_are_float32(tmp_path):
    reference = _hdr()[::-1].copy()
    names = write_obtained(tmp_path, side="reference", stem="direct-calibration", image=reference, exact=True)
    assert names == {"reference": "direct-calibration.exr", "reference_png": "direct-calibration.png"}
    assert exr_precision(tmp_path / names["reference"]) == "float"
    assert np.array_equal(read_image(tmp_path / names["reference"]), reference)


def test_an_image_beyond_half_range_is_stored_as_float32_not_clipped(tmp_path):
    realtime = _hdr()
    realtime[7, 7] = [1e5, 0.5, 70000.0]  # a sun's pixel: beyond 65504, a half would be infinity
    write_obtained(tmp_path, side="realtime", stem="realtime", image=realtime)
    assert exr_precision(tmp_path / "realtime.exr") == "float"
    assert np.array_equal(read_image(tmp_path / "realtime.exr"), realtime)


@pytest.mark.parametrize("exact", [False, True])
def test_the_flip_map_is_an_exr_only_with_exact(tmp_path, exact):
    flip = np.linspace(0.0, 1.0, 37 * 53, dtype=np.float32).reshape(37, 53)
    names = write_case_obtained(tmp_path, realtime=_hdr(), flip_map=flip, exact=exact)
    expected = {"realtime": "realtime.exr", "realtime_png": "realtime.png"}
    assert names == ({**expected, "error_exr": "error.exr"} if exact else expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names.values())
    if exact:
        assert np.array_equal(read_image(tmp_path / "error.exr")[..., 0], flip)


def _unfiltered_half(values: np.ndarray) -> str:
    """The ``half`` data of reports before the row filter: byte planes of the half floats, deflated."""
    planes = values.astype("<f2").reshape(-1).view(np.uint8).reshape(-1, 2).T
    return base64.b64encode(zlib.compress(np.ascontiguousarray(planes).tobytes(), 6)).decode("ascii")


def test_half_records_without_a_row_filter_still_decode():
    img = _hdr()
    record = {"width": 53, "height": 37, "encoding": "half", "channels": 3, "data": _unfiltered_half(img)}
    assert np.array_equal(decode(record), img.astype(np.float16).astype(np.float32))
    with pytest.raises(ValueError, match="unknown row filter 'paeth'"):
        decode({**record, "filter": "paeth"})


def test_the_row_filter_makes_a_rendering_smaller():
    # A lit wall: smooth in both directions with a little noise, as a rendering's rows resemble each other.
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:180, 0:320].astype(np.float32)
    img = (np.exp(-((x - 160) ** 2 + (y - 60) ** 2) / 8000.0)[..., None] * [2.0, 1.5, 1.0]
           * (1 + 0.002 * rng.standard_normal((180, 320, 1)))).astype(np.float32)
    filtered, unfiltered = len(encode_half(img)), len(_unfiltered_half(img))
    assert filtered < 0.8 * unfiltered, (filtered, unfiltered)
    assert np.array_equal(decode_half(encode_half(img), img.shape), img.astype(np.float16).astype(np.float32))


def test_unorm8_for_maps_in_0_1(tmp_path):
    flip = np.linspace(0.0, 1.0, 20 * 30).reshape(20, 30)  # a mask's encoding
    write_view(tmp_path / "flip.view.js", "flip", flip, encoding="unorm8")
    back = decode(read_view(tmp_path / "flip.view.js")[1])
    assert back.shape == (20, 30) and np.abs(back - flip).max() <= 0.5 / 255 + 1e-7


def test_unknown_encoding():
    with pytest.raises(ValueError, match="unknown view encoding 'png16'"):
        write_view("x.js", "x", np.zeros((2, 2)), encoding="png16")
