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

from fxval.effects import Effect, FigureInputs, MaskSpec, Param, RealtimeOutput, Variant
from fxval.gl import (
    GpuTimer, build_program, context, flip_rows, fullscreen_vertex, read_glsl, set_uniforms, variant_program,
)
from fxval.realtime.deferred import camera_matrices, gl_matrix, renderer_for

HERE = Path(__file__).parent
RADIUS = 1.0  # metres: the ground truth's ray length, and every variant's default radius


def _radius():
    return Param("radius", RADIUS, "occlusion radius, metres (the ground truth's is 1 m)", minimum=1e-3)


def _blur(default: int):
    return Param("blur_radius", default, "depth-aware blur radius in pixels, 0 = off", minimum=0, maximum=8,
                 uniform=False)


_SAMPLES = Param("samples", 16, "samples per pixel", minimum=1, maximum=256)
_BIAS = Param("bias", 0.02, "depth bias, metres", minimum=0.0, maximum=1.0)
_GTAO = (_radius(), Param("slices", 4, "slices of the hemisphere", minimum=1, maximum=32),
         Param("steps", 8, "horizon search steps per side", minimum=1, maximum=64),
         Param("falloff", 0.1, "fraction of the radius over which occluders fade", minimum=0.0, maximum=1.0))

VARIANTS = {
    "flat": Variant("flat", HERE / "flat.glsl", summary="AO = 1: the flat ambient term (the seed's baseline)"),
    "sphere": Variant("sphere", HERE / "sphere.glsl", (_radius(), _SAMPLES, _BIAS, _blur(0)),
                      summary="the seed's SSAO: points in a sphere, no range check"),
    "hemisphere": Variant("hemisphere", HERE / "hemisphere.glsl", (_radius(), _SAMPLES, _BIAS, _blur(0)),
                          summary="normal-oriented hemisphere with a range check (the seed's first fix)"),
    "hemisphere_blur": Variant("hemisphere_blur", HERE / "hemisphere.glsl",
                               (_radius(), _SAMPLES, _BIAS, _blur(2)),
                               summary="hemisphere + depth-aware blur (the seed's second fix)"),
    "gtao": Variant("gtao", HERE / "gtao.glsl", (*_GTAO, _blur(0)),
                    summary="horizon-based, cosine-weighted (Jimenez et al. 2016, after XeGTAO)"),
    "gtao_blur": Variant("gtao_blur", HERE / "gtao.glsl", (*_GTAO, _blur(2)), summary="gtao + depth-aware blur"),
}

PASS_UNIFORMS = {"normal_depth", "projection", "world_to_view", "resolution", "tan_half_fov"}


class AOPass:
    """The AO pass (a variant's GLSL) and the optional blur, at one resolution."""

    def __init__(self, resolution: tuple[int, int]):
        ctx = self.ctx = context()
        self.resolution = resolution
        self.input = ctx.texture(resolution, 4, dtype="f4")
        self.ao = ctx.texture(resolution, 1, dtype="f4")
        self.blurred = ctx.texture(resolution, 1, dtype="f4")
        for t in (self.input, self.ao, self.blurred):
            t.filter = (0x2600, 0x2600)  # GL_NEAREST
        self.ao_fbo = ctx.framebuffer(color_attachments=[self.ao])
        self.blur_fbo = ctx.framebuffer(color_attachments=[self.blurred])
        self.blur_prog = build_program(
            vertex=fullscreen_vertex(), fragment_parts=[("blur.frag", read_glsl(HERE / "blur.frag"))],
            host_uniforms={"ao_tex", "normal_depth", "blur_radius", "depth_sigma"}, label="ssao blur")

    def program(self, variant: Variant):
        return variant_program(variant, vertex=fullscreen_vertex(),
                               frame_parts=[("ao.frag", read_glsl(HERE / "ao.frag"))],
                               host_uniforms=PASS_UNIFORMS, label="ssao")

    def run(self, normal_depth_tex, variant: Variant, params: dict, view: np.ndarray, proj: np.ndarray,
            timer: GpuTimer) -> None:
        ctx = self.ctx
        prog = self.program(variant)
        w, h = self.resolution
        ctx.disable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND)
        normal_depth_tex.use(location=0)
        set_uniforms(prog, {"normal_depth": 0, "resolution": (float(w), float(h)),
                            "tan_half_fov": (1.0 / proj[0, 0], 1.0 / proj[1, 1]), **variant.uniform_params(params)})
        if "projection" in prog:
            prog["projection"].write(gl_matrix(proj))
        if "world_to_view" in prog:
            prog["world_to_view"].write(np.ascontiguousarray(view[:3, :3].T, dtype="f4").tobytes())
        with timer.measure("ssao"):
            self.ao_fbo.use()
            ctx.vertex_array(prog, []).render(vertices=3)
        radius = int(params.get("blur_radius", 0))
        self.result = self.ao
        if radius > 0:
            with timer.measure("blur"):
                self.blur_fbo.use()
                self.ao.use(location=1)
                set_uniforms(self.blur_prog, {"ao_tex": 1, "normal_depth": 0, "blur_radius": radius,
                                              "depth_sigma": 0.05})
                ctx.vertex_array(self.blur_prog, []).render(vertices=3)
            self.result = self.blurred

    def read(self) -> np.ndarray:
        w, h = self.resolution
        return flip_rows(np.frombuffer(self.result.read(), dtype="f4").reshape(h, w))


