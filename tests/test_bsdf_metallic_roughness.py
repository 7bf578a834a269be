"""The reference side's glTF material: the metallic-roughness BSDF plugin of ``fxval.mitsuba_scene``
(``METALLIC_ROUGHNESS_BSDF_NAME``), tested as ``tests/test_bsdf.py`` tests the Blinn-Phong one.

- ``sample`` against ``pdf`` (Mitsuba's chi-square test), and ``sample``'s weight is ``eval / pdf``;
- ``eval`` is the BRDF of ``fxval.scene.model.MetallicRoughness``'s docstring (glTF 2.0 Appendix B: Lambert and
  GGX / height-correlated Smith with Schlick's Fresnel, mixed by metallic), computed here independently in
  float64, over base colours, metallic 0 / 0.5 / 1 and roughness 0 (clamped) to 1, grazing and back-side angles;
- energy: the directional albedo of a white base stays <= 1 at metallic 0 and 1, and the Lambert part of a
  dielectric is the (1 - F)-weighted albedo of its closed form;
- reciprocity and two-sidedness on the shading normal;
- the normal map (rule 2 of the shared contract: tangent frame from the mesh's attributes, normal_scale),
  KHR_texture_transform through ``bitmap_texture``, the alpha test, the ambient albedo (c_diff x occlusion);
- the direct integrator adds emission once, at the surface the camera sees, and a tiny render of a quad
  under a spotlight equals f I cos / d^2 at its centre pixel.

Each check is a function that returns what it found wrong; each is run on the plugin (nothing found) and on a
deliberately broken variant of it (the same check must find the fault), so none can pass vacuously.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxval.mitsuba_env import mitsuba

mi = mitsuba()
import drjit as dr  # after mitsuba(): the variant and libLLVM are chosen there

from fxval import mitsuba_scene
from fxval.scene.geometry import SceneGeometry, TriangleMesh
from fxval.scene.model import (MIN_ROUGHNESS, Camera, MetallicRoughness, PlaneMesh, Scene, Spotlight, TextureSlot,
                               slot_key)
from fxval.scene.textures import Texture

if mi.variant().startswith("scalar"):  # the checks run on arrays of directions, as Mitsuba's chi2 tests do
    pytest.skip(f"needs a vectorised Mitsuba variant, not {mi.variant()}", allow_module_level=True)

from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

mitsuba_scene.register_bsdfs()
NAME = mitsuba_scene.METALLIC_ROUGHNESS_BSDF_NAME

# (base colour, metallic, roughness)
MATERIALS = [
    ((0.8, 0.8, 0.8), 0.0, 1.0),
    ((0.7, 0.12, 0.1), 0.0, 0.3),
    ((0.95, 0.64, 0.54), 1.0, 0.3),
    ((0.5, 0.4, 0.3), 0.5, 0.045),
]
# Incident polar angles in degrees: above 90 is the back side of the surface; 89.5 and 90.5 are grazing.
ANGLES = [0.0, 45.0, 80.0, 89.5, 90.5, 100.0, 135.0, 180.0]


def direction(theta_deg: float, phi: float = 0.7) -> list[float]:
    t = math.radians(theta_deg)
    return [math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi), math.cos(t)]


def bsdf_dict(name: str, material) -> dict:
    base, metallic, roughness = material
    return {"type": name, "base_color": {"type": "rgb", "value": list(base)}, "metallic": float(metallic),
            "roughness": float(roughness)}


def load(name: str, material):
    return mi.load_dict(bsdf_dict(name, material))


def interaction(wi, n: int, uv=(0.5, 0.5)):
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.wi = wi
    si.uv = mi.Point2f(*uv) if isinstance(uv, tuple) else uv
    return si


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def vec(a: np.ndarray):
    return mi.Vector3f(a[:, 0], a[:, 1], a[:, 2])


def rgb(c) -> np.ndarray:
    """A Color3f array as (n, 3) numpy."""
    return np.stack([np.array(c[i]) for i in range(3)], axis=1).astype(np.float64)


def model_f(base, metallic, roughness, wi: np.ndarray, wo: np.ndarray, n_prime=None) -> np.ndarray:
    """The MetallicRoughness docstring's BRDF in float64 times n'.wo, with the contract's rules 3 and 4: n' (the
    shading normal, (0, 0, 1) by default) is turned over where wi is behind the interpolated normal (0, 0, 1);
    zero unless n'.wi > 0 and n'.wo > 0. ``base`` (3,) or (N, 3); ``metallic``, ``roughness`` scalars or (N,)."""
    n = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if n_prime is None else n_prime, wi.shape)
    n = np.where(wi[:, 2:] < 0, -n, n)
    base = np.broadcast_to(np.asarray(base, dtype=np.float64), wi.shape)
    metallic = np.broadcast_to(np.asarray(metallic, dtype=np.float64), wi.shape[:1])[:, None]
    r = np.maximum(np.broadcast_to(np.asarray(roughness, dtype=np.float64), wi.shape[:1]), MIN_ROUGHNESS)[:, None]
    nv, nl = np.sum(n * wi, axis=1, keepdims=True), np.sum(n * wo, axis=1, keepdims=True)
    h = wi + wo
    h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
    nh, vh = np.sum(n * h, axis=1, keepdims=True), np.maximum(np.sum(wi * h, axis=1, keepdims=True), 0)
    a2 = r ** 4
    c_diff = base * (1 - metallic)
    f0 = 0.04 * (1 - metallic) + base * metallic
    F = f0 + (1 - f0) * (1 - vh) ** 5
    D = a2 / (np.pi * (nh ** 2 * (a2 - 1) + 1) ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        V = 0.5 / (nl * np.sqrt(nv ** 2 * (1 - a2) + a2) + nv * np.sqrt(nl ** 2 * (1 - a2) + a2))
        f = (1 - F) * c_diff / np.pi + F * D * V
    ok = (nv > 0) & (nl > 0)
    return np.where(ok, f * np.where(ok, nl, 0), 0.0)


# ------------------------------------------------------------------ deliberately broken variants of the plugin

Plugin = type(load(NAME, MATERIALS[1]))
assert Plugin.__name__ == "MetallicRoughnessBSDF", Plugin


class PdfOff5Percent(Plugin):
    def pdf(self, ctx, si, wo, active=True):
        return 1.05 * Plugin.pdf(self, ctx, si, wo, active)


class SampleFrontOnly(Plugin):
    """Forgets to turn the sampled direction to the side wi is on."""

    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = Plugin.sample(self, ctx, si, sample1, sample2, active)
        bs.wo = mi.Vector3f(bs.wo.x, bs.wo.y, dr.abs(bs.wo.z))
        return bs, weight


class WeightWithoutCosine(Plugin):
    def sample(self, ctx, si, sample1, sample2, active=True):
        bs, weight = Plugin.sample(self, ctx, si, sample1, sample2, active)
        return bs, weight / dr.maximum(dr.abs(bs.wo.z), 1e-6)


class FresnelOnNormal(Plugin):
    """Schlick's Fresnel on n.v instead of v.h (a common slip)."""

    @staticmethod
    def _fresnel(f0, n, wi, h):
        return f0 + (1.0 - f0) * dr.power(1.0 - dr.maximum(dr.dot(n, wi), 0.0), 5.0)


