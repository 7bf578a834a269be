"""Bloom against the exact convolution of the HDR reference with the optics' PSF (``reference/bloom``).

* ``isolated`` mode: the effect applied to the reference's own (unconvolved) HDR image;
* ``end_to_end`` mode: applied to the realtime pipeline's lit image.

Variants run as one of two pipelines: ``gather`` (a single pass; the variant's GLSL defines ``bloom()``,
see ``gather.frag``) or ``pyramid`` (down/upsample chain; the GLSL defines ``downsample()`` and
``upsample()``, see ``pyramid.frag``), whose per-level weights are fitted to the target PSF.

Figures: ``energy_ratio`` (output over input energy), ``hdr_flip`` (FLIP in its HDR mode) and a plot of
the radial profile of each variant applied to one bright pixel, against the target PSF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fxval.effects import Effect, FigureInputs, Param, RealtimeOutput, RealtimeRequest, Variant
from fxval.gl import GpuTimer, context, flip_rows, fullscreen_vertex, read_glsl, set_uniforms, variant_program
from fxval.realtime.deferred import lit_frame, slot

HERE = Path(__file__).parent
DEFAULT_PSF = "spencer"
LEVELS = 6

_SEED = lambda threshold: (  # noqa: E731
    Param("threshold", threshold, "luminance a sample must exceed to bloom", minimum=0.0),
    Param("radius", 8, "half-size of the square, pixels", minimum=1, maximum=64),
    Param("strength", 1.0, "gain of the added light", minimum=0.0),
)

VARIANTS = {
    "seed": Variant("seed", HERE / "seed.glsl", _SEED(1.0),
                    summary="the seed's thresholded square gather, outer samples weighted more"),
    "seed_low_threshold": Variant("seed_low_threshold", HERE / "seed.glsl", _SEED(0.02),
                                  summary="the seed's gather with its very low threshold (its figures 1 and 2)"),
    "mipchain": Variant("mipchain", HERE / "mipchain.glsl",
                        (Param("levels", LEVELS, "pyramid levels", minimum=1, maximum=10, uniform=False),),
                        summary="13-tap down / tent up pyramid, level weights fitted to the PSF, energy-conserving"),
}
PIPELINES = {"seed": "gather", "seed_low_threshold": "gather", "mipchain": "pyramid"}


class BloomPasses:
    def __init__(self, resolution: tuple[int, int]):
        ctx = self.ctx = context()
        self.resolution = resolution
        w, h = resolution
        self.input = self._texture((w, h))
        self.output = self._texture((w, h))
        self.output_fbo = ctx.framebuffer(color_attachments=[self.output])
        self.levels = []  # (size, down texture, its fbo, accumulated texture, its fbo)
        size = (w, h)
        for _ in range(10):
            size = (max(1, (size[0] + 1) // 2), max(1, (size[1] + 1) // 2))
            down, acc = self._texture(size), self._texture(size)
            self.levels.append((size, down, ctx.framebuffer(color_attachments=[down]), acc,
                                ctx.framebuffer(color_attachments=[acc])))

    def _texture(self, size):
        t = self.ctx.texture(size, 4, dtype="f4")
        t.filter = (0x2601, 0x2601)  # bilinear: the pyramid's taps rely on it
        t.repeat_x = t.repeat_y = False  # clamp to edge
        return t

    def program(self, variant: Variant, pipeline: str):
        frame = "gather.frag" if pipeline == "gather" else "pyramid.frag"
        host = ({"color_tex", "resolution"} if pipeline == "gather" else
                {"src", "level_tex", "src_texel", "dst_size", "stage", "level_weight", "coarse_weight"})
        return variant_program(variant, vertex=fullscreen_vertex(), frame_parts=[(frame, read_glsl(HERE / frame))],
                               host_uniforms=host, label="bloom")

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
        self.ctx.vertex_array(prog, []).render(vertices=3)

    def gather(self, variant, params):
        prog = self.program(variant, "gather")
        self.input.use(location=0)
        w, h = self.resolution
        self._draw(prog, self.output_fbo, self.resolution,
                   {"color_tex": 0, "resolution": (float(w), float(h)), **variant.uniform_params(params)})

    def pyramid(self, variant, params, weights: np.ndarray):
        """output = weights[0] * input + sum_k weights[k] * up^k(down^k(input)), k = 1..levels."""
        prog = self.program(variant, "pyramid")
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


_PASSES: dict[tuple, BloomPasses] = {}
_FITS: dict[tuple, np.ndarray] = {}


def passes_for(resolution) -> BloomPasses:
    key = tuple(resolution)
    if key not in _PASSES:
        _PASSES[key] = BloomPasses(key)
    return _PASSES[key]


def impulse(resolution, value: float = 1.0) -> tuple[np.ndarray, tuple[int, int]]:
    w, h = resolution
    img = np.zeros((h, w, 3), np.float32)
    y, x = h // 2, w // 2
    img[y, x] = value
    return img, (y, x)


def fitted_weights(variant: Variant, params: dict, geometry, resolution, psf_name: str) -> np.ndarray:
    """Level weights (finest first) whose pyramid best matches the target PSF, summing energy to 1.

    Each level's impulse response R_k is rendered by the pipeline itself; non-negative least squares
    fits sum_k a_k R_k to the PSF around the impulse, and the weights are scaled so that their responses'
    energies sum to 1.
    """
    from scipy.optimize import nnls

    from fxval.reference.bloom import target_psf

    levels = int(params["levels"])
    key = (tuple(resolution), psf_name, levels, variant.glsl.read_text(), geometry.digest)
    if key not in _FITS:
        passes = passes_for(resolution)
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
        _FITS[key] = weights / float(weights @ energies)
    return _FITS[key]


def apply(variant: Variant, params: dict, image: np.ndarray, geometry, resolution, *, psf_name: str,
          frames=(1, 3)) -> tuple[np.ndarray, dict]:
    """Run the variant's bloom on an HDR image; returns (output, pass ms)."""
    passes = passes_for(resolution)
    pipeline = PIPELINES.get(variant.name, "pyramid" if "levels" in params else "gather")
    weights = fitted_weights(variant, params, geometry, resolution, psf_name) if pipeline == "pyramid" else None
    passes.upload(image)
    context().disable(context().DEPTH_TEST)
    context().disable(context().BLEND)
    timer = GpuTimer()
    for frame in range(frames[0] + frames[1]):
        timer.recording = frame >= frames[0]
        with timer.measure("bloom"):
            if pipeline == "gather":
                passes.gather(variant, params)
            else:
                passes.pyramid(variant, params, weights)
    return passes.read(), timer.medians()


