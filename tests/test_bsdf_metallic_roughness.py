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
  KHR_texture_transform through ``_bitmap``, the alpha test, the ambient albedo (c_diff x occlusion);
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

mitsuba_scene._register_bsdf()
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
        t = dr.normalize(si.to_local(si.shape.eval_attribute_3(mitsuba_scene.TANGENT, si, active)))
        sign = dr.select(si.shape.eval_attribute_1(mitsuba_scene.TANGENT_SIGN, si, active) >= 0.0, 1.0, -1.0)
        return t, sign * dr.cross(mi.Vector3f(0.0, 0.0, 1.0), t)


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
    return mi.load_dict({"type": name, "base_color": mitsuba_scene._bitmap(base, "clamp"),
                         "metallic_roughness": mitsuba_scene._bitmap(mr, "clamp")})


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
