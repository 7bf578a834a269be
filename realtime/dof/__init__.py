"""Depth of field against Mitsuba's thin lens (``reference/thinlens``).

* ``isolated`` mode: the pass runs on the reference's own pinhole colour and depth;
* ``end_to_end`` mode: on the realtime pipeline's lit image (Blinn-Phong, PCF shadows) and its depth.

Figures: the metrics inside and outside the in-focus region (where the thin lens's circle of confusion is
under two pixels), and ``coc_error_px``: a small bright sphere on black at three depths, out of focus, whose
blur disc must have the diameter the lens predicts (the worst error of the three, in pixels).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fxval.effects import (IDENTITY_FIGURE, Effect, FigureInputs, FromReference, NotMeasurable, Param, RealtimeOutput,
                           RealtimeRequest, SceneNeed, Variant, identity_deviation)
from fxval.gl import FrameShader, Hook, Owned, flip_rows, set_uniforms
from fxval.imageio import luminance
from fxval.optics import circle_of_confusion, horizontal_fov
from fxval.realtime.deferred import LIT_COLOR, LIT_DEPTH

HERE = Path(__file__).parent

def _seed(*, running_mix: int = 0, linear_depth: int = 0):
    return (Param("blur_scale", 400.0, "pixels of half-size per unit of depth difference (not in the paper: "
                  "tuned by eye)", minimum=0.0),
            Param("max_radius", 12, "largest half-size, pixels (not in the paper)", minimum=0, maximum=64),
            Param("mix_scale", 1.0, "scale of the mix weight abs(FocusPoint - depth_np); 1 = the formula as "
                  "printed", minimum=0.0),
            Param("running_mix", running_mix, "1: each nearer neighbour mixed into the running result; 0: the "
                  "mean of mix(cp, np, w) over the square", minimum=0, maximum=1),
            Param("linear_depth", linear_depth, "1: linearised depth (the paper's fix); 0: depth-buffer values",
                  minimum=0, maximum=1))


# The seed paper's sentences (section 2.2, discussion 4.2) and how each is read.
_SEED_READINGS = (
    ("we calculate the distance between our adjustable focal plane and the depth in our depth buffer as "
     "abs(FocusPoint - depth_cp)",
     "depth_cp is the depth-buffer value (window depth in [0, 1], non-linear: the paper's discussion blames "
     "it); FocusPoint is the camera's focus distance written in the same units"),
    ("This value determines how big area we will blur the point with",
     "the square's half-size is that distance times blur_scale (400 px per unit), capped at max_radius (12 px): "
     "the paper gives no numbers; both are sweep parameters"),
    ("the pixel is blurred by looking at nearby pixels quadratically",
     "a square of (2 extent + 1)^2 taps around the pixel, every pixel of it"),
    ("For each of those pixels that have less depth than the current pixel",
     "strictly nearer (depth_np < depth_cp); the pixel itself and farther taps are not mixed"),
    ("mix(colorBuffer_cp, colorBuffer_np, abs(FocusPoint - depth_np))",
     "taken as printed: each nearer tap gives mix(cp, np, w) with w = abs(FocusPoint - depth_np) (mix_scale "
     "= 1, clamped to [0, 1]), a tap not mixed gives cp, and the pixel is the mean over the square: the "
     "paper names no running result, and the formula's first argument is the current pixel's colour"),
)
_RUNNING = (("mix(colorBuffer_cp, colorBuffer_np, abs(FocusPoint - depth_np))",
             "read as a running mix: colorBuffer_cp is the result so far, each nearer tap mixed into it in "
             "scan order (the former `seed`); the weights then depend on the order of the taps"),)
_LINEAR = (("Due to the non-linear depth buffer, the in focus depth becomes larger far away from the camera "
            "[...] This could be fixed by [...] calculating more on the depth",
            "the fix as one change: depth linearised (view depth), in the depth buffer's units at the focus "
            "plane (its slope there), so the seed's tuning means the same at the focus plane"),)

VARIANTS = {
    "seed": Variant(
        "seed", HERE / "seed.glsl", _seed(), origin="paper",
        summary="the seed paper's DoF as printed: mean over a square of mix(cp, np, |FocusPoint - depth_np|) "
                "for nearer taps, non-linear depth-buffer units (paper's own)",
        readings=_SEED_READINGS),
    "seed_running_mix": Variant(
        "seed_running_mix", HERE / "seed.glsl", _seed(running_mix=1), origin="paper",
        summary="the seed with each nearer tap mixed into the running result (the other reading of its mix; "
                "paper's own)",
        readings=_SEED_READINGS[:4] + _RUNNING),
    "seed_linear": Variant(
        "seed_linear", HERE / "seed.glsl", _seed(linear_depth=1), origin="paper_fix",
        summary="the seed with linearised depth (the paper's proposed fix, alone)",
        readings=_SEED_READINGS + _LINEAR),
    "physical": Variant(
        "physical", HERE / "physical.glsl",
        (Param("samples", 128, "gather taps", minimum=8, maximum=1024),
         Param("max_coc", 32.0, "largest circle of confusion gathered, pixels", minimum=1.0, maximum=256.0)),
        origin="fxval",
        summary="thin-lens CoC, scatter-as-gather with per-tap CoC test, separate near and far fields "
                "(fxval's addition; the paper's 'physical camera' suggestion)"),
    "none": Variant("none", HERE / "none.glsl", origin="identity",
                    summary="no depth of field: the pinhole (unblurred) image, passed through (doing nothing, "
                            "the zero of skill)"),
}

PASS_UNIFORMS = {"color_tex", "depth_tex", "resolution", "focus_distance", "aperture_radius", "tan_half_fov_x",
                 "near_plane", "far_plane"}
DOF_PASS = FrameShader("dof", (HERE / "dof.frag",), hooks=(Hook("vec3 depth_of_field(ivec2 px)"),),
                       host_uniforms=frozenset(PASS_UNIFORMS))


class DofPass(Owned):
    def __init__(self, session, resolution: tuple[int, int]):
        super().__init__(session, resolution)
        ctx = self.ctx
        self.color, self.depth, self.output = self.float_textures(resolution, 4, 1, 4)
        self.fbo = self.own(ctx.framebuffer(color_attachments=[self.output]))

    def run(self, color: np.ndarray, depth: np.ndarray, camera, variant: Variant, params: dict,
            frames: tuple[int, int]) -> tuple[np.ndarray, dict]:
        ctx, gpu = self.ctx, self.session
        w, h = self.resolution
        rgba = np.concatenate([color, np.ones_like(color[..., :1])], axis=-1)
        self.color.write(np.ascontiguousarray(rgba[::-1], dtype="f4").tobytes())
        self.depth.write(np.ascontiguousarray(depth[::-1], dtype="f4").tobytes())
        prog = gpu.program(DOF_PASS, variant)
        self.color.use(location=0)
        self.depth.use(location=1)
        set_uniforms(prog, {
            "color_tex": 0, "depth_tex": 1, "resolution": (float(w), float(h)),
            "focus_distance": float(camera.focus_distance), "aperture_radius": float(camera.aperture_radius),
            "tan_half_fov_x": math.tan(math.radians(horizontal_fov(camera, self.resolution)) / 2),
            "near_plane": float(camera.near), "far_plane": float(camera.far), **DOF_PASS.uniforms(params)})
        ctx.disable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND)

        def dof():
            self.fbo.use()
            gpu.draw_fullscreen(prog)

        timings = gpu.run_frames(frames, [("dof", dof)])
        image = flip_rows(np.frombuffer(self.output.read(), dtype="f4").reshape(h, w, 4))[..., :3]
        return image, timings


def render(request: RealtimeRequest) -> RealtimeOutput:
    geometry, res, gpu = request.geometry, request.resolution, request.gpu
    color, depth = request.inputs["color"], request.inputs["depth"]
    dof = gpu.resource(("dof", tuple(res)), lambda: DofPass(gpu, tuple(res)))
    image, timings = dof.run(color, depth, geometry.scene.camera, request.variant, request.params, request.frames)
    extras = {"depth": depth}
    if request.variant.is_identity:  # what it must equal, the sharp input (the figure identity_deviation)
        extras["input"] = np.ascontiguousarray(color, dtype=np.float32)
    return RealtimeOutput(image=image, timings_ms=timings, extras=extras)


# ---- figures -------------------------------------------------------------------------------------------

# In front of, a little behind and far behind the focal plane: these depths for a focus at 3.5 m (the
# atrium's), scaled with the camera's focus distance, so the check means the same at every scene scale.
DISC_DEPTHS, DISC_FOCUS = (1.5, 6.0, 15.0), 3.5


def disc_depths(camera) -> list[float]:
    """The view depths of the CoC check's discs for ``camera``, kept inside its clip planes."""
    return [min(max(d * camera.focus_distance / DISC_FOCUS, 2.0 * camera.near), 0.9 * camera.far)
            for d in DISC_DEPTHS]


