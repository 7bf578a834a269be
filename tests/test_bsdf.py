"""The reference side's material: the Blinn-Phong BSDF plugin of ``fxval.mitsuba_scene``, tested as Mitsuba tests
its own BSDFs.

- ``sample`` against ``pdf``: Pearson's chi-square test of Mitsuba (``mitsuba.chi2``: ``BSDFAdapter`` on a
  ``SphericalDomain``), over several materials and incident angles, grazing ones and the back side included;
- ``sample``'s weight is ``eval / pdf`` and its pdf is ``pdf``; ``eval`` is the scene model's formula
  (``fxval.scene.model``), computed here independently in float64;
- energy: the directional albedo (quadrature of ``eval`` over the whole sphere) of the Lambert part is the albedo,
  that of the lobe matches its closed form, and both together stay within the bound that form gives;
- reciprocity and two-sidedness on the shading normal;
- ``mi.traverse`` exposes albedo (a texture), specular and exponent, and a change through it changes ``eval``.

Each check is a function that returns what it found wrong; each is run on the plugin (nothing found) and on a
deliberately broken subclass of it (the same check must find the fault), so none can pass vacuously.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxval.mitsuba_env import mitsuba

mi = mitsuba()
import drjit as dr  # after mitsuba(): the variant and libLLVM are chosen there

from fxval import mitsuba_scene

if mi.variant().startswith("scalar"):  # the checks run on arrays of directions, as Mitsuba's chi2 tests do
    pytest.skip(f"needs a vectorised Mitsuba variant, not {mi.variant()}", allow_module_level=True)

from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

mitsuba_scene.register_bsdfs()
NAME = mitsuba_scene.BSDF_NAME

# (albedo, specular, exponent): pure Lambert, the scenes' kind of material, a tight lobe over a dark base.
MATERIALS = [
    ((0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 1.0),
    ((0.7, 0.12, 0.1), (0.3, 0.3, 0.3), 16.0),
    ((0.05, 0.1, 0.2), (0.9, 0.8, 0.7), 500.0),
]
# Incident polar angles in degrees: above 90 is the back side of the surface; 89.5 and 90.5 are grazing.
ANGLES = [0.0, 45.0, 80.0, 89.5, 90.5, 100.0, 135.0, 180.0]


def direction(theta_deg: float, phi: float = 0.7) -> list[float]:
    t = math.radians(theta_deg)
    return [math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi), math.cos(t)]


def bsdf_dict(name: str, material) -> dict:
    albedo, specular, exponent = material
    return {"type": name, "albedo": {"type": "rgb", "value": list(albedo)}, "specular": list(specular),
            "exponent": float(exponent)}


def load(name: str, material):
    return mi.load_dict(bsdf_dict(name, material))


def interaction(wi, n: int):
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = wi
    si.uv = mi.Point2f(0.5, 0.5)
    return si


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def vec(a: np.ndarray):
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2])


def rgb(c) -> np.ndarray:
    """A Color3f array as (n, 3) numpy."""
    return np.stack([np.array(c[i]) for i in range(3)], axis=1).astype(np.float64)


# ------------------------------------------------------------------ deliberately broken variants of the plugin

Plugin = type(load(NAME, MATERIALS[1]))
assert Plugin.__name__ == "BlinnPhongBSDF", Plugin


class PdfOff5Percent(Plugin):
    def pdf(self, ctx, si, wo, active=True):
        return 1.05 * Plugin.pdf(self, ctx, si, wo, active)


class PdfUniform(Plugin):
    """Claims uniform hemisphere sampling while sampling cosine-weighted."""

    def pdf(self, ctx, si, wo, active=True):
        return dr.select(Plugin.pdf(self, ctx, si, wo, active) > 0, dr.inv_two_pi, 0.0)


class SampleFrontOnly(Plugin):
    """Forgets to mirror the sampled direction to the side wi is on."""

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = Plugin.sample(self, ctx, si, sample1, sample2, active)
        bs.wo = mi.Vector3f(bs.wo.x, bs.wo.y, dr.abs(bs.wo.z))
        return bs, weight


class WeightWithoutCosine(Plugin):
    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = Plugin.sample(self, ctx, si, sample1, sample2, active)
        return bs, weight / dr.maximum(dr.abs(bs.wo.z), 1e-6)


class SampledPdfDoubled(Plugin):
    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = Plugin.sample(self, ctx, si, sample1, sample2, active)
        bs.pdf = 2.0 * bs.pdf
        return bs, weight


class PhongNormalisation(Plugin):
    """The Phong lobe's (n+2)/(2 pi) on the Blinn-Phong lobe: about 4x too much energy."""

    def _brdf(self, si, wi, wo, active):
        h = dr.normalize(wi + wo)
        lobe = dr.power(dr.maximum(h.z, 0.0), self.exponent) * (self.exponent + 2.0) / (2.0 * dr.pi)
        return self.albedo.eval(si, active) * dr.inv_pi + self.specular * lobe


