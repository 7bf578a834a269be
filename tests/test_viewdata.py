"""The viewer's HDR data (fxval.viewdata): shared-exponent RGBE in a lossless WebP, in a script file."""

from __future__ import annotations

import numpy as np
import pytest

from fxval.viewdata import decode, decode_rgbe, encode_rgbe, read_view, write_view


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


@pytest.mark.parametrize("grey", [False, True])
def test_view_script_round_trip(tmp_path, grey):
    img = _hdr()[..., 0] if grey else _hdr()
    path = tmp_path / "ref.view.js"
    write_view(path, "references/ref.view.js", img)
    text = path.read_text()
    assert text.startswith('fxvalView("references/ref.view.js", {') and "data:image/webp;base64," in text
    name, record = read_view(path)
    assert name == "references/ref.view.js"
    assert (record["width"], record["height"], record["encoding"]) == (53, 37, "rgbe")
    back = decode(record)
    rgb = np.repeat(img[..., None], 3, axis=-1) if grey else img
    assert np.array_equal(back, decode_rgbe(encode_rgbe(rgb)))  # the WebP is lossless


def test_unorm8_for_maps_in_0_1(tmp_path):
    flip = np.linspace(0.0, 1.0, 20 * 30).reshape(20, 30)
    write_view(tmp_path / "flip.view.js", "flip", flip, encoding="unorm8")
    back = decode(read_view(tmp_path / "flip.view.js")[1])
    assert back.shape == (20, 30) and np.abs(back - flip).max() <= 0.5 / 255 + 1e-7


def test_unknown_encoding():
    with pytest.raises(ValueError, match="unknown view encoding 'png16'"):
        write_view("x.js", "x", np.zeros((2, 2)), encoding="png16")
