"""The per-pixel test of direct shading's exactness claim (fxval.pixeltest), small: it holds its false-alarm
rate over independent reference seeds, deliberately wrong realtime images fail it, a reference converges,
and one that does not is an error. ``benchmarks/bench_pixeltest.py`` measures the same at 640x360 with 20
seeds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fxval.acceptance import case_images, check_converges, convergence, false_alarms
from fxval.cache import RenderCache
from fxval.errors import CaseError
from fxval.pixeltest import ALPHA, pixel_test, sidak_level
from fxval.references import product
from fxval.run import plan, run

RESOLUTION = (160, 90)
SEEDS = 4


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> RenderCache:
    return RenderCache(tmp_path_factory.mktemp("pixeltest-cache"))


@pytest.mark.parametrize("effect_name, variant", [("shading", "blinn_phong"), ("phong", "phong")])
def test_realtime_holds_the_false_alarm_rate_and_wrong_images_fail(cache, effect_name, variant):
    case = case_images(effect_name, variant, "calibration", RESOLUTION, cache)
    measured = false_alarms(case, SEEDS, cache)
    # At alpha = 0.01, two or more failures of four seeds has probability below 6e-4 while the claim holds.
    assert measured.realtime_failures <= 1, measured
    assert measured.wrong_failures == {"1% intensity error": SEEDS, "half-texel shift": SEEDS}, measured


def test_a_one_percent_brighter_variant_fails_the_pixel_test(tmp_path, cache, broken_variant):
    """Through the realtime pipeline, not the image: the GLSL's radiance times 1.01."""
    name = broken_variant.edited("shading", "blinn_phong", "one_percent_brighter",
                                 {"return brdf * irradiance;": "return 1.01 * brdf * irradiance;"})
    (case,) = run(plan(["shading"], scene="calibration", variants=[name], resolution=RESOLUTION), None,
                  cache=cache, quiet=True).cases
    assert case.figures["pixel_test_p_value"] < ALPHA, case.figures
    assert case.figures["pixel_test_fail_fraction"] > 0.1, case.figures


def test_the_calibration_case_passes_its_pixel_test_and_shows_where(tmp_path, cache):
    out = tmp_path / "report"
    (case,) = run(plan(["shading"], variants=["blinn_phong"], resolution=RESOLUTION), out, cache=cache,
                  quiet=True).cases
    assert case.status == "pass", (case.failures, case.figures)
    assert case.figures["pixel_test_p_value"] >= ALPHA and case.figures["pixel_test_fail_fraction"] == 0.0
    assert (out / case.images["pixel_test"]).is_file()
    assert case.images["pixel_test"] in (out / "index.html").read_text()


def test_the_direct_reference_converges(cache):
    case = case_images("shading", "blinn_phong", "calibration", RESOLUTION, cache)
    measured = convergence(case.product, case.geometry, RESOLUTION, [16, 32, 64], cache, params=case.params)
    check_converges(measured, "direct")
    assert measured.errors[0] > measured.errors[-1] > 0


def test_a_reference_whose_passes_ignore_their_seed_does_not_converge(tmp_path):
    """Each pass renders seed 0's pattern: more passes add nothing, its error against twice the samples does
    not fall, and that is an error (a fresh cache: the broken renders are not the real ones)."""
    direct = product("direct")

    def prepare(job):
        render_pass = direct.prepare(job)
        return lambda seed, spp: render_pass(0, spp)

    broken = dataclasses.replace(direct, prepare=prepare, pass_spp=4)
    case = case_images("shading", "blinn_phong", "calibration", RESOLUTION, RenderCache(tmp_path / "real"))
    measured = convergence(broken, case.geometry, RESOLUTION, [8, 16, 32], RenderCache(tmp_path / "broken"),
                           params=case.params)
    assert not measured.converges
    with pytest.raises(CaseError, match="does not converge"):
        check_converges(measured, "direct (passes ignore their seed)")


def test_the_pixel_test_fails_closed_and_holds_its_size_on_gaussian_noise():
    rng = np.random.default_rng(7)
    truth = np.full((60, 80, 3), 0.5)
    sigma = 0.01
    fails = 0
    for _ in range(100):  # the null exactly: a tested image at the expectation, two Gaussian references
        ref, twin = (truth + rng.normal(0.0, sigma, truth.shape) for _ in range(2))
        fails += pixel_test(truth, ref, twin, None, tolerance=0.0).p_value < ALPHA
    assert fails <= 5  # P(more than 5 of 100 at alpha = 0.01) < 6e-4
    ref, twin = (truth + rng.normal(0.0, sigma, truth.shape) for _ in range(2))
    broken = truth.copy()
    broken[30, 40, 1] = np.nan  # unmeasurable is a failure
    assert pixel_test(broken, ref, twin, None, tolerance=0.0).p_value < ALPHA
    with pytest.raises(ValueError, match="no pixel"):
        pixel_test(truth, ref, twin, np.zeros(truth.shape[:2], bool), tolerance=0.0)
    assert sidak_level(0.01, 1) == pytest.approx(0.01)