class VisibilityWithoutHalf(Plugin):
    """V without its 0.5: the specular lobe twice too strong (a metal reflects more than it receives)."""

    @staticmethod
    def _visibility(n_dot_v, n_dot_l, a2):
        return 2.0 * Plugin._visibility(n_dot_v, n_dot_l, a2)


class DiffuseWithoutFresnel(Plugin):
    """The Lambert part without its (1 - F): a dielectric reflects its whole base colour diffusely."""

    @staticmethod
    def _diffuse(F, c_diff):
        return c_diff * dr.inv_pi


class NoRoughnessClamp(Plugin):
    """Roughness not clamped at MIN_ROUGHNESS (barely: at 1e-3, so that it stays finite)."""

    min_roughness = 1e-3


class CosineOfIncident(Plugin):
    """Foreshortening by the wrong direction's cosine: eval = f n.wi, not f n.wo."""

    def eval(self, ctx, si, wo, active=True):
        n = self._normal(si, active)
        f, cos = self._brdf(si, n, si.wi, wo, active)
        return f * dr.maximum(dr.dot(n, si.wi), 0.0)


class OneSided(Plugin):
    def _normal(self, si, active):
        return self.shading_normal(si, active)


class BitangentUnsigned(Plugin):
    """The normal map's bitangent without the tangent's sign (mirrored UVs come out wrong)."""

    def _tangent_frame(self, si, active):
        t, b = Plugin._tangent_frame(self, si, active)
        return t, mi.Vector3f(-t.y, t.x, 0.0)


class TangentNotOrthogonalised(Plugin):
    """The interpolated tangent used as it is (not made orthogonal to n first)."""

    def _tangent_frame(self, si, active):
        t4, _ = self._interpolated_tangent(si, active)
        t = dr.normalize(si.to_local(mi.Vector3f(t4.x, t4.y, t4.z)))
        return t, dr.select(t4.w >= 0.0, 1.0, -1.0) * dr.cross(mi.Vector3f(0.0, 0.0, 1.0), t)


class NormalScaleOnAll(Plugin):
    """normal_scale applied to z too (normalisation undoes it: the scale does nothing)."""

    def shading_normal(self, si, active=True):
        if self.normal is None:
            return mi.Vector3f(0.0, 0.0, 1.0)
        t, b = self._tangent_frame(si, active)
        c = (2.0 * self.normal.eval(si, active) - 1.0) * self.normal_scale
        return dr.normalize(t * c.x + b * c.y + mi.Vector3f(0.0, 0.0, c.z))


class AmbientWithoutOcclusion(Plugin):
    def eval_diffuse_reflectance(self, si, active=True):
        metallic, _ = self._metallic_roughness(si, active)
        return self.base_color.eval(si, active) * (1.0 - metallic)


class AmbientWithoutMetallic(Plugin):
    def eval_diffuse_reflectance(self, si, active=True):
        albedo = self.base_color.eval(si, active)
        return albedo * self.occlusion.eval(si, active).x if self.occlusion is not None else albedo


def _factory(cls):
    return lambda props: cls(props)


BROKEN = {}
for _cls in (PdfOff5Percent, SampleFrontOnly, WeightWithoutCosine, FresnelOnNormal, VisibilityWithoutHalf,
             DiffuseWithoutFresnel, NoRoughnessClamp, CosineOfIncident, OneSided, BitangentUnsigned,
             TangentNotOrthogonalised, NormalScaleOnAll, AmbientWithoutOcclusion, AmbientWithoutMetallic):
    BROKEN[_cls.__name__] = f"fxval_test_mr_{_cls.__name__.lower()}"
    mi.register_bsdf(BROKEN[_cls.__name__], _factory(_cls))


# ------------------------------------------------------------------ sample against pdf: the chi-square test

CHI2_CASES = [(m, a) for m in (1, 3) for a in (0.0, 45.0, 89.5, 90.5, 135.0)]
CHI2_SAMPLES = 200_000


def chi2(name: str, material, theta: float, *, seed: int, test_count: int = 1) -> tuple[bool, ChiSquareTest]:
    sample_func, pdf_func = BSDFAdapter(name, bsdf_dict(name, material), wi=direction(theta))
    test = ChiSquareTest(SphericalDomain(), sample_func, pdf_func, sample_dim=3, sample_count=CHI2_SAMPLES,
                         res=61, ires=4, seed=seed)
    return test.run(significance_level=0.01, test_count=test_count, quiet=True), test


@pytest.mark.parametrize("m,theta", CHI2_CASES, ids=[f"mat{m}-theta{a:g}" for m, a in CHI2_CASES])
def test_sampling_matches_pdf_chi2(m, theta):
    ok, test = chi2(NAME, MATERIALS[m], theta, seed=CHI2_CASES.index((m, theta)), test_count=len(CHI2_CASES))
    assert ok, test.messages


@pytest.mark.parametrize("broken,theta", [("PdfOff5Percent", 45.0), ("SampleFrontOnly", 135.0)])
def test_chi2_rejects_a_wrong_pdf(broken, theta):
    ok, test = chi2(BROKEN[broken], MATERIALS[1], theta, seed=1000, test_count=len(CHI2_CASES))
    assert not ok, f"{broken} passed the chi-square test:\n{test.messages}"


# ------------------------------------------------------------------ sample's weight and pdf against eval and pdf

