"""Statistical acceptance of an exactness claim: a per-pixel test of "the realtime image equals the
expectation of the reference", with a known false-alarm rate, as Mitsuba 3 tests its own renders (a Z-test
per pixel against a variance image, Sidak-corrected over the pixels).

The reference's per-pixel variance comes from its samples: a reference that declares the output
:data:`SECOND_MOMENT` (each pixel's mean of its samples' squares, as ``reference/direct`` renders it) gives
each pixel's sample variance, ``second_moment - color^2``, and the variance of its estimate is that over the
samples (:func:`estimate_variance`; for stratified samples this overstates it, which makes the test
conservative, never liberal). A pixel where the integrand jumps (the edge of a spotlight's cone, a shadow's
edge) has a large variance of its own, whatever its neighbours have. The test compares the realtime image
with the mean of the reference and its noise-floor twin (independent seeds), whose variance is a quarter
of the sum of theirs, with Student's t of ``2 (spp - 1)`` degrees of freedom.

Without a second moment, the variance is the squared difference of the reference and its twin,
``(a - b)^2 / 2``, pooled over :data:`NEIGHBOURHOOD` pixels a side (:func:`reference_variance`). That
estimate misses a pixel whose estimator takes few values (a cone's edge crossing a pixel: two renders of
different seeds often agree there exactly), so its false-alarm rate is not the declared one; the second
moment is the variance to test with.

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
SECOND_MOMENT = "second_moment"  # the reference output of each pixel's mean of its samples' squares
FLOAT32_EPSILON = float(np.finfo(np.float32).eps)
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


def estimate_variance(color: np.ndarray, second_moment: np.ndarray, spp: int) -> np.ndarray:
    """The variance (float64, per channel) of a reference's per-pixel estimate ``color`` of ``spp`` samples
    whose mean square is ``second_moment``: their sample variance over their number, and at least the
    estimate's own rounding. Both are float32 sums of ``spp`` samples: where the samples barely differ,
    ``second_moment - color^2`` cancels to nothing, and the estimate is still only as exact as a float32
    sum of ``spp`` terms, about ``sqrt(spp)`` units in the last place of its value."""
    color = np.asarray(color, dtype=np.float64)
    sampled = np.maximum(np.asarray(second_moment, dtype=np.float64) - color * color, 0.0) / float(spp)
    rounding = (math.sqrt(spp) * FLOAT32_EPSILON * np.abs(color)) ** 2
    return np.maximum(sampled, rounding)


def pair_variance(reference, twin, reference_image: np.ndarray, twin_image: np.ndarray):
    """(the variance of the mean of two references' estimates, its degrees of freedom) from their second
    moments, or (None, None) where either has none: ``reference`` and ``twin`` are
    :class:`fxval.references.ReferenceResult` s, the images their compared outputs."""
    a, b = reference.images.get(SECOND_MOMENT), twin.images.get(SECOND_MOMENT)
    if a is None or b is None or a.shape != reference_image.shape or b.shape != twin_image.shape:
        return None, None
    variance = (estimate_variance(reference_image, a, reference.spp) + estimate_variance(twin_image, b, twin.spp))
    return variance / 4.0, (reference.spp - 1) + (twin.spp - 1)


def pixel_test(realtime: np.ndarray, reference: np.ndarray, twin: np.ndarray, mask: np.ndarray | None, *,
               tolerance: float, alpha: float = ALPHA, size: int = NEIGHBOURHOOD,
               tested_variance: np.ndarray | None = None, variance: np.ndarray | None = None,
               dof: int | None = None) -> PixelTestResult:
    """Test ``realtime`` against the expectation of the reference estimated by ``reference`` and ``twin``
    (two independent renders of equal samples) on ``mask`` (None: every pixel). ``tested_variance``: the
    per-pixel variance of ``realtime`` itself where it is an estimate too (None: 0, a realtime frame).
    ``variance``: the per-pixel variance of the mean of ``reference`` and ``twin`` (from their second moments,
    :func:`estimate_variance`), with ``dof`` degrees of freedom; None: pooled from their difference.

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
    if variance is None:
        variance_of_mean, dof = reference_variance(reference, twin, size) / 2.0, size * size
    else:
        variance_of_mean = np.asarray(variance, dtype=np.float64)
        if dof is None:
            raise ValueError("pixel test: a given variance needs its degrees of freedom")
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
    p = 2.0 * stdtr(dof, -inside)  # Student's t, two-sided: 2 P(T < -|t|)
    p_min = float(p.min())
    family_p = -math.expm1(tests * math.log1p(-p_min)) if p_min < 1.0 else 1.0
    evidence = np.zeros((h, w), np.float32)
    strongest = -np.log10(np.maximum(p.min(axis=-1), 1e-300)) / -math.log10(level)
    evidence[where] = strongest.astype(np.float32)
    return PixelTestResult(statistic=float(inside.max()), p_value=float(family_p),
                           fail_fraction=float(np.mean(p < level)), tests=int(tests), alpha=alpha,
                           tolerance=tolerance, evidence=evidence)
