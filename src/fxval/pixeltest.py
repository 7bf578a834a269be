"""Statistical acceptance of an exactness claim: a per-pixel test of "the realtime image equals the
expectation of the reference", with a known false-alarm rate, as Mitsuba 3 tests its own renders (a Z-test
per pixel against a variance image, Sidak-corrected over the pixels).

The reference's per-pixel variance comes from the two references every case already renders (the reference
and its noise-floor twin, independent seeds): the squared difference of the two, ``(a - b)^2 / 2``, is an
unbiased estimate of one reference's variance with one degree of freedom; pooled over a small neighbourhood
(:data:`NEIGHBOURHOOD` pixels a side, inside the interior mask where the variance changes slowly) it has
``NEIGHBOURHOOD^2``. It is the variance of the estimator as rendered (stratified samples included, which an
i.i.d. per-sample variance would overstate) and costs no render. The test compares the realtime image with
the mean of the two, ``(a + b) / 2`` (variance ``s^2 / 2``; for Gaussian noise independent of ``a - b``),
so the statistic is Student's t with ``NEIGHBOURHOOD^2`` degrees of freedom.

The realtime side is not the expectation to the last bit: it shades a 4x4 grid of points per pixel where
the reference integrates the pixel's footprint, in float32 GL arithmetic, with GL's interpolation of the
vertex normals (where a spotlight's falloff ramps down to its cutoff the two sides differ by a small
absolute amount, large beside the small value there). What an effect declares as that known, systematic
difference (:class:`PixelTest`'s ``tolerance``) is the null hypothesis's margin, relative to the pixel's
value and to the image's mean over the mask: a pixel fails when ``|realtime - mean| - tolerance * (|mean| +
image mean)`` exceeds what the reference's noise explains. At the margin's edge the test's size is at
most ``alpha`` (the excess over the margin is at most ``(1 + tolerance) |mean - expectation|``), so a case
whose realtime is within the margin everywhere fails with probability at most ``alpha``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter
# Student's t from scipy.special, not scipy.stats: importing scipy.stats alone adds more resident memory to
# a run than the rest of SciPy it loads.
from scipy.special import stdtr

ALPHA = 0.01  # the family-wise false-alarm rate of a case's test, over all its pixels and channels
NEIGHBOURHOOD = 5  # pixels a side pooled for the variance: 25 degrees of freedom


@dataclass(frozen=True)
class PixelTest:
    """An effect's claim that its realtime image is the expectation of its reference, within ``tolerance``
    (relative) for the systematic differences named in ``why``."""

    tolerance: float
    why: str
    alpha: float = ALPHA

    def __post_init__(self):
        if not (0.0 <= self.tolerance < 1.0):
            raise ValueError(f"pixel test tolerance {self.tolerance!r}: expected 0 <= tolerance < 1")
        if not (0.0 < self.alpha < 1.0):
            raise ValueError(f"pixel test alpha {self.alpha!r}: expected 0 < alpha < 1")


@dataclass(frozen=True)
class PixelTestResult:
    """The test over a mask: the largest statistic, its family-wise p-value (Sidak), the fraction of the
    tests (pixels x channels) that fail at the corrected level, and a map of where (per pixel, the
    strongest channel's evidence as a multiple of the corrected level's, in -log10 p: 1 and above fail)."""

    statistic: float
    p_value: float
    fail_fraction: float
    tests: int
    alpha: float
    tolerance: float
    evidence: np.ndarray  # float32 (H, W), 0 outside the mask

    def figures(self) -> dict[str, float]:
        return {"pixel_test_statistic": self.statistic, "pixel_test_p_value": self.p_value,
                "pixel_test_fail_fraction": self.fail_fraction}


def sidak_level(alpha: float, tests: int) -> float:
    """The per-test level at which ``tests`` independent tests fail together with probability ``alpha``."""
    return -math.expm1(math.log1p(-alpha) / tests)


def reference_variance(reference: np.ndarray, twin: np.ndarray, size: int = NEIGHBOURHOOD) -> np.ndarray:
    """One reference's per-pixel variance (float64, per channel), from it and its independent twin, pooled
    over ``size`` x ``size`` pixels."""
    d = np.asarray(reference, dtype=np.float64) - np.asarray(twin, dtype=np.float64)
    one_channel = d.ndim == 2
    spread = d * d / 2.0
    pooled = uniform_filter(spread, size=(size, size) if one_channel else (size, size, 1), mode="reflect")
    return np.maximum(pooled, 0.0)  # uniform_filter's running sums can leave -0.0 and -1e-30


def pixel_test(realtime: np.ndarray, reference: np.ndarray, twin: np.ndarray, mask: np.ndarray | None, *,
               tolerance: float, alpha: float = ALPHA, size: int = NEIGHBOURHOOD,
               tested_variance: np.ndarray | None = None) -> PixelTestResult:
    """Test ``realtime`` against the expectation of the reference estimated by ``reference`` and ``twin``
    (two independent renders of equal samples) on ``mask`` (None: every pixel). ``tested_variance``: the
    per-pixel variance of ``realtime`` itself where it is an estimate too (None: 0, a realtime frame).

    Fails closed: a pixel whose statistic cannot be computed (NaN) fails, and so does a mask with no pixel
    (``ValueError``: nothing would be tested).
    """
    realtime, reference, twin = (np.asarray(x, dtype=np.float64) for x in (realtime, reference, twin))
    if not (realtime.shape == reference.shape == twin.shape):
        raise ValueError(f"pixel test: shapes {realtime.shape}, {reference.shape}, {twin.shape} differ")
    h, w = realtime.shape[:2]
    where = np.ones((h, w), bool) if mask is None else np.asarray(mask, bool)
    if not where.any():
        raise ValueError("pixel test: the mask selects no pixel")
    mean = (reference + twin) / 2.0
    variance_of_mean = reference_variance(reference, twin, size) / 2.0
    if tested_variance is not None:
        variance_of_mean = variance_of_mean + np.asarray(tested_variance, dtype=np.float64)
    scale = np.abs(mean[where]).mean(axis=0)  # per channel: the image's mean over the mask
    excess = np.abs(realtime - mean) - tolerance * (np.abs(mean) + scale)
    sigma = np.sqrt(variance_of_mean)
    with np.errstate(divide="ignore", invalid="ignore"):
        statistic = np.where(excess > 0.0, excess / sigma, 0.0) / (1.0 + tolerance)
    statistic = np.where(np.isnan(excess) | np.isnan(statistic), np.inf, statistic)  # unmeasurable fails
    if statistic.ndim == 2:
        statistic = statistic[..., None]
    inside = statistic[where]  # (pixels, channels)
    tests = inside.size
    level = sidak_level(alpha, tests)
    p = 2.0 * stdtr(size * size, -inside)  # Student's t, two-sided: 2 P(T < -|t|)
    p_min = float(p.min())
    family_p = -math.expm1(tests * math.log1p(-p_min)) if p_min < 1.0 else 1.0
    evidence = np.zeros((h, w), np.float32)
    strongest = -np.log10(np.maximum(p.min(axis=-1), 1e-300)) / -math.log10(level)
    evidence[where] = strongest.astype(np.float32)
    return PixelTestResult(statistic=float(inside.max()), p_value=float(family_p),
                           fail_fraction=float(np.mean(p < level)), tests=int(tests), alpha=alpha,
                           tolerance=tolerance, evidence=evidence)
