"""What an effect declares, the checks of those declarations, and the registry that finds them.

An effect is one folder of ``realtime/`` whose ``__init__.py`` defines ``EFFECT``, an :class:`Effect`: its
variants (each one GLSL file, its parameters and its typed options), the frame shaders a variant completes
(:class:`fxval.gl.FrameShader`: the GLSL functions, hooks, a variant must define), the ground truth it is
compared with (a product of ``reference/``, by name, whose declared outputs it reads), per mode the inputs
it needs and where they come from (:class:`FromReference`, or :class:`FromRealtime`: a
:class:`RealtimeProduct` such as the deferred pipeline's lit frame), which pixels count, and its default
thresholds (``thresholds.toml`` beside it). :func:`check_cases` checks all of it before anything renders.
The core finds effects by walking ``fxval.realtime``; it never names one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from fxval.errors import InputError
from fxval.inputfiles import parse_toml
from fxval.scene.geometry import SceneGeometry
from fxval.scene.model import FLOAT32_MAX
from fxval.scene.parts import PARTS
from fxval.skill import FIGURE_PREFIX, SKILL_METRICS

QUALITIES = ("draft", "final")
MODES = ("end_to_end", "isolated")

IDENTITY = "identity"
# Where a variant comes from, as `fxval effects` and the report say it. "identity" is doing nothing (the
# effect left out): the zero every other variant's skill is measured from (fxval.skill).
ORIGINS = {
    IDENTITY: "doing nothing: the effect left out",
    "paper": "the paper's own",
    "paper_fix": "the paper's proposed fix",
    "fxval": "fxval's addition",
    "": "not stated",
}


@dataclass(frozen=True)
class Param:
    """A variant parameter: set on the program as the uniform of the same name, unless the effect's pass
    consumes it itself (its frame shader's ``host_params``: a pass count, a blur radius that configures
    another pass)."""

    name: str
    default: float | int
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None

    def check(self, value, where: str):
        kind = type(self.default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: parameter '{self.name}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{where}: parameter '{self.name}' must be a finite number, got {value!r}")
        if kind is float and abs(value) > FLOAT32_MAX:
            raise InputError(f"{where}: parameter '{self.name}' = {value!r} is infinite in float32 (the GLSL's "
                             f"precision; at most {FLOAT32_MAX:.6g})")
        if kind is int and not -2**31 <= value < 2**31:
            raise InputError(f"{where}: parameter '{self.name}' = {value!r} does not fit a 32-bit integer")
        if kind is int and float(value) != int(value):
            raise InputError(f"{where}: parameter '{self.name}' must be an integer, got {value!r}")
        if self.minimum is not None and value < self.minimum:
            raise InputError(f"{where}: parameter '{self.name}' = {value} is below its minimum {self.minimum}")
        if self.maximum is not None and value > self.maximum:
            raise InputError(f"{where}: parameter '{self.name}' = {value} is above its maximum {self.maximum}")
        return kind(value)


@dataclass(frozen=True)
class Option:
    """A typed choice an effect offers its variants (bloom's ``pipeline``, fur's ``fins``): not a number to
    sweep, but what the pass does. Declared by the effect, set by a variant (``Variant(options=...)``, or an
    ``[variants.options]`` table of a user's TOML), checked by :meth:`Effect.options_of`."""

    name: str
    default: bool | int | str
    doc: str = ""
    choices: tuple = ()  # the allowed values, when not any value of the default's type

    def check(self, value, where: str):
        kind = type(self.default)
        if type(value) is not kind:
            raise InputError(f"{where}: option '{self.name}' must be a {kind.__name__}, got {value!r}")
        if self.choices and value not in self.choices:
            raise InputError(f"{where}: option '{self.name}' = {value!r} is not one of "
                             f"{', '.join(map(repr, self.choices))}")
        return value


@dataclass(frozen=True)
class Variant:
    """One way of computing an effect: one GLSL file, the parameters it declares, the options it sets."""

    name: str
    glsl: Path
    params: tuple[Param, ...] = ()
    summary: str = ""
    options: tuple = ()  # (name, value) pairs; a dict is accepted
    # Where a variant implements a paper: each choice the text leaves open, as (the sentence it interprets,
    # quoted; the reading taken and why). Shown by `fxval effects`; no effect on rendering.
    readings: tuple = ()
    origin: str = ""  # a key of ORIGINS; "identity": the effect's doing-nothing variant

    def __post_init__(self):
        if isinstance(self.options, dict):
            object.__setattr__(self, "options", tuple(sorted(self.options.items())))
        if self.origin not in ORIGINS:
            raise InputError(f"variant '{self.name}': origin {self.origin!r} is not one of "
                             f"{', '.join(repr(o) for o in ORIGINS)}")

    @property
    def is_identity(self) -> bool:
        return self.origin == IDENTITY

    def resolve_params(self, overrides: dict | None, *, where: str) -> dict:
        overrides = dict(overrides or {})
        known = {p.name: p for p in self.params}
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            names = ", ".join(known) or "none"
            raise InputError(f"{where}: unknown parameter '{unknown[0]}' (parameters of this variant: {names})")
        return {name: p.check(overrides.get(name, p.default), where) for name, p in known.items()}

    @property
    def declared_in(self) -> str:
        return f"the declaration of variant '{self.name}' ({self.glsl.name})"


@dataclass
class RealtimeRequest:
    geometry: SceneGeometry
    resolution: tuple[int, int]
    variant: Variant
    params: dict
    mode: str
    frames: tuple[int, int]  # (warm-up frames, timed frames)
    reference: dict[str, np.ndarray] | None = None  # the ground truth's images, for 'isolated' mode
    effect_params: dict = field(default_factory=dict)  # the effect's own parameters (e.g. bloom's PSF)
    session: object | None = None  # the fxval.gl.GpuSession to render in (None: the process's)
    # Set by Effect.render from the declarations: the mode's inputs by name, the variant's checked options.
    inputs: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)

    @property
    def gpu(self):
        from fxval.gl import session

        return self.session if self.session is not None else session()


