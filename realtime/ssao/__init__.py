"""Screen-space ambient occlusion against ray-traced AO (``reference/ao``).

All variants estimate the ground truth's quantity, AO(p) = (1/pi) * integral of V_r(p, w) max(0, n.w) dw
over the hemisphere, with V_r = 1 when no geometry lies within r along w (1 = unoccluded), from a depth
buffer and normals:

* ``isolated`` mode: on the reference's own pinhole depth and normals (uploaded), so only the algorithm
  differs from the ground truth;
* ``end_to_end`` mode: on the rasterized G-buffer (one sample per pixel).

The metrics compare the AO buffer over the pixels that fully see a surface; ``figures`` adds the bias
and the ambient-lit image (albedo x ambient radiance x AO) against the reference's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fxval.effects import (IDENTITY_FIGURE, Effect, FigureInputs, FromRealtime, FromReference, MaskSpec, Param,
                           RealtimeOutput, Variant, identity_deviation)
from fxval.gl import FrameShader, Hook, Owned, flip_rows, set_uniforms
from fxval.realtime.deferred import GBUFFER, camera_matrices, gl_matrix

HERE = Path(__file__).parent
RADIUS = 1.0  # metres: the ground truth's ray length, and every variant's default radius


def _radius():
    return Param("radius", RADIUS, "occlusion radius, metres (the ground truth's is 1 m)", minimum=1e-3)


def _blur(default: int):
    return Param("blur_radius", default, "depth-aware blur radius in pixels, 0 = off", minimum=0, maximum=8)


_SAMPLES = Param("samples", 16, "samples per pixel", minimum=1, maximum=256)
_BIAS = Param("bias", 0.02, "depth bias, metres", minimum=0.0, maximum=1.0)
_GTAO = (_radius(), Param("slices", 4, "slices of the hemisphere", minimum=1, maximum=32),
         Param("steps", 8, "horizon search steps per side", minimum=1, maximum=64),
         Param("falloff", 0.1, "fraction of the radius over which occluders fade", minimum=0.0, maximum=1.0))

def _half_sphere(blur: int = 0, *, cosine: int = 0, range_check: int = 0):
    return (_radius(), _SAMPLES, _BIAS, _blur(blur),
            Param("cosine", cosine, "1: cosine-weighted directions (fxval's addition); 0: uniform", minimum=0, maximum=1),
            Param("range_check", range_check, "1: occluders beyond the radius fade out (fxval's addition)",
                  minimum=0, maximum=1))


# The seed paper's sentences (section 2.3, discussion 4.3) and how each is read.
_SEED_READINGS = (
    ("This is done by taking random sampling points in a sphere around the current pixel",
     "points uniform in the volume of a ball (cube-root radius) around the pixel's view-space position, of "
     "radius 1 m (none is given: the ground truth's), 16 of them (none given), from a per-pixel hash"),
    ("For each of those sampling points we compare the depth of the random point with the corresponding depth "
     "from the depth buffer",
     "the point is projected to the screen and the depth buffer's view depth at that pixel read"),
    ("If the value in the depth buffer is lower than the depth in the sampling point, it means that the point "
     "is hidden behind an object",
     "hidden when buffer depth < point depth - 2 cm: the bias (not in the paper) keeps a surface from "
     "occluding itself through depth quantisation; no range check (none is described)"),
    ("In this case we make the ambient factor lower",
     "ambient factor = 1 - the hidden fraction of the points"),
)
_HALF = (("A half sphere with the z-axis in the direction of the surface normal would probably give a better "
          "effect since planar areas such as walls should have no occlusion",
          "the same points restricted to the half ball about the normal: cos(theta) uniform in [0, 1], "
          "distances uniform in volume; nothing else changed"),)
_BLURRED = (("The noise that is inevitable with the random generation algorithm could also be blurred for a "
             "more smooth effect",
             "fxval's depth-aware blur pass (radius 2 px, depth sigma 5 cm; the paper names no filter)"),)

VARIANTS = {
    "flat": Variant("flat", HERE / "flat.glsl", origin="identity",
                    summary="AO = 1: the flat ambient term (the seed's baseline; doing nothing, the zero of skill)"),
    "seed": Variant("seed", HERE / "sphere.glsl", (_radius(), _SAMPLES, _BIAS, _blur(0)), readings=_SEED_READINGS,
                    origin="paper",
                    summary="the seed's SSAO: points in a sphere, no range check (paper's own)"),
    "seed_blur": Variant("seed_blur", HERE / "sphere.glsl", (_radius(), _SAMPLES, _BIAS, _blur(2)),
                         readings=_SEED_READINGS + _BLURRED,
                         origin="paper_fix",
                         summary="the seed + depth-aware blur (the paper's second proposed fix, alone)"),
    "half_sphere": Variant("half_sphere", HERE / "half_sphere.glsl", _half_sphere(),
                           readings=_SEED_READINGS + _HALF,
                           origin="paper_fix",
                           summary="points in the normal's half sphere (the paper's first proposed fix, alone)"),
    "half_sphere_blur": Variant("half_sphere_blur", HERE / "half_sphere.glsl", _half_sphere(2),
                                readings=_SEED_READINGS + _HALF + _BLURRED,
                                origin="paper_fix",
                                summary="half sphere + blur (both of the paper's proposed fixes)"),
    "half_sphere_cosine": Variant("half_sphere_cosine", HERE / "half_sphere.glsl", _half_sphere(cosine=1),
                                  readings=_SEED_READINGS + _HALF,
                                  origin="fxval",
                                  summary="half sphere, cosine-weighted directions (fxval's addition, alone)"),
    "half_sphere_range": Variant("half_sphere_range", HERE / "half_sphere.glsl", _half_sphere(range_check=1),
                                 readings=_SEED_READINGS + _HALF,
                                 origin="fxval",
                                 summary="half sphere with a range check (fxval's addition, alone)"),
    "hemisphere": Variant("hemisphere", HERE / "hemisphere.glsl", (_radius(), _SAMPLES, _BIAS, _blur(0)),
                          origin="fxval",
                          summary="normal-oriented hemisphere, cosine-weighted, distances over the radius, range "
                                  "check (fxval's additions together)"),
    "hemisphere_blur": Variant("hemisphere_blur", HERE / "hemisphere.glsl",
                               (_radius(), _SAMPLES, _BIAS, _blur(2)),
                               origin="fxval",
                               summary="hemisphere + depth-aware blur (fxval's additions + the paper's blur)"),
    "gtao": Variant("gtao", HERE / "gtao.glsl", (*_GTAO, _blur(0)),
                    origin="fxval",
                    summary="horizon-based, cosine-weighted (Jimenez et al. 2016, after XeGTAO; fxval's addition)"),
    "gtao_blur": Variant("gtao_blur", HERE / "gtao.glsl", (*_GTAO, _blur(2)),
                         origin="fxval",
                         summary="gtao + depth-aware blur (fxval's addition)"),
}

PASS_UNIFORMS = {"normal_depth", "projection", "world_to_view", "resolution", "tan_half_fov"}
AO_PASS = FrameShader("ssao", (HERE / "ao.frag",), hooks=(Hook("float ambient_occlusion(vec3 P, vec3 N, ivec2 px)"),),
                      host_uniforms=frozenset(PASS_UNIFORMS), host_params=frozenset({"blur_radius"}))
BLUR_PASS = FrameShader("ssao blur", (HERE / "blur.frag",),
                        host_uniforms=frozenset({"ao_tex", "normal_depth", "blur_radius", "depth_sigma"}))


class AOPass(Owned):
    """The targets of the AO pass (a variant's GLSL) and the optional blur, at one resolution."""

    def __init__(self, session, resolution: tuple[int, int]):
        super().__init__(session, resolution)
        ctx = self.ctx
        self.input, self.ao, self.blurred = self.float_textures(resolution, 4, 1, 1)
        self.ao_fbo = self.own(ctx.framebuffer(color_attachments=[self.ao]))
        self.blur_fbo = self.own(ctx.framebuffer(color_attachments=[self.blurred]))
        self.result = self.ao

    def passes(self, normal_depth_tex, variant: Variant, params: dict, view: np.ndarray, proj: np.ndarray):
        """The frame's passes [(name, draw)], their uniforms set."""
        ctx, gpu = self.ctx, self.session
        prog = gpu.program(AO_PASS, variant)
        w, h = self.resolution
        set_uniforms(prog, {"normal_depth": 0, "resolution": (float(w), float(h)),
                            "tan_half_fov": (1.0 / proj[0, 0], 1.0 / proj[1, 1]), **AO_PASS.uniforms(params)})
        if "projection" in prog:
            prog["projection"].write(gl_matrix(proj))
        if "world_to_view" in prog:
            prog["world_to_view"].write(np.ascontiguousarray(view[:3, :3].T, dtype="f4").tobytes())

        def setup():
            ctx.disable(ctx.DEPTH_TEST)
            ctx.disable(ctx.BLEND)
            normal_depth_tex.use(location=0)

        def ssao():
            self.ao_fbo.use()
            gpu.draw_fullscreen(prog)

        passes = [(None, setup), ("ssao", ssao)]
        radius = int(params.get("blur_radius", 0))
        self.result = self.ao
        if radius > 0:
            blur = gpu.program(BLUR_PASS)
            set_uniforms(blur, {"ao_tex": 1, "normal_depth": 0, "blur_radius": radius, "depth_sigma": 0.05})

            def blur_pass():
                self.blur_fbo.use()
                self.ao.use(location=1)
                gpu.draw_fullscreen(blur)

            passes.append(("blur", blur_pass))
            self.result = self.blurred
        return passes

    def read(self) -> np.ndarray:
        w, h = self.resolution
        return flip_rows(np.frombuffer(self.result.read(), dtype="f4").reshape(h, w))


def facing_camera(normals: np.ndarray, geometry, resolution) -> np.ndarray:
    """Reference normals turned towards the camera (materials are two-sided; so are the G-buffer's)."""
    view, proj = camera_matrices(geometry, resolution)
    w, h = resolution
    x = ((np.arange(w) + 0.5) / w * 2 - 1) / proj[0, 0]
    y = (1 - (np.arange(h) + 0.5) / h * 2) / proj[1, 1]
    rays_view = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -np.ones((h, 1))), axis=-1)
    rays_world = rays_view @ view[:3, :3]  # inverse rotation = transpose
    flip = np.sum(normals * rays_world, axis=-1) > 0
    out = np.where(flip[..., None], -normals, normals)
    length = np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(length > 0, out / np.maximum(length, 1e-12), 0.0).astype(np.float32)


