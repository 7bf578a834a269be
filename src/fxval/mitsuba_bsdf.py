"""The material model as Mitsuba BSDF plugins: Lambert + normalised Blinn-Phong (``BSDF_NAME``), and the
same materials read as reflection-vector Phong (``PHONG_BSDF_NAME``), registered by
:func:`fxval.mitsuba_scene.scene_dict`.

Imported only once Mitsuba's variant is chosen and set (:func:`fxval.mitsuba_env.mitsuba`): the classes
derive from that variant's ``mi.BSDF``.
"""

from __future__ import annotations

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import OPACITY

mi = mitsuba()  # first: it sets up the libLLVM that Dr.Jit loads

import drjit as dr  # noqa: E402


class BlinnPhongBSDF(mi.BSDF):
    """Two-sided Lambert + normalised Blinn-Phong: albedo/pi + ks (n+8)/(8 pi) max(0, n.h)^n.

    Sampling is cosine-weighted (the lobe is only evaluated against delta lights and AO-free direct
    lighting here, where sampling quality does not matter; it stays unbiased for any integrator).
    """

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        # A texture object is kept as given; a colour or a number (a scene dict's {"type": "rgb"}) becomes
        # a texture, as Mitsuba's own BSDFs take their reflectances.
        self.albedo = props.get_texture("albedo")
        self.specular = mi.Color3f(props["specular"])
        self.exponent = mi.Float(props["exponent"])
        # The alpha test: the surface exists where the alpha texture's bilinear lookup >= the cutoff.
        self.alpha = props.get_texture("alpha") if "alpha" in props else None
        self.alpha_cutoff = float(props.get("alpha_cutoff", 0.0))
        self.m_flags = (
            mi.BSDFFlags.DiffuseReflection
            | mi.BSDFFlags.GlossyReflection
            | mi.BSDFFlags.FrontSide
            | mi.BSDFFlags.BackSide
        )
        self.m_components = [self.m_flags]

    @staticmethod
    def _two_sided(si, wo):
        flip = mi.Frame3f.cos_theta(si.wi) < 0
        wi = mi.Vector3f(si.wi.x, si.wi.y, dr.select(flip, -si.wi.z, si.wi.z))
        wo = mi.Vector3f(wo.x, wo.y, dr.select(flip, -wo.z, wo.z))
        return wi, wo

    def _brdf(self, si, wi, wo, active):
        h = dr.normalize(wi + wo)
        lobe = dr.power(dr.maximum(h.z, 0.0), self.exponent) * (self.exponent + 8.0) / (8.0 * dr.pi)
        return self.albedo.eval(si, active) * dr.inv_pi + self.specular * lobe

    def eval(self, ctx, si, wo, active=True):
        wi, wo_l = self._two_sided(si, wo)
        ok = active & (wi.z > 0) & (wo_l.z > 0)
        return dr.select(ok, self._brdf(si, wi, wo_l, ok) * wo_l.z, 0.0)

    def pdf(self, ctx, si, wo, active=True):
        wi, wo_l = self._two_sided(si, wo)
        ok = active & (wi.z > 0) & (wo_l.z > 0)
        return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo_l), 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        flip = mi.Frame3f.cos_theta(si.wi) < 0
        local = mi.warp.square_to_cosine_hemisphere(sample2)
        wo = mi.Vector3f(local.x, local.y, dr.select(flip, -local.z, local.z))
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(local)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        wi, wo_l = self._two_sided(si, wo)
        ok = active & (wi.z > 0) & (bs.pdf > 0)
        weight = self._brdf(si, wi, wo_l, ok) * wo_l.z / dr.maximum(bs.pdf, 1e-12)
        return bs, dr.select(ok, weight, 0.0)

    def eval_diffuse_reflectance(self, si, active=True):
        return self.albedo.eval(si, active)

    def has_attribute(self, name, active=True):
        return name == OPACITY and self.alpha is not None

    def eval_attribute_1(self, name, si, active=True):
        """``opacity``: 1 where the alpha test keeps the surface, 0 where it cuts it away."""
        if self.alpha is None:
            return mi.Float(1.0)
        return dr.select(self.alpha.eval_1(si, active) >= self.alpha_cutoff, 1.0, 0.0)

    def traverse(self, callback):
        # The very objects eval reads: mi.traverse(...)[key] = value assigns into them in place.
        callback.put("albedo", self.albedo, +mi.ParamFlags.Differentiable)
        callback.put("specular", self.specular, +mi.ParamFlags.Differentiable)
        callback.put("exponent", self.exponent, +mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=None):
        # Nothing is derived from the parameters; a changed value is evaluated once and kept opaque, so
        # a sweep over values reuses one compiled kernel instead of baking each value in as a literal.
        keys = keys or []
        if "specular" in keys:
            dr.make_opaque(self.specular)
        if "exponent" in keys:
            dr.make_opaque(self.exponent)

    def to_string(self):
        return f"BlinnPhongBSDF[albedo={self.albedo}, specular={self.specular}, exponent={self.exponent}]"

class PhongBSDF(BlinnPhongBSDF):
    """Two-sided Lambert + normalised Phong on the reflection vector (the seed paper's "Phong shading"):
    albedo/pi + ks (n+2)/(2 pi) max(0, r.wo)^n, r = wi mirrored about the shading normal. Symmetric in
    wi and wo; the lobe reflects exactly ks at normal incidence. Sampled as Blinn-Phong (cosine)."""

    def _brdf(self, si, wi, wo, active):
        r_dot_wo = dr.maximum(wi.z * wo.z - wi.x * wo.x - wi.y * wo.y, 0.0)
        lobe = dr.power(r_dot_wo, self.exponent) * (self.exponent + 2.0) / (2.0 * dr.pi)
        return self.albedo.eval(si, active) * dr.inv_pi + self.specular * lobe

    def to_string(self):
        return f"PhongBSDF[albedo={self.albedo}, specular={self.specular}, exponent={self.exponent}]"