@dataclass
class RealtimeOutput:
    """A case's realtime frame and what it cost.

    ``timings_ms`` are the GPU ms of the variant's own passes and their ``total``; the realtime products
    it read (a lit frame, a G-buffer), rendered once for every case that reads them, are timed apart in
    ``shared``: :func:`shared_product_key` -> :func:`shared_product_entry`, so that no case is charged
    for work it does not do and that is not repeated for it.
    """

    image: np.ndarray  # linear HDR float32 (H, W, 3), row 0 at the top
    timings_ms: dict[str, float]  # GPU ms of the variant's own passes and 'total'
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # e.g. object ids, for masks
    shared: dict[str, dict] = field(default_factory=dict)  # the products read, by key, with their passes' ms


@dataclass(frozen=True)
class MaskSpec:
    """Which pixels a comparison counts, and why (shown in the report)."""

    name: str
    doc: str
    compute: Callable[[RealtimeOutput, dict], np.ndarray | None]  # (realtime output, reference images)
    reads: tuple[str, ...] = ()  # the reference outputs ``compute`` reads


@dataclass(frozen=True)
class NotMeasurable:
    """What an effect's ``figures`` returns for a figure it cannot measure on this case, with the reason
    (e.g. too few pixels in focus): the figure's bounds are not applied and the case does not fail."""

    reason: str


@dataclass
class FigureInputs:
    """What an effect's ``figures`` function may use: both sides' images, and more ground truth."""

    geometry: SceneGeometry
    resolution: tuple[int, int]
    reference: dict[str, np.ndarray]  # the ground truth the metrics used
    realtime: RealtimeOutput
    mask: np.ndarray | None
    reference_with: Callable[[dict], dict[str, np.ndarray]]  # the same product with other parameters
    request: RealtimeRequest | None = None  # the case's realtime request (variant, parameters, mode)
    # The effect's ground truth of another scene: (geometry, resolution, spp) -> images (cached).
    reference_of: Callable[..., dict[str, np.ndarray]] | None = None
    # The FLIP error map of the case's frame against the reference (compare.flip at exposure 0, the whole
    # frame): a figure over a part of the frame takes its mean there (compare.masked_mean) instead of
    # filtering the whole frame again.
    flip_map: np.ndarray | None = None


