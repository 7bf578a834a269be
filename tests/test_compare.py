"""Tests for fxval.compare (metrics, error maps) and fxval.imageio (files)."""

from __future__ import annotations

import dataclasses
import math
import os
import struct
import zlib

import imageio.v3 as iio
import numpy as np
import pytest

from fxval import compare
from fxval.compare import (
    Metrics,
    compute_metrics,
    error_map_image,
    error_map_png,
    error_thumbnail_png,
    flip,
    non_finite,
    psnr,
    relmse,
    rmse,
    ssim,
    tonemap,
)
from fxval.errors import InputError
from fxval.imageio import read_image, srgb_decode, srgb_encode, write_exr, write_png

# ---------------------------------------------------------------------------
# Fixtures: small deterministic images
# ---------------------------------------------------------------------------


def gradient(h: int = 32, w: int = 48) -> np.ndarray:
    """Linear RGB ramp: R along x, G along y, B constant; values in [0, 0.8]."""
    y, x = np.mgrid[0:h, 0:w]
    return (np.stack([x / (w - 1), y / (h - 1), np.full(x.shape, 0.5)], axis=-1) * 0.8).astype(np.float32)


def gradient_with_square() -> tuple[np.ndarray, np.ndarray]:
    """The gradient, and a copy with an 8x8 square 1.5x brighter at rows 8-15, cols 30-37."""
    ref = gradient()
    test = ref.copy()
    test[8:16, 30:38] *= 1.5
    return ref, test


def left_mask(cols: int = 16, h: int = 32, w: int = 48) -> np.ndarray:
    mask = np.zeros((h, w), dtype=bool)
    mask[:, :cols] = True
    return mask


# ---------------------------------------------------------------------------
# sRGB transfer functions and the tonemap
# ---------------------------------------------------------------------------


def test_srgb_known_values():
    # Standard sRGB values: encode(0.5) = 1.055 * 0.5**(1/2.4) - 0.055,
    # decode(0.5) = (0.555 / 1.055)**2.4, and the segment joint at 0.0031308.
    assert srgb_encode(np.float64(0.5)) == pytest.approx(0.7353569830524495, abs=1e-12)
    assert srgb_decode(np.float64(0.5)) == pytest.approx(0.21404114048223255, abs=1e-12)
    assert srgb_encode(np.float64(0.0031308)) == pytest.approx(0.0031308 * 12.92, abs=1e-12)
    assert srgb_encode(np.float64(0.001)) == pytest.approx(0.01292, abs=1e-12)
    np.testing.assert_allclose(srgb_encode(np.array([0.0, 1.0])), [0.0, 1.0], atol=1e-12)


def test_srgb_round_trip_and_dtype():
    x = np.linspace(0.0, 1.0, 1001, dtype=np.float32)
    enc = srgb_encode(x)
    assert enc.dtype == np.float32
    np.testing.assert_allclose(srgb_decode(enc), x, atol=1e-6)
    assert np.all(np.diff(enc) > 0)  # strictly increasing


def test_tonemap_exposure_and_clamps():
    hdr = np.array([[[-1.0, 0.25, 4.0]]], dtype=np.float32)
    out = tonemap(hdr, exposure=1.0)  # x2: -2 -> 0, 0.5 -> encode(0.5), 8 -> 1
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[0, 0], [0.0, 0.7353569830524495, 1.0], atol=1e-6)
    np.testing.assert_allclose(tonemap(hdr), [[[0.0, srgb_encode(0.25), 1.0]]], atol=1e-6)


# ---------------------------------------------------------------------------
# Linear HDR metrics: analytic values
# ---------------------------------------------------------------------------


