"""Skill against doing nothing (fxval.skill), measured by real runs: the identity's skill is 0, a variant
that does nothing (but is not the identity) gets exactly 0 and is graded no better than doing nothing, a
better variant gets a positive skill beyond the noise, an effect without an identity has no skill (NaN, never
a pass), and the identity's metrics are computed once for the cases that share them."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import pytest
import xmlschema

from fxval.cache import RenderCache
from fxval.case import make_case
from fxval.config import load_variant_file
from fxval.diff import diff_lines, diff_runs
from fxval.effects import Variant, effect, register_variant, unregister_variant
from fxval.errors import InputError
from fxval.junit import junit_xml, skill_property
from fxval.realtime.deferred import BLINN_PHONG
from fxval.run import plan, run
from fxval.skill import SKILL_METRICS, describe, grade_of, headline, measure_skill, no_better

SCHEMA = Path(__file__).parent / "data" / "junit-10.xsd"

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


@contextmanager
def inert_variant(effect_name: str, folder: Path, summary: str):
    """``effect_name``'s ``inert``, registered while in the block: a variant of origin "" whose GLSL is a
    copy of the identity's (it passes every pixel through, as doing nothing does)."""
    glsl = folder / "inert.glsl"
    glsl.write_text(Path(effect(effect_name).identity.glsl).read_text())
    register_variant(effect_name, Variant("inert", glsl, summary=summary))
    try:
        yield "inert"
    finally:
        unregister_variant(effect_name, "inert")


@pytest.fixture(scope="module")
def inert(tmp_path_factory):
    """bloom's ``inert`` (:func:`inert_variant`)."""
    with inert_variant("bloom", tmp_path_factory.mktemp("inert"), "a bloom that adds nothing") as name:
        yield name


@pytest.fixture(scope="module")
def bloom_run(tmp_path_factory, inert):
    root = tmp_path_factory.mktemp("skill")
    cache = CountingCache(root / "cache")
    specs = plan(["bloom"], scene="atrium", variants=["seed", "mipchain", inert, "none"], mode="isolated",
                 resolution=RES)
    result = run(specs, root / "out", cache=cache, quiet=True)
    cases = {c.variant: c for c in result.cases}
    return cases, json.loads((root / "out" / "results.json").read_text()), cache, result, root / "out"


def test_the_identity_case_has_skill_zero(bloom_run):
    cases, *_ = bloom_run
    none = cases["none"]
    assert none.status == "pass" and none.figures["identity_deviation"] == 0.0
    assert none.skill == {m: 0.0 for m in SKILL_METRICS}
    assert none.skill_grade == "identity" and none.skill_identity == "none" and none.skill_reason is None


def test_an_inert_variant_has_skill_zero_and_is_no_better_than_doing_nothing(bloom_run):
    cases, *_ = bloom_run
    inert = cases["inert"]
    assert inert.metrics == cases["none"].metrics  # the same frame as doing nothing
    assert inert.skill == {m: 0.0 for m in SKILL_METRICS}
    assert inert.skill_grade == "no_difference" and no_better(inert.skill_grade)


def test_a_better_variant_has_positive_skill_beyond_the_noise(bloom_run):
    cases, *_ = bloom_run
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
    cases, *_ = bloom_run
    seed = cases["seed"]  # output energy 1.8 times the input's: far worse than no bloom
    assert seed.skill_grade == "worse" and all(seed.skill[m] < -seed.skill_noise_share[m] for m in SKILL_METRICS)


def test_skill_is_in_results_json_beside_the_metrics(bloom_run):
    _, doc, *_ = bloom_run
    for case in doc["cases"]:
        assert set(case["skill"]) == set(SKILL_METRICS) == set(case["skill_noise_share"])
        assert case["skill_identity"] == "none" and case["skill_grade"] in ("identity", "better", "worse",
                                                                            "no_difference", "mixed")


def test_doing_nothing_is_measured_once_for_the_cases_that_share_it(bloom_run):
    cases, _, cache, *_ = bloom_run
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
    cases, *_ = bloom_run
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


# ---- where skill is shown ----------------------------------------------------------------------------------

def _row(html: str, case_id: str) -> str:
    return re.search(rf'<tr data-passed="[a-z]+"><td><a href="#[^"]*">{re.escape(case_id)}</a>.*?</tr>', html).group()