IDENTITY_FIGURE = "identity_deviation"


def identity_deviation(image: np.ndarray, nothing: np.ndarray) -> float:
    """The largest difference between an identity variant's output and what doing nothing gives (its input
    passed through, the unshadowed frame, no coverage): 0 when the identity is exact, the figure an
    identity variant's accuracy bound holds at 0 (``max_figures.identity_deviation``)."""
    return float(np.max(np.abs(np.asarray(image, np.float64) - np.asarray(nothing, np.float64))))


@dataclass(frozen=True)
class FromReference:
    """An input read from an output the effect's reference product declares (e.g. ``pinhole``)."""

    output: str


@dataclass(frozen=True)
class RealtimeProduct:
    """A realtime output that effects take as input (the deferred pipeline's lit frame, its G-buffer).

    ``render(session, geometry, resolution, frames)`` returns (outputs by name, GPU ms per pass); with
    ``shared`` it runs once per session for the same scene, resolution and frames, and every effect that
    reads it gets the same outputs (and times), which are so reported apart from each effect's own passes
    (:attr:`RealtimeOutput.shared`).
    """

    name: str
    outputs: tuple[str, ...]
    render: Callable
    shared: bool = True

    def outputs_of(self, session, geometry, resolution, frames) -> tuple[dict, dict]:
        compute = lambda: self.render(session, geometry, tuple(resolution), tuple(frames))  # noqa: E731
        if not self.shared:
            return compute()
        return session.memo(("product", self.name, geometry.digest, tuple(resolution), tuple(frames)), compute)


def shared_product_key(product_name: str, geometry, resolution, frames) -> str:
    """The name of one render of a realtime product: the product, the scene (its name and the first
    digits of its digest: two scene files of one name are two renders), resolution and frames
    (warm-up + timed), e.g. ``lit/calibration-1a2b3c4d/64x36/1+2``."""
    w, h = resolution
    warm, timed = frames
    return f"{product_name}/{geometry.scene.name}-{geometry.digest[:8]}/{w}x{h}/{warm}+{timed}"


def shared_product_entry(product_name: str, geometry, resolution, frames, ms: dict) -> dict:
    """What results.json reports once of one render of a realtime product (its ``shared_passes``, less the
    cases that read it): the product, scene, resolution, frames and GPU ms per pass with their ``total``."""
    passes = {k: float(v) for k, v in ms.items() if k != "total"}
    return {"product": product_name, "scene": geometry.scene.name, "resolution": [int(v) for v in resolution],
            "frames": [int(v) for v in frames], "ms": {**passes, "total": sum(passes.values())}}


@dataclass(frozen=True)
class FromRealtime:
    """An input read from an output of a :class:`RealtimeProduct`."""

    product: RealtimeProduct
    output: str


@dataclass(frozen=True)
class SceneNeed:
    """What an effect needs from a scene to apply to it (fur: a fur-bearing surface; dof: an aperture):
    ``check(scene)`` (a :class:`fxval.scene.model.Scene`) is None where the scene has it, else why not."""

    what: str
    check: Callable[[object], str | None]


