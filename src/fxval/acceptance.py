"""How well the statistical acceptance of an exactness claim works: the per-pixel test's false-alarm rate
over many reference seeds, whether deliberately wrong realtime images fail it, and whether a reference
converges.

These render many references (two per seed, or a ladder of sample counts), so they are measured by
``benchmarks/bench_pixeltest.py`` and, small, by ``tests/test_pixeltest.py``, not in every run: a run's
cases test one reference pair each (:mod:`fxval.pixeltest`).

A reference converges when its error against an independent reference of twice the samples falls at least
as fast as 1/N: for an unbiased estimator of independent samples that error's expectation is
``1.5 var(one sample) / N``; stratified samples fall faster. A flat error (its log-log slope near 0) is an
estimator whose extra samples add nothing (a seed that is not used, passes that repeat one pattern) or a
bias that depends on N; :func:`check_converges` makes it an error, never a pass.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from fxval.cache import RenderCache
from fxval.errors import CaseError
from fxval.pixeltest import pixel_test, reference_variance

FIRST_SEED = 1000  # the seeds of these measurements, apart from a run's noise seeds (fxval.run.NOISE_SEEDS)
SLOPE_TOLERANCE = 0.25  # a converging reference's error falls with log-log slope at most -1 + this


@dataclass
class CaseImages:
    """What a case's per-pixel test reads that does not depend on the reference's seed."""

    realtime: np.ndarray
    mask: np.ndarray | None
    product: object  # fxval.references.ReferenceProduct
    geometry: object  # fxval.scene.geometry.SceneGeometry
    resolution: tuple[int, int]
    spp: int
    params: dict
    compared: str
    claim: object  # fxval.pixeltest.PixelTest


def case_images(effect_name: str, variant: str, scene: str, resolution: tuple[int, int], cache: RenderCache,
                quality: str = "draft") -> CaseImages:
    """The realtime image and mask of one case (rendered through :class:`fxval.run.Runner`, as a run does),
    with what renders its reference."""
    from fxval.references import product
    from fxval.run import Progress, Runner, plan

    runner = Runner(cache=cache, plots=False)
    try:
        (spec,) = plan([effect_name], scene=scene, variants=[variant], resolution=resolution, quality=quality)
        runner.check([spec])
        with Progress(True) as progress:
            work = runner.begin_case(spec, Path("."), progress)
        if work.error is not None:
            raise CaseError(work.error)
        eff = work.eff
        if eff.pixel_test is None:
            raise CaseError(f"effect '{effect_name}' declares no pixel test")
        prod = product(eff.reference)
        return CaseImages(realtime=work.out.image, mask=work.mask, product=prod, geometry=work.geometry,
                          resolution=tuple(resolution), spp=prod.spp[quality], params=dict(eff.reference_params),
                          compared=eff.compared, claim=eff.pixel_test)
    finally:
        runner.release()


def reference_pair(case: CaseImages, index: int, cache: RenderCache) -> tuple[np.ndarray, np.ndarray]:
    """The ``index``-th independent (reference, twin) pair of the case's reference, seeds from
    :data:`FIRST_SEED`."""
    from fxval.references import render_reference

    def one(seed: int) -> np.ndarray:
        images = render_reference(case.product, case.geometry, case.resolution, spp=case.spp, seed=seed,
                                  params=case.params, cache=cache).images
        image = images[case.compared]
        return image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=-1)

    return one(FIRST_SEED + 2 * index), one(FIRST_SEED + 2 * index + 1)


def half_texel_shift(image: np.ndarray) -> np.ndarray:
    """``image`` read half a texel off, at the texels' corners with bilinear filtering: each pixel the mean of
    itself and its right, lower and lower-right neighbours (the last row and column kept)."""
    out = image.copy()
    out[:-1, :-1] = (image[:-1, :-1] + image[1:, :-1] + image[:-1, 1:] + image[1:, 1:]) / 4.0
    return out


WRONG = {
    "1% intensity error": lambda image: image * 1.01,
    "half-texel shift": half_texel_shift,
}


@dataclass
class FalseAlarms:
    """Per seed pair: whether the realtime image failed (p < alpha), and the same for each wrong image; and
    the pure null, one reference against the next pair with no margin, whose failures measure the test's
    own size."""

    seeds: int
    alpha: float
    realtime_failures: int
    realtime_statistics: list[float]
    null_failures: int
    null_statistics: list[float]
    wrong_failures: dict[str, int]
    wrong_fail_fractions: dict[str, list[float]]


def false_alarms(case: CaseImages, seeds: int, cache: RenderCache,
                 wrong: dict[str, Callable[[np.ndarray], np.ndarray]] | None = None) -> FalseAlarms:
    """The case's per-pixel test against ``seeds`` independent reference pairs."""
    wrong = WRONG if wrong is None else wrong
    claim = case.claim
    pairs = [reference_pair(case, i, cache) for i in range(seeds + 1)]  # one more: the null's tested image
    result = FalseAlarms(seeds, claim.alpha, 0, [], 0, [], {name: 0 for name in wrong},
                         {name: [] for name in wrong})
    for index in range(seeds):
        ref, twin = pairs[index]
        tested = pixel_test(case.realtime, ref, twin, case.mask, tolerance=claim.tolerance, alpha=claim.alpha)
        result.realtime_failures += tested.p_value < claim.alpha
        result.realtime_statistics.append(tested.statistic)
        # The pure null: an independent reference (itself noisy: its variance, the pair's estimate, is added).
        other = pairs[index + 1][0]
        null = pixel_test(other, ref, twin, case.mask, tolerance=0.0, alpha=claim.alpha,
                          tested_variance=reference_variance(ref, twin))
        result.null_failures += null.p_value < claim.alpha
        result.null_statistics.append(null.statistic)
        for name, make in wrong.items():
            broken = pixel_test(make(case.realtime), ref, twin, case.mask, tolerance=claim.tolerance,
                                alpha=claim.alpha)
            result.wrong_failures[name] += broken.p_value < claim.alpha
            result.wrong_fail_fractions[name].append(broken.fail_fraction)
    return result