def test_the_report_matrix_has_a_sortable_coloured_skill_column_and_flags_no_better(bloom_run):
    cases, _, _, _, out = bloom_run
    html = (out / "index.html").read_text()
    head = re.search(r'<table class="summary matrix" id="matrix"><thead><tr>(.*?)</tr></thead>', html).group(1)
    assert "<th>skill</th>" in head
    assert "Skill against doing nothing: 1 of 3 cases better, 2 no better than doing nothing, 0 mixed, 0 not " \
           "measurable;" in html  # mipchain; seed and inert (none is the zero itself)
    seed, mip, none = (_row(html, cases[v].case_id) for v in ("seed", "mipchain", "none"))
    value = float(re.search(r'class="num skill skill-worse" data-v="([^"]+)"', seed).group(1))
    assert value == pytest.approx(headline(cases["seed"].skill)) and value < 0
    assert 'class="no-better">seed on atrium: worse than doing nothing' in seed
    assert re.search(r'class="num skill skill-better" data-v="0\.\d+"', mip) and "no-better" not in mip
    assert 'class="num skill skill-identity" data-v="0.0"' in none
    inert = _row(html, cases["inert"].case_id)
    assert "skill-no_difference" in inert and "no better than doing nothing (within the noise)" in inert
    # the case view: each metric's skill and noise share, against which identity
    section = html[html.index(f'id="{cases["seed"].case_id}"'):]
    section = section[:section.index("</section>")]
    assert "<h3>Skill</h3>" in section and "against none (doing nothing)" in section
    assert f'{cases["seed"].skill["flip"]:.4f}' in section


def test_a_paper_s_fix_that_does_not_help_is_said_so_plainly(bloom_run, tmp_path):
    """A paper's fix graded no better than doing nothing reads "the paper's fix does not help on this
    scene": bloom's seed_high_threshold with its strength set to 0 adds no light at all (a real render)."""
    cases, *_ = bloom_run
    inert_fix = make_case("bloom", "seed_high_threshold", "atrium", mode="isolated", resolution=RES,
                          params={"strength": 0.0})
    [weak] = run([inert_fix], tmp_path / "out", cache=RenderCache(tmp_path), quiet=True).cases
    assert weak.origin == "paper_fix"
    assert weak.metrics == cases["none"].metrics and weak.skill_grade == "no_difference"
    html = (tmp_path / "out" / "index.html").read_text()
    assert "seed_high_threshold on atrium: the paper&#x27;s fix does not help on this scene" in html


def test_junit_carries_each_case_s_skill_as_a_property(bloom_run):
    cases, _, _, result, out = bloom_run
    xml = junit_xml(result, report=out)
    xmlschema.XMLSchema(str(SCHEMA)).validate(ET.fromstring(xml))
    suite = ET.fromstring(xml).find("testsuite")
    props = {p.get("name"): p.get("value") for p in suite.find("properties")}
    seed = props["fxval.skill.bloom.seed.atrium-isolated-96x54"]
    assert seed.startswith("grade=worse ") and f"flip={cases['seed'].skill['flip']:.6g}" in seed
    assert props["fxval.skill.bloom.none.atrium-isolated-96x54"].startswith("grade=identity ssim=0 ")
    outs = {t.get("classname"): t.find("system-out").text for t in suite.iter("testcase")}
    assert "skill: worse than doing nothing" in outs["bloom.seed"]


def test_fxval_diff_lists_skill_apart_and_it_does_not_make_a_run_worse(bloom_run):
    _, doc, *_ = bloom_run
    before = json.loads(json.dumps(doc))  # the same run as a file written before skill was measured
    for case in before["cases"]:
        for key in ("skill", "skill_noise_share", "skill_grade", "skill_identity", "skill_reason"):
            case.pop(key)
    result = diff_runs(before, doc)
    assert not result.got_worse  # every metric the same: skill that appears is no regression
    seed = next(c for c in result.by_case.values() if "/seed/" in c.case_id)
    assert seed.skill_changed and seed.grades == (None, "worse")
    assert {m.metric for m in seed.skill_moves} == set(SKILL_METRICS)
    text = "\n".join(diff_lines(result))
    assert "skill   grade none -> worse" in text and "seed on atrium: worse than doing nothing" in text
    assert not diff_runs(doc, doc).changed  # the same skill: nothing to say


def test_an_identity_that_cannot_be_computed_gives_no_skill_and_the_case_is_judged_as_before(tmp_path,
                                                                                           broken_variant):
    """A user's doing nothing for shading (which declares none) whose every lit pixel is NaN: the case it
    would be the zero of has no skill, says why, and keeps its own verdict (skill is no bound)."""
    source = Path(BLINN_PHONG).read_text()
    assert "return brdf * irradiance;" in source
    glsl = tmp_path / "nan_nothing.glsl"
    glsl.write_text(source.replace("return brdf * irradiance;", "return sqrt(-brdf) * irradiance;"))
    broken_variant("shading", Variant("nan_nothing", glsl, origin="identity", summary="NaN, not nothing"))
    assert effect("shading").identity.name == "nan_nothing" and not effect("shading").no_identity
    [case] = run(plan(["shading"], variants=["blinn_phong"], resolution=RES), None, cache=RenderCache(tmp_path),
                 quiet=True).cases
    assert case.status == "pass"  # its accuracy bound, as before
    assert all(math.isnan(v) for v in case.skill.values()) and case.skill_grade == "not_measurable"
    assert case.skill_identity == "nan_nothing"
    assert "identity variant 'nan_nothing' could not be computed" in case.skill_reason
    assert "non-finite" in case.skill_reason