def render(request: RealtimeRequest) -> RealtimeOutput:
    geometry, res = request.geometry, request.resolution
    timings: dict[str, float] = {}
    if request.mode == "isolated":
        source = request.reference["sharp"]
    else:
        from fxval.realtime.shading import VARIANTS as SHADING
        from fxval.realtime.shadows import VARIANTS as SHADOWS

        pcf = SHADOWS["pcf"]
        frame = lit_frame(geometry, res, slot(SHADING["blinn_phong"], {}),
                          slot(pcf, pcf.resolve_params(None, where="shadows/pcf")), request.frames)
        source = frame.image
        timings.update(frame.timings_ms)
    psf = (request.effect_params or {}).get("psf", DEFAULT_PSF)
    out, bloom_ms = apply(request.variant, request.params, source, geometry, res, psf_name=psf,
                          frames=request.frames)
    timings["bloom"] = bloom_ms["bloom"]
    timings["total"] = sum(timings.values())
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
    energy = lambda img: float(np.sum(img @ np.array([0.2126, 0.7152, 0.0722])))  # noqa: E731
    flip_map, hdr_flip, _ = flip_evaluator.evaluate(inputs.reference["color"], out, "HDR")
    return {"energy_ratio": energy(out) / max(energy(source), 1e-12), "hdr_flip": float(hdr_flip)}


def plots(inputs: FigureInputs, folder: Path) -> dict[str, str]:
    """The variant applied to one bright pixel, as a radial profile against the target PSF (log scale)."""
    from fxval.plots import pyplot, save_png
    from fxval.reference.bloom import target_psf

    plt = pyplot()

    res, request = inputs.resolution, inputs.request
    psf = (request.effect_params or {}).get("psf", DEFAULT_PSF)
    img, centre = impulse(res)
    response, _ = apply(request.variant, request.params, img, inputs.geometry, res, psf_name=psf, frames=(0, 1))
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


EFFECT = Effect(
    name="bloom",
    summary="bloom against the exact convolution of the HDR image with the optics' PSF",
    default_scene="atrium",
    reference="bloom",
    reference_params={"psf": DEFAULT_PSF},
    variants=VARIANTS,
    render=render,
    thresholds_file=HERE / "thresholds.toml",
    modes=("isolated", "end_to_end"),
    figures=figures,
    plots=plots,
)