def sample_problems(name: str, material, theta: float, n: int = 4096) -> list[str]:
    bsdf, ctx = load(name, material), mi.BSDFContext()
    rng = np.random.default_rng(int(theta * 10))
    u = rng.random((3, n))
    si = interaction(mi.Vector3f(direction(theta)), n)
    bs, weight = bsdf.sample(ctx, si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
    f, pdf = bsdf.eval(ctx, si, bs.wo), bsdf.pdf(ctx, si, bs.wo)
    f2, pdf2 = bsdf.eval_pdf(ctx, si, bs.wo)
    f, f2, weight = rgb(f), rgb(f2), rgb(weight)
    pdf, pdf2, bs_pdf = (np.array(x, dtype=np.float64) for x in (pdf, pdf2, bs.pdf))
    problems = []
    if not (np.all(np.isfinite(weight)) and np.all(weight >= 0)):
        problems.append("weight not finite and non-negative")
    if not np.all(np.sign(np.array(bs.wo.z)) == math.copysign(1, direction(theta)[2])):
        problems.append("a sampled direction is not on wi's side")
    live = pdf > 0
    if not np.allclose(weight[live], f[live] / pdf[live, None], rtol=1e-4, atol=1e-6):
        problems.append("weight != eval/pdf")
    if np.any(weight[~live] != 0):
        problems.append("nonzero weight where pdf is 0")
    if not np.allclose(bs_pdf[live], pdf[live], rtol=1e-5, atol=0):
        problems.append("sample's pdf != pdf(wo)")
    if not (np.array_equal(f, f2) and np.array_equal(pdf, pdf2)):
        problems.append("eval_pdf != (eval, pdf)")
    return problems


def test_sample_weight_is_eval_over_pdf():
    for material in MATERIALS:
        for theta in ANGLES:
            assert sample_problems(NAME, material, theta) == [], (material, theta)


@pytest.mark.parametrize("broken", ["WeightWithoutCosine", "PdfOff5Percent", "SampleFrontOnly"])
def test_weight_check_rejects(broken):
    assert sample_problems(BROKEN[broken], MATERIALS[1], 135.0 if broken == "SampleFrontOnly" else 45.0), broken


# ------------------------------------------------------------------ eval against the docstring's formula

# Every material of the grid at once, through textures (one texel each: the factors are already applied, as
# fxval.scene.geometry bakes them), besides MATERIALS through the plugin's numbers.
GRID_BASES = [(0.9, 0.9, 0.9), (0.7, 0.12, 0.1), (0.05, 0.3, 0.6)]
GRID = [(b, m, r) for b in GRID_BASES for m in (0.0, 0.5, 1.0) for r in (0.0, 0.045, 0.3, 1.0)]


def grid_bsdf(name: str):
    base = np.array([[b for b, _, _ in GRID]], dtype=np.float32)
    mr = np.array([[(0.0, r, m) for _, m, r in GRID]], dtype=np.float32)
    return mi.load_dict({"type": name, "base_color": mitsuba_scene.bitmap_texture(base, "clamp"),
                         "metallic_roughness": mitsuba_scene.bitmap_texture(mr, "clamp")})


def eval_pairs(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Random pairs (half on one side), and every angle of ANGLES against random directions."""
    rng = np.random.default_rng(seed)
    wi, wo = unit_vectors(rng, n), unit_vectors(rng, n)
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2]) * np.sign(wi[: n // 2, 2])
    k = n // 4
    wi[-k:] = np.array([direction(a) for a in ANGLES])[np.arange(k) % len(ANGLES)]
    wo[-k:, 2] = np.abs(wo[-k:, 2]) * np.sign(wi[-k:, 2] + 1e-12)
    return wi, wo


def eval_problems(name: str, n: int = 36 * 800) -> list[str]:
    wi, wo = eval_pairs(n)
    index = np.arange(n) % len(GRID)
    uv = mi.Point2f((index + 0.5) / len(GRID), np.full(n, 0.5))
    got = rgb(grid_bsdf(name).eval(mi.BSDFContext(), interaction(vec(wi), n, uv), vec(wo)))
    base = np.array([GRID[i][0] for i in index])
    want = model_f(base, np.array([GRID[i][1] for i in index]), np.array([GRID[i][2] for i in index]), wi, wo)
    found = []
    bad = ~np.isclose(got, want, rtol=2e-3, atol=1e-7)
    if np.any(bad):
        found.append(f"textured eval differs from the model's f cos at {np.sum(np.any(bad, axis=1))} of {n} pairs "
                     f"(materials {sorted({GRID[i] for i in index[np.any(bad, axis=1)]})[:3]}...)")
    wi, wo = eval_pairs(4000, seed=4)
    for material in MATERIALS:
        got = rgb(load(name, material).eval(mi.BSDFContext(), interaction(vec(wi), len(wi)), vec(wo)))
        if not np.allclose(got, model_f(*material, wi, wo), rtol=2e-3, atol=1e-7):
            found.append(f"eval of {material} differs from the model's f cos")
    return found


def test_eval_is_the_models_formula():
    assert eval_problems(NAME) == []


@pytest.mark.parametrize("broken", ["FresnelOnNormal", "VisibilityWithoutHalf", "DiffuseWithoutFresnel",
                                    "NoRoughnessClamp", "CosineOfIncident", "OneSided"])
def test_eval_check_rejects(broken):
    assert eval_problems(BROKEN[broken]), broken


# ------------------------------------------------------------------ energy

def _half_vector_nodes(a: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints and widths of theta_h cells on [0, pi/2]: a uniform grid merged with GGX's own (the lobe of
    roughness 0.045 is a few thousandths of a radian wide)."""
    x = np.linspace(0.0, 1.0, n + 1)
    with np.errstate(divide="ignore"):
        ggx = np.arctan(a * np.sqrt(x / (1.0 - x)))
    edges = np.unique(np.concatenate([np.linspace(0.0, np.pi / 2, n + 1), ggx]))
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)


def _half_vector_quadrature(material, theta: float, n: int, n_phi: int):
    """wi, and the wo and weights of a quadrature over half vectors h (wo = wi mirrored about h, d(omega_o) =
    4 (wi.h) d(omega_h)), midpoint rule on a grid that resolves the GGX lobe."""
    a = max(material[2], MIN_ROUGHNESS) ** 2
    th, dth = _half_vector_nodes(a, n)
    ph = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    T, P = (g.ravel() for g in np.meshgrid(th, ph, indexing="ij"))
    wi = np.array(direction(theta, phi=0.0))
    side = 1.0 if wi[2] >= 0 else -1.0
    h = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), side * np.cos(T)], axis=1)
    ih = h @ wi
    weight = np.where(ih > 0, 4 * ih * np.sin(T) * np.repeat(dth, n_phi) * (2 * np.pi / n_phi), 0.0)
    return wi, 2 * ih[:, None] * h - wi, weight


def directional_albedo(name: str, material, theta: float, n: int = 1024, n_phi: int = 256) -> np.ndarray:
    """Integral of the plugin's eval(wi, wo) over all wo, per channel."""
    wi, wo, weight = _half_vector_quadrature(material, theta, n, n_phi)
    f = rgb(load(name, material).eval(mi.BSDFContext(), interaction(mi.Vector3f(wi), len(wo)), vec(wo)))
    return np.sum(f * weight[:, None], axis=0)


def model_albedo(material, theta: float, n: int = 2048, n_phi: int = 512) -> np.ndarray:
    """The same integral of :func:`model_f` (float64, finer)."""
    wi, wo, weight = _half_vector_quadrature(material, theta, n, n_phi)
    return np.sum(model_f(*material, np.broadcast_to(wi, wo.shape).copy(), wo) * weight[:, None], axis=0)


ENERGY_CASES = [((1.0, 1.0, 1.0), m, r) for m in (0.0, 1.0) for r in (0.045, 0.3, 1.0)]
ENERGY_ANGLES = (0.0, 45.0, 80.0, 135.0)
ALBEDOS: dict = {}  # (material, theta): the plugin's directional albedo, for the log