@dataclass(frozen=True)
class Effect:
    name: str
    summary: str
    default_scene: str
    reference: str  # name of a product in reference/
    variants: dict[str, Variant]
    # The effect's passes: (request with its inputs and options resolved) -> output and its own passes' ms.
    compute: Callable[[RealtimeRequest], RealtimeOutput]
    thresholds_file: Path
    # The frame shaders a variant completes, given its resolved options (each checked and compiled at plan
    # time: the variant defines their hooks, declares the uniforms it adds).
    frames: Callable[[dict], tuple]
    mask: MaskSpec | None = None
    reference_params: dict = field(default_factory=dict)
    modes: tuple[str, ...] = ("end_to_end",)
    # Per mode, the inputs the passes read: name -> FromReference or FromRealtime.
    inputs: dict[str, dict] = field(default_factory=dict)
    options: tuple[Option, ...] = ()  # the options the effect offers its variants
    figures: Callable[[FigureInputs], dict[str, float]] | None = None  # effect-specific measurements
    # A claim that the realtime image is the expectation of the reference within a declared margin
    # (fxval.pixeltest.PixelTest): the case's figures then hold a per-pixel test of it.
    pixel_test: object = None
    compared: str = "color"  # the reference image the metrics compare the realtime output with
    reads: tuple[str, ...] = ()  # further reference outputs the figures read
    # Effect-specific plots: (inputs, case folder) -> {"plot_NAME": file name in that folder}.
    plots: Callable[[FigureInputs, Path], dict[str, str]] | None = None
    # Samples per pixel along each axis of the realtime side's largest framebuffers (the deferred
    # renderer's ``supersample`` and fur's ``MAX_SUPERSAMPLE``, both 4): resolution x this must fit the GL
    # context's maximum texture size, checked before anything renders.
    supersample: int = 4
    # What the effect needs from a scene; `fxval run --scene X` plans only the effects whose needs X meets.
    needs: tuple[SceneNeed, ...] = ()
    # Embedded scenes the default run also validates the effect on, next to its default scene: the cases
    # where its technique is known to fail (the seed paper's own failure cases).
    failure_scenes: tuple[str, ...] = ()
    # Why the effect has no identity variant, where doing nothing has no meaning that a skill could be
    # measured from (``effect.toml``'s ``no_identity``); its skill is then not measurable.
    no_identity: str = ""
    # The figures that are errors, 0 at the ground truth (``effect.toml``'s ``error_figures``: name -> the
    # figure that is its noise floor, the reference's own error in it, or "" for none): each has a skill
    # against the identity's, as the metrics have (fxval.skill, keyed "figures.NAME").
    error_figures: dict = field(default_factory=dict)
    # Per mode, the parts of the scene (fxval.scene.parts.PARTS) the realtime side reads itself, besides what
    # it reads through the reference's images; a mode not named reads every part.
    scene_reads: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self):
        identities = [v.name for v in self.variants.values() if v.is_identity]
        if len(identities) > 1:
            raise InputError(f"effect '{self.name}': {len(identities)} identity variants ({', '.join(identities)}); "
                             f"doing nothing is one variant")
        if identities and self.no_identity:
            raise InputError(f"effect '{self.name}': declares identity variant '{identities[0]}' and no_identity "
                             f"({self.no_identity!r}); one or the other")

    @property
    def identity(self) -> Variant | None:
        """The variant that does nothing (origin "identity"), or None where the effect has none."""
        return next((v for v in self.variants.values() if v.is_identity), None)

    def reads_of_scene(self, mode: str) -> tuple[str, ...]:
        """The parts of the scene a case of ``mode`` depends on: the realtime side's and its reference's."""
        from fxval.references import product

        own = self.scene_reads.get(mode, PARTS)
        theirs = product(self.reference).scene_reads
        return tuple(p for p in PARTS if p in own or p in theirs)

    @classmethod
    def declared(cls, folder: Path, variants: dict[str, Variant], compute, **code) -> "Effect":
        """The effect whose folder is ``folder``: what it is (name, summary, default scene, reference,
        modes, ...) from ``effect.toml`` there, its bounds from ``thresholds.toml`` beside it, and what is
        code (its variants, passes, frame shaders, inputs, figures, masks, needs) from ``code``."""
        path = Path(folder) / DECLARATION_FILE
        data = _load_declaration(path)
        both = sorted(set(data) & set(code))
        if both:
            raise InputError(f"{path}: '{both[0]}' is declared both here and in the effect's code")
        return cls(**data, variants=variants, compute=compute, thresholds_file=Path(folder) / "thresholds.toml",
                   **code)

    def skip_reason(self, scene) -> str | None:
        """Why the effect does not apply to ``scene`` (a Scene), or None where it does."""
        for need in self.needs:
            why = need.check(scene)
            if why is not None:
                return f"needs {need.what}: {why}"
        return None

    def variant(self, name: str) -> Variant:
        if name not in self.variants:
            raise InputError(
                f"effect '{self.name}': unknown variant '{name}' (known: {', '.join(sorted(self.variants))})"
            )
        return self.variants[name]

    def thresholds(self, variant: str) -> dict[str, float]:
        """The variant's accuracy bounds (its flat keys); the regression bounds of each embedded scene,
        mode and resolution are its sub-tables, read by :func:`fxval.config.stock_bounds`."""
        table = _load_thresholds(self.thresholds_file).get(variant, {})
        return {k: v for k, v in table.items() if not isinstance(v, dict)}

    def reference_read(self, mode: str) -> tuple[str, ...]:
        """The reference's outputs that :meth:`render` reads in ``mode`` (its declared inputs)."""
        return tuple(source.output for source in self.inputs.get(mode, {}).values()
                     if isinstance(source, FromReference))

    def options_of(self, variant: Variant) -> dict:
        """The variant's options checked against the effect's, the effect's defaults for those it leaves."""
        where = f"{self.name}/{variant.name}"
        known = {o.name: o for o in self.options}
        given = dict(variant.options)
        unknown = sorted(set(given) - set(known))
        if unknown:
            raise InputError(f"{where}: unknown option '{unknown[0]}' (options of effect '{self.name}': "
                             f"{', '.join(known) or 'none'})")
        return {name: o.check(given.get(name, o.default), where) for name, o in known.items()}

    def frame_shaders(self, variant: Variant) -> tuple:
        return tuple(self.frames(self.options_of(variant)))

    def check(self, variant: Variant, *, compile: bool = True, gpu=None) -> None:
        """The declarations of this effect and ``variant`` agree, before anything renders (Falcor's
        ``reflect()``): options, hooks the variant's GLSL must define, inputs and compared outputs that the
        reference product and realtime products declare, and (``compile``) each program, built in ``gpu``
        (a :class:`fxval.gl.GpuSession`; None: the process's), whose active uniforms must be exactly what
        the pass and the variant's declaration set."""
        from fxval.gl import session
        from fxval.references import product

        prod = product(self.reference)
        wanted = [(f"compared output '{self.compared}'", self.compared)]
        wanted += [(f"figures' output '{o}'", o) for o in self.reads]
        if self.mask is not None:
            wanted += [(f"mask '{self.mask.name}'s output '{o}'", o) for o in self.mask.reads]
        for mode, inputs in self.inputs.items():
            if mode not in self.modes:
                raise InputError(f"effect '{self.name}': inputs for mode '{mode}', which it does not have")
            for name, source in inputs.items():
                if isinstance(source, FromReference):
                    wanted.append((f"input '{name}' ({mode})", source.output))
                elif source.output not in source.product.outputs:
                    raise InputError(
                        f"effect '{self.name}': input '{name}' ({mode}) reads output '{source.output}' of realtime "
                        f"product '{source.product.name}', which declares {', '.join(source.product.outputs)}")
        for what, output in wanted:
            if output not in prod.outputs:
                raise InputError(f"effect '{self.name}': {what} is not an output of reference '{prod.name}' "
                                 f"(it declares {', '.join(prod.outputs)})")
        frames = self.frame_shaders(variant)
        for frame in frames:
            frame.check_variant(variant)
        if compile:
            gpu = gpu if gpu is not None else session()
            for frame in frames:
                gpu.program(frame, variant)

    def render(self, request: RealtimeRequest) -> RealtimeOutput:
        """The realtime output of ``request``: the mode's declared inputs resolved (reference outputs, or
        realtime products rendered in the request's session), the variant's options checked, the effect's
        passes run. Its ``timings_ms`` are the ms of the effect's own passes with their ``total``; the
        products it read are in its ``shared``, each with the ms of its passes (a product is rendered once
        for all the cases that read it, so its time is no one case's)."""
        gpu = request.gpu
        inputs, shared = {}, {}
        for name, source in self.inputs.get(request.mode, {}).items():
            if isinstance(source, FromReference):
                inputs[name] = request.reference[source.output]
            else:
                where = (request.geometry, request.resolution, request.frames)
                outputs, ms = source.product.outputs_of(gpu, *where)
                inputs[name] = outputs[source.output]
                shared[shared_product_key(source.product.name, *where)] = shared_product_entry(
                    source.product.name, *where, ms)
        request = dataclasses.replace(request, session=gpu, inputs=inputs, options=self.options_of(request.variant))
        out = self.compute(request)
        own = {k: v for k, v in out.timings_ms.items() if k != "total"}
        own["total"] = sum(own.values())
        return RealtimeOutput(image=out.image, timings_ms=own, extras=out.extras, shared=shared)