@dataclass
class Convergence:
    """A reference's error against an independent one of twice the samples, at each sample count."""

    spps: list[int]
    errors: list[float]  # relative mean squared difference over the image
    slope: float  # of log(error) against log(spp), least squares

    @property
    def converges(self) -> bool:
        return bool(np.isfinite(self.slope)) and self.slope <= -1.0 + SLOPE_TOLERANCE


def convergence(prod, geometry, resolution: tuple[int, int], spps: list[int], cache: RenderCache, *,
                params: dict | None = None, output: str = "color") -> Convergence:
    """:class:`Convergence` of ``prod`` on ``geometry``: at each of ``spps``, a reference of N samples
    against an independent one of 2N (distinct seeds, from :data:`FIRST_SEED` on)."""
    from fxval.references import render_reference

    errors = []
    for i, spp in enumerate(spps):
        seed = FIRST_SEED + 100 + 2 * i

        def image(n: int, s: int) -> np.ndarray:
            return render_reference(prod, geometry, resolution, spp=n, seed=s, params=params,
                                    cache=cache).images[output].astype(np.float64)

        a, b = image(spp, seed), image(2 * spp, seed + 1)
        errors.append(float(np.mean((a - b) ** 2) / max(np.mean(b * b), 1e-300)))
    with np.errstate(divide="ignore", invalid="ignore"):  # an error of 0 (nothing changed) is no slope
        logs = np.log(np.asarray(errors, dtype=np.float64))
        slope = float(np.polyfit(np.log(spps), logs, 1)[0]) if np.all(np.isfinite(logs)) else float("nan")
    return Convergence(list(spps), errors, slope)


def check_converges(measured: Convergence, what: str) -> None:
    """A :class:`~fxval.errors.CaseError` naming ``what`` unless its error falls at least as 1/N."""
    if not measured.converges:
        ladder = ", ".join(f"{n} spp {e:.3g}" for n, e in zip(measured.spps, measured.errors))
        raise CaseError(f"reference {what} does not converge: its error against twice the samples has log-log "
                        f"slope {measured.slope:.2f}, at most {-1 + SLOPE_TOLERANCE:.2f} expected ({ladder})")