class LambertWithoutInvPi(Plugin):
    def _brdf(self, si, wi, wo, active):
        return Plugin._brdf(self, si, wi, wo, active) + self.albedo.eval(si, active) * (1.0 - dr.inv_pi)


class CosineOfIncident(Plugin):
    """Foreshortening by the wrong direction's cosine: eval = f cos(theta_i), not f cos(theta_o)."""

    def eval(self, ctx, si, wo, active=True):
        wi, wo_l = self._two_sided(si, wo)
        ok = active & (wi.z > 0) & (wo_l.z > 0)
        return dr.select(ok, self._brdf(si, wi, wo_l, ok) * wi.z, 0.0)


class OneSided(Plugin):
    @staticmethod
    def _two_sided(si, wo):
        return si.wi, wo


class StubTraverse(Plugin):
    def traverse(self, callback):
        pass


class CopiedTraverse(Plugin):
    """Exposes copies: writes through the traversal never reach what eval reads."""

    def traverse(self, callback):
        callback.put("albedo", self.albedo, +mi.ParamFlags.Differentiable)
        callback.put("specular", mi.Color3f(self.specular), +mi.ParamFlags.Differentiable)
        callback.put("exponent", mi.Float(self.exponent), +mi.ParamFlags.Differentiable)


def _factory(cls):
    return lambda props: cls(props)


BROKEN = {}
for _cls in (PdfOff5Percent, PdfUniform, SampleFrontOnly, WeightWithoutCosine, SampledPdfDoubled,
             PhongNormalisation, LambertWithoutInvPi, CosineOfIncident, OneSided, StubTraverse, CopiedTraverse):
    BROKEN[_cls.__name__] = f"fxval_test_{_cls.__name__.lower()}"
    mi.register_bsdf(BROKEN[_cls.__name__], _factory(_cls))


# ------------------------------------------------------------------ sample against pdf: the chi-square test

CHI2_CASES = [(m, a) for m in range(len(MATERIALS)) for a in ANGLES]
CHI2_SAMPLES = 500_000


def chi2(name: str, material, theta: float, *, seed: int, test_count: int = 1) -> tuple[bool, ChiSquareTest]:
    sample_func, pdf_func = BSDFAdapter(name, bsdf_dict(name, material), wi=direction(theta))
    test = ChiSquareTest(SphericalDomain(), sample_func, pdf_func, sample_dim=3, sample_count=CHI2_SAMPLES,
                         res=101, ires=4, seed=seed)
    return test.run(significance_level=0.01, test_count=test_count, quiet=True), test


@pytest.mark.parametrize("m,theta", CHI2_CASES, ids=[f"mat{m}-theta{a:g}" for m, a in CHI2_CASES])
def test_sampling_matches_pdf_chi2(m, theta):
    seed = CHI2_CASES.index((m, theta))  # independent samples per case (the sampling ignores the material)
    ok, test = chi2(NAME, MATERIALS[m], theta, seed=seed, test_count=len(CHI2_CASES))
    print(f"chi2 material {m} theta {theta:g}: p = {test.p_value:.4f}")
    assert ok, test.messages


@pytest.mark.parametrize("broken,theta", [("PdfOff5Percent", 45.0), ("PdfUniform", 45.0), ("PdfUniform", 135.0),
                                          ("SampleFrontOnly", 135.0), ("SampleFrontOnly", 90.5)])
def test_chi2_rejects_a_wrong_pdf(broken, theta):
    ok, test = chi2(BROKEN[broken], MATERIALS[1], theta, seed=1000, test_count=len(CHI2_CASES))
    print(f"chi2 {broken} theta {theta:g}: p = {test.p_value:.3g}")
    assert not ok, f"{broken} passed the chi-square test:\n{test.messages}"


# ------------------------------------------------------------------ sample's weight and pdf against eval and pdf