def check_cases(specs, gpu=None) -> None:
    """:meth:`Effect.check` of each (effect, variant) that ``specs`` (:class:`fxval.case.Case`) name, once,
    compiled in ``gpu`` (a :class:`fxval.gl.GpuSession`; None: the process's)."""
    seen = set()
    for spec in specs:
        if (spec.effect, spec.variant) not in seen:
            seen.add((spec.effect, spec.variant))
            eff = effect(spec.effect)
            eff.check(eff.variant(spec.variant), gpu=gpu)


THRESHOLD_NAMES = {
    "min_ssim": ("ssim", "min"),
    "min_psnr": ("psnr", "min"),
    "max_rmse": ("rmse", "max"),
    "max_relmse": ("relmse", "max"),
    "max_flip": ("flip", "max"),
    "min_skill": ("skill", "min"),
}


def parse_threshold(name: str) -> tuple[str, str]:
    """'max_relmse' -> ('relmse', 'max'); 'max_figures.energy_ratio' -> ('figures.energy_ratio', 'max');
    'min_skill' -> ('skill', 'min'): the case's skill against doing nothing (the median of its metrics'),
    'min_skill.relmse' -> ('skill.relmse', 'min'): one metric's; 'min_skill.figures.coc_error_px' ->
    ('skill.figures.coc_error_px', 'min'): an error figure's (Effect.error_figures)."""
    if name in THRESHOLD_NAMES:
        return THRESHOLD_NAMES[name]
    for prefix in ("min_", "max_"):
        if name.startswith(prefix + "figures."):
            return name[len(prefix) :], prefix[:-1]
    rest = name[len("min_skill."):] if name.startswith("min_skill.") else None
    if rest in SKILL_METRICS or (rest or "").startswith(FIGURE_PREFIX) and len(rest) > len(FIGURE_PREFIX):
        return name[len("min_"):], "min"
    raise InputError(
        f"unknown threshold '{name}' (known: {', '.join(THRESHOLD_NAMES)}, "
        f"min_skill.{'|'.join(SKILL_METRICS)}, min_skill.figures.NAME, or min_/max_figures.NAME)"
    )