def disc_scene(camera, depth: float, resolution) -> dict:
    """A small bright sphere on the camera axis at view depth ``depth``, on black, lit from the camera."""
    eye = np.asarray(camera.position, dtype=np.float64)
    forward = np.subtract(camera.target, camera.position)
    forward /= np.linalg.norm(forward)
    centre = eye + depth * forward
    pixel = 2 * math.tan(math.radians(horizontal_fov(camera, resolution)) / 2) * depth / resolution[0]
    return {
        "name": f"dof_disc_{depth:g}m",
        "camera": camera.model_dump(),
        "lights": [{"name": "headlight", "position": list(eye), "target": list(centre),
                    "intensity": [40.0 * depth**2] * 3, "cutoff_angle": 5.0, "beam_width": 4.0}],
        "materials": {"white": {"albedo": [1.0, 1.0, 1.0]}},
        "meshes": [{"name": "point", "shape": "sphere", "radius": 1.0 * pixel, "subdivisions": 3,
                    "material": "white", "transform": {"translate": list(centre)}}],
    }


def second_moment(image: np.ndarray) -> float:
    """Energy-weighted mean squared distance (pixels^2) of the image's light from its centroid."""
    lum = luminance(image).astype(np.float64)
    lum = np.maximum(lum, 0.0)
    total = lum.sum()
    if total <= 0:
        return 0.0
    y, x = np.mgrid[0 : lum.shape[0], 0 : lum.shape[1]] + 0.5
    cy, cx = (lum * y).sum() / total, (lum * x).sum() / total
    return float((lum * ((y - cy) ** 2 + (x - cx) ** 2)).sum() / total)


