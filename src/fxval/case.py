"""One validation case, checked in one place.

A :class:`Case` is (effect, variant, scene, mode, resolution, quality, params). :func:`make_case` is the
only way the command line (``fxval run``, ``fxval sweep``, ``fxval approve``) and the pytest fixture
``fxval_case`` build one: every value is checked there, and a bad one is one :class:`InputError` that
names it (an effect's missing mode, an unknown quality, a resolution that is not two positive integers,
a parameter the variant does not declare or out of its range). What needs the scene or the GL context
(the scene file, the GL texture limit, a user variant's GLSL) is checked by
:meth:`fxval.run.Runner.check`, still before anything renders.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from fxval.errors import InputError

MAX_PIXELS = 7680 * 4320
QUALITIES = ("draft", "final")
MODES = ("end_to_end", "isolated")


@dataclass(frozen=True)
class Case:
    effect: str
    variant: str
    scene: str  # an embedded scene's name or a scene .toml path
    mode: str = "end_to_end"
    resolution: tuple[int, int] = (640, 360)
    quality: str = "draft"
    params: tuple = ()  # sorted (name, value) pairs, overriding the variant's defaults (checked values)


# ASCII digits, no spaces or leading zeros (a sign and 0 are read, to be refused as not positive)
RESOLUTION = re.compile(r"(-?(?:0|[1-9][0-9]*))[xX](-?(?:0|[1-9][0-9]*))")


def parse_resolution(text: str) -> tuple[int, int]:
    match = RESOLUTION.fullmatch(text)
    if match is None:
        raise InputError(f"resolution {text!r}: expected WIDTHxHEIGHT in ASCII digits, e.g. 640x360")
    return check_resolution((int(match[1]), int(match[2])))


def check_resolution(res) -> tuple[int, int]:
    """``res`` as ``(width, height)`` ints, or an InputError naming it."""
    try:
        w, h = res
    except (TypeError, ValueError):
        raise InputError(f"resolution {res!r}: expected (width, height)") from None
    if any(isinstance(v, bool) or not isinstance(v, int) for v in (w, h)):
        raise InputError(f"resolution {res!r}: width and height must be integers")
    if w <= 0 or h <= 0:
        raise InputError(f"resolution {w}x{h}: width and height must be positive")
    if w < 16 or h < 16:
        raise InputError(f"resolution {w}x{h}: too small for the metrics (at least 16x16)")
    if w * h > MAX_PIXELS:
        raise InputError(f"resolution {w}x{h}: absurdly large (more than 8K, {MAX_PIXELS} pixels)")
    return int(w), int(h)


def check_quality(quality) -> str:
    if quality not in QUALITIES:
        raise InputError(f"quality {quality!r}: expected one of {', '.join(QUALITIES)}")
    return quality


def check_mode(eff, mode) -> str:
    if mode not in MODES:
        raise InputError(f"mode {mode!r}: expected one of {', '.join(MODES)}")
    if mode not in eff.modes:
        raise InputError(f"effect '{eff.name}' has no mode '{mode}' (modes: {', '.join(eff.modes)})")
    return mode


def make_case(effect_name: str, variant: str, scene: str | None = None, *, mode: str = "end_to_end",
              resolution=(640, 360), quality: str = "draft", params: dict | None = None) -> Case:
    """A checked :class:`Case` (see the module docstring); ``scene`` defaults to the effect's own."""
    from fxval.effects import effect

    eff = effect(effect_name)
    declared = eff.variant(variant)
    check_mode(eff, mode)
    check_quality(quality)
    resolution = check_resolution(resolution)
    if params is not None and not isinstance(params, dict):
        raise InputError(f"{effect_name}/{variant}: params must be a table of name = value, got {params!r}")
    resolved = declared.resolve_params(params or {}, where=f"{effect_name}/{variant}")
    overrides = tuple(sorted((k, resolved[k]) for k in (params or {})))
    scene = str(scene) if scene is not None and str(scene) else eff.default_scene
    return Case(effect_name, variant, scene, mode, resolution, quality, overrides)
