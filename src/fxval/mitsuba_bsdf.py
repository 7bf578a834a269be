"""The material models as Mitsuba BSDF plugins: Lambert + normalised Blinn-Phong (``BSDF_NAME``), the
same materials read as reflection-vector Phong (``PHONG_BSDF_NAME``), and glTF's metallic-roughness model
(``METALLIC_ROUGHNESS_BSDF_NAME``), registered by :func:`fxval.mitsuba_scene.scene_dict`.

Imported only once Mitsuba's variant is chosen and set (:func:`fxval.mitsuba_env.mitsuba`): the classes
derive from that variant's ``mi.BSDF``.
"""

from __future__ import annotations

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import BLEND_ALPHA, EMISSION, OPACITY
from fxval.scene.model import MIN_ROUGHNESS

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
        """``opacity``: 1 where the alpha test keeps the surface, 0 where it cuts it away; ``blend_alpha``:
        -1 (a Blinn-Phong material never blends)."""
        if name == BLEND_ALPHA:
            return mi.Float(-1.0)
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


class MetallicRoughnessBSDF(mi.BSDF):
    """glTF 2.0's metallic-roughness BRDF (``fxval.scene.model.MetallicRoughness``), two-sided, per texel.

    Properties: ``base_color`` (texture or colour); ``alpha`` (texture) and ``alpha_cutoff``: the alpha test,
    as ``BlinnPhongBSDF`` has it; ``metallic_roughness`` (texture: green = roughness, blue = metallic) or the
    numbers ``metallic`` and ``roughness``; ``normal`` (texture of raw [0, 1] values) and ``normal_scale``;
    ``occlusion`` (texture, channel 0: the factor on the ambient term); ``emissive`` (texture or colour:
    radiance, read through the attribute ``emission``); ``coverage`` (texture or number), only for a BLEND
    material: its alpha, read through the attribute ``blend_alpha`` (-1 for a material that does not blend;
    ``fxval.mitsuba_scene.first_hit`` composites it).

    Computed in the shading frame of the interpolated normal n (Mitsuba's ``sh_frame``), which is the
    world-space arithmetic of the contract's rules rotated: with a normal map, t = the mesh's interpolated
    tangent (xyz) made orthogonal to n, b = sign(w) n x t, n' = normalize(t c.x + b c.y + n c.z) for
    c = 2 texel - 1 with c.xy scaled by ``normal_scale``; n' is turned over where the viewer is behind n
    (two-sided), and the BRDF is evaluated on it: zero unless n'.l > 0 and n'.v > 0. The tangents are those
    ``fxval.mitsuba_scene.mesh_shape`` hands over (:meth:`add_tangents`, the same as the mesh's ``vertex_tangent``
    and ``vertex_tangent_sign`` attributes); where the plugin has none for a mesh, t is the frame's own.

    Sampling is cosine-weighted around n' (the references evaluate the BRDF only against delta lights; this
    stays unbiased for any integrator).
    """

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.base_color = props.get_texture("base_color")
        self.alpha = props.get_texture("alpha") if "alpha" in props else None
        self.metallic_roughness = props.get_texture("metallic_roughness") if "metallic_roughness" in props else None
        # Numbers are opaque, not literals: materials that differ only in them share one compiled callable
        # (Dr.Jit merges identical ones; a scene of 100 materials would otherwise compile 100 of them).
        self.alpha_cutoff = dr.opaque(mi.Float, float(props.get("alpha_cutoff", 0.0)))
        self.metallic = dr.opaque(mi.Float, float(props.get("metallic", 1.0)))
        self.roughness = dr.opaque(mi.Float, float(props.get("roughness", 1.0)))
        self.normal = props.get_texture("normal") if "normal" in props else None
        self.normal_scale = dr.opaque(mi.Float, float(props.get("normal_scale", 1.0)))
        self.occlusion = props.get_texture("occlusion") if "occlusion" in props else None
        self.emissive = props.get_texture("emissive") if "emissive" in props else None
        self.coverage = props.get_texture("coverage") if "coverage" in props else None
        self._tangent_meshes: list = []  # add_tangents
        self._tangent_data = None
        self.m_flags = (
            mi.BSDFFlags.DiffuseReflection
            | mi.BSDFFlags.GlossyReflection
            | mi.BSDFFlags.FrontSide
            | mi.BSDFFlags.BackSide
        )
        self.m_components = [self.m_flags]

    # -------------------------------------------------------------- the material at a point

    def _metallic_roughness(self, si, active):
        if self.metallic_roughness is None:
            return self.metallic, self.roughness
        mr = self.metallic_roughness.eval(si, active)
        return mr.z, mr.y

    def add_tangents(self, shape, positions, indices, tangents) -> None:
        """The tangent frame of a mesh ``shape`` drawn with this material (``fxval.mitsuba_scene.mesh_shape``):
        its world-space vertex positions (N, 3), triangles (M, 3) and tangents (N, 4: xyz, w the sign).

        The BSDF interpolates the tangents itself, from its own copies, rather than through the shape's
        ``vertex_tangent`` attribute: ``si.shape.eval_attribute_3`` inside a BSDF is a call nested in the
        call of every BSDF, which Dr.Jit records for every shape of the scene in every material's trace
        (100 materials on 100 meshes: a 230,000-operation kernel and 40 s of compilation a render)."""
        shape_id = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])
        self._tangent_meshes.append((shape_id, np.asarray(positions, np.float32), np.asarray(indices, np.uint32),
                                     np.asarray(tangents, np.float32)))
        self._tangent_data = None

    def _tangent_buffers(self):
        if self._tangent_data is None and self._tangent_meshes:
            ids = [m[0] for m in self._tangent_meshes]
            first_face = np.zeros(max(ids) + 1, dtype=np.uint32)  # by shape id: 1 + its first face, 0: none
            positions, faces, tangents, vertices, count = [], [], [], 0, 0
            for shape_id, p, f, t in self._tangent_meshes:
                first_face[shape_id] = count + 1
                positions.append(p)
                faces.append(f + np.uint32(vertices))
                tangents.append(t)
                vertices, count = vertices + len(p), count + len(f)
            # The table's size is opaque, not a literal: materials that differ only in their data share one
            # compiled callable (Dr.Jit merges identical ones), whatever their meshes.
            self._tangent_data = (mi.UInt32(first_face), dr.opaque(mi.UInt32, len(first_face)),
                                  mi.Float(np.concatenate(positions).ravel()),
                                  mi.UInt32(np.concatenate(faces).ravel()), mi.Float(np.concatenate(tangents).ravel()))
        return self._tangent_data

    def _interpolated_tangent(self, si, active):
        """The tangent (xyz, w) of the mesh at si, interpolated with the barycentric coordinates of si.p in
        its triangle, and where the BSDF knows the shape's tangents."""
        first_face, size, positions, faces, tangents = self._tangent_buffers()
        shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
        base = dr.gather(mi.UInt32, first_face, shape_id, active & (shape_id < size))
        known = active & (base > 0)
        face = base - 1 + si.prim_index
        index = [dr.gather(mi.UInt32, faces, 3 * face + k, known) for k in range(3)]
        p0, p1, p2 = (dr.gather(mi.Point3f, positions, i, known) for i in index)
        du, dv, rel = p1 - p0, p2 - p0, si.p - p0
        d00, d01, d11 = dr.dot(du, du), dr.dot(du, dv), dr.dot(dv, dv)
        d20, d21 = dr.dot(rel, du), dr.dot(rel, dv)
        inv = dr.rcp(d00 * d11 - d01 * d01)
        b1, b2 = (d11 * d20 - d01 * d21) * inv, (d00 * d21 - d01 * d20) * inv
        t0, t1, t2 = (dr.gather(mi.Vector4f, tangents, i, known) for i in index)
        return (1.0 - b1 - b2) * t0 + b1 * t1 + b2 * t2, known

    def _tangent_frame(self, si, active):
        """t and b of the normal map in the shading frame: the mesh's interpolated tangent made orthogonal to n,
        and sign(w) n x t."""
        if self._tangent_buffers() is None:
            t_i, sign, known = mi.Vector3f(1.0, 0.0, 0.0), mi.Float(1.0), mi.Bool(False)
        else:
            t4, known = self._interpolated_tangent(si, active)
            t_i = si.to_local(mi.Vector3f(t4.x, t4.y, t4.z))
            sign = dr.select(t4.w >= 0.0, 1.0, -1.0)
        t = mi.Vector3f(t_i.x, t_i.y, 0.0)  # t_i - n (n . t_i), n = z
        length2 = dr.squared_norm(t)
        # A mesh without tangents (or a degenerate one) falls back on the frame's own first axis.
        ok = known & (length2 > 1e-20)
        t = dr.select(ok, t * dr.rsqrt(dr.maximum(length2, 1e-20)), mi.Vector3f(1.0, 0.0, 0.0))
        return t, dr.select(ok, sign, 1.0) * mi.Vector3f(-t.y, t.x, 0.0)  # b = s n x t

    def shading_normal(self, si, active=True):
        """n' in the shading frame (rule 2), before the two-sided flip: (0, 0, 1) without a normal map."""
        if self.normal is None:
            return mi.Vector3f(0.0, 0.0, 1.0)
        t, b = self._tangent_frame(si, active)
        c = 2.0 * self.normal.eval(si, active) - 1.0
        return dr.normalize(t * (c.x * self.normal_scale) + b * (c.y * self.normal_scale)
                            + mi.Vector3f(0.0, 0.0, c.z))

    def _normal(self, si, active):
        """n' turned towards the viewer's side of the interpolated normal (rule 3)."""
        n = self.shading_normal(si, active)
        return dr.select(si.wi.z < 0.0, -n, n)

    # The terms of the BRDF (separate, so that a test can break one of them).
    min_roughness = MIN_ROUGHNESS

    @staticmethod
    def _fresnel(f0, n, wi, h):
        return f0 + (1.0 - f0) * dr.power(1.0 - dr.maximum(dr.dot(wi, h), 0.0), 5.0)

    @staticmethod
    def _visibility(n_dot_v, n_dot_l, a2):
        """The height-correlated Smith term of GGX, with the 1 / (4 n.l n.v) of the microfacet BRDF."""
        return 0.5 / (n_dot_l * dr.sqrt(dr.square(n_dot_v) * (1.0 - a2) + a2)
                      + n_dot_v * dr.sqrt(dr.square(n_dot_l) * (1.0 - a2) + a2))

    @staticmethod
    def _diffuse(F, c_diff):
        return (1.0 - F) * c_diff * dr.inv_pi

    def _brdf(self, si, n, wi, wo, active):
        """f(wi, wo) on the shading normal n (local frame), and n.wo; zero unless n.wi > 0 and n.wo > 0."""
        n_dot_v, n_dot_l = dr.dot(n, wi), dr.dot(n, wo)
        ok = active & (n_dot_v > 0.0) & (n_dot_l > 0.0)
        base = self.base_color.eval(si, ok)
        metallic, roughness = self._metallic_roughness(si, ok)
        r = dr.maximum(roughness, self.min_roughness)
        a2 = dr.square(r * r)
        h = dr.normalize(wi + wo)
        c_diff = base * (1.0 - metallic)
        F = self._fresnel(0.04 * (1.0 - metallic) + base * metallic, n, wi, h)
        # (n.h)^2 (a^2 - 1) + 1 as (n.h)^2 a^2 + |n x h|^2: 1 - (n.h)^2 cancels in float32 near the mirror
        # direction, where a rough-0.045 lobe is a few 1e-6 wide.
        D = a2 / (dr.pi * dr.square(dr.square(dr.dot(n, h)) * a2 + dr.squared_norm(dr.cross(n, h))))
        f = self._diffuse(F, c_diff) + F * (D * self._visibility(n_dot_v, n_dot_l, a2))
        return dr.select(ok, f, 0.0), dr.select(ok, n_dot_l, 0.0)

    # -------------------------------------------------------------- mi.BSDF

    def eval(self, ctx, si, wo, active=True):
        f, cos = self._brdf(si, self._normal(si, active), si.wi, wo, active)
        return f * cos

    def pdf(self, ctx, si, wo, active=True):
        n = self._normal(si, active)
        return dr.select(active, dr.maximum(dr.dot(n, wo), 0.0) * dr.inv_pi, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        n = self._normal(si, active)
        f, cos = self._brdf(si, n, si.wi, wo, active)
        return f * cos, dr.select(active, dr.maximum(dr.dot(n, wo), 0.0) * dr.inv_pi, 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        n = self._normal(si, active)
        local = mi.warp.square_to_cosine_hemisphere(sample2)
        bs = mi.BSDFSample3f()
        bs.wo = mi.Frame3f(n).to_world(local)
        bs.pdf = dr.select(active, mi.warp.square_to_cosine_hemisphere_pdf(local), 0.0)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        f, cos = self._brdf(si, n, si.wi, bs.wo, active & (bs.pdf > 0))
        return bs, dr.select(bs.pdf > 0, f * cos / dr.maximum(bs.pdf, 1e-12), 0.0)

    def eval_diffuse_reflectance(self, si, active=True):
        """The albedo the ambient term sees: c_diff x occlusion (rule 5)."""
        metallic, _ = self._metallic_roughness(si, active)
        albedo = self.base_color.eval(si, active) * (1.0 - metallic)
        if self.occlusion is not None:
            albedo = albedo * self.occlusion.eval(si, active).x
        return albedo

    def has_attribute(self, name, active=True):
        if name == OPACITY:
            return self.alpha is not None
        if name == BLEND_ALPHA:
            return self.coverage is not None
        return name == EMISSION and self.emissive is not None

    def eval_attribute_1(self, name, si, active=True):
        """``opacity``: 1 where the alpha test keeps the surface, 0 where it cuts it away; ``blend_alpha``:
        a BLEND material's coverage alpha, -1 for a material that does not blend."""
        if name == BLEND_ALPHA:
            return mi.Float(-1.0) if self.coverage is None else self.coverage.eval_1(si, active)
        if name != OPACITY or self.alpha is None:
            return mi.Float(1.0)
        return dr.select(self.alpha.eval_1(si, active) >= self.alpha_cutoff, 1.0, 0.0)

    def eval_attribute_3(self, name, si, active=True):
        """``emission``: the radiance the surface emits (both sides), zero for a material that does not."""
        if name != EMISSION or self.emissive is None:
            return mi.Color3f(0.0)
        return self.emissive.eval(si, active)

    def traverse(self, callback):
        callback.put("base_color", self.base_color, +mi.ParamFlags.Differentiable)
        if self.metallic_roughness is not None:
            callback.put("metallic_roughness", self.metallic_roughness, +mi.ParamFlags.Differentiable)
        callback.put("metallic", self.metallic, +mi.ParamFlags.Differentiable)
        callback.put("roughness", self.roughness, +mi.ParamFlags.Differentiable)
        callback.put("normal_scale", self.normal_scale, +mi.ParamFlags.Differentiable)
        for key in ("normal", "occlusion", "emissive"):
            if getattr(self, key) is not None:
                callback.put(key, getattr(self, key), +mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys=None):
        for key in keys or []:
            if key in ("metallic", "roughness", "normal_scale"):
                dr.make_opaque(getattr(self, key))

    def to_string(self):
        return (f"MetallicRoughnessBSDF[base_color={self.base_color}, metallic_roughness={self.metallic_roughness}, "
                f"metallic={self.metallic}, roughness={self.roughness}, normal={self.normal is not None}, "
                f"occlusion={self.occlusion is not None}, emissive={self.emissive is not None}]")