def sample_problems(name: str, material, theta: float, n: int = 8192) -> list[str]:
    bsdf, ctx = load(name, material), mi.BSDFContext()
    rng = np.random.default_rng(int(theta * 10))
    u = rng.random((3, n))
    si = interaction(mi.Vector3f(direction(theta)), n)
    bs, weight = bsdf.sample(ctx, si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    f, pdf = bsdf.eval(ctx, si, bs.wo), bsdf.pdf(ctx, si, bs.wo)
    f2, pdf2 = bsdf.eval_pdf(ctx, si, bs.wo)
    f, f2, weight = rgb(f), rgb(f2), rgb(weight)
    pdf, pdf2, bs_pdf = (np.array(x, dtype=np.float64) for x in (pdf, pdf2, bs.pdf))
    wo_z = np.array(bs.wo.z)
    problems = []
    if not (np.all(np.isfinite(weight)) and np.all(weight >= 0)):
        problems.append("weight not finite and non-negative")
    if not np.all(np.sign(wo_z) == math.copysign(1, direction(theta)[2])):
        problems.append("a sampled direction is not on wi's side")
    live = pdf > 0
    if not np.allclose(weight[live], f[live] / pdf[live, None], rtol=1e-5, atol=0):
        err = np.max(np.abs(weight[live] / (f[live] / pdf[live, None]) - 1))
        problems.append(f"weight != eval/pdf (relative error up to {err:.3g})")
    if np.any(weight[~live] != 0):
        problems.append("nonzero weight where pdf is 0")
    if not np.allclose(bs_pdf[live], pdf[live], rtol=1e-5, atol=0):
        problems.append("sample's pdf != pdf(wo)")
    if not (np.array_equal(f, f2) and np.array_equal(pdf, pdf2)):
        problems.append("eval_pdf != (eval, pdf)")
    return problems


@pytest.mark.parametrize("m", range(len(MATERIALS)))
def test_sample_weight_is_eval_over_pdf(m):
    for theta in ANGLES:
        assert sample_problems(NAME, MATERIALS[m], theta) == [], f"theta {theta}"


@pytest.mark.parametrize("broken", ["WeightWithoutCosine", "SampledPdfDoubled", "PdfOff5Percent"])
def test_weight_check_rejects(broken):
    assert sample_problems(BROKEN[broken], MATERIALS[1], 45.0), broken


def model_f(albedo, specular, exponent, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """fxval.scene.model's material, in float64, two-sided: f cos(theta_o) where wi and wo share a side, else 0."""
    same = wi[:, 2] * wo[:, 2] > 0
    s = np.sign(wi[:, 2])[:, None]
    wi_l, wo_l = wi.copy(), wo.copy()
    wi_l[:, 2:] *= s
    wo_l[:, 2:] *= s
    h = wi_l + wo_l
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    lobe = (exponent + 8) / (8 * np.pi) * np.maximum(h[:, 2], 0) ** exponent
    f = np.asarray(albedo) / np.pi + np.asarray(specular) * lobe[:, None]
    return np.where(same[:, None], f * np.abs(wo[:, 2:]), 0.0)


def eval_problems(name: str, material, n: int = 20000) -> list[str]:
    rng = np.random.default_rng(3)
    wi, wo = unit_vectors(rng, n), unit_vectors(rng, n)
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2]) * np.sign(wi[: n // 2, 2])  # half of the pairs on one side
    bsdf = load(name, material)
    got = rgb(bsdf.eval(mi.BSDFContext(), interaction(vec(wi), n), vec(wo)))
    want = model_f(*material, wi, wo)
    if np.allclose(got, want, rtol=2e-4, atol=1e-7):
        return []
    return [f"eval differs from the model's f cos: max abs error {np.max(np.abs(got - want)):.3g}"]


@pytest.mark.parametrize("m", range(len(MATERIALS)))
def test_eval_is_the_scene_models_formula(m):
    assert eval_problems(NAME, MATERIALS[m]) == []


@pytest.mark.parametrize("broken", ["PhongNormalisation", "LambertWithoutInvPi", "CosineOfIncident", "OneSided"])
def test_eval_check_rejects(broken):
    assert eval_problems(BROKEN[broken], MATERIALS[1]), broken


# ------------------------------------------------------------------ energy

def directional_albedo(name: str, material, theta: float, n_theta: int = 2048, n_phi: int = 1024) -> np.ndarray:
    """Integral of eval(wi, wo) over the whole sphere of wo (midpoint rule in theta_o, phi_o), per channel."""
    t = (np.arange(n_theta) + 0.5) * (np.pi / n_theta)
    p = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    T, P = (a.ravel() for a in np.meshgrid(t, p, indexing="ij"))
    wo = mi.Vector3f(np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T))
    bsdf = load(name, material)
    f = bsdf.eval(mi.BSDFContext(), interaction(mi.Vector3f(direction(theta, phi=0.0)), len(T)), wo)
    dw = mi.Float(np.sin(T) * (np.pi / n_theta) * (2 * np.pi / n_phi))
    return np.array([dr.sum(mi.Float64(f[i] * dw))[0] for i in range(3)])


def lobe_albedo_normal_incidence(n: float) -> float:
    """Closed form of the integral of (n+8)/(8 pi) (n.h)^n cos(theta_o) over the hemisphere, for wi = n.

    With h at theta_h, wo is at 2 theta_h and d(omega_o) = 4 cos(theta_h) d(omega_h); with c = cos(theta_h):
    (n+8) * integral from 1/sqrt(2) to 1 of c^(n+1) (2c^2 - 1) dc. It is 1 at n = 0 and above 1 for every n > 0
    (at most 1.0752, near n = 8.8): the (n+8)/(8 pi) normalisation is the usual approximation, not exact.
    """
    return (n + 8) * (2 / (n + 4) - 1 / (n + 2) - 2 ** (1 - (n + 4) / 2) / (n + 4) + 2 ** (-(n + 2) / 2) / (n + 2))


LOBE_ALBEDO_MAX = 1.0753  # the maximum of lobe_albedo_normal_incidence over n >= 0 (1.07520 at n = 8.76)


def test_closed_form_lobe_albedo():
    assert lobe_albedo_normal_incidence(0.0) == pytest.approx(1.0)
    ns = np.linspace(0, 10000, 1000001)
    assert lobe_albedo_normal_incidence(ns).max() < LOBE_ALBEDO_MAX
    assert lobe_albedo_normal_incidence(8.0) == pytest.approx(1.075)


def lambert_problems(name: str, albedo=(0.8, 0.5, 0.2)) -> list[str]:
    found = []
    for theta in (0.0, 60.0, 89.5, 90.5, 180.0):
        a = directional_albedo(name, (albedo, (0, 0, 0), 16.0), theta, n_theta=512, n_phi=64)
        if not np.allclose(a, albedo, rtol=1e-3):
            found.append(f"theta {theta}: directional albedo {np.round(a, 5).tolist()} != albedo {list(albedo)}")
    return found


def test_lambert_part_reflects_its_albedo():
    assert lambert_problems(NAME) == []


def test_lambert_check_rejects():
    assert lambert_problems(BROKEN["LambertWithoutInvPi"])


LOBE_EXPONENTS = [1.0, 8.0, 80.0, 500.0]
LOBE_ALBEDOS: dict = {}  # exponent: the plugin's lobe albedo at normal incidence, for the log


def lobe_problems(name: str, exponents=LOBE_EXPONENTS) -> list[str]:
    found = []
    for n in exponents:
        a = directional_albedo(name, ((0, 0, 0), (1, 1, 1), n), 0.0)[0]
        if name == NAME:
            LOBE_ALBEDOS[n] = a
        if a != pytest.approx(lobe_albedo_normal_incidence(n), rel=2e-3):
            found.append(f"n {n}: lobe albedo at normal incidence {a:.5f} != {lobe_albedo_normal_incidence(n):.5f}")
    return found


def test_lobe_albedo_matches_closed_form():
    assert lobe_problems(NAME) == []
    print({n: round(float(a), 5) for n, a in LOBE_ALBEDOS.items()})


def test_lobe_check_rejects():
    assert lobe_problems(BROKEN["PhongNormalisation"], exponents=[8.0])


ENERGY_MATERIALS = [MATERIALS[1], MATERIALS[2], ((0.5, 0.3, 0.0), (0.45, 0.65, 0.9), 8.0)]
ENERGY_ANGLES = (0.0, 30.0, 75.0, 89.5, 120.0, 180.0)


def energy_problems(name: str, materials=ENERGY_MATERIALS, angles=ENERGY_ANGLES) -> list[str]:
    """albedo + ks * lobe(n) bounds the directional albedo at every angle (the lobe reflects most at normal
    incidence), so albedo + LOBE_ALBEDO_MAX * ks <= 1 keeps it <= 1.

    albedo + ks <= 1 is not enough: albedo 0.5, ks 0.5, n 8 reflects 0.5 + 0.5 * 1.075 = 1.0375 at normal
    incidence (test_albedo_plus_specular_of_one_is_not_enough)."""
    found = []
    for material in materials:
        albedo, ks, n = (np.asarray(x, dtype=np.float64) for x in material)
        bound = albedo + ks * lobe_albedo_normal_incidence(float(n))
        for theta in angles:
            a = directional_albedo(name, material, theta, n_theta=1024 if n < 100 else 2048, n_phi=512)
            if np.any(a > bound * (1 + 2e-3)):
                found.append(f"{material} theta {theta}: {np.round(a, 4).tolist()} above {np.round(bound, 4)}")
            if np.all(albedo + LOBE_ALBEDO_MAX * ks <= 1) and np.any(a > 1 + 2e-3):
                found.append(f"{material} theta {theta}: {np.round(a, 4).tolist()} reflects more than it receives")
    return found


def test_energy_bound():
    assert energy_problems(NAME) == []


def test_energy_check_rejects():
    assert energy_problems(BROKEN["PhongNormalisation"], materials=[ENERGY_MATERIALS[2]], angles=[0.0])


def test_albedo_plus_specular_of_one_is_not_enough():
    """The scene model's normalisation is approximate: with albedo + ks = 1 the material reflects up to 3.75%
    more than it receives, at normal incidence (a property of the model both renderers share, not of the plugin)."""
    a = directional_albedo(NAME, ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5), 8.0), 0.0, n_theta=1024, n_phi=512)
    assert a == pytest.approx([1.0375] * 3, rel=1e-3)