def test_fxval_effects_shows_each_variant_s_skill_on_its_default_scene_from_a_run(bloom_run):
    cases, _, _, _, out = bloom_run
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "effects", "--results", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    seed = lines[lines.index(next(line for line in lines if line.startswith("  seed: the seed's thresholded"))) + 1]
    assert seed.startswith("    skill on atrium (isolated, 96x54): ")
    assert seed.endswith("[no better than doing nothing]")
    assert f"{headline(cases['seed'].skill):.3f} (worse: worse than doing nothing)" in seed
    assert any(line.startswith("  none: no bloom") and "(origin: identity)" in line for line in lines)
    assert any("no identity variant (skill not measurable): doing nothing is a black frame" in line for line in lines)


def test_a_user_declares_a_variant_s_origin_and_a_wrong_one_is_one_line(tmp_path):
    glsl = tmp_path / "mine.glsl"
    glsl.write_text(Path(effect("bloom").identity.glsl).read_text())
    declared = tmp_path / "fxval-variants.toml"
    declared.write_text('[[variants]]\neffect = "bloom"\nname = "mine"\nglsl = "mine.glsl"\norigin = "paper_fix"\n')
    [(effect_name, variant, _)] = load_variant_file(declared)
    assert (effect_name, variant.origin) == ("bloom", "paper_fix")
    for wrong in ('"papers"', '["paper"]', "1"):
        declared.write_text(f'[[variants]]\neffect = "bloom"\nname = "mine"\nglsl = "mine.glsl"\norigin = {wrong}\n')
        with pytest.raises(InputError, match=r"variants\[0\]: 'origin' must be one of 'identity', 'paper'"):
            load_variant_file(declared)


# ---- what skill says of the seed paper's fixes (measured, 320x180, the pytest fixture's size) ------------------

@pytest.mark.parametrize("variant", ["seed_high_threshold", "seed_inner_weighted"])
def test_the_paper_s_bloom_fixes_are_worse_than_no_bloom_on_the_atrium(fxval_case, variant):
    """Measured: on the atrium, each of the paper's two bloom fixes is further from the glare PSF's ground
    truth than no bloom at all, beyond the noise; its regression bounds pass all the same (they were set at
    its own measured values)."""
    case = fxval_case("bloom", variant, "atrium", mode="isolated")
    assert case.status == "pass" and case.origin == "paper_fix"
    assert case.skill_grade == "worse" and case.skill["relmse"] < -case.skill_noise_share["relmse"]
    assert "the paper's fix does not help on this scene" in describe(case.skill_grade, case.origin)


# ---- min_skill: a bound on quality, like any other -------------------------------------------------------

def test_min_skill_fails_an_inert_variant_and_passes_a_better_one(bloom_run):
    from fxval.judge import Bound, judge

    cases, *_ = bloom_run
    floor = [Bound("min_skill", 0.1, source="command line"), Bound("min_skill.relmse", 0.1, source="project")]
    assert {b.kind for b in floor} == {"quality"}  # every skill bound is of the quality kind, wherever it is set
    for name, outcome in (("inert", "fail"), ("none", "fail"), ("mipchain", "pass"), ("seed", "fail")):
        c = cases[name]
        verdict = judge(c.metrics, c.figures, c.noise_floor, floor, skill=c.skill, skill_reason=c.skill_reason)
        assert [k.outcome for k in verdict.checks] == [outcome, outcome], (name, [k.line() for k in verdict.checks])
    c = cases["inert"]
    [line, _] = [k.line() for k in judge(c.metrics, c.figures, c.noise_floor, floor, skill=c.skill).checks]
    assert line == "skill = 0 < min_skill = 0.1"


def test_min_skill_on_a_case_without_skill_fails_closed_with_the_reason():
    from fxval.judge import Bound, judge

    nan = {m: math.nan for m in SKILL_METRICS}
    [check] = judge({}, {}, {}, [Bound("min_skill", 0.0)], skill=nan,
                    skill_reason="effect 'shading' has no identity variant").checks
    assert check.outcome == "fail" and check.value is None and check.kind == "quality"
    assert check.line() == "skill: no value (effect 'shading' has no identity variant), bound min_skill = 0"


def test_skill_bound_names_are_checked_like_any_other():
    from fxval.config import check_threshold_options
    from fxval.judge import Bound

    for bad in ("bloom/mipchain:max_skill=0.5", "bloom/mipchain:min_skill.psnr=0.5", "bloom/mipchain:min_skil=1"):
        with pytest.raises(InputError, match="unknown threshold"):
            check_threshold_options([bad])
    with pytest.raises(ValueError, match="never an accuracy claim"):
        Bound("min_skill", 0.5, kind="accuracy")