def energy_problems(name: str, cases=ENERGY_CASES, angles=ENERGY_ANGLES) -> list[str]:
    """A white base reflects at most what it receives, at every roughness: a metal at every angle, a
    dielectric up to 45 degrees from the normal (beyond, the model itself reflects more:
    test_white_dielectric_at_grazing_incidence_reflects_more_than_it_receives). Single-scattering GGX loses
    energy, so nothing bounds the albedo from below but 0."""
    found = []
    for material in cases:
        for theta in angles:
            a = directional_albedo(name, material, theta)
            ALBEDOS[material, theta] = round(float(a[0]), 4)
            grazing = 45.0 < theta < 135.0
            if (material[1] == 1.0 or not grazing) and np.any(a > 1 + 2e-3) or np.any(a <= 0):
                found.append(f"{material} theta {theta}: directional albedo {np.round(a, 4).tolist()}")
    return found


def test_energy_at_most_one():
    assert energy_problems(NAME) == []
    print(ALBEDOS)


def test_energy_check_rejects():
    assert energy_problems(BROKEN["VisibilityWithoutHalf"], cases=[ENERGY_CASES[4]], angles=[0.0])


def test_white_dielectric_at_grazing_incidence_reflects_more_than_it_receives():
    """glTF's BRDF mixes Lambert and GGX by (1 - F) and F of each pair of directions, which does not conserve
    energy: a white dielectric lit at 80 degrees reflects 1.35 (roughness 0.045) and 1.22 (0.3) of what it
    receives, by its formula integrated in float64 here and by the plugin (a property of the model both
    renderers share, not of the plugin; metals stay below 1)."""
    for roughness, albedo in ((0.045, 1.3537), (0.3, 1.2213)):
        material = ((1.0, 1.0, 1.0), 0.0, roughness)
        assert model_albedo(material, 80.0) == pytest.approx([albedo] * 3, rel=1e-3)
        assert directional_albedo(NAME, material, 80.0) == pytest.approx([albedo] * 3, rel=2e-3)


def lambert_part_closed_form(theta: float, f0: float = 0.04, n: int = 400_000) -> float:
    """The integral of (1 - F(v.h)) cos(theta_o) / pi over the hemisphere, for wi at ``theta`` (a dense midpoint
    rule over wo; at normal incidence a 1-D integral: v.h = cos(theta_o / 2))."""
    if theta == 0.0:
        t = (np.arange(n) + 0.5) * (np.pi / 2 / n)
        F = f0 + (1 - f0) * (1 - np.cos(t / 2)) ** 5
        return float(np.sum(2 * (1 - F) * np.cos(t) * np.sin(t)) * (np.pi / 2 / n))
    m = int(math.sqrt(n))
    t, p = (np.arange(m) + 0.5) * (np.pi / 2 / m), (np.arange(2 * m) + 0.5) * (np.pi / m)
    T, P = np.meshgrid(t, p, indexing="ij")
    wo = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    wi = np.array(direction(theta, phi=0.0))
    h = wo + wi
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    F = f0 + (1 - f0) * (1 - np.maximum(h @ wi, 0)) ** 5
    return float(np.sum((1 - F) * np.cos(T) * np.sin(T)) / np.pi * (np.pi / 2 / m) * (np.pi / m))


def lambert_problems(name: str, base=(0.8, 0.5, 0.2), angles=(0.0, 60.0)) -> list[str]:
    """The Lambert part of a rough dielectric (its albedo less that of a black one: the specular part does
    not depend on the base colour) is the base colour times its (1 - F)-weighted closed form."""
    found = []
    for theta in angles:
        for r in (0.3, 1.0):
            part = (directional_albedo(name, (base, 0.0, r), theta)
                    - directional_albedo(name, ((0.0, 0.0, 0.0), 0.0, r), theta))
            want = np.asarray(base) * lambert_part_closed_form(theta)
            if not np.allclose(part, want, rtol=1e-3):
                found.append(f"theta {theta} roughness {r}: Lambert part {np.round(part, 5).tolist()} != "
                             f"{np.round(want, 5).tolist()}")
    return found


def test_lambert_part_is_fresnel_weighted():
    assert lambert_problems(NAME) == []


def test_lambert_check_rejects():
    assert lambert_problems(BROKEN["DiffuseWithoutFresnel"], angles=(0.0,))


# ------------------------------------------------------------------ reciprocity and two-sidedness