def render(request) -> RealtimeOutput:
    geometry, res, gpu = request.geometry, request.resolution, request.gpu
    ao_pass = gpu.resource(("ssao", tuple(res)), lambda: AOPass(gpu, tuple(res)))
    view, proj = camera_matrices(geometry, res)
    inputs = request.inputs
    if request.mode == "isolated":
        normal = facing_camera(inputs["normal"], geometry, res)
        nd = np.concatenate([normal, np.where(inputs["coverage"] > 0, inputs["depth"], 0.0)[..., None]], axis=-1)
        ao_pass.input.write(np.ascontiguousarray(nd[::-1], dtype="f4").tobytes())
        source = ao_pass.input
    else:
        source = inputs["normal_depth"]
    timings = gpu.run_frames(request.frames, ao_pass.passes(source, request.variant, request.params, view, proj))
    ao = ao_pass.read()
    ambient = inputs["albedo"] * np.asarray(geometry.scene.ambient.radiance, dtype=np.float32) * ao[..., None]
    return RealtimeOutput(image=np.repeat(ao[..., None], 3, axis=-1), timings_ms=timings,
                          extras={"ambient": ambient.astype(np.float32)})


def figures(inputs: FigureInputs) -> dict[str, float]:
    """``mean_bias``: mean of realtime AO minus ground truth (negative = too dark), over the mask;
    ``ambient_*``: the ambient-lit image (albedo x ambient radiance x AO) against the reference's."""
    from fxval import compare

    mask = inputs.mask
    ao_rt = inputs.realtime.image[..., 0]
    bias = float(np.mean((ao_rt - inputs.reference["ao"])[mask]))
    lit_ref, lit_rt = inputs.reference["color"], inputs.realtime.extras["ambient"]
    exposure = math.log2(0.18 / max(float(np.mean(lit_ref[mask])), 1e-6))  # a mid-grey exposure for display
    found = {
        "mean_bias": bias,
        "ambient_ssim": compare.ssim(lit_ref, lit_rt, data_range=1.0, mask=mask, exposure=exposure),
        "ambient_relmse": compare.relmse(lit_ref, lit_rt, mask=mask),
        "ambient_flip": compare.flip(lit_ref, lit_rt, mask=mask, exposure=exposure)[0],
    }
    if inputs.request.variant.is_identity:  # no occlusion: AO = 1 everywhere
        found[IDENTITY_FIGURE] = identity_deviation(ao_rt, np.ones_like(ao_rt))
    return found


COVERED = MaskSpec(
    name="covered",
    doc="pixels whose whole footprint sees a surface in the reference (coverage 1): no sky, no silhouette mix",
    compute=lambda out, ref: ref["coverage"] >= 0.999,
    reads=("coverage",),
)

EFFECT = Effect.declared(HERE, VARIANTS, render, reference_params={"radius": RADIUS}, mask=COVERED, inputs={
    # The reference's own pinhole AOVs (normals turned to the camera, depth where covered)...
    "isolated": {name: FromReference(name) for name in ("normal", "depth", "coverage", "albedo")},
    # ...or the rasterized G-buffer, one sample per pixel.
    "end_to_end": {"normal_depth": FromRealtime(GBUFFER, "normal_depth"), "albedo": FromRealtime(GBUFFER, "albedo")},
}, frames=lambda options: (AO_PASS,), figures=figures,
    # On the reference's AOVs the pass reads the camera (its rays) and the ambient radiance (the ambient image);
    # on the rasterized G-buffer, the surfaces too. Neither reads a light.
    scene_reads={"isolated": ("camera", "ambient"), "end_to_end": ("camera", "ambient", "materials", "meshes")})