# ------------------------------------------------------------------ reciprocity and two-sidedness

def reciprocity_problems(name: str, material=MATERIALS[1], n: int = 20000) -> list[str]:
    rng = np.random.default_rng(5)
    wi, wo = unit_vectors(rng, n), unit_vectors(rng, n)
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2]) * np.sign(wi[: n // 2, 2])
    keep = (np.abs(wi[:, 2]) > 1e-3) & (np.abs(wo[:, 2]) > 1e-3)
    wi, wo = wi[keep], wo[keep]
    bsdf, ctx = load(name, material), mi.BSDFContext()
    # eval carries cos(theta_o); the BSDF itself is eval / |cos(theta_o)|
    f_io = rgb(bsdf.eval(ctx, interaction(vec(wi), len(wi)), vec(wo))) / np.abs(wo[:, 2:])
    f_oi = rgb(bsdf.eval(ctx, interaction(vec(wo), len(wo)), vec(wi))) / np.abs(wi[:, 2:])
    if not np.allclose(f_io, f_oi, rtol=1e-5, atol=1e-7):
        return [f"f(wi, wo) != f(wo, wi): max relative error {np.max(np.abs(f_io - f_oi) / (f_oi + 1e-12)):.3g}"]
    return []


def test_reciprocity():
    for material in MATERIALS:
        assert reciprocity_problems(NAME, material) == []


def test_reciprocity_check_rejects():
    assert reciprocity_problems(BROKEN["CosineOfIncident"])


def sidedness_problems(name: str, material=MATERIALS[1], n: int = 20000) -> list[str]:
    rng = np.random.default_rng(7)
    wi, wo = unit_vectors(rng, n), unit_vectors(rng, n)
    wi[:, 2], wo[:, 2] = np.abs(wi[:, 2]) + 1e-3, np.abs(wo[:, 2]) + 1e-3
    flip = np.array([1, 1, -1])
    bsdf, ctx = load(name, material), mi.BSDFContext()

    def ev(a, b):
        si = interaction(vec(a), n)
        return rgb(bsdf.eval(ctx, si, vec(b))), np.array(bsdf.pdf(ctx, si, vec(b)))

    front, back, across, across2 = ev(wi, wo), ev(wi * flip, wo * flip), ev(wi, wo * flip), ev(wi * flip, wo)
    found = []
    if not (np.array_equal(front[0], back[0]) and np.array_equal(front[1], back[1])):
        found.append("the back side differs from the front side")
    if not np.all(front[0] > 0):
        found.append("eval is 0 for directions on one side")
    if any(np.any(x[0] != 0) or np.any(x[1] != 0) for x in (across, across2)):
        found.append("eval or pdf nonzero across the surface (the material does not transmit)")
    return found


def test_two_sided_on_the_shading_normal():
    assert sidedness_problems(NAME) == []


def test_sidedness_check_rejects():
    assert sidedness_problems(BROKEN["OneSided"])


# ------------------------------------------------------------------ traverse

def _eval_at(bsdf, theta_i=30.0, theta_o=40.0) -> np.ndarray:
    si = interaction(mi.Vector3f(direction(theta_i, 0.0)), 1)
    return rgb(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(direction(theta_o, math.pi))))[0]


def traverse_problems(name: str) -> list[str]:
    material = MATERIALS[1]
    bsdf = load(name, material)
    params = mi.traverse(bsdf)
    missing = {"albedo.value", "specular", "exponent"} - set(params.keys())
    if missing:
        return [f"mi.traverse does not expose {sorted(missing)} (has {sorted(params.keys())})"]
    found = []
    changed = ((0.2, 0.3, 0.4), (0.6, 0.5, 0.1), 40.0)
    for key, value in (("albedo.value", mi.Color3f(changed[0])), ("specular", mi.Color3f(changed[1])),
                       ("exponent", mi.Float(changed[2]))):
        before = _eval_at(bsdf)
        params[key] = value
        params.update()
        if np.allclose(_eval_at(bsdf), before, rtol=1e-6):
            found.append(f"changing {key} through mi.traverse does not change eval")
    if not np.allclose(_eval_at(bsdf), _eval_at(load(name, changed)), rtol=1e-6):
        found.append("after changing every parameter, eval differs from a BSDF loaded with the new values")
    if not (np.allclose(np.array(params["specular"]).ravel(), changed[1])
            and np.allclose(np.array(params["exponent"]).ravel(), changed[2])):
        found.append("mi.traverse reads back other values than were set")
    return found


def test_traverse_exposes_parameters_and_changes_eval():
    assert traverse_problems(NAME) == []


@pytest.mark.parametrize("broken", ["StubTraverse", "CopiedTraverse"])
def test_traverse_check_rejects(broken):
    assert traverse_problems(BROKEN[broken]), broken


def test_traverse_of_a_texture_and_through_a_shape():
    """As mitsuba_scene builds a textured material (a bitmap texture object), reached through its mesh."""
    texels = np.full((4, 4, 3), 0.5, dtype=np.float32)
    albedo = mi.load_dict({"type": "bitmap", "bitmap": mi.Bitmap(texels), "raw": True, "filter_type": "nearest"})
    bsdf = mi.load_dict({"type": NAME, "albedo": albedo, "specular": [0.0, 0.0, 0.0], "exponent": 10.0})
    shape = mi.load_dict({"type": "rectangle", "bsdf": bsdf})
    params = mi.traverse(shape)
    assert {"bsdf.albedo.data", "bsdf.specular", "bsdf.exponent"} <= set(params.keys()), params
    cos_o = math.cos(math.radians(40.0))
    assert _eval_at(bsdf) == pytest.approx(0.5 / math.pi * cos_o, rel=1e-5)
    params["bsdf.albedo.data"] = mi.TensorXf(np.full((4, 4, 3), 0.25, dtype=np.float32))
    params["bsdf.specular"] = mi.Color3f(0.5, 0.5, 0.5)
    params.update()
    h = np.array(direction(30.0, 0.0)) + np.array(direction(40.0, math.pi))
    lobe = 0.5 * 18 / (8 * math.pi) * (h[2] / np.linalg.norm(h)) ** 10
    assert _eval_at(bsdf) == pytest.approx((0.25 / math.pi + lobe) * cos_o, rel=1e-5)


def test_scene_dict_albedo_forms():
    """The albedo may be a texture object (as mitsuba_scene passes it), a scene dict's {"type": "rgb"}, or a
    number, as for Mitsuba's own BSDFs; all three evaluate alike."""
    texture = mi.load_dict({"type": "rgb", "value": [0.4, 0.4, 0.4]})
    forms = [texture, {"type": "rgb", "value": [0.4, 0.4, 0.4]}, 0.4]
    values = [_eval_at(mi.load_dict({"type": NAME, "albedo": a, "specular": [0.1] * 3, "exponent": 9.0}))
              for a in forms]
    for v in values[1:]:
        assert np.allclose(v, values[0], rtol=1e-6)