DECLARATION_FILE = "effect.toml"
# The keys an effect's ``effect.toml`` may hold, with their types; lists become tuples.
_DECLARATION_KEYS = {"name": str, "summary": str, "default_scene": str, "reference": str, "modes": list,
                     "reads": list, "compared": str, "reference_params": dict, "supersample": int,
                     "failure_scenes": list, "no_identity": str, "error_figures": dict}
_REQUIRED_KEYS = ("name", "summary", "default_scene", "reference")


def _load_declaration(path: Path) -> dict:
    """``path`` (an effect's ``effect.toml``) checked as pbrt checks a scene: a key nobody reads, a
    missing one or one of the wrong type is an error that names the file and the key."""
    try:
        text = path.read_text()
    except OSError as err:
        raise InputError(f"{path}: cannot read the effect's declaration ({err.strerror})") from None
    data = parse_toml(text, path)
    unknown = sorted(set(data) - set(_DECLARATION_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown key '{unknown[0]}' (known: {', '.join(_DECLARATION_KEYS)})")
    missing = [k for k in _REQUIRED_KEYS if k not in data]
    if missing:
        raise InputError(f"{path}: missing key '{missing[0]}'")
    for key, value in data.items():
        kind = _DECLARATION_KEYS[key]
        if not isinstance(value, kind) or isinstance(value, bool) or (
                kind is list and not all(isinstance(v, str) for v in value)):
            raise InputError(f"{path}: '{key}' must be {'a list of strings' if kind is list else kind.__name__}, "
                             f"got {value!r}")
    for name, floor in data.get("error_figures", {}).items():
        if not isinstance(floor, str):
            raise InputError(f"{path}: 'error_figures.{name}' must name the figure that is its noise floor "
                             f"(a string, \"\" for none), got {floor!r}")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


@lru_cache(maxsize=None)
def _load_thresholds(path: Path) -> dict[str, dict[str, float]]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        return {}
    data = parse_toml(text, path)
    for variant, table in data.items():
        if not isinstance(table, dict):
            raise InputError(f"{path}: '{variant}' must be a table of bounds")
        for name, bound in table.items():
            if isinstance(bound, dict):
                continue  # [VARIANT.SCENE.MODE."WxH"]: checked by fxval.config.stock_table
            try:
                parse_threshold(name)
            except InputError as err:
                raise InputError(f"{path}: [{variant}] {err}") from None
            if isinstance(bound, bool) or not isinstance(bound, (int, float)) or not math.isfinite(bound):
                raise InputError(f"{path}: [{variant}] {name}: bound must be a finite number, got {bound!r}")
    return data


_EXTRA_VARIANTS: dict[str, dict[str, Variant]] = {}


def register_variant(effect: str, variant: Variant) -> None:
    """Add a variant to an effect from outside its folder (a user's GLSL, or a test's broken variant)."""
    _EXTRA_VARIANTS.setdefault(effect, {})[variant.name] = variant
    effects.cache_clear()


def registered_variant(effect: str, name: str) -> Variant | None:
    """The variant ``name`` of ``effect`` that :func:`register_variant` added (None for a built-in one, an
    entry point's, or none at all)."""
    return _EXTRA_VARIANTS.get(effect, {}).get(name)


def unregister_variant(effect: str, name: str) -> None:
    _EXTRA_VARIANTS.get(effect, {}).pop(name, None)
    effects.cache_clear()


ENTRY_POINT_GROUP = "fxval.variants"


@lru_cache(maxsize=1)
def _entry_point_variants() -> dict[str, dict[str, Variant]]:
    """Variants that installed packages declare through the ``fxval.variants`` entry-point group."""
    from importlib.metadata import entry_points

    found: dict[str, dict[str, Variant]] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            pairs = obj() if callable(obj) else obj
            for effect_name, variant in pairs:
                if not isinstance(variant, Variant):
                    raise TypeError(f"{variant!r} is not an fxval.effects.Variant")
                found.setdefault(effect_name, {})[variant.name] = variant
        except InputError:
            raise
        except Exception as err:
            raise InputError(
                f"entry point '{ep.name} = {ep.value}' ({ENTRY_POINT_GROUP}): {type(err).__name__}: {err}"
            ) from None
    return found


@lru_cache(maxsize=1)
def effects() -> dict[str, Effect]:
    import dataclasses

    import fxval.realtime as pkg

    from fxval.registry import declarations

    found: dict[str, Effect] = {}
    for effect in declarations(pkg, "EFFECT", Effect):
        entry_points = _entry_point_variants().get(effect.name, {})
        shadowed = sorted(set(entry_points) & set(effect.variants))
        if shadowed:  # it would silently replace the built-in variant that bounds and baselines were made for
            raise InputError(f"entry points ({ENTRY_POINT_GROUP}) add variant '{shadowed[0]}' to effect "
                             f"'{effect.name}', which has a built-in variant of that name; give it another name")
        extra = {**entry_points, **_EXTRA_VARIANTS.get(effect.name, {})}
        if extra:
            replaced = {"variants": {**effect.variants, **extra}}
            if any(v.is_identity for v in extra.values()):
                replaced["no_identity"] = ""  # a user's doing nothing, where the effect declares none of its own
            effect = dataclasses.replace(effect, **replaced)
        found[effect.name] = effect
    unknown = sorted(set(_entry_point_variants()) - set(found))
    if unknown:
        raise InputError(f"entry points ({ENTRY_POINT_GROUP}) add variants to unknown effect '{unknown[0]}'")
    return found


def effect(name: str) -> Effect:
    from fxval.registry import by_name

    return by_name(effects(), "effect", name)


def load_declaration_glsl(variant: Variant) -> str:
    try:
        return variant.glsl.read_text()
    except OSError as err:
        raise InputError(f"variant '{variant.name}': cannot read {variant.glsl} ({err.strerror})") from None