def offset_pair(delta: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Reference with channels 0.1, 0.5, 1.0 everywhere; test = reference + delta."""
    ref = np.empty((16, 16, 3), dtype=np.float64)
    ref[:] = [0.1, 0.5, 1.0]
    return ref, ref + delta


def test_rmse_and_psnr_of_constant_offset():
    ref, test = offset_pair(0.1)
    # MSE = 0.1**2 everywhere, so RMSE = 0.1 and PSNR = 20 log10(1 / 0.1) = 20 dB.
    assert rmse(ref, test) == pytest.approx(0.1, rel=1e-12)
    assert psnr(ref, test, data_range=1.0) == pytest.approx(20.0, rel=1e-12)
    # PSNR with peak 2: 10 log10(4 / 0.01) = 26.0206 dB.
    assert psnr(ref, test, data_range=2.0) == pytest.approx(10 * math.log10(400.0), rel=1e-12)


def test_relmse_of_constant_offset():
    ref, test = offset_pair(0.1)
    # By hand: mean over channels of 0.01 / (y**2 + 0.01) for y = 0.1, 0.5, 1.0
    # = (0.5 + 0.0384615 + 0.0099010) / 3 = 0.1827875
    expected = (0.5 + 0.01 / 0.26 + 0.01 / 1.01) / 3
    assert relmse(ref, test) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.1827875, abs=1e-7)
    # Larger epsilon, smaller relMSE: (0.01/1.01 + 0.01/1.25 + 0.01/2) / 3.
    assert relmse(ref, test, epsilon=1.0) == pytest.approx((0.01 / 1.01 + 0.01 / 1.25 + 0.01 / 2) / 3, rel=1e-12)


def test_identical_images():
    ref = gradient()
    assert rmse(ref, ref) == 0.0
    assert relmse(ref, ref) == 0.0
    assert psnr(ref, ref, data_range=1.0) == math.inf
    assert ssim(ref, ref, data_range=1.0) == pytest.approx(1.0, abs=1e-9)
    mean, error_map = flip(ref, ref)
    assert mean == 0.0
    assert error_map.shape == ref.shape[:2]
    assert np.all(error_map == 0)


def test_linear_metrics_ignore_tonemap_range():
    # Both images clip to white on display, but differ in linear HDR.
    ref = np.full((16, 16, 3), 4.0)
    test = np.full((16, 16, 3), 5.0)
    assert rmse(ref, test) == pytest.approx(1.0)
    assert relmse(ref, test) == pytest.approx(1.0 / 16.01)
    assert ssim(ref, test, data_range=1.0) == pytest.approx(1.0, abs=1e-9)
    assert flip(ref, test)[0] == 0.0
    # ...until the exposure brings them into range.
    assert flip(ref, test, exposure=-3.0)[0] > 0.01


# ---------------------------------------------------------------------------
# SSIM and FLIP
# ---------------------------------------------------------------------------


def test_ssim_of_constant_images_is_analytic():
    # Flat images have zero variance, so SSIM = (2ab + C1) / (a^2 + b^2 + C1)
    # with a, b the tonemapped values and C1 = (0.01 * data_range)^2.
    ref = np.full((16, 16, 3), 0.2)
    test = np.full((16, 16, 3), 0.3)
    a, b = float(tonemap(np.float64(0.2))), float(tonemap(np.float64(0.3)))
    c1 = 0.01**2
    expected = (2 * a * b + c1) / (a * a + b * b + c1)
    assert ssim(ref, test, data_range=1.0) == pytest.approx(expected, abs=1e-6)
    assert expected < 0.99


def test_ssim_of_noisy_copy_is_lower():
    ref = gradient()
    rng = np.random.default_rng(1)
    noisy = ref + rng.normal(0.0, 0.05, ref.shape).astype(np.float32)
    value = ssim(ref, noisy, data_range=1.0)
    assert 0.0 < value < 0.95
    # More noise, lower SSIM.
    noisier = ref + rng.normal(0.0, 0.2, ref.shape).astype(np.float32)
    assert ssim(ref, noisier, data_range=1.0) < value


def test_ssim_requires_data_range_and_7x7():
    ref = gradient()
    with pytest.raises(TypeError):
        ssim(ref, ref)  # data_range has no default
    with pytest.raises(ValueError, match="data_range"):
        ssim(ref, ref, data_range=0.0)
    with pytest.raises(InputError, match="at least 7x7 pixels, got 5x4"):
        ssim(ref[:4, :5], ref[:4, :5], data_range=1.0)


def test_flip_pinned_value():
    ref, test = gradient_with_square()
    mean, error_map = flip(ref, test)
    # Pinned: computed once with flip-evaluator 1.7 (LDR, default 67 ppd) on
    # this deterministic pair; mean of the float32 map in float64.
    assert mean == pytest.approx(0.03305440558469878, rel=1e-5)
    assert error_map.dtype == np.float32 and error_map.shape == (32, 48)
    assert float(error_map.max()) > 0.3
    # The error map's mean is the returned mean.
    assert float(error_map.mean(dtype=np.float64)) == pytest.approx(mean, rel=1e-9)


# ---------------------------------------------------------------------------
# Masks
# ---------------------------------------------------------------------------


def test_mask_excluding_the_error_hides_it():
    ref, test = gradient_with_square()  # error only in cols 30-37
    mask = left_mask(16)  # cols 0-15: beyond SSIM's window and FLIP's filters
    assert rmse(ref, test) > 0.04
    assert rmse(ref, test, mask=mask) == 0.0
    assert relmse(ref, test, mask=mask) == 0.0
    assert psnr(ref, test, data_range=1.0, mask=mask) == math.inf
    assert ssim(ref, test, data_range=1.0) < 0.95
    assert ssim(ref, test, data_range=1.0, mask=mask) == pytest.approx(1.0, abs=1e-9)
    assert flip(ref, test)[0] > 0.03
    assert flip(ref, test, mask=mask)[0] == 0.0


def test_mask_on_the_error_raises_it():
    ref, test = gradient_with_square()
    mask = np.zeros((32, 48), dtype=bool)
    mask[8:16, 30:38] = True  # exactly the changed square
    # Inside the square test = 1.5 ref, so RMSE = 0.5 * RMS(ref over the square).
    expected = 0.5 * math.sqrt(np.mean(ref[8:16, 30:38].astype(np.float64) ** 2))
    assert rmse(ref, test, mask=mask) == pytest.approx(expected, rel=1e-6)
    assert rmse(ref, test, mask=mask) > rmse(ref, test)
    assert flip(ref, test, mask=mask)[0] > flip(ref, test)[0]


def test_bad_masks():
    ref = gradient()
    with pytest.raises(InputError, match=r"^mask is 10x5 but the images are 48x32$"):
        rmse(ref, ref, mask=np.ones((5, 10), dtype=bool))
    with pytest.raises(InputError, match="no pixels"):
        rmse(ref, ref, mask=np.zeros((32, 48), dtype=bool))
    with pytest.raises(InputError, match="boolean"):
        rmse(ref, ref, mask=np.ones((32, 48), dtype=np.float32))


# ---------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------


def test_size_mismatch_message():
    ref = np.zeros((360, 640, 3), dtype=np.float32)
    test = np.zeros((180, 320, 3), dtype=np.float32)
    for call in (
        lambda: rmse(ref, test),
        lambda: psnr(ref, test, data_range=1.0),
        lambda: relmse(ref, test),
        lambda: ssim(ref, test, data_range=1.0),
        lambda: flip(ref, test),
        lambda: compute_metrics(ref, test),
    ):
        with pytest.raises(InputError) as info:
            call()
        assert str(info.value) == "images differ in size: reference 640x360, test 320x180"


def test_non_finite_pixels_are_named_and_counted():
    ref = gradient()
    test = ref.copy()
    test[0, 0, 0] = np.nan
    test[3, 4, :] = np.inf  # one pixel, three channels
    with pytest.raises(InputError) as info:
        compute_metrics(ref, test)
    assert str(info.value) == "test image has 2 non-finite pixels (NaN or Inf)"
    with pytest.raises(InputError, match=r"^reference image has 1 non-finite pixel \(NaN or Inf\)$"):
        rmse(np.full((1, 1, 3), np.nan), np.zeros((1, 1, 3)))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_non_finite_finds_every_nan_and_inf_also_where_a_sum_would_overflow(dtype):
    """non_finite first tests the sum of the values: huge finite values whose sum overflows, and +Inf and
    -Inf that cancel into a NaN, must still give the exact count."""
    big = np.full((6, 7, 3), np.finfo(dtype).max / 2, dtype=dtype)
    assert non_finite(big, "big") is None
    big[2, 3, 1], big[4, 5, 0], big[4, 5, 2] = np.inf, -np.inf, np.nan
    assert non_finite(big, "big", locate=True) == ("big has 2 non-finite pixels (NaN or Inf) of 42, "
                                                   "the first at x=3, y=2")
    assert non_finite(np.zeros((2, 2, 3), np.uint8), "png") is None


def test_non_rgb_input():
    with pytest.raises(InputError, match="HxWx3"):
        rmse(np.zeros((8, 8)), np.zeros((8, 8)))


# ---------------------------------------------------------------------------
# compute_metrics
# ---------------------------------------------------------------------------


def test_compute_metrics_matches_the_single_metrics():
    ref, test = gradient_with_square()
    metrics, flip_map = compute_metrics(ref, test, exposure=0.5)
    assert isinstance(metrics, Metrics)
    peak = float(ref.max())  # PSNR peak = max of the reference
    assert metrics.psnr == pytest.approx(psnr(ref, test, data_range=peak))
    assert metrics.ssim == pytest.approx(ssim(ref, test, data_range=1.0, exposure=0.5))
    assert metrics.rmse == pytest.approx(rmse(ref, test))
    assert metrics.relmse == pytest.approx(relmse(ref, test, epsilon=0.01))
    mean, error_map = flip(ref, test, exposure=0.5)
    assert metrics.flip == pytest.approx(mean)
    np.testing.assert_array_equal(flip_map, error_map)
    assert list(metrics.as_dict()) == ["ssim", "psnr", "rmse", "relmse", "flip"]
    assert metrics.as_dict()["rmse"] == metrics.rmse
    with pytest.raises(dataclasses.FrozenInstanceError):
        metrics.ssim = 0.0  # type: ignore[misc]


def test_compute_metrics_psnr_peak_is_taken_over_the_mask():
    ref, test = gradient_with_square()
    mask = np.zeros((32, 48), dtype=bool)
    mask[4:20, 24:44] = True
    metrics, _ = compute_metrics(ref, test, mask=mask)
    peak = float(ref[mask].max())
    assert peak < float(ref.max())
    assert metrics.psnr == pytest.approx(psnr(ref, test, data_range=peak, mask=mask))


def test_compute_metrics_rejects_black_reference():
    black = np.zeros((16, 16, 3))
    with pytest.raises(InputError, match="no positive value"):
        compute_metrics(black, black + 0.1)


# ---------------------------------------------------------------------------
# Error maps
# ---------------------------------------------------------------------------


def test_error_map_image_uses_the_colormap():
    import matplotlib

    error = np.array([[0.0, 0.25, 0.5, 2.0]])
    picture = error_map_image(error, vmax=0.5)
    assert picture.dtype == np.uint8 and picture.shape == (1, 4, 3)
    magma = matplotlib.colormaps["magma"]
    np.testing.assert_array_equal(picture[0, 0], magma(0.0, bytes=True)[:3])
    np.testing.assert_array_equal(picture[0, 1], magma(0.5, bytes=True)[:3])
    np.testing.assert_array_equal(picture[0, 2], magma(1.0, bytes=True)[:3])
    np.testing.assert_array_equal(picture[0, 3], picture[0, 2])  # clipped at vmax
    with pytest.raises(ValueError):
        error_map_image(error, vmax=0.0)


def test_error_map_png_adds_a_bar_and_keeps_pixels(tmp_path):
    _, error_map = flip(*gradient_with_square())
    path = tmp_path / "flip.png"
    error_map_png(path, error_map, vmax=0.5, label="FLIP")
    png = iio.imread(path)
    h, w = error_map.shape
    assert png.shape[1] == w and png.shape[0] > h and png.shape[2] == 3
    # The picture is copied 1:1 above the bar.
    np.testing.assert_array_equal(png[:h], error_map_image(error_map, vmax=0.5))
    bar = png[h:]
    assert len(np.unique(bar.reshape(-1, 3), axis=0)) > 10  # colours and text were drawn
    assert os.listdir(tmp_path) == ["flip.png"]


def test_error_thumbnail_keeps_the_largest_error_of_each_block(tmp_path):
    error = np.zeros((360, 640), dtype=np.float32)
    error[100, 333] = 0.9  # one pixel: a box filter would dilute it to 0.9 / 16
    path = tmp_path / "thumbnail.png"
    error_thumbnail_png(path, error, vmax=1.0)
    png = iio.imread(path)
    assert png.shape[:2] == (90, 160)  # blocks of 4: 640 / 4 = 160 <= 192 wide
    expected = np.zeros((90, 160), dtype=np.float32)
    expected[100 // 4, 333 // 4] = 0.9
    np.testing.assert_array_equal(png[..., :3], error_map_image(expected, vmax=1.0))
    # A width the blocks do not divide: the last block is cut short, nothing is dropped.
    error_thumbnail_png(path, np.full((37, 1001), 0.5, dtype=np.float32), vmax=1.0)
    assert iio.imread(path).shape[:2] == (7, 167)  # blocks of ceil(1001 / 192) = 6: ceil(37 / 6), ceil(1001 / 6)
    assert os.listdir(tmp_path) == ["thumbnail.png"]


# ---------------------------------------------------------------------------
# Image files
# ---------------------------------------------------------------------------


def test_exr_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(2)
    rgb = (rng.random((7, 9, 3)) * 100 - 10).astype(np.float32)  # HDR and negative values
    rgb[0, 0] = [1e-30, 65504.0, 3.0e38]
    path = tmp_path / "image.exr"
    write_exr(path, rgb)
    back = read_image(path)
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, rgb)
    assert os.listdir(tmp_path) == ["image.exr"]


def test_exr_single_channel_reads_as_grey(tmp_path):
    y = np.arange(12, dtype=np.float32).reshape(3, 4)
    write_exr(tmp_path / "y.exr", y)
    back = read_image(str(tmp_path / "y.exr"))
    assert back.shape == (3, 4, 3)
    for c in range(3):
        np.testing.assert_array_equal(back[:, :, c], y)


def test_png_round_trip_within_8_bit(tmp_path):
    rng = np.random.default_rng(3)
    display = rng.random((6, 10, 3)).astype(np.float32)
    path = tmp_path / "image.png"
    write_png(path, display)
    assert os.listdir(tmp_path) == ["image.png"]
    linear = read_image(path)
    assert linear.dtype == np.float32 and linear.shape == (6, 10, 3)
    # read_image decodes sRGB to linear; re-encoding gives the display values
    # back within half an 8-bit step.
    np.testing.assert_allclose(srgb_encode(linear), display, atol=0.5 / 255 + 1e-6)
    np.testing.assert_array_equal(iio.imread(path), np.round(display * 255).astype(np.uint8))


def test_png_8_bit_is_decoded_from_srgb(tmp_path):
    values = np.array([[[0, 128, 255]]], dtype=np.uint8)
    write_png(tmp_path / "v.png", values)
    np.testing.assert_allclose(read_image(tmp_path / "v.png")[0, 0], srgb_decode(np.array([0, 128, 255]) / 255.0), atol=1e-7)


def _png16(path, samples: np.ndarray, filters=(0, 1, 2, 3, 4)) -> None:
    """Encode a 16-bit PNG, row y with PNG filter type ``filters[y % len(filters)]``.

    Filtering uses the unfiltered bytes only, so it is easy to vectorise; the
    decoder has to undo it sequentially, which is what this exercises.
    """
    h, w, channels = samples.shape
    colour_type = {2: 4, 3: 2, 4: 6}[channels]
    raw = samples.astype(">u2").view(np.uint8).reshape(h, w * channels * 2).astype(np.int32)
    bpp = channels * 2
    left = np.zeros_like(raw)
    left[:, bpp:] = raw[:, :-bpp]
    up = np.zeros_like(raw)
    up[1:] = raw[:-1]
    upleft = np.zeros_like(raw)
    upleft[1:] = left[:-1]
    p = left + up - upleft
    pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - upleft)
    paeth = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
    predictors = [np.zeros_like(raw), left, up, (left + up) // 2, paeth]
    lines = b"".join(
        bytes([f]) + ((raw[y] - predictors[f][y]) % 256).astype(np.uint8).tobytes()
        for y, f in ((y, filters[y % len(filters)]) for y in range(h))
    )

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, colour_type, 0, 0, 0)
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(lines)) + chunk(b"IEND", b""))


@pytest.mark.parametrize("filters", [(0, 1, 2, 3, 4), (4, 3), (0, 1, 2)])
@pytest.mark.parametrize("channels", [3, 4, 2])
def test_png_16_bit_keeps_16_bits(tmp_path, channels, filters):
    # imageio's Pillow backend truncates 16-bit colour PNGs to 8 bits; read_image must not.
    rng = np.random.default_rng(4)
    samples = rng.integers(0, 65536, size=(11, 7, channels), dtype=np.uint16)
    _png16(tmp_path / "deep.png", samples, filters)
    linear = read_image(tmp_path / "deep.png")
    rgb = samples[:, :, :3] if channels >= 3 else np.repeat(samples[:, :, :1], 3, axis=2)
    expected = srgb_decode(rgb.astype(np.float32) / np.float32(65535.0))
    np.testing.assert_allclose(linear, expected, rtol=0, atol=1e-7)


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "image.exr"
    write_exr(path, np.ones((2, 2, 3), dtype=np.float32))

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_exr(path, np.zeros((2, 2, 3), dtype=np.float32))
    with pytest.raises(KeyboardInterrupt):
        write_png(tmp_path / "image.png", np.zeros((2, 2, 3)))
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ["image.exr"]  # no temp file, no partial PNG
    np.testing.assert_array_equal(read_image(path), np.ones((2, 2, 3), dtype=np.float32))


def test_write_to_missing_folder(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        write_exr(tmp_path / "nope" / "a.exr", np.zeros((2, 2, 3)))


def test_read_image_errors(tmp_path):
    missing = tmp_path / "missing.exr"
    with pytest.raises(InputError) as info:
        read_image(missing)
    assert str(info.value) == f"{missing}: file does not exist"

    with pytest.raises(InputError, match="is a folder"):
        read_image(tmp_path)

    jpg = tmp_path / "photo.jpg"
    jpg.write_bytes(b"\xff\xd8\xff")
    with pytest.raises(InputError, match=r"photo\.jpg: unsupported image format '\.jpg'"):
        read_image(jpg)

    fake_exr = tmp_path / "fake.exr"
    fake_exr.write_text("not an image")
    with pytest.raises(InputError, match=r"fake\.exr: not an OpenEXR image$"):
        read_image(fake_exr)

    fake_png = tmp_path / "fake.png"
    fake_png.write_text("not an image")
    with pytest.raises(InputError, match=r"fake\.png: not a PNG image$"):
        read_image(fake_png)

    good = tmp_path / "good.png"
    write_png(good, np.zeros((8, 8, 3)))
    truncated = tmp_path / "truncated.png"
    truncated.write_bytes(good.read_bytes()[:40])
    with pytest.raises(InputError, match=r"truncated\.png: cannot read PNG file") as info:
        read_image(truncated)
    assert "\n" not in str(info.value)

    exr = tmp_path / "good.exr"
    write_exr(exr, np.zeros((8, 8, 3)))
    truncated_exr = tmp_path / "truncated.exr"
    truncated_exr.write_bytes(exr.read_bytes()[:-20])
    with pytest.raises(InputError, match=r"truncated\.exr: cannot read OpenEXR file") as info:
        read_image(truncated_exr)
    assert "\n" not in str(info.value)


def test_read_exr_without_rgb_channels(tmp_path):
    import OpenEXR

    path = tmp_path / "depth.exr"
    z = np.zeros((4, 4), dtype=np.float32)
    with OpenEXR.File({}, {"Z": z, "depth.V": z}) as exr:
        exr.write(str(path))
    with pytest.raises(InputError, match=r"depth\.exr: OpenEXR file has no RGB channels .*found: Z, depth\.V$"):
        read_image(path)


def test_module_docstring_documents_conventions():
    doc = compare.__doc__
    assert "linear" in doc.lower() and "tonemap" in doc and "display" in doc.lower()
