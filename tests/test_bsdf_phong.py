"""The Phong BSDF plugin of ``fxval.mitsuba_scene`` (``PHONG_BSDF_NAME``), the ground truth of ``phong``, tested
as ``tests/test_bsdf.py`` tests the Blinn-Phong one, with that file's checks (each also run on a deliberately
broken plugin, so none passes vacuously):

- ``sample`` against ``pdf`` (Mitsuba's chi-square test), and ``sample``'s weight is ``eval / pdf``;
- ``eval`` is Lambert + (n+2)/(2 pi) max(0, r.wo)^n, computed here independently in float64;
- the lobe reflects exactly ks at normal incidence (the closed form of that normalisation);
- reciprocity, two-sidedness, ``mi.traverse``;
- and the realtime side (``realtime/phong``) equals it on ``calibration``: relMSE <= 1e-4 on the interior mask.
"""

from __future__ import annotations

import numpy as np
import pytest

import test_bsdf as blinn  # the checks, and the Blinn-Phong plugin (a wrong model for this one)
from fxval import mitsuba_scene
from fxval.testing import assert_passes, failed_metrics, judged_as

dr, mi = blinn.dr, blinn.mi
PHONG = mitsuba_scene.PHONG_BSDF_NAME
Plugin = type(blinn.load(PHONG, blinn.MATERIALS[1]))
assert Plugin.__name__ == "PhongBSDF", Plugin


class PhongUnnormalised(Plugin):
    """The lobe with (n+1)/(2 pi), the normalisation of Phong's lobe without the cosine: too little energy."""

    def _brdf(self, si, wi, wo, active):
        r_dot_wo = dr.maximum(wi.z * wo.z - wi.x * wo.x - wi.y * wo.y, 0.0)
        lobe = dr.power(r_dot_wo, self.exponent) * (self.exponent + 1.0) / (2.0 * dr.pi)
        return self.albedo.eval(si, active) * dr.inv_pi + self.specular * lobe


class MirrorOfWo(Plugin):
    """r = wo mirrored, compared with wo itself (not with wi): a lobe around the normal, not the mirror."""

    def _brdf(self, si, wi, wo, active):
        lobe = dr.power(dr.maximum(wo.z, 0.0), self.exponent) * (self.exponent + 2.0) / (2.0 * dr.pi)
        return self.albedo.eval(si, active) * dr.inv_pi + self.specular * lobe


BROKEN = {}
for _cls in (PhongUnnormalised, MirrorOfWo):
    BROKEN[_cls.__name__] = f"fxval_test_phong_{_cls.__name__.lower()}"
    mi.register_bsdf(BROKEN[_cls.__name__], (lambda cls: lambda props: cls(props))(_cls))


def phong_f(albedo, specular, exponent, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Lambert + normalised Phong in float64, two-sided: f cos(theta_o) where wi and wo share a side, else 0."""
    same = wi[:, 2] * wo[:, 2] > 0
    r = wi * np.array([-1.0, -1.0, 1.0])  # wi mirrored about the normal (on either side)
    lobe = (exponent + 2) / (2 * np.pi) * np.maximum(np.sum(r * wo, axis=1), 0) ** exponent
    f = np.asarray(albedo) / np.pi + np.asarray(specular) * lobe[:, None]
    return np.where(same[:, None], f * np.abs(wo[:, 2:]), 0.0)


def eval_problems(name: str, material, n: int = 20000) -> list[str]:
    rng = np.random.default_rng(3)
    wi, wo = blinn.unit_vectors(rng, n), blinn.unit_vectors(rng, n)
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2]) * np.sign(wi[: n // 2, 2])
    got = blinn.rgb(blinn.load(name, material).eval(mi.BSDFContext(), blinn.interaction(blinn.vec(wi), n),
                                                     blinn.vec(wo)))
    want = phong_f(*material, wi, wo)
    if np.allclose(got, want, rtol=2e-4, atol=1e-7):
        return []
    return [f"eval differs from Phong's f cos: max abs error {np.max(np.abs(got - want)):.3g}"]


@pytest.mark.parametrize("m", range(len(blinn.MATERIALS)))
def test_eval_is_phongs_formula(m):
    assert eval_problems(PHONG, blinn.MATERIALS[m]) == []


@pytest.mark.parametrize("broken", [blinn.NAME, BROKEN["PhongUnnormalised"], BROKEN["MirrorOfWo"]])
def test_eval_check_rejects(broken):
    assert eval_problems(broken, blinn.MATERIALS[1]), broken


@pytest.mark.parametrize("m,theta", [(1, 0.0), (1, 80.0), (2, 45.0), (2, 135.0), (0, 90.5)])
def test_sampling_matches_pdf_chi2(m, theta):
    ok, test = blinn.chi2(PHONG, blinn.MATERIALS[m], theta, seed=7 + int(theta), test_count=5)
    assert ok, test.messages


def test_sample_weight_is_eval_over_pdf():
    for m in range(len(blinn.MATERIALS)):
        for theta in blinn.ANGLES:
            assert blinn.sample_problems(PHONG, blinn.MATERIALS[m], theta) == [], (m, theta)


def lobe_problems(name: str, exponents=(1.0, 8.0, 80.0, 500.0)) -> list[str]:
    """(n+2)/(2 pi) integral of cos^n(theta) cos(theta) over the hemisphere = 1: the lobe reflects ks at
    normal incidence, for every exponent."""
    found = []
    for n in exponents:
        a = blinn.directional_albedo(name, ((0, 0, 0), (1, 1, 1), n), 0.0)[0]
        if a != pytest.approx(1.0, rel=2e-3):
            found.append(f"n {n}: lobe albedo at normal incidence {a:.5f} != 1")
    return found


def test_lobe_reflects_ks_at_normal_incidence():
    assert lobe_problems(PHONG) == []


def test_lobe_check_rejects():
    assert lobe_problems(BROKEN["PhongUnnormalised"], exponents=(8.0,))


def test_lambert_part_reciprocity_two_sidedness_and_traverse():
    assert blinn.lambert_problems(PHONG) == []
    for material in blinn.MATERIALS:
        assert blinn.reciprocity_problems(PHONG, material) == []
    assert blinn.sidedness_problems(PHONG) == []
    assert blinn.traverse_problems(PHONG) == []


def test_reciprocity_check_rejects():
    assert blinn.reciprocity_problems(BROKEN["MirrorOfWo"])


# ------------------------------------------------------------------ the pairing: realtime Phong equals Mitsuba's

RES = (640, 360)


def test_realtime_phong_meets_the_calibration_bound(fxval_case):
    case = fxval_case("phong", "phong", resolution=RES)
    assert_passes(case)
    assert case.metrics["relmse"] <= 1e-4


def test_the_half_vector_in_place_of_the_reflection_vector_fails(fxval_case, broken_variant):
    """realtime/phong with Blinn's half vector (and Blinn's normalisation): the bound sees the other model."""
    name = broken_variant.edited("phong", "phong", "phong_as_blinn", {
        "vec3 r = reflect(-l, s.normal);": "vec3 r = s.normal; vec3 hv = normalize(l + s.view_dir);",
        "pow(max(dot(r, s.view_dir), 0.0), s.exponent)": "pow(max(dot(r, hv), 0.0), s.exponent)",
    })
    case = judged_as(fxval_case("phong", name, resolution=RES), "phong")
    assert "relmse" in failed_metrics(case)
