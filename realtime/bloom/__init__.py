"""Bloom against the exact convolution of the HDR reference with the optics' PSF (``reference/bloom``).

* ``isolated`` mode: the effect applied to the reference's own (unconvolved) HDR image;
* ``end_to_end`` mode: applied to the realtime pipeline's lit image.

A variant picks one of two pipelines with its ``pipeline`` option: ``gather`` (a single pass; the variant's
GLSL defines the hook ``bloom()``, see ``gather.frag``) or ``pyramid`` (down/upsample chain; the GLSL
defines the hooks ``downsample()`` and ``upsample()``, see ``pyramid.frag``), whose per-level weights are
fitted to the target PSF (:func:`fxval.optics.target_psf`, the reference's own).

Figures: ``energy_ratio`` (output over input energy), ``hdr_flip`` (FLIP in its HDR mode) and a plot of
the radial profile of each variant applied to one bright pixel, against the target PSF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fxval.effects import (IDENTITY_FIGURE, Effect, FigureInputs, FromReference, Option, Param, RealtimeOutput,
                           RealtimeRequest, Variant, identity_deviation)
from fxval.gl import FrameShader, Hook, Owned, flip_rows, set_uniforms
from fxval.imageio import luminance
from fxval.optics import target_psf
from fxval.realtime.deferred import LIT_COLOR

HERE = Path(__file__).parent
DEFAULT_PSF = "spencer"
LEVELS = 6

def _seed(threshold: float, inner_weighted: int = 0):
    return (Param("threshold", threshold, "luminance a sample must exceed to bloom", minimum=0.0),
            Param("radius", 8, "half-size of the square, pixels", minimum=1, maximum=64),
            Param("strength", 1.0, "gain of the added light", minimum=0.0),
            Param("inner_weighted", inner_weighted, "0: sample weight r / radius (outer samples more, the "
                  "paper's); 1: the ramp reversed, (sqrt(2) radius - r) / radius", minimum=0, maximum=1))


# The seed paper's sentences (section 2.1, results 3.1, discussion 4.1) and how each is read.
_SEED_READINGS = (
    ("The algorithm starts by sampling pixels in an area around the current pixel",
     "every pixel of a square ('the quadratic area we are blending in', 4.1) of half-size 8 px: the paper "
     "gives no size; a sweep parameter"),
    ("For each of those samples with intensity higher than a threshold",
     "intensity = Rec.709 luminance of the linear HDR sample"),
    ("we add extra intensity to the current pixel",
     "the whole sample's colour is added (not its excess over the threshold), times its weight, the sum "
     "divided by the number of taps and scaled by strength = 1 (no normalisation is given)"),
    ("We weight the light from the outermost samples higher because it gave the best result",
     "weight r / radius, linear in the tap's distance (0 at the pixel, sqrt(2) at the corners)"),
)
_LOW = (("We therefore display the bloom effect with a very low threshold to make the bloom effect appear over "
         "the whole light cone",
         "threshold 0.02 (no number is given): low enough that every lit surface of `atrium` blooms, the "
         "cones over their whole extent (output energy 1.8 times the input's there); a sweep parameter"),)
_HIGH = (("In other cases you may want only very intense light sources to bleed over. Like sunlight coming in "
          "from a window [...] This can be done with a higher threshold value",
          "threshold 1.0: only what is brighter than a white surface at unit irradiance blooms"),)
_INNER = (("But it would probably in other situations give a better effect the other way around, especially "
           "with higher threshold (we have not tested those situations)",
           "the same linear ramp reversed over the square, (sqrt(2) radius - r) / radius, so the weights "
           "stay positive to the corners; with the higher threshold of 1.0"),)

VARIANTS = {
    "seed": Variant("seed", HERE / "seed.glsl", _seed(0.02), readings=_SEED_READINGS + _LOW, origin="paper",
                    summary="the seed's thresholded square gather, outer samples weighted more, its very low "
                            "threshold (its figures 1 and 2; paper's own)"),
    "seed_high_threshold": Variant(
        "seed_high_threshold", HERE / "seed.glsl", _seed(1.0), readings=_SEED_READINGS + _HIGH, origin="paper_fix",
        summary="the seed with a higher threshold, for very intense sources only (the paper's proposed fix)"),
    "seed_inner_weighted": Variant(
        "seed_inner_weighted", HERE / "seed.glsl", _seed(1.0, 1), readings=_SEED_READINGS + _HIGH + _INNER,
        origin="paper_fix",
        summary="the seed with a higher threshold and inner samples weighted more (the paper's proposed fix)"),
    "mipchain": Variant("mipchain", HERE / "mipchain.glsl",
                        (Param("levels", LEVELS, "pyramid levels", minimum=1, maximum=10),),
                        summary="13-tap down / tent up pyramid, level weights fitted to the PSF, energy-conserving "
                                "(fxval's addition)",
                        options={"pipeline": "pyramid"}, origin="fxval"),
    "none": Variant("none", HERE / "none.glsl", origin="identity",
                    summary="no bloom: the unbloomed image, passed through (doing nothing, the zero of skill)"),
}

PIPELINE = Option("pipeline", "gather", "gather: one pass, the GLSL defines bloom(); pyramid: a down/up chain, "
                  "the GLSL defines downsample() and upsample(), level weights fitted to the PSF",
                  choices=("gather", "pyramid"))
GATHER = FrameShader("bloom", (HERE / "gather.frag",), hooks=(Hook("vec3 bloom(ivec2 px)"),),
                     host_uniforms=frozenset({"color_tex", "resolution"}))
PYRAMID = FrameShader("bloom", (HERE / "pyramid.frag",),
                      hooks=(Hook("vec3 downsample(sampler2D src, vec2 uv, vec2 texel)"),
                             Hook("vec3 upsample(sampler2D src, vec2 uv, vec2 texel)")),
                      host_uniforms=frozenset({"src", "level_tex", "src_texel", "dst_size", "stage", "level_weight",
                                               "coarse_weight"}),
                      host_params=frozenset({"levels"}))
FRAMES = {"gather": GATHER, "pyramid": PYRAMID}


class BloomPasses(Owned):
    def __init__(self, session, resolution: tuple[int, int]):
        super().__init__(session, resolution)
        ctx = self.ctx
        w, h = resolution
        self.input = self._texture((w, h))
        self.output = self._texture((w, h))
        self.output_fbo = self.own(ctx.framebuffer(color_attachments=[self.output]))
        self.levels = []  # (size, down texture, its fbo, accumulated texture, its fbo)
        size = (w, h)
        for _ in range(10):
            size = (max(1, (size[0] + 1) // 2), max(1, (size[1] + 1) // 2))
            down, acc = self._texture(size), self._texture(size)
            self.levels.append((size, down, self.own(ctx.framebuffer(color_attachments=[down])), acc,
                                self.own(ctx.framebuffer(color_attachments=[acc]))))

    def _texture(self, size):
        t = self.own(self.ctx.texture(size, 4, dtype="f4"))
        t.filter = (0x2601, 0x2601)  # bilinear: the pyramid's taps rely on it
        t.repeat_x = t.repeat_y = False  # clamp to edge
        return t

    def upload(self, image: np.ndarray) -> None:
        rgba = np.concatenate([image, np.ones_like(image[..., :1])], axis=-1)
        self.input.write(np.ascontiguousarray(rgba[::-1], dtype="f4").tobytes())

    def read(self) -> np.ndarray:
        w, h = self.resolution
        return flip_rows(np.frombuffer(self.output.read(), dtype="f4").reshape(h, w, 4))[..., :3]

    def _draw(self, prog, fbo, size, uniforms):
        fbo.use()
        self.ctx.viewport = (0, 0, size[0], size[1])
        set_uniforms(prog, uniforms)
        self.session.draw_fullscreen(prog)

    def gather(self, variant, params):
        prog = self.session.program(GATHER, variant)
        self.input.use(location=0)
        w, h = self.resolution
        self._draw(prog, self.output_fbo, self.resolution,
                   {"color_tex": 0, "resolution": (float(w), float(h)), **GATHER.uniforms(params)})

    def pyramid(self, variant, params, weights: np.ndarray):
        """output = weights[0] * input + sum_k weights[k] * up^k(down^k(input)), k = 1..levels."""
        prog = self.session.program(PYRAMID, variant)
        n = len(weights) - 1
        src, src_size = self.input, self.resolution
        for size, down, fbo, _, _ in self.levels[:n]:
            src.use(location=0)
            self._draw(prog, fbo, size, {"src": 0, "level_tex": 0, "stage": 0, "dst_size": tuple(map(float, size)),
                                         "src_texel": (1.0 / src_size[0], 1.0 / src_size[1]),
                                         "level_weight": 0.0, "coarse_weight": 0.0})
            src, src_size = down, size
        coarse, coarse_size = None, None
        for k in range(n, -1, -1):  # accumulate from the coarsest level up
            if k == 0:
                level_tex, size, fbo = self.input, self.resolution, self.output_fbo
            else:
                size, level_tex, _, acc, fbo = self.levels[k - 1]
            level_tex.use(location=1)
            (coarse if coarse is not None else level_tex).use(location=0)
            texel = (1.0 / coarse_size[0], 1.0 / coarse_size[1]) if coarse is not None else (0.0, 0.0)
            self._draw(prog, fbo, size, {"src": 0, "level_tex": 1, "stage": 1, "dst_size": tuple(map(float, size)),
                                         "src_texel": texel, "level_weight": float(weights[k]),
                                         "coarse_weight": 1.0 if coarse is not None else 0.0})
            if k > 0:
                coarse, coarse_size = self.levels[k - 1][3], size
        self.ctx.viewport = (0, 0, *self.resolution)


def passes_for(session, resolution) -> BloomPasses:
    return session.resource(("bloom", tuple(resolution)), lambda: BloomPasses(session, tuple(resolution)))


def impulse(resolution, value: float = 1.0) -> tuple[np.ndarray, tuple[int, int]]:
    w, h = resolution
    img = np.zeros((h, w, 3), np.float32)
    y, x = h // 2, w // 2
    img[y, x] = value
    return img, (y, x)


def fitted_weights(session, variant: Variant, params: dict, geometry, resolution, psf_name: str) -> np.ndarray:
    """Level weights (finest first) whose pyramid best matches the target PSF, summing energy to 1.

    Each level's impulse response R_k is rendered by the pipeline itself; non-negative least squares
    fits sum_k a_k R_k to the PSF around the impulse, and the weights are scaled so that their responses'
    energies sum to 1.
    """
    levels = int(params["levels"])
    key = ("bloom weights", tuple(resolution), psf_name, levels, variant.glsl.read_text(), geometry.digest)
    return session.memo(key, lambda: _fit(session, variant, params, geometry, resolution, psf_name, levels))


def _fit(session, variant, params, geometry, resolution, psf_name, levels):
    from scipy.optimize import nnls

    passes = passes_for(session, resolution)
    img, (y, x) = impulse(resolution)
    passes.upload(img)
    responses = []
    for k in range(levels + 1):
        e = np.zeros(levels + 1)
        e[k] = 1.0
        passes.pyramid(variant, params, e)
        responses.append(passes.read()[..., 0])
    kernel = target_psf(psf_name, geometry, resolution)
    h, w = resolution[1], resolution[0]
    target = kernel[h - 1 - y : 2 * h - 1 - y, w - 1 - x : 2 * w - 1 - x]  # the PSF centred on the impulse
    # Fit where the light goes: the energy in each 1-pixel ring around the impulse, each ring by its
    # relative error (an absolute fit would match the centre pixel and ignore the halo).
    reach = min(4 << levels, y, x)
    rings = lambda img: ring_sums(img, (y, x), reach)  # noqa: E731
    goal = rings(target)
    scale = 1.0 / np.maximum(goal, 1e-12)
    a = np.stack([rings(resp) * scale for resp in responses], axis=1)
    weights, _ = nnls(a, goal * scale)
    energies = np.array([resp.sum() for resp in responses])
    return weights / float(weights @ energies)


def apply(session, variant: Variant, params: dict, image: np.ndarray, geometry, resolution, *, psf_name: str,
          frames=(1, 3)) -> tuple[np.ndarray, dict]:
    """Run the variant's bloom on an HDR image; returns (output, pass ms)."""
    passes = passes_for(session, resolution)
    pipeline = EFFECT.options_of(variant)["pipeline"]
    weights = fitted_weights(session, variant, params, geometry, resolution, psf_name) if pipeline == "pyramid" else None
    passes.upload(image)
    ctx = session.ctx
    ctx.disable(ctx.DEPTH_TEST)
    ctx.disable(ctx.BLEND)
    draw = (lambda: passes.gather(variant, params)) if pipeline == "gather" else \
        (lambda: passes.pyramid(variant, params, weights))
    timings = session.run_frames(frames, [("bloom", draw)])
    return passes.read(), timings