def reciprocity_problems(name: str, n: int = 20000) -> list[str]:
    rng = np.random.default_rng(5)
    wi, wo = unit_vectors(rng, n), unit_vectors(rng, n)
    wo[: n // 2, 2] = np.abs(wo[: n // 2, 2]) * np.sign(wi[: n // 2, 2])
    keep = (np.abs(wi[:, 2]) > 1e-3) & (np.abs(wo[:, 2]) > 1e-3)
    wi, wo = wi[keep], wo[keep]
    found = []
    for material in MATERIALS:
        bsdf, ctx = load(name, material), mi.BSDFContext()
        # eval carries n'.wo; the BSDF itself is eval / |n'.wo| (n' = n without a normal map)
        f_io = rgb(bsdf.eval(ctx, interaction(vec(wi), len(wi)), vec(wo))) / np.abs(wo[:, 2:])
        f_oi = rgb(bsdf.eval(ctx, interaction(vec(wo), len(wo)), vec(wi))) / np.abs(wi[:, 2:])
        if not np.allclose(f_io, f_oi, rtol=1e-4, atol=1e-7):
            found.append(f"{material}: f(wi, wo) != f(wo, wi)")
    return found


def test_reciprocity():
    assert reciprocity_problems(NAME) == []


def test_reciprocity_check_rejects():
    assert reciprocity_problems(BROKEN["CosineOfIncident"])


def sidedness_problems(name: str, material=MATERIALS[2], n: int = 20000) -> list[str]:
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


# ------------------------------------------------------------------ scenes built as fxval builds them

class plugin_named:
    """Within it, ``mitsuba_scene.material_bsdf`` builds metallic-roughness materials with the plugin ``name``."""

    def __init__(self, name: str):
        self.name = name

    def __enter__(self):
        self.saved, mitsuba_scene.METALLIC_ROUGHNESS_BSDF_NAME = mitsuba_scene.METALLIC_ROUGHNESS_BSDF_NAME, self.name

    def __exit__(self, *exc):
        mitsuba_scene.METALLIC_ROUGHNESS_BSDF_NAME = self.saved


def constant(value, size: int = 2) -> np.ndarray:
    return np.full((size, size, 3), value, dtype=np.float32)


def quad_mesh(tangent=(1.0, 0.0, 0.0, 1.0)) -> TriangleMesh:
    """The square [-1, 1]^2 at z = 0, normal +z, u along +x and v along -y (row 0 of a texture at y = 1)."""
    positions = np.array([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], dtype=np.float32)
    uvs = np.stack([(positions[:, 0] + 1) / 2, (1 - positions[:, 1]) / 2], axis=1).astype(np.float32)
    return TriangleMesh(name="quad", material="mat", positions=positions,
                        normals=np.tile(np.float32([0, 0, 1]), (4, 1)), uvs=uvs,
                        indices=np.array([(0, 1, 2), (0, 2, 3)], dtype=np.uint32),
                        tangents=None if tangent is None else np.tile(np.float32(tangent), (4, 1)))


def quad_geometry(material: MetallicRoughness, textures: dict | None = None, *, tangent=(1.0, 0.0, 0.0, 1.0),
                  lights=(), camera=((0.0, 0.0, 3.0), (0.0, 0.0, 0.0)), fov: float = 45.0) -> SceneGeometry:
    scene = Scene(name="t", camera=Camera(position=camera[0], target=camera[1], fov=fov), lights=list(lights),
                  materials={"mat": material}, meshes=[PlaneMesh(name="quad", material="mat", shape="plane")])
    textures = {slot_key("mat", slot): tex if isinstance(tex, Texture) else Texture(name=slot, texels=tex)
                for slot, tex in (textures or {}).items()}
    return SceneGeometry(scene=scene, meshes=(quad_mesh(tangent),), textures=textures, digest="test",
                         materials={"mat": material})


SLOT = TextureSlot(image="test")


def intersect(geometry: SceneGeometry, origins: np.ndarray, directions: np.ndarray, plugin: str = NAME):
    """The plugin object of the quad (built by material_bsdf, on the mesh mesh_shape makes), the loaded scene, and the
    interactions of the rays."""
    with plugin_named(plugin):
        bsdf = mitsuba_scene.material_bsdf(geometry, "mat")
    scene = mi.load_dict({"type": "scene", "quad": mitsuba_scene.mesh_shape(geometry, geometry.meshes[0], bsdf)})
    ray = mi.Ray3f(mi.Point3f(*origins.T), mi.Vector3f(*directions.T))
    si = scene.ray_intersect(ray)
    assert np.all(np.array(si.is_valid())), "a test ray missed the quad"
    return bsdf, scene, si


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# (tangent xyzw, normal texel, normal_scale, viewer side): a plain frame, a mirrored one (w < 0), a tangent
# that is not orthogonal to n (nor unit), a scaled normal, and a face seen from behind.
NORMAL_CASES = [((1.0, 0.0, 0.0, 1.0), (0.7, 0.4, 0.8), 1.0, 1),
                ((1.0, 0.0, 0.0, -1.0), (0.7, 0.4, 0.8), 1.0, 1),
                ((0.8, 0.6, 0.9, 1.0), (0.3, 0.65, 0.9), 1.0, 1),
                ((1.0, 0.0, 0.0, 1.0), (0.8, 0.3, 0.7), 0.5, 1),
                ((0.0, 1.0, 0.0, -1.0), (0.7, 0.4, 0.8), 1.0, -1)]


def expected_normal(tangent, texel, scale, side) -> np.ndarray:
    """Rule 2 (and 3) of the contract in float64, for the quad's interpolated normal (0, 0, 1)."""
    n = np.array([0.0, 0.0, 1.0])
    t_i = np.asarray(tangent[:3])
    t = _unit(t_i - n * (n @ t_i))
    b = (1.0 if tangent[3] >= 0 else -1.0) * np.cross(n, t)
    c = 2 * np.asarray(texel) - 1
    return side * _unit(t * c[0] * scale + b * c[1] * scale + n * c[2])


def normal_map_problems(name: str, cases=NORMAL_CASES, n: int = 2000) -> list[str]:
    found = []
    rng = np.random.default_rng(11)
    for tangent, texel, scale, side in cases:
        material = MetallicRoughness(model="metallic_roughness", base_color=(0.6, 0.5, 0.4), metallic=0.3,
                                     roughness=0.35, normal_texture=SLOT, normal_scale=scale)
        geometry = quad_geometry(material, {"normal": constant(texel)}, tangent=tangent)
        targets = np.column_stack([rng.uniform(-0.9, 0.9, (n, 2)), np.zeros(n)])
        wi = unit_vectors(rng, n)
        wi[:, 2] = side * (np.abs(wi[:, 2]) + 0.05)
        wi = _unit(wi)
        bsdf, _, si = intersect(geometry, targets + wi, -wi, name)
        got_n = np.stack([np.array(c) for c in si.to_world(bsdf.shading_normal(si))], axis=1)
        want_n = expected_normal(tangent, texel, scale, 1)
        if not np.allclose(got_n, want_n, atol=2e-6):
            found.append(f"{tangent, texel, scale}: n' {np.round(got_n[0], 5).tolist()} != {np.round(want_n, 5)}")
        wo = unit_vectors(rng, n)
        got = rgb(si.bsdf().eval(mi.BSDFContext(), si, si.to_local(vec(wo))))
        want = model_f(material.base_color, material.metallic, material.roughness, wi, wo,
                       n_prime=expected_normal(tangent, texel, scale, 1))
        if not np.allclose(got, want, rtol=2e-3, atol=1e-6):
            found.append(f"{tangent, texel, scale, side}: eval differs from the formula on n'")
    return found


def test_normal_map_tilts_the_shading_normal():
    assert normal_map_problems(NAME) == []


@pytest.mark.parametrize("broken,case", [("BitangentUnsigned", 1), ("TangentNotOrthogonalised", 2),
                                         ("NormalScaleOnAll", 3), ("OneSided", 4)])
def test_normal_map_check_rejects(broken, case):
    assert normal_map_problems(BROKEN[broken], cases=[NORMAL_CASES[case]]), broken


def test_sampling_around_a_mapped_normal():
    """With a normal map, sample draws cosine-weighted around n' (turned to the viewer's side): its pdf is
    pdf(wo), its weight eval / pdf, and its directions lie above n'."""
    rng = np.random.default_rng(13)
    for tangent, texel, scale, side in (NORMAL_CASES[2], NORMAL_CASES[4]):
        material = MetallicRoughness(model="metallic_roughness", base_color=(0.6, 0.5, 0.4), metallic=0.3,
                                     roughness=0.35, normal_texture=SLOT, normal_scale=scale)
        n = 4096
        wi = unit_vectors(rng, n)
        wi[:, 2] = side * (np.abs(wi[:, 2]) + 0.05)
        wi = _unit(wi)
        targets = np.column_stack([rng.uniform(-0.9, 0.9, (n, 2)), np.zeros(n)])
        _, _, si = intersect(quad_geometry(material, {"normal": constant(texel)}, tangent=tangent), targets + wi, -wi)
        bsdf, ctx, u = si.bsdf(), mi.BSDFContext(), rng.random((3, n))
        bs, weight = bsdf.sample(ctx, si, mi.Float(u[0]), mi.Point2f(u[1], u[2]))
        f, pdf = rgb(bsdf.eval(ctx, si, bs.wo)), np.array(bsdf.pdf(ctx, si, bs.wo), dtype=np.float64)
        wo = np.stack([np.array(c) for c in si.to_world(bs.wo)], axis=1)
        n_side = expected_normal(tangent, texel, scale, side)
        assert np.all(wo @ n_side > -1e-6)
        assert np.allclose(np.array(bs.pdf), pdf, rtol=1e-5)
        assert np.allclose(rgb(weight), f / pdf[:, None], rtol=1e-4, atol=1e-6)
        assert np.mean(np.any(rgb(weight) > 0, axis=1)) > 0.5  # most samples light up


class FirstVertexTangent(Plugin):
    """The tangent of the triangle's first vertex, not interpolated."""

    def _interpolated_tangent(self, si, active):
        first_face, size, positions, faces, tangents = self._tangent_buffers()
        shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
        base = dr.gather(mi.UInt32, first_face, shape_id, active & (shape_id < size))
        known = active & (base > 0)
        i0 = dr.gather(mi.UInt32, faces, 3 * (base - 1 + si.prim_index), known)
        return dr.gather(mi.Vector4f, tangents, i0, known), known


BROKEN["FirstVertexTangent"] = "fxval_test_mr_firstvertextangent"
mi.register_bsdf(BROKEN["FirstVertexTangent"], _factory(FirstVertexTangent))


def interpolated_tangent_problems(name: str, n: int = 3000) -> list[str]:
    """Two meshes share a normal-mapped material (as scene_dict builds them): at every hit, the tangent the
    plugin interpolates is the mesh's ``vertex_tangent`` attribute as Mitsuba interpolates it, and its w
    the attribute ``vertex_tangent_sign``'s."""
    rng = np.random.default_rng(21)
    material = MetallicRoughness(model="metallic_roughness", normal_texture=SLOT)
    quads = []
    for k, shift in enumerate((-1.5, 1.5)):
        q = quad_mesh()
        tangents = np.column_stack([rng.normal(size=(4, 3)), np.where(rng.random(4) < 0.5, -1.0, 1.0)])
        quads.append(TriangleMesh(name=f"q{k}", material="mat", positions=q.positions + np.float32([shift, 0, 0]),
                                  normals=q.normals, uvs=q.uvs, indices=q.indices, tangents=tangents.astype(np.float32)))
    geometry = quad_geometry(material, {"normal": constant((0.6, 0.4, 0.9))})
    geometry = SceneGeometry(scene=geometry.scene, meshes=tuple(quads), textures=geometry.textures, digest="test",
                             materials=geometry.materials)
    with plugin_named(name):
        d = mitsuba_scene.scene_dict(geometry, (8, 8), seed=0, integrator={"type": DIRECT})
    scene = mi.load_dict(d)
    origins = np.column_stack([rng.uniform(-2.45, 2.45, n), rng.uniform(-0.95, 0.95, n), np.ones(n)])
    origins = origins[np.abs(np.abs(origins[:, 0]) - 1.5) < 0.95]
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(*origins.T), mi.Vector3f(0.0, 0.0, -1.0)))
    assert np.all(np.array(si.is_valid()))
    bsdf = d["mesh_0"].bsdf()
    assert d["mesh_1"].bsdf() is bsdf, "the meshes do not share their material's BSDF"
    t4, known = bsdf._interpolated_tangent(si, mi.Bool(True))
    got = np.stack([np.array(c) for c in (t4.x, t4.y, t4.z, t4.w)], axis=1)
    want = np.column_stack([np.stack([np.array(c) for c in si.shape.eval_attribute_3(mitsuba_scene.TANGENT, si)],
                                     axis=1), np.array(si.shape.eval_attribute_1(mitsuba_scene.TANGENT_SIGN, si))])
    found = []
    if not np.all(np.array(known)):
        found.append("the plugin does not know the tangents of a mesh drawn with it")
    if not np.allclose(got, want, atol=1e-5):
        found.append(f"interpolated tangents differ from the mesh attribute's by up to {np.max(np.abs(got - want)):.3g}")
    return found