def test_min_skill_set_on_the_command_line_fails_the_run_on_an_inert_variant(tmp_path, inert, capsys):
    from fxval.cli import main

    out = tmp_path / "out"
    status = main(["run", "--effects", "bloom", "--variants", f"{inert},mipchain", "--scene", "atrium",
                   "--mode", "isolated", "--res", "96x54", "--quiet", "--out", str(out),
                   "--cache", str(tmp_path / "cache"),
                   "--threshold", f"bloom/{inert}:min_skill=0.1", "--threshold", "bloom/mipchain:min_skill=0.1"])
    text = capsys.readouterr().out
    assert status == 1
    doc = {c["variant"]: c for c in json.loads((out / "results.json").read_text())["cases"]}
    assert doc[inert]["status"] == "fail" and doc["mipchain"]["status"] == "pass"
    [check] = [k for k in doc[inert]["checks"] if k["name"] == "min_skill"]
    assert (check["kind"], check["source"], check["outcome"]) == ("quality", "command line", "fail")
    assert "skill bounds (min_skill) hold on 1 of 2 cases (fail on 1)" in text
    page = (out / "index.html").read_text()
    assert "skill bounds hold on 1 of 2" in re.search(r'<div class="banner fail">(.*?)</div>', page).group(1)


@pytest.fixture(scope="module")
def dof_run(tmp_path_factory):
    """DoF's physical, doing nothing and an inert copy of doing nothing on the atrium, isolated."""
    folder = tmp_path_factory.mktemp("dof_inert")
    with inert_variant("dof", folder, "a depth of field that blurs nothing") as inert_name:
        specs = plan(["dof"], scene="atrium", variants=["physical", inert_name, "none"], mode="isolated",
                     resolution=(160, 90))
        result = run(specs, folder / "out", cache=RenderCache(folder / "cache"), quiet=True)
    return {c.variant: c for c in result.cases}, folder / "out"


COC_SKILL = "figures.coc_error_px"


def test_an_error_figure_has_a_skill_against_doing_nothing_s_beside_the_metrics(dof_run):
    """DoF's CoC error (0 at the thin lens) has a skill as the metrics have: 1 - error / doing nothing's,
    its noise share the reference's own CoC error over doing nothing's; the grade stays the metrics'."""
    cases, _ = dof_run
    none, physical, inert = cases["none"], cases["physical"], cases["inert"]
    nothing = none.figures["coc_error_px"]
    assert nothing > 1.0  # the pinhole's discs stay sharp: its error is the CoC itself
    assert none.skill[COC_SKILL] == 0.0
    assert physical.skill[COC_SKILL] == pytest.approx(1 - physical.figures["coc_error_px"] / nothing, abs=1e-12)
    share = physical.figures["reference_coc_error_px"] / nothing
    assert physical.skill_noise_share[COC_SKILL] == pytest.approx(share, abs=1e-12)
    assert physical.skill[COC_SKILL] > 0.5 > share
    assert inert.figures["coc_error_px"] == nothing and inert.skill[COC_SKILL] == 0.0
    assert headline(physical.skill) == headline({m: physical.skill[m] for m in SKILL_METRICS})
    assert physical.skill_grade == grade_of({m: physical.skill[m] for m in SKILL_METRICS},
                                            physical.skill_noise_share)


def test_min_skill_of_an_error_figure_fails_an_inert_variant_and_passes_a_better_one(dof_run):
    from fxval.effects import parse_threshold
    from fxval.judge import Bound, judge

    cases, _ = dof_run
    assert parse_threshold(f"min_skill.{COC_SKILL}") == (f"skill.{COC_SKILL}", "min")
    bound = [Bound(f"min_skill.{COC_SKILL}", 0.5, source="project")]
    for name, outcome in (("inert", "fail"), ("none", "fail"), ("physical", "pass")):
        c = cases[name]
        [check] = judge(c.metrics, c.figures, c.noise_floor, bound, skill=c.skill, skill_reason=c.skill_reason).checks
        assert (check.kind, check.outcome) == ("quality", outcome), (name, check.line())
    with pytest.raises(InputError, match="unknown threshold"):
        parse_threshold("min_skill.figures.")


def test_an_error_figure_s_skill_is_in_the_case_view_and_junit(dof_run):
    cases, out = dof_run
    physical = cases["physical"]
    name, value = skill_property(physical)
    assert f"{COC_SKILL}={physical.skill[COC_SKILL]:.6g}" in value.split()
    pages = [p.read_text() for p in out.rglob("*.html")]
    assert any(f"<td>{COC_SKILL}</td>" in page for page in pages)