_PASSES: dict[tuple, AOPass] = {}


def _ao_pass(resolution) -> AOPass:
    key = tuple(resolution)
    if key not in _PASSES:
        _PASSES[key] = AOPass(key)
    return _PASSES[key]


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
    geometry, res = request.geometry, request.resolution
    timer = GpuTimer()
    ao_pass = _ao_pass(res)
    view, proj = camera_matrices(geometry, res)
    timings: dict[str, float] = {}
    if request.mode == "isolated":
        ref = request.reference
        normal = facing_camera(ref["normal"], geometry, res)
        nd = np.concatenate([normal, np.where(ref["coverage"] > 0, ref["depth"], 0.0)[..., None]], axis=-1)
        ao_pass.input.write(np.ascontiguousarray(nd[::-1], dtype="f4").tobytes())
        source, albedo = ao_pass.input, ref["albedo"]
    else:
        deferred = renderer_for(geometry, res, supersample=1)
        timings.update(deferred.render_gbuffer(frames=request.frames))
        timings.pop("total", None)
        source, albedo = deferred.normal_depth_texture, deferred.gbuffer()["albedo"]
    warmup, timed = request.frames
    for frame in range(warmup + timed):
        timer.recording = frame >= warmup
        ao_pass.run(source, request.variant, request.params, view, proj, timer)
    context().finish()
    ao = ao_pass.read()
    timings.update({k: v for k, v in timer.medians().items() if k != "total"})
    timings["total"] = sum(timings.values())
    ambient = albedo * np.asarray(geometry.scene.ambient.radiance, dtype=np.float32) * ao[..., None]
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
    return {
        "mean_bias": bias,
        "ambient_ssim": compare.ssim(lit_ref, lit_rt, data_range=1.0, mask=mask, exposure=exposure),
        "ambient_relmse": compare.relmse(lit_ref, lit_rt, mask=mask),
        "ambient_flip": compare.flip(lit_ref, lit_rt, mask=mask, exposure=exposure)[0],
    }


COVERED = MaskSpec(
    name="covered",
    doc="pixels whose whole footprint sees a surface in the reference (coverage 1): no sky, no silhouette mix",
    compute=lambda out, ref: ref["coverage"] >= 0.999,
)

EFFECT = Effect(
    name="ssao",
    summary="screen-space ambient occlusion against ray-traced AO (radius 1 m)",
    default_scene="atrium",
    reference="ao",
    reference_params={"radius": RADIUS},
    variants=VARIANTS,
    render=render,
    thresholds_file=HERE / "thresholds.toml",
    mask=COVERED,
    modes=("isolated", "end_to_end"),
    figures=figures,
    compared="ao",
)