def render(request: RealtimeRequest) -> RealtimeOutput:
    source = request.inputs["color"]
    psf = (request.effect_params or {}).get("psf", DEFAULT_PSF)
    out, timings = apply(request.gpu, request.variant, request.params, source, request.geometry, request.resolution,
                         psf_name=psf, frames=request.frames)
    return RealtimeOutput(image=out, timings_ms=timings, extras={"input": source})


def ring_sums(image: np.ndarray, centre: tuple[int, int], max_radius: int) -> np.ndarray:
    """Sum of a 2D array over 1-pixel-wide rings around ``centre``, radius 0 .. max_radius - 1."""
    y, x = np.indices(image.shape)
    r = np.rint(np.hypot(y - centre[0], x - centre[1])).astype(int)
    return np.bincount(r.ravel(), weights=image.ravel(), minlength=max_radius)[:max_radius]


def radial_profile(image: np.ndarray, centre: tuple[int, int], max_radius: int) -> np.ndarray:
    """Mean of a 2D array over 1-pixel-wide rings around ``centre``, radius 0 .. max_radius - 1."""
    y, x = np.indices(image.shape)
    r = np.rint(np.hypot(y - centre[0], x - centre[1])).astype(int)
    sums = np.bincount(r.ravel(), weights=image.ravel(), minlength=max_radius)[:max_radius]
    counts = np.bincount(r.ravel(), minlength=max_radius)[:max_radius]
    return sums / np.maximum(counts, 1)