def disc_diameter(blurred: np.ndarray, sharp: np.ndarray) -> float:
    """Diameter (pixels) of the blur disc that turned ``sharp`` into ``blurred``.

    A uniform disc of diameter c has a second moment of c^2 / 8, and second moments add under
    convolution, so c = sqrt(8 (m(blurred) - m(sharp))). Unlike a threshold, this uses every pixel's
    light and is robust to the reference's noise."""
    return math.sqrt(max(0.0, 8.0 * (second_moment(blurred) - second_moment(sharp))))


def coc_check(inputs: FigureInputs, *, spp: int = 256) -> list[dict]:
    """For each of :func:`disc_depths`: the predicted CoC, the reference's and the realtime variant's disc."""
    from fxval.scene.geometry import build_geometry
    from fxval.scene.load import scene_from_dict

    camera, res = inputs.geometry.scene.camera, inputs.resolution
    gpu = inputs.request.gpu
    rows = []
    for depth in disc_depths(camera):
        geometry = build_geometry(scene_from_dict(disc_scene(camera, depth, res), source="dof disc scene"))
        reference = inputs.reference_of(geometry, res, spp)
        request = RealtimeRequest(geometry, res, inputs.request.variant, inputs.request.params,
                                  inputs.request.mode, (0, 1), reference=reference, session=gpu)
        realtime = EFFECT.render(request).image
        # A disc scene is this figure's alone: its framebuffers (a supersampled G-buffer where the mode
        # renders the lit frame) go at once; its lit frame stays memoised for the next variant's check.
        gpu.release_where(lambda key, digest=geometry.digest: isinstance(key, tuple) and digest in key, memos=False)
        predicted = float(circle_of_confusion(depth, focus_distance=camera.focus_distance,
                                              aperture_radius=camera.aperture_radius, width=res[0],
                                              fov_x_degrees=horizontal_fov(camera, res)))
        sharp = reference["pinhole"]
        rows.append({"depth": depth, "predicted": predicted,
                     "reference": disc_diameter(reference["color"], sharp),
                     "realtime": disc_diameter(realtime, sharp)})
    return rows


