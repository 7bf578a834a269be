"""Bloom against the exact convolution with the optics' PSF: the PSFs and the convolution themselves, every
variant's thresholds, and variants that fail them."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import convolve2d

from fxval.optics import pixels_per_degree, psf_kernel, spencer
from fxval.reference.bloom import convolve
from fxval.testing import assert_passes, failed_metrics

RES = (640, 360)


@pytest.mark.parametrize("name", ["spencer", "gaussians"])
def test_psf_is_normalised_symmetric_and_falls_off(name):
    k = psf_kernel(name, (90, 160), pixels_per_degree(160, 75.0))
    assert k.shape == (179, 319)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(k, k[::-1, ::-1])
    row = k[89, 159:]
    assert np.all(np.diff(row) <= 0)


def test_spencer_psf_values():
    # Pinned from the formula of Spencer et al. 1995 (photopic): P(0) = 0.384*2.61e6 + 0.478*20.91/0.02^3
    # + 0.138*72.37/0.02^2, and at 1 degree the f0 term has vanished.
    assert spencer(0.0) == pytest.approx(0.384 * 2.61e6 + 0.478 * 20.91 / 0.02**3 + 0.138 * 72.37 / 0.02**2)
    assert spencer(1.0) == pytest.approx(0.478 * 20.91 / 1.02**3 + 0.138 * 72.37 / 1.02**2)


def test_fft_convolution_is_the_direct_sum():
    rng = np.random.default_rng(0)
    image = rng.random((23, 31, 3)).astype(np.float32)
    kernel = psf_kernel("spencer", (23, 31), 3.0)
    fast = convolve(image, kernel)
    for c in range(3):
        direct = convolve2d(image[..., c].astype(np.float64), kernel, mode="same")
        assert np.allclose(fast[..., c], direct, rtol=1e-5, atol=1e-7)


def test_convolution_conserves_energy_inside_the_kernel():
    h, w = 90, 160
    image = np.zeros((h, w, 3), np.float32)
    image[45, 80] = 1.0
    kernel = psf_kernel("spencer", (h, w), pixels_per_degree(w, 75.0))
    out = convolve(image, kernel)
    # Everything the kernel keeps inside the frame arrives; the rest scatters out of the image.
    inside = kernel[h - 1 - 45 : 2 * h - 1 - 45, w - 1 - 80 : 2 * w - 1 - 80].sum()
    assert out[..., 0].sum() == pytest.approx(inside, rel=1e-5)


def test_mipchain_beats_seed_and_conserves_energy(fxval_case):
    seed = fxval_case("bloom", "seed", mode="isolated", resolution=RES)
    mip = fxval_case("bloom", "mipchain", mode="isolated", resolution=RES)
    assert mip.figures["hdr_flip"] < seed.figures["hdr_flip"]
    assert mip.metrics["relmse"] < seed.metrics["relmse"] and mip.metrics["flip"] < seed.metrics["flip"]
    assert abs(mip.figures["energy_ratio"] - 1.0) < 0.01
    assert "plot_radial_profile" not in mip.images  # a picture for a report: this session writes none


def test_a_pyramid_too_short_for_the_halo_fails(fxval_case):
    case = fxval_case("bloom", "mipchain", mode="isolated", resolution=RES, params={"levels": 2})
    failed = failed_metrics(case)
    assert {"ssim", "flip", "figures.hdr_flip"} <= failed, failed


@pytest.mark.parametrize("variant", ["seed", "seed_high_threshold"])
def test_seed_with_too_much_strength_fails(fxval_case, variant):
    case = fxval_case("bloom", variant, mode="isolated", resolution=RES, params={"strength": 5.0})
    assert "relmse" in failed_metrics(case)
    with pytest.raises(AssertionError):
        assert_passes(case)


def test_inner_weighting_alone_on_atrium(fxval_case):
    """At the same higher threshold, the paper's other weighting changes the gather by little on `atrium`,
    whose sources are smooth cones (the paper had not tested it)."""
    outer = fxval_case("bloom", "seed_high_threshold", mode="isolated", resolution=RES)
    inner = fxval_case("bloom", "seed_inner_weighted", mode="isolated", resolution=RES)
    assert inner.metrics["relmse"] < outer.metrics["relmse"]
    assert abs(inner.figures["energy_ratio"] - outer.figures["energy_ratio"]) < 0.01