def test_tangents_are_interpolated_as_the_mesh_attribute():
    assert interpolated_tangent_problems(NAME) == []


def test_tangent_check_rejects():
    assert interpolated_tangent_problems(BROKEN["FirstVertexTangent"])


def test_normal_scale_zero_is_the_unperturbed_normal():
    rng = np.random.default_rng(12)
    wi, wo = _unit(rng.normal(size=(500, 3)) + [0, 0, 2]), unit_vectors(rng, 500)
    targets = np.column_stack([rng.uniform(-0.9, 0.9, (500, 2)), np.zeros(500)])
    plain = MetallicRoughness(model="metallic_roughness", base_color=(0.6, 0.5, 0.4), metallic=0.3, roughness=0.35)
    evals = []
    for material, textures in ((plain, {}), (plain.model_copy(update={"normal_texture": SLOT, "normal_scale": 0.0}),
                                             {"normal": constant((0.9, 0.1, 0.6))})):
        _, _, si = intersect(quad_geometry(material, textures, tangent=(0.6, 0.8, 0.0, -1.0)), targets + wi, -wi)
        evals.append(rgb(si.bsdf().eval(mi.BSDFContext(), si, si.to_local(vec(wo)))))
    assert np.allclose(evals[0], evals[1], rtol=1e-5, atol=1e-8)
    assert np.allclose(evals[0], model_f((0.6, 0.5, 0.4), 0.3, 0.35, wi, wo), rtol=2e-3, atol=1e-6)


def test_a_mesh_without_tangents_has_no_tangent_attributes():
    geometry = quad_geometry(MetallicRoughness(model="metallic_roughness"), tangent=None)
    mesh = mitsuba_scene.mesh_shape(geometry, geometry.meshes[0], mitsuba_scene.material_bsdf(geometry, "mat"))
    assert not mesh.has_attribute(mitsuba_scene.TANGENT)
    with_tangents = quad_geometry(MetallicRoughness(model="metallic_roughness"))
    mesh = mitsuba_scene.mesh_shape(with_tangents, with_tangents.meshes[0], mitsuba_scene.material_bsdf(with_tangents, "mat"))
    assert mesh.has_attribute(mitsuba_scene.TANGENT) and mesh.has_attribute(mitsuba_scene.TANGENT_SIGN)


# ------------------------------------------------------------------ KHR_texture_transform through bitmap_texture

TRANSFORM = TextureSlot(image="test", offset=(0.25, -0.1), rotation=0.6, scale=(2.0, 0.5))


