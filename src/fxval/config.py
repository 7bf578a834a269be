"""A user project's fxval configuration: ``[tool.fxval]`` of its pyproject.toml, and what it names.

::

    [tool.fxval]
    thresholds = "fxval-thresholds.toml"   # or an inline table, same layout as the file
    variants = ["fxval-variants.toml"]     # declarations of the project's own variants
    baselines = "baselines"                # folder of approved realtime baselines
    cache = ".fxval-cache"                 # render cache (default: FXVAL_CACHE_DIR or the user cache)

Thresholds, in the file or inline, per effect and variant, optionally per scene::

    [shading.my_phong]            # effect.variant, every scene
    max_relmse = 2e-4
    [shading.my_phong.calibration]  # effect.variant.scene, overrides the line above on that scene
    min_ssim = 0.99

Variant declarations: one GLSL file and its parameters, checked against the compiled program::

    [[variants]]
    effect = "shading"
    name = "my_phong"
    glsl = "glsl/my_phong.glsl"     # relative to the declaring file
    summary = "what it does"
    [variants.params.gain]
    default = 1.0
    minimum = 0.0
    doc = "overall gain"

Variants can also come from an installed package, through the entry-point group ``fxval.variants``: each
entry point names an iterable of ``(effect_name, Variant)`` pairs, or a function returning one.

Precedence of thresholds: effect default < project file < command line < pytest marker.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fxval.errors import InputError

# fxval.effects (numpy, the effect registry) is imported only where needed: the pytest plugin reads
# this configuration at the start of every session of a project that has fxval installed.

KNOWN_KEYS = {"thresholds", "variants", "baselines", "cache"}
VARIANT_KEYS = {"effect", "name", "glsl", "summary", "params"}
PARAM_KEYS = {"default", "minimum", "maximum", "doc"}


@dataclass
class ProjectConfig:
    root: Path | None = None
    source: str = "(no project configuration)"
    thresholds: dict = field(default_factory=dict)  # {effect: {variant: {bounds..., scene: {bounds}}}}
    variant_files: list[Path] = field(default_factory=list)
    baselines: Path | None = None
    cache: Path | None = None


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: not found") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: malformed TOML: {err}") from None


def check_thresholds(table: dict, source: str) -> dict:
    """Validate a thresholds table (layout in the module docstring); returns it."""
    for effect_name, variants in table.items():
        if not isinstance(variants, dict):
            raise InputError(f"{source}: thresholds '{effect_name}' must be a table of variants")
        for variant, bounds in variants.items():
            if not isinstance(bounds, dict):
                raise InputError(f"{source}: thresholds '{effect_name}.{variant}' must be a table")
            for name, value in bounds.items():
                where = f"{source}: thresholds '{effect_name}.{variant}.{name}'"
                if isinstance(value, dict):  # a scene's own bounds
                    for sub, bound in value.items():
                        _check_bound(sub, bound, f"{where}.{sub}")
                else:
                    _check_bound(name, value, where)
    return table


def _check_bound(name: str, bound, where: str) -> None:
    from fxval.effects import parse_threshold

    try:
        parse_threshold(name)
    except InputError as err:
        raise InputError(f"{where}: {err}") from None
    if isinstance(bound, bool) or not isinstance(bound, (int, float)):
        raise InputError(f"{where}: bound must be a number, got {bound!r}")


def find_pyproject(start: Path) -> Path | None:
    for folder in [start, *start.parents]:
        candidate = folder / "pyproject.toml"
        if candidate.is_file():
            return candidate
    return None


def load_project(start: Path | None = None, *, pyproject: Path | None = None) -> ProjectConfig:
    """The ``[tool.fxval]`` table of the nearest pyproject.toml (an empty config when there is none)."""
    path = pyproject or find_pyproject(Path(start or Path.cwd()).resolve())
    if path is None:
        return ProjectConfig()
    table = _read_toml(path).get("tool", {}).get("fxval")
    if table is None:
        return ProjectConfig(root=path.parent)
    source = f"{path} [tool.fxval]"
    unknown = sorted(set(table) - KNOWN_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key '{unknown[0]}' (known: {', '.join(sorted(KNOWN_KEYS))})")
    root = path.parent
    cfg = ProjectConfig(root=root, source=source)
    thresholds = table.get("thresholds", {})
    if isinstance(thresholds, str):
        file = root / thresholds
        cfg.thresholds = check_thresholds(_read_toml(file), str(file))
    elif isinstance(thresholds, dict):
        cfg.thresholds = check_thresholds(thresholds, source)
    else:
        raise InputError(f"{source}: 'thresholds' must be a file name or a table")
    variants = table.get("variants", [])
    if isinstance(variants, str):
        variants = [variants]
    cfg.variant_files = [root / v for v in variants]
    if "baselines" in table:
        cfg.baselines = root / table["baselines"]
    if "cache" in table:
        cfg.cache = root / table["cache"]
    return cfg


def project_bounds(cfg: ProjectConfig, effect_name: str, variant: str, scene: str) -> dict[str, float]:
    table = cfg.thresholds.get(effect_name, {}).get(variant, {})
    bounds = {k: v for k, v in table.items() if not isinstance(v, dict)}
    bounds.update(table.get(scene, {}) if isinstance(table.get(scene), dict) else {})
    return bounds


def parse_threshold_option(text: str) -> tuple[tuple[str, str, str | None], str, float]:
    """'shading/blinn_phong[/scene]:max_relmse=2e-4' -> ((effect, variant, scene), name, bound)."""
    try:
        target, assignment = text.split(":", 1)
        name, value = assignment.split("=", 1)
        parts = target.split("/")
        if len(parts) not in (2, 3) or not all(parts):
            raise ValueError
        bound = float(value)
    except ValueError:
        raise InputError(
            f"threshold '{text}': expected EFFECT/VARIANT[/SCENE]:NAME=BOUND, e.g. shading/blinn_phong:max_relmse=2e-4"
        ) from None
    from fxval.effects import parse_threshold

    parse_threshold(name.strip())
    scene = parts[2] if len(parts) == 3 else None
    return (parts[0], parts[1], scene), name.strip(), bound


def load_variant_file(path: Path) -> list:
    """Read a file of variant declarations (layout in the module docstring)."""
    from fxval.effects import Param, Variant

    data = _read_toml(path)
    unknown = sorted(set(data) - {"variants"})
    if unknown:
        raise InputError(f"{path}: unknown key '{unknown[0]}' (expected [[variants]] tables)")
    out = []
    for i, entry in enumerate(data.get("variants", [])):
        where = f"{path}: variants[{i}]"
        extra = sorted(set(entry) - VARIANT_KEYS)
        if extra:
            raise InputError(f"{where}: unknown key '{extra[0]}' (known: {', '.join(sorted(VARIANT_KEYS))})")
        for key in ("effect", "name", "glsl"):
            if not isinstance(entry.get(key), str):
                raise InputError(f"{where}: '{key}' is required and must be a string")
        glsl = (path.parent / entry["glsl"]).resolve()
        if not glsl.is_file():
            raise InputError(f"{where}: GLSL file '{entry['glsl']}' not found ({glsl})")
        params = []
        for pname, spec in entry.get("params", {}).items():
            if not isinstance(spec, dict) or "default" not in spec:
                raise InputError(f"{where}: parameter '{pname}' needs a table with a 'default'")
            bad = sorted(set(spec) - PARAM_KEYS)
            if bad:
                raise InputError(f"{where}: parameter '{pname}': unknown key '{bad[0]}'")
            params.append(Param(pname, spec["default"], spec.get("doc", ""), spec.get("minimum"),
                                spec.get("maximum")))
        out.append((entry["effect"], Variant(entry["name"], glsl, tuple(params), entry.get("summary", ""))))
    return out


def register_project_variants(cfg: ProjectConfig) -> list[tuple[str, str]]:
    """Register the variants the project declares (files named in its config); returns (effect, name)."""
    if not cfg.variant_files:
        return []  # keep pytest sessions of projects without fxval variants free of fxval's heavy imports
    from fxval.effects import effect, register_variant

    added = []
    for path in cfg.variant_files:
        for effect_name, variant in load_variant_file(path):
            effect(effect_name)  # an unknown effect is an error here, naming the effect
            register_variant(effect_name, variant)
            added.append((effect_name, variant.name))
    return added


def resolve_thresholds(
    effect_name: str,
    variant: str,
    scene: str,
    *,
    project: ProjectConfig | None = None,
    command_line: list[str] | tuple[str, ...] = (),
    marker: dict | None = None,
) -> dict[str, float]:
    """The bounds of one case: effect default < project file < command line < marker (later wins)."""
    from fxval.effects import effect

    bounds = dict(effect(effect_name).thresholds(variant))
    if project is not None:
        bounds.update(project_bounds(project, effect_name, variant, scene))
    parsed = [parse_threshold_option(text) for text in command_line]
    for scene_level in (False, True):  # a scene's own bound beats the variant-wide one
        for (e, v, s), name, bound in parsed:
            if e == effect_name and v == variant and (s == scene if scene_level else s is None):
                bounds[name] = bound
    for name, bound in (marker or {}).items():
        _check_bound(name, bound, f"pytest marker fxval({name}=...)")
        bounds[name] = float(bound)
    return bounds