def figures(inputs: FigureInputs) -> dict[str, float]:
    import flip_evaluator

    out, source = inputs.realtime.image, inputs.realtime.extras["input"]
    energy = lambda img: float(np.sum(luminance(img, np.float64)))  # noqa: E731
    flip_map, hdr_flip, _ = flip_evaluator.evaluate(inputs.reference["color"], out, "HDR")
    found = {"energy_ratio": energy(out) / max(energy(source), 1e-12), "hdr_flip": float(hdr_flip)}
    if inputs.request.variant.is_identity:  # no bloom: the input itself
        found[IDENTITY_FIGURE] = identity_deviation(out, source)
    return found


def plots(inputs: FigureInputs, folder: Path) -> dict[str, str]:
    """The variant applied to one bright pixel, as a radial profile against the target PSF (log scale)."""
    from fxval.gl import session
    from fxval.plots import pyplot, save_png

    plt = pyplot()

    res, request = inputs.resolution, inputs.request
    psf = (request.effect_params or {}).get("psf", DEFAULT_PSF)
    img, centre = impulse(res)
    gpu = request.session if request.session is not None else session()
    response, _ = apply(gpu, request.variant, request.params, img, inputs.geometry, res, psf_name=psf, frames=(0, 1))
    kernel = target_psf(psf, inputs.geometry, res)
    r = min(centre) - 1
    ring = np.arange(r)
    target = radial_profile(kernel, (res[1] - 1, res[0] - 1), r)
    got = radial_profile(response[..., 0], centre, r)
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    ax.semilogy(ring, np.maximum(target, 1e-12), label=f"target PSF ({psf})", color="black")
    ax.semilogy(ring, np.maximum(got, 1e-12), label=f"{request.variant.name}", color="tab:orange")
    ax.set_xlabel("radius, pixels")
    ax.set_ylabel("energy per pixel (impulse of 1)")
    ax.set_ylim(1e-9, 1.5)
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    save_png(fig, folder / "radial_profile.png")
    return {"plot_radial_profile": "radial_profile.png"}


EFFECT = Effect.declared(HERE, VARIANTS, render, reference_params={"psf": DEFAULT_PSF}, options=(PIPELINE,),
                         frames=lambda options: (FRAMES[options["pipeline"]],), figures=figures, plots=plots, inputs={
    "isolated": {"color": FromReference("sharp")},  # the reference's own unconvolved HDR image
    "end_to_end": {"color": LIT_COLOR},  # the deferred pipeline's lit frame
})