def texture_transform_problems(bitmap=mitsuba_scene.bitmap_texture, slot=TRANSFORM, size: int = 8) -> list[str]:
    """A uv_matrix M (offset, rotation, scale) samples texel (i, j) at the (u, v) that M maps onto its centre."""
    texels = np.zeros((size, size, 3), dtype=np.float32)
    texels[..., 0] = np.arange(size * size).reshape(size, size) / (size * size)  # every texel its own value
    texels[..., 1] = 0.5
    m = np.array(slot.uv_matrix())
    rows, cols = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    target = np.stack([(cols.ravel() + 0.5) / size, (rows.ravel() + 0.5) / size], axis=1)
    uv = np.linalg.solve(m[:, :2], (target - m[:, 2]).T).T  # M (u, v, 1) = the texel's centre
    texture = bitmap(texels, "repeat", slot.uv_matrix())
    got = rgb(texture.eval(interaction(mi.Vector3f(0, 0, 1), len(uv), mi.Point2f(uv[:, 0], uv[:, 1]))))
    want = texels.reshape(-1, 3)
    if not np.allclose(got, want, atol=1e-4):
        return [f"{np.sum(~np.all(np.isclose(got, want, atol=1e-4), axis=1))} of {len(uv)} texels sampled wrong"]
    return []


def test_texture_transform_samples_the_expected_texel():
    assert texture_transform_problems() == []
    assert texture_transform_problems(slot=TextureSlot(image="test", rotation=-2.0, scale=(-1.0, 3.0))) == []


@pytest.mark.parametrize("broken", ["ignored", "transposed", "inverse"])
def test_texture_transform_check_rejects(broken):
    def bitmap(texels, wrap, uv_matrix):
        m = np.vstack([np.array(uv_matrix), [0.0, 0.0, 1.0]])
        transposed = m.copy()
        transposed[:2, :2] = m[:2, :2].T  # the rotation the other way round
        wrong = {"ignored": np.eye(3), "transposed": transposed, "inverse": np.linalg.inv(m)}[broken]
        return mitsuba_scene.bitmap_texture(texels, wrap, tuple(map(tuple, wrong[:2])))

    assert texture_transform_problems(bitmap)


