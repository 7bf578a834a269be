"""What an effect declares, and the registry that finds them.

An effect is one folder of ``realtime/`` whose ``__init__.py`` defines ``EFFECT``, an :class:`Effect`: its
variants (each one GLSL file and a declaration of its parameters), the ground truth it is compared with (a
product of ``reference/``, by name), which pixels count, and its default thresholds (``thresholds.toml``
beside it). The core finds effects by walking ``fxval.realtime``; it never names one.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from fxval.errors import InputError
from fxval.scene.geometry import SceneGeometry
from fxval.scene.model import FLOAT32_MAX

QUALITIES = ("draft", "final")
MODES = ("end_to_end", "isolated")


@dataclass(frozen=True)
class Param:
    """A variant parameter: set on the program as the uniform of the same name.

    ``uniform=False`` marks a parameter the host consumes itself (a pass count, a blur radius that
    configures another pass); it is then exempt from the check against the variant's GLSL.
    """

    name: str
    default: float | int
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    uniform: bool = True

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
class Variant:
    """One way of computing an effect: one GLSL file and the parameters it declares."""

    name: str
    glsl: Path
    params: tuple[Param, ...] = ()
    summary: str = ""

    def resolve_params(self, overrides: dict | None, *, where: str) -> dict:
        overrides = dict(overrides or {})
        known = {p.name: p for p in self.params}
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            names = ", ".join(known) or "none"
            raise InputError(f"{where}: unknown parameter '{unknown[0]}' (parameters of this variant: {names})")
        return {name: p.check(overrides.get(name, p.default), where) for name, p in known.items()}

    def uniform_params(self, values: dict) -> dict:
        """The subset of resolved ``values`` that the variant's GLSL receives as uniforms."""
        host = {p.name for p in self.params if not p.uniform}
        return {k: v for k, v in values.items() if k not in host}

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


@dataclass
class RealtimeOutput:
    image: np.ndarray  # linear HDR float32 (H, W, 3), row 0 at the top
    timings_ms: dict[str, float]  # GPU ms per pass and 'total'
    extras: dict[str, np.ndarray] = field(default_factory=dict)  # e.g. object ids, for masks


@dataclass(frozen=True)
class MaskSpec:
    """Which pixels a comparison counts, and why (shown in the report)."""

    name: str
    doc: str
    compute: Callable[[RealtimeOutput, dict], np.ndarray | None]  # (realtime output, reference images)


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


@dataclass(frozen=True)
class Effect:
    name: str
    summary: str
    default_scene: str
    reference: str  # name of a product in reference/
    variants: dict[str, Variant]
    render: Callable[[RealtimeRequest], RealtimeOutput]
    thresholds_file: Path
    mask: MaskSpec | None = None
    reference_params: dict = field(default_factory=dict)
    modes: tuple[str, ...] = ("end_to_end",)
    default_variants: tuple[str, ...] | None = None  # those `fxval run` takes; all variants if None
    exposure: float = 0.0  # stops, for display-value metrics and pictures
    figures: Callable[[FigureInputs], dict[str, float]] | None = None  # effect-specific measurements
    compared: str = "color"  # the reference image the metrics compare the realtime output with
    # Effect-specific plots: (inputs, case folder) -> {"plot_NAME": file name in that folder}.
    plots: Callable[[FigureInputs, Path], dict[str, str]] | None = None
    # Samples per pixel along each axis of the realtime side's largest framebuffers (the deferred
    # renderer's ``supersample`` and fur's ``SUPERSAMPLE``, both 4): resolution x this must fit the GL
    # context's maximum texture size, checked before anything renders.
    supersample: int = 4

    def variant(self, name: str) -> Variant:
        if name not in self.variants:
            raise InputError(
                f"effect '{self.name}': unknown variant '{name}' (known: {', '.join(sorted(self.variants))})"
            )
        return self.variants[name]

    def thresholds(self, variant: str) -> dict[str, float]:
        return _load_thresholds(self.thresholds_file).get(variant, {})


THRESHOLD_NAMES = {
    "min_ssim": ("ssim", "min"),
    "min_psnr": ("psnr", "min"),
    "max_rmse": ("rmse", "max"),
    "max_relmse": ("relmse", "max"),
    "max_flip": ("flip", "max"),
}


def parse_threshold(name: str) -> tuple[str, str]:
    """'max_relmse' -> ('relmse', 'max'); 'max_figures.energy_ratio' -> ('figures.energy_ratio', 'max')."""
    if name in THRESHOLD_NAMES:
        return THRESHOLD_NAMES[name]
    for prefix in ("min_", "max_"):
        if name.startswith(prefix + "figures."):
            return name[len(prefix) :], prefix[:-1]
    raise InputError(
        f"unknown threshold '{name}' (known: {', '.join(THRESHOLD_NAMES)}, or min_/max_figures.NAME)"
    )


@lru_cache(maxsize=None)
def _load_thresholds(path: Path) -> dict[str, dict[str, float]]:
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: malformed TOML: {err}") from None
    for variant, table in data.items():
        if not isinstance(table, dict):
            raise InputError(f"{path}: '{variant}' must be a table of bounds")
        for name, bound in table.items():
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
        extra = {**_entry_point_variants().get(effect.name, {}), **_EXTRA_VARIANTS.get(effect.name, {})}
        if extra:
            effect = dataclasses.replace(effect, variants={**effect.variants, **extra})
        found[effect.name] = effect
    unknown = sorted(set(_entry_point_variants()) - set(found))
    if unknown:
        raise InputError(f"entry points ({ENTRY_POINT_GROUP}) add variants to unknown effect '{unknown[0]}'")
    return found


def effect(name: str) -> Effect:
    found = effects()
    if name not in found:
        raise InputError(f"unknown effect '{name}' (known: {', '.join(sorted(found))})")
    return found[name]


def load_declaration_glsl(variant: Variant) -> str:
    try:
        return variant.glsl.read_text()
    except OSError as err:
        raise InputError(f"variant '{variant.name}': cannot read {variant.glsl} ({err.strerror})") from None
