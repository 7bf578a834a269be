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

from fxval.effects import Effect, FigureInputs, Param, RealtimeOutput, RealtimeRequest, Variant
from fxval.gl import GpuTimer, context, flip_rows, fullscreen_vertex, read_glsl, set_uniforms, variant_program
from fxval.reference.thinlens import circle_of_confusion, horizontal_fov
from fxval.realtime.deferred import lit_frame, slot

HERE = Path(__file__).parent

VARIANTS = {
    "seed": Variant(
        "seed", HERE / "seed.glsl",
        (Param("blur_scale", 400.0, "pixels of half-size per unit of depth-buffer difference", minimum=0.0),
         Param("max_radius", 12, "largest half-size, pixels", minimum=0, maximum=64)),
        summary="the seed's blur by |FocusPoint - depth| in non-linear depth-buffer units, square kernel"),
    "physical": Variant(
        "physical", HERE / "physical.glsl",
        (Param("samples", 128, "gather taps", minimum=8, maximum=1024),
         Param("max_coc", 32.0, "largest circle of confusion gathered, pixels", minimum=1.0, maximum=256.0)),
        summary="thin-lens CoC, scatter-as-gather with per-tap CoC test, separate near and far fields"),
}

PASS_UNIFORMS = {"color_tex", "depth_tex", "resolution", "focus_distance", "aperture_radius", "tan_half_fov_x",
                 "near_plane", "far_plane"}


class DofPass:
    def __init__(self, resolution: tuple[int, int]):
        ctx = self.ctx = context()
        self.resolution = resolution
        self.color = ctx.texture(resolution, 4, dtype="f4")
        self.depth = ctx.texture(resolution, 1, dtype="f4")
        self.output = ctx.texture(resolution, 4, dtype="f4")
        for t in (self.color, self.depth, self.output):
            t.filter = (0x2600, 0x2600)
        self.fbo = ctx.framebuffer(color_attachments=[self.output])

    def program(self, variant: Variant):
        return variant_program(variant, vertex=fullscreen_vertex(),
                               frame_parts=[("dof.frag", read_glsl(HERE / "dof.frag"))],
                               host_uniforms=PASS_UNIFORMS, label="dof")

    def run(self, color: np.ndarray, depth: np.ndarray, camera, variant: Variant, params: dict,
            frames: tuple[int, int]) -> tuple[np.ndarray, dict]:
        ctx = self.ctx
        w, h = self.resolution
        rgba = np.concatenate([color, np.ones_like(color[..., :1])], axis=-1)
        self.color.write(np.ascontiguousarray(rgba[::-1], dtype="f4").tobytes())
        self.depth.write(np.ascontiguousarray(depth[::-1], dtype="f4").tobytes())
        prog = self.program(variant)
        self.color.use(location=0)
        self.depth.use(location=1)
        set_uniforms(prog, {
            "color_tex": 0, "depth_tex": 1, "resolution": (float(w), float(h)),
            "focus_distance": float(camera.focus_distance), "aperture_radius": float(camera.aperture_radius),
            "tan_half_fov_x": math.tan(math.radians(horizontal_fov(camera, self.resolution)) / 2),
            "near_plane": float(camera.near), "far_plane": float(camera.far), **variant.uniform_params(params)})
        ctx.disable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND)
        vao = ctx.vertex_array(prog, [])
        timer = GpuTimer()
        warmup, timed = frames
        for frame in range(warmup + timed):
            timer.recording = frame >= warmup
            with timer.measure("dof"):
                self.fbo.use()
                vao.render(vertices=3)
        image = flip_rows(np.frombuffer(self.output.read(), dtype="f4").reshape(h, w, 4))[..., :3]
        return image, timer.medians()


_PASSES: dict[tuple, DofPass] = {}


def render(request: RealtimeRequest) -> RealtimeOutput:
    geometry, res = request.geometry, request.resolution
    key = tuple(res)
    if key not in _PASSES:
        _PASSES[key] = DofPass(key)
    timings: dict[str, float] = {}
    if request.mode == "isolated":
        color, depth = request.reference["pinhole"], request.reference["depth"]
    else:
        from fxval.realtime.shading import VARIANTS as SHADING
        from fxval.realtime.shadows import VARIANTS as SHADOWS

        pcf = SHADOWS["pcf"]
        frame = lit_frame(geometry, res, slot(SHADING["blinn_phong"], {}),
                          slot(pcf, pcf.resolve_params(None, where="shadows/pcf")), request.frames)
        color, depth = frame.image, frame.depth
        timings.update(frame.timings_ms)
    image, dof_timings = _PASSES[key].run(color, depth, geometry.scene.camera, request.variant, request.params,
                                          request.frames)
    timings.update({k: v for k, v in dof_timings.items() if k != "total"})
    timings["total"] = sum(timings.values())
    return RealtimeOutput(image=image, timings_ms=timings, extras={"depth": depth})


# ---- figures -------------------------------------------------------------------------------------------

DISC_DEPTHS = (1.5, 6.0, 15.0)  # metres: in front of, a little behind and far behind a 3.5 m focus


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
    lum = (image @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)).astype(np.float64)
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
    """For each of DISC_DEPTHS: the predicted CoC, the reference's and the realtime variant's disc."""
    from fxval.scene.geometry import build_geometry
    from fxval.scene.load import scene_from_dict

    camera, res = inputs.geometry.scene.camera, inputs.resolution
    rows = []
    for depth in DISC_DEPTHS:
        geometry = build_geometry(scene_from_dict(disc_scene(camera, depth, res), source="dof disc scene"))
        reference = inputs.reference_of(geometry, res, spp)
        request = RealtimeRequest(geometry, res, inputs.request.variant, inputs.request.params,
                                  inputs.request.mode, (0, 1), reference=reference)
        realtime = render(request).image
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


def figures(inputs: FigureInputs) -> dict[str, float]:
    from fxval import compare

    ref, rt = inputs.reference["color"], inputs.realtime.image
    in_focus = focus_mask(inputs)
    out: dict[str, float] = {"in_focus_fraction": float(in_focus.mean())}
    for name, mask in (("focus", in_focus), ("blur", ~in_focus)):
        if mask.sum() >= 64:
            out[f"{name}_ssim"] = compare.ssim(ref, rt, data_range=1.0, mask=mask)
            out[f"{name}_relmse"] = compare.relmse(ref, rt, mask=mask)
            out[f"{name}_flip"] = compare.flip(ref, rt, mask=mask)[0]
    rows = coc_check(inputs)
    out["coc_error_px"] = max(abs(r["realtime"] - r["predicted"]) for r in rows)
    out["reference_coc_error_px"] = max(abs(r["reference"] - r["predicted"]) for r in rows)
    return out


EFFECT = Effect(
    name="dof",
    summary="depth of field against Mitsuba's thin lens",
    default_scene="atrium",
    reference="thinlens",
    variants=VARIANTS,
    render=render,
    thresholds_file=HERE / "thresholds.toml",
    modes=("isolated", "end_to_end"),
    figures=figures,
)