def test_bsdf_samples_every_slot_through_its_own_transform():
    """material_bsdf hands each slot's uv_matrix to its bitmap: a base colour texture with a transform is the base
    colour the transform says at a hit point."""
    texels = np.zeros((2, 2, 3), dtype=np.float32)
    texels[0, 0], texels[0, 1], texels[1, 0], texels[1, 1] = (0.9, 0, 0), (0, 0.9, 0), (0, 0, 0.9), (0.5, 0.5, 0.5)
    shift = TextureSlot(image="test", offset=(0.5, 0.0))  # u + 0.5: the other column
    material = MetallicRoughness(model="metallic_roughness", base_color_texture=shift, metallic=0.0, roughness=1.0)
    geometry = quad_geometry(material, {"base_color": Texture(name="b", texels=texels, uv_matrix=shift.uv_matrix(),
                                                              wrap="repeat")})
    # uv of the hit (0.25, 0.25) at the quad's point (-0.5, 0.5): the transform reads texel (0, 1)
    bsdf, _, si = intersect(geometry, np.array([[-0.5, 0.5, 1.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert rgb(si.bsdf().eval_diffuse_reflectance(si)) == pytest.approx(np.array([[0.0, 0.9, 0.0]]), abs=1e-5)


# ------------------------------------------------------------------ the alpha test and the ambient albedo

class AlphaIgnored(Plugin):
    def eval_attribute_1(self, name, si, active=True):
        return mi.Float(1.0)


class EmissionTwice(Plugin):
    def eval_attribute_3(self, name, si, active=True):
        return 2.0 * Plugin.eval_attribute_3(self, name, si, active)


for _cls in (AlphaIgnored, EmissionTwice):
    BROKEN[_cls.__name__] = f"fxval_test_mr_{_cls.__name__.lower()}"
    mi.register_bsdf(BROKEN[_cls.__name__], _factory(_cls))


def alpha_problems(name: str) -> list[str]:
    """Alpha 1 on the texture's left half and 0 on its right (cutoff 0.5, bilinear): the left of the quad exists,
    the right is cut away, and rays pass through the cut part to what lies behind."""
    alpha = np.zeros((4, 4), dtype=np.float32)
    alpha[:, :2] = 1.0
    material = MetallicRoughness(model="metallic_roughness", base_color_texture=SLOT, alpha_mode="MASK",
                                 alpha_cutoff=0.5)
    geometry = quad_geometry(material, {"base_color": Texture(name="b", texels=constant(0.5, 4), alpha=alpha)})
    xs = np.array([-0.8, -0.3, 0.3, 0.8])
    origins = np.column_stack([xs, np.zeros(4), np.ones(4)])
    bsdf, scene, si = intersect(geometry, origins, np.tile([0.0, 0.0, -1.0], (4, 1)), name)
    found = []
    if not mitsuba_scene.has_alpha_test(scene):
        found.append("has_alpha_test is False")
    opacity = np.array(si.bsdf().eval_attribute_1(mitsuba_scene.OPACITY, si))
    if not np.array_equal(opacity, [1.0, 1.0, 0.0, 0.0]):
        found.append(f"opacity {opacity.tolist()} != [1, 1, 0, 0]")
    ray = mi.Ray3f(mi.Point3f(*origins.T), mi.Vector3f(0.0, 0.0, -1.0))
    hit = np.array(mitsuba_scene.first_surface(scene, ray, mi.Bool(True))[1])
    if not np.array_equal(hit, [True, True, False, False]):
        found.append(f"first_surface hits {hit.tolist()} != [True, True, False, False]")
    return found


def test_alpha_test():
    assert alpha_problems(NAME) == []


def test_alpha_check_rejects():
    assert alpha_problems(BROKEN["AlphaIgnored"])


def ambient_problems(name: str) -> list[str]:
    """The albedo the ambient term sees (rule 5): c_diff x occlusion = base (1 - metallic) occlusion."""
    found = []
    for metallic, occlusion in ((0.25, 0.5), (0.0, 1.0), (1.0, 0.7), (0.6, 0.2)):
        material = MetallicRoughness(model="metallic_roughness", base_color=(0.8, 0.6, 0.4),
                                     metallic_roughness_texture=SLOT, occlusion_texture=SLOT)
        geometry = quad_geometry(material, {"metallic_roughness": constant((0.0, 0.5, metallic)),
                                            "occlusion": constant((occlusion, 0.9, 0.9))})
        _, _, si = intersect(geometry, np.array([[0.1, 0.2, 1.0]]), np.array([[0.0, 0.0, -1.0]]), name)
        got = rgb(si.bsdf().eval_diffuse_reflectance(si))[0]
        want = np.array([0.8, 0.6, 0.4]) * (1 - metallic) * occlusion
        if not np.allclose(got, want, rtol=1e-5, atol=1e-7):
            found.append(f"metallic {metallic} occlusion {occlusion}: {np.round(got, 5).tolist()} != {want.tolist()}")
    return found


def test_ambient_albedo_is_c_diff_times_occlusion():
    assert ambient_problems(NAME) == []


@pytest.mark.parametrize("broken", ["AmbientWithoutOcclusion", "AmbientWithoutMetallic"])
def test_ambient_check_rejects(broken):
    assert ambient_problems(BROKEN[broken])


# ------------------------------------------------------------------ emission and a render, by the direct integrator

from fxval.reference.direct import INTEGRATOR as DIRECT  # noqa: E402
from fxval.reference.direct import register as register_direct  # noqa: E402

register_direct()
RESOLUTION = (31, 31)  # an odd size: the centre pixel is centred on the camera's target
CENTRE = (15, 15)
SPOTS = [Spotlight(name="a", position=(0.6, 0.4, 2.0), target=(0.0, 0.0, 0.0), intensity=(8.0, 6.0, 4.0),
                   cutoff_angle=60.0, beam_width=50.0),
         Spotlight(name="b", position=(-1.0, -0.5, 1.5), target=(0.0, 0.0, 0.0), intensity=(2.0, 3.0, 5.0),
                   cutoff_angle=60.0, beam_width=50.0)]
CAMERA = ((0.3, -0.6, 3.0), (0.0, 0.0, 0.0))


def render(geometry: SceneGeometry, plugin: str = NAME, integrator: str = DIRECT, spp: int = 16) -> np.ndarray:
    with plugin_named(plugin):
        d = mitsuba_scene.scene_dict(geometry, RESOLUTION, seed=0, integrator={"type": integrator})
    return np.array(mi.render(mi.load_dict(d), spp=spp, seed=0), dtype=np.float64)[..., :3]


def closed_form(material: MetallicRoughness, lights, camera=CAMERA) -> np.ndarray:
    """f I cos / d^2 summed over the spotlights, at the quad's point the camera looks at (its target)."""
    p = np.asarray(camera[1])
    wi = _unit(np.asarray(camera[0]) - p)[None]
    total = np.zeros(3)
    for light in lights:
        to_light = np.asarray(light.position) - p
        f_cos = model_f(material.base_color, material.metallic, material.roughness, wi, _unit(to_light)[None])[0]
        total += f_cos * np.asarray(light.intensity) / (to_light @ to_light)
    return total


def direct_problems(plugin: str = NAME, integrator: str = DIRECT) -> list[str]:
    """The centre pixel of a quad under two spotlights is f I cos / d^2 of each, plus what the quad emits (once)."""
    lit = MetallicRoughness(model="metallic_roughness", base_color=(0.7, 0.5, 0.3), metallic=0.5, roughness=0.4)
    emitting = lit.model_copy(update={"emissive": (3.0, 2.0, 0.1)})  # above 1: KHR_materials_emissive_strength
    found = []
    for material, lights, emitted in ((lit, SPOTS, 0.0), (emitting, [], 1.0), (emitting, SPOTS, 1.0)):
        geometry = quad_geometry(material, lights=lights, camera=CAMERA, fov=10.0)
        got = render(geometry, plugin, integrator)[CENTRE]
        want = closed_form(material, lights) + emitted * np.asarray(material.emissive)
        if not np.allclose(got, want, rtol=1e-3):
            found.append(f"{len(lights)} lights, emissive {material.emissive}: centre pixel "
                         f"{np.round(got, 5).tolist()} != {np.round(want, 5).tolist()}")
    return found


def test_direct_render_matches_the_closed_form_and_adds_emission_once():
    assert direct_problems() == []


def _emission_per_light(mi, dr):
    """The direct integrator with the emission added once per spotlight instead of once."""
    from fxval.reference.direct import define_direct_all_lights

    base = define_direct_all_lights(mi, dr)

    class EmissionPerLight(base):
        def sample(self, scene, sampler, ray, medium=None, active=True):
            result, valid, aovs = base.sample(self, scene, sampler, ray, medium, active)
            si, ok = mitsuba_scene.first_surface(scene, ray, active)
            for _ in range(len(scene.emitters()) - 1):
                result += dr.select(ok, mitsuba_scene.emission(si, ray, ok), 0.0)
            return result, valid, aovs

    return EmissionPerLight


mitsuba_scene.register_integrator("fxval_test_emission_per_light", _emission_per_light)


@pytest.mark.parametrize("plugin,integrator", [("EmissionTwice", DIRECT), ("CosineOfIncident", DIRECT),
                                               (None, "fxval_test_emission_per_light")])
def test_direct_check_rejects(plugin, integrator):
    assert direct_problems(NAME if plugin is None else BROKEN[plugin], integrator)


def test_textured_material_renders_as_its_numbers():
    """The same material through constant textures (base colour, metallic-roughness, occlusion, emissive) and
    through its numbers renders the same image."""
    numbers = MetallicRoughness(model="metallic_roughness", base_color=(0.7, 0.5, 0.3), metallic=0.5, roughness=0.4,
                                emissive=(0.05, 0.1, 0.02))
    textured = numbers.model_copy(update={"base_color_texture": SLOT, "metallic_roughness_texture": SLOT,
                                          "occlusion_texture": SLOT, "emissive_texture": SLOT})
    textures = {"base_color": constant((0.7, 0.5, 0.3)), "metallic_roughness": constant((0.0, 0.4, 0.5)),
                "occlusion": constant((0.3, 0.3, 0.3)), "emissive": constant((0.05, 0.1, 0.02))}
    a = render(quad_geometry(numbers, lights=SPOTS, camera=CAMERA, fov=10.0))
    b = render(quad_geometry(textured, textures, lights=SPOTS, camera=CAMERA, fov=10.0))
    assert np.allclose(a, b, rtol=1e-5, atol=1e-7)


def test_ambient_occlusion_reference_sees_c_diff_times_occlusion():
    """reference/ao on a lone quad (nothing occludes it): its ambient-lit colour and its albedo AOV are
    ambient x base (1 - metallic) x occlusion."""
    from fxval.reference.ao import REFERENCE as AO
    from fxval.references import ReferenceJob
    from fxval.scene.model import Ambient

    material = MetallicRoughness(model="metallic_roughness", base_color=(0.7, 0.5, 0.3), metallic=0.5,
                                 roughness=0.4, occlusion_texture=SLOT)
    geometry = quad_geometry(material, {"occlusion": constant((0.5, 0.5, 0.5))}, camera=CAMERA, fov=10.0)
    scene = geometry.scene.model_copy(update={"ambient": Ambient(radiance=(2.0, 1.0, 0.5))})
    geometry = SceneGeometry(scene=scene, meshes=geometry.meshes, textures=geometry.textures, digest="test",
                             materials=geometry.materials)
    out = AO.prepare(ReferenceJob(geometry=geometry, resolution=(15, 15), params=dict(AO.defaults)))(0, 16)
    albedo = np.array([0.7, 0.5, 0.3]) * 0.5 * 0.5
    assert out["albedo"][7, 7] == pytest.approx(albedo, rel=1e-5)
    assert out["color"][7, 7] == pytest.approx(albedo * [2.0, 1.0, 0.5], rel=1e-5)