def focus_mask(inputs: FigureInputs) -> np.ndarray:
    camera = inputs.geometry.scene.camera
    coc = circle_of_confusion(inputs.reference["depth"], focus_distance=camera.focus_distance,
                              aperture_radius=camera.aperture_radius, width=inputs.resolution[0],
                              fov_x_degrees=horizontal_fov(camera, inputs.resolution))
    return (inputs.reference["depth"] > 0) & (coc < 2.0)


MIN_REGION_PIXELS = 64  # fewer pixels in focus (or blurred) than this: its figures are not measurable


def figures(inputs: FigureInputs) -> dict:
    from fxval import compare

    ref, rt = inputs.reference["color"], inputs.realtime.image
    in_focus = focus_mask(inputs)
    out: dict[str, float] = {"in_focus_fraction": float(in_focus.mean())}
    for name, mask in (("focus", in_focus), ("blur", ~in_focus)):
        count = int(mask.sum())
        if count >= MIN_REGION_PIXELS:
            out[f"{name}_ssim"] = compare.ssim(ref, rt, data_range=1.0, mask=mask)
            out[f"{name}_relmse"] = compare.relmse(ref, rt, mask=mask)
            out[f"{name}_flip"] = (compare.flip(ref, rt, mask=mask)[0] if inputs.flip_map is None
                                   else compare.masked_mean(inputs.flip_map, mask))
        else:  # a scene with (almost) nothing in focus, or nothing blurred: say so, do not fail the case
            where = "in focus (CoC < 2 px)" if name == "focus" else "out of focus"
            why = NotMeasurable(f"{count} pixels {where}, at least {MIN_REGION_PIXELS} needed")
            out.update({f"{name}_{metric}": why for metric in ("ssim", "relmse", "flip")})
    rows = coc_check(inputs)
    out["coc_error_px"] = max(abs(r["realtime"] - r["predicted"]) for r in rows)
    out["reference_coc_error_px"] = max(abs(r["reference"] - r["predicted"]) for r in rows)
    if inputs.request.variant.is_identity:  # no depth of field: the sharp input itself
        out[IDENTITY_FIGURE] = identity_deviation(rt, inputs.realtime.extras["input"])
    return out


EFFECT = Effect.declared(HERE, VARIANTS, render, frames=lambda options: (DOF_PASS,), figures=figures, inputs={
    "isolated": {"color": FromReference("pinhole"), "depth": FromReference("depth")},  # the reference's own
    "end_to_end": {"color": LIT_COLOR, "depth": LIT_DEPTH},  # the deferred pipeline's lit frame
}, needs=(SceneNeed("an aperture (camera.aperture_radius > 0)",
                    lambda scene: None if scene.camera.aperture_radius > 0 else "the camera is a pinhole"),))
