"""Skill against doing nothing (fxval.skill), measured by real runs: the identity's skill is 0, a variant
that does nothing (but is not the identity) gets exactly 0 and is graded no better than doing nothing, a
better variant gets a positive skill beyond the noise, an effect without an identity has no skill (NaN, never
a pass), and the identity's metrics are computed once for the cases that share them."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import pytest

from fxval.cache import RenderCache
from fxval.effects import Variant, effect
from fxval.run import plan, run
from fxval.skill import SKILL_METRICS, grade_of, measure_skill, no_better

RES = (96, 54)


class CountingCache(RenderCache):
    """The render cache, counting the derived values it stores by kind."""

    def __init__(self, root: Path):
        super().__init__(root)
        self.stored: Counter = Counter()

    def store(self, key, arrays, info):
        if "derived" in info:
            self.stored[info["derived"]["kind"]] += 1
        super().store(key, arrays, info)


@pytest.fixture(scope="module")
def inert(tmp_path_factory):
    """bloom's ``inert``: a variant of origin "" whose GLSL passes every pixel through, as `none` does."""
    from fxval.effects import register_variant, unregister_variant

    folder = tmp_path_factory.mktemp("inert")
    glsl = folder / "inert.glsl"
    glsl.write_text(Path(effect("bloom").identity.glsl).read_text())
    register_variant("bloom", Variant("inert", glsl, summary="a bloom that adds nothing"))
    yield "inert"
    unregister_variant("bloom", "inert")


@pytest.fixture(scope="module")
def bloom_run(tmp_path_factory, inert):
    root = tmp_path_factory.mktemp("skill")
    cache = CountingCache(root / "cache")
    specs = plan(["bloom"], scene="atrium", variants=["seed", "mipchain", inert, "none"], mode="isolated",
                 resolution=RES)
    result = run(specs, root / "out", cache=cache, quiet=True)
    cases = {c.variant: c for c in result.cases}
    return cases, json.loads((root / "out" / "results.json").read_text()), cache


def test_the_identity_case_has_skill_zero(bloom_run):
    cases, _, _ = bloom_run
    none = cases["none"]
    assert none.status == "pass" and none.figures["identity_deviation"] == 0.0
    assert none.skill == {m: 0.0 for m in SKILL_METRICS}
    assert none.skill_grade == "identity" and none.skill_identity == "none" and none.skill_reason is None


def test_an_inert_variant_has_skill_zero_and_is_no_better_than_doing_nothing(bloom_run):
    cases, _, _ = bloom_run
    inert = cases["inert"]
    assert inert.metrics == cases["none"].metrics  # the same frame as doing nothing
    assert inert.skill == {m: 0.0 for m in SKILL_METRICS}
    assert inert.skill_grade == "no_difference" and no_better(inert.skill_grade)


def test_a_better_variant_has_positive_skill_beyond_the_noise(bloom_run):
    cases, _, _ = bloom_run
    mip = cases["mipchain"]
    assert mip.skill_grade == "better" and not no_better(mip.skill_grade)
    for m in SKILL_METRICS:
        assert mip.skill[m] > mip.skill_noise_share[m] >= 0, m
        assert mip.skill[m] < 1
    # skill is 1 - error / doing nothing's error, with SSIM's error 1 - SSIM
    none = cases["none"]
    assert mip.skill["ssim"] == pytest.approx(1 - (1 - mip.metrics["ssim"]) / (1 - none.metrics["ssim"]))
    assert mip.skill["relmse"] == pytest.approx(1 - mip.metrics["relmse"] / none.metrics["relmse"])
    assert mip.skill_noise_share["flip"] == pytest.approx(mip.noise_floor["flip"] / none.metrics["flip"])


def test_the_seed_with_its_very_low_threshold_is_worse_than_doing_nothing(bloom_run):
    cases, _, _ = bloom_run
    seed = cases["seed"]  # output energy 1.8 times the input's: far worse than no bloom
    assert seed.skill_grade == "worse" and all(seed.skill[m] < -seed.skill_noise_share[m] for m in SKILL_METRICS)


def test_skill_is_in_results_json_beside_the_metrics(bloom_run):
    _, doc, _ = bloom_run
    for case in doc["cases"]:
        assert set(case["skill"]) == set(SKILL_METRICS) == set(case["skill_noise_share"])
        assert case["skill_identity"] == "none" and case["skill_grade"] in ("identity", "better", "worse",
                                                                            "no_difference", "mixed")


def test_doing_nothing_is_measured_once_for_the_cases_that_share_it(bloom_run):
    cases, _, cache = bloom_run
    # One comparison per frame (inert's frame is none's: one comparison for both) and one noise floor for
    # all (no mask: one set of pixels). Doing nothing's comparison, which every case's skill reads, is the
    # identity case's own, not one more per case.
    frames = len(cases) - 1
    assert cache.stored["metrics"] == frames + 1


def test_an_effect_without_an_identity_has_no_skill_and_no_pass_from_it(tmp_path):
    result = run(plan(["shading"], resolution=RES), None, cache=RenderCache(tmp_path), quiet=True)
    [case] = result.cases
    assert all(math.isnan(v) for v in case.skill.values()) and set(case.skill) == set(SKILL_METRICS)
    assert case.skill_grade == "not_measurable" and "black frame" in case.skill_reason
    assert case.skill_identity is None


def test_a_case_alone_measures_its_skill_against_doing_nothing_rendered_for_it(tmp_path, bloom_run):
    cases, _, _ = bloom_run
    alone = run(plan(["bloom"], scene="atrium", variants=["mipchain"], mode="isolated", resolution=RES), None,
                cache=RenderCache(tmp_path), quiet=True).cases[0]
    assert alone.metrics == cases["mipchain"].metrics  # skill adds to a case, changes none of its metrics
    assert alone.skill == cases["mipchain"].skill


def test_no_skill_where_doing_nothing_has_no_error_or_the_case_no_value():
    metrics = {"ssim": 0.9, "rmse": 0.1, "relmse": 0.01, "flip": 0.05}
    perfect = {"ssim": 1.0, "rmse": 0.0, "relmse": 0.0, "flip": 0.0}
    floor = {"ssim": 0.999, "rmse": 0.001, "relmse": 1e-4, "flip": 0.001}
    s = measure_skill(metrics, perfect, floor, identity="none")
    assert s.grade == "not_measurable" and all(math.isnan(v) for v in s.skill.values()) and "error is 0" in s.reason
    nan = {m: math.nan for m in metrics}
    s = measure_skill(nan, metrics, floor, identity="none")
    assert s.grade == "not_measurable" and all(math.isnan(v) for v in s.skill.values())
    s = measure_skill(metrics, metrics, nan, identity="none")  # no noise floor: no grade beyond "not measurable"
    assert s.skill == {m: 0.0 for m in metrics} and s.grade == "not_measurable"
    assert grade_of({"ssim": 0.5, "flip": -0.5}, {"ssim": 0.1, "flip": 0.1}) == "mixed"
    assert grade_of({"ssim": 0.05, "flip": -0.05}, {"ssim": 0.1, "flip": 0.1}) == "no_difference"
