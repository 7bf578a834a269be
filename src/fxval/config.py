"""A user project's fxval configuration: ``[tool.fxval]`` of its pyproject.toml, and what it names.

::

    [tool.fxval]
    thresholds = "fxval-thresholds.toml"   # or an inline table, same layout as the file
    variants = ["fxval-variants.toml"]     # declarations of the project's own variants
    baselines = "baselines"                # folder of approved realtime baselines
    cache = ".fxval-cache"                 # render cache, a folder or a store URL (s3://bucket/prefix)
    cluster = "tcp://scheduler:8786"       # render references on this Dask scheduler (fxval.farm)
    workers = 4                            # or on a LocalCluster of this many worker processes
    jobs = 2                               # or without Dask, on this many worker processes (fxval.pool)
    farm_metrics = true                    # on a farm (cluster, workers), its workers compute metrics too
    farm_realtime = true                   # and render the realtime frames, with their GL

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
    origin = "paper_fix"            # optional: "identity" (doing nothing), "paper", "paper_fix", "fxval"
    [variants.params.gain]
    default = 1.0
    minimum = 0.0
    doc = "overall gain"
    [variants.options]              # the effect's typed options (e.g. bloom's pipeline = "pyramid")
    pipeline = "pyramid"

Variants can also come from an installed package, through the entry-point group ``fxval.variants``: each
entry point names an iterable of ``(effect_name, Variant)`` pairs, or a function returning one.

Precedence of thresholds: effect default < project file < command line < pytest marker.

What is checked, and when (every problem is one line naming the file, key or value):

* When the configuration is read (:func:`load_project`): the files are UTF-8 TOML (a folder or a device
  where a file is expected is said to be one); ``[tool]`` and ``[tool.fxval]`` are tables; ``thresholds``
  is a file name or a table, ``variants`` a file name or a list of them, ``baselines`` and ``cache``
  folder names (strings) that are not files; every bound is a known threshold name and a finite number
  (TOML allows ``nan`` and ``inf``; a bound of NaN would pass everything).
* When the project's variants are registered (:func:`register_project_variants`, which every command and
  the pytest plugin call before looking anything up): each declaration's types, its GLSL file (UTF-8), and
  that every thresholds table names a known effect and one of its variants (built-in, from an entry
  point, or the project's own): a misspelt ``[shading.negatve]`` is an error, not a variant that silently
  passes unjudged. A project's variant may not take the name of a built-in variant (or an entry point's)
  of its effect, nor be declared twice: it would silently replace the other. A command line's
  ``--threshold`` (and pytest's ``--fxval-threshold``) is checked by the same functions
  (:func:`check_threshold_options`), before anything renders, and one bound given twice is refused.
* Per case (:func:`resolve_thresholds`), a scene-level table (a table inside a variant's table) must name
  an embedded scene or the scene the case runs on (the ``name`` of the ``--scene`` file). A scene file's
  name is only known once it is loaded, so this is where a misspelt scene key is found; ``fxval run`` and
  ``fxval sweep`` resolve every case's thresholds before anything renders. Under pytest (a call with the
  test's marker bounds) a session covers many of the project's scenes, known one test at a time, so a
  key naming another of them cannot be told from a misspelling there; scene keys are not checked then
  (``strict_scenes`` overrides either default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fxval.errors import InputError
from fxval.inputfiles import file_problem, folder_problem, parse_toml, plain_number, read_text
from fxval.pool import process_count_problem

# fxval.effects (numpy, the effect registry) is imported only where needed: the pytest plugin reads
# this configuration at the start of every session of a project that has fxval installed.

KNOWN_KEYS = {"thresholds", "variants", "baselines", "cache", "cluster", "workers", "jobs", "farm_metrics",
              "farm_realtime"}
VARIANT_KEYS = {"effect", "name", "glsl", "summary", "params", "options", "origin"}
PARAM_KEYS = {"default", "minimum", "maximum", "doc"}


@dataclass
class ProjectConfig:
    root: Path | None = None
    source: str = "(no project configuration)"
    thresholds: dict = field(default_factory=dict)  # {effect: {variant: {bounds..., scene: {bounds}}}}
    thresholds_source: str = ""  # the file (or the [tool.fxval] table) the thresholds come from
    variant_files: list[Path] = field(default_factory=list)
    baselines: Path | None = None
    cache: Path | str | None = None  # a folder, or a store URL (fxval.store)
    cluster: str | None = None  # a Dask scheduler's address (fxval.farm)
    workers: int | None = None  # worker processes of a local Dask cluster
    jobs: int | None = None  # worker processes of fxval.pool (no Dask)
    farm_metrics: bool = False  # a farm's workers compute the metrics too
    farm_realtime: bool = False  # a farm's workers render the realtime frames too


def _read_toml(path: Path, what: str = "file") -> dict:
    return parse_toml(read_text(path, what), path)


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(value), type(value).__name__)


def _got(value) -> str:
    shown = repr(value) if not isinstance(value, (dict, list)) else _type_name(value)
    return shown if len(shown) <= 60 else shown[:57] + "..."


def check_thresholds(table: dict, source: str) -> dict:
    """Validate a thresholds table (layout in the module docstring); returns it.

    Names of effects, variants and scenes are checked later (see the module docstring): they may be the
    project's own, registered after this is read.
    """
    for effect_name, variants in table.items():
        if not isinstance(variants, dict):
            raise InputError(f"{source}: thresholds '{effect_name}' must be a table of variants, "
                             f"got {_got(variants)}")
        for variant, bounds in variants.items():
            if not isinstance(bounds, dict):
                raise InputError(f"{source}: thresholds '{effect_name}.{variant}' must be a table, "
                                 f"got {_got(bounds)}")
            for name, value in bounds.items():
                key = f"{effect_name}.{variant}.{name}"
                if isinstance(value, dict):  # a scene's own bounds
                    for sub, bound in value.items():
                        where = f"{source}: thresholds '{key}.{sub}'"
                        if isinstance(bound, dict):
                            raise InputError(f"{where}: a scene's table holds bounds, not tables")
                        _check_bound(sub, bound, where)
                else:
                    _check_bound(name, value, f"{source}: thresholds '{key}'")
    return table


def _check_bound(name: str, bound, where: str) -> None:
    from fxval.effects import parse_threshold

    try:
        parse_threshold(name)
    except InputError as err:
        raise InputError(f"{where}: {err}") from None
    if isinstance(bound, bool) or not isinstance(bound, (int, float)):
        raise InputError(f"{where}: bound must be a number, got {_got(bound)}")
    if not math.isfinite(bound):
        raise InputError(f"{where}: bound must be a finite number, got {bound!r}")


def threshold_target_problem(effect_name: str, variant: str | None = None) -> str | None:
    """Why thresholds of ``effect_name`` (and ``variant``) name nothing that runs (None when they name a
    known effect and one of its variants): shared by the project file and ``--threshold``, so that a
    misspelling is refused wherever it is written rather than silently judging nothing."""
    from fxval.effects import effects

    known = effects()
    if effect_name not in known:
        return f"names no effect '{effect_name}' (known: {', '.join(sorted(known))})"
    names = known[effect_name].variants
    if variant is not None and variant not in names:
        return f"effect '{effect_name}' has no variant '{variant}' (known: {', '.join(sorted(names))})"
    return None


def threshold_scene_problem(key: str, scene: str) -> str | None:
    """Why a scene-level threshold key ``key`` names no scene a case on ``scene`` (its name) can be on."""
    from fxval.scene import scene_names

    if key in scene_names() or key == scene:
        return None
    return f"names no scene '{key}' (this case's scene: {scene}; embedded: {', '.join(scene_names())})"


def check_threshold_names(cfg: "ProjectConfig") -> None:
    """Every thresholds table names a known effect and one of its variants (after registration)."""
    source = cfg.thresholds_source or cfg.source
    for effect_name, variants in cfg.thresholds.items():
        problem = threshold_target_problem(effect_name)
        if problem is not None:
            raise InputError(f"{source}: thresholds table [{effect_name}] {problem}")
        for variant in variants:
            problem = threshold_target_problem(effect_name, variant)
            if problem is not None:
                raise InputError(f"{source}: thresholds table [{effect_name}.{variant}]: {problem}")


def check_threshold_scenes(cfg: "ProjectConfig", effect_name: str, variant: str, scene: str) -> None:
    """The scene-level tables of ``effect_name.variant`` name an embedded scene or ``scene``."""
    table = cfg.thresholds.get(effect_name, {}).get(variant, {})
    for key in sorted(k for k, v in table.items() if isinstance(v, dict)):
        problem = threshold_scene_problem(key, scene)
        if problem is not None:
            raise InputError(f"{cfg.thresholds_source or cfg.source}: thresholds table "
                             f"[{effect_name}.{variant}.{key}] {problem}")


def check_threshold_options(texts, scene: str | None = None) -> list:
    """Every ``--threshold`` of ``texts`` parsed (:func:`parse_threshold_option`), naming a known effect and
    variant, and (given ``scene``, the name of the scene a case runs on) an embedded scene or ``scene``;
    one target and bound name given twice is refused, since one of the two would be ignored. Returns
    ``(text, parsed)`` pairs."""
    parsed, seen = [], {}
    for text in texts:
        (effect_name, variant, scene_key), name, bound = parse_threshold_option(text)
        problem = threshold_target_problem(effect_name, variant)
        if problem is None and scene_key is not None and scene is not None:
            problem = threshold_scene_problem(scene_key, scene)
        if problem is not None:
            raise InputError(f"threshold '{text}': {problem}")
        key = (effect_name, variant, scene_key, name)
        if key in seen:
            target = "/".join(k for k in key[:3] if k)
            raise InputError(f"threshold '{text}': '{name}' of {target} is given twice (also by '{seen[key]}')")
        seen[key] = text
        parsed.append((text, ((effect_name, variant, scene_key), name, bound)))
    return parsed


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
    tool = _read_toml(path, "pyproject.toml").get("tool", {})
    if not isinstance(tool, dict):
        raise InputError(f"{path}: 'tool' must be a table, got {_got(tool)}")
    table = tool.get("fxval")
    if table is None:
        return ProjectConfig(root=path.parent)
    if not isinstance(table, dict):
        raise InputError(f"{path}: 'tool.fxval' must be a table ([tool.fxval]), got {_got(table)}")
    source = f"{path} [tool.fxval]"
    unknown = sorted(set(table) - KNOWN_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key '{unknown[0]}' (known: {', '.join(sorted(KNOWN_KEYS))})")
    root = path.parent
    cfg = ProjectConfig(root=root, source=source)
    thresholds = table.get("thresholds", {})
    if isinstance(thresholds, str):
        file = root / thresholds
        cfg.thresholds = check_thresholds(_read_toml(file, "thresholds file"), str(file))
        cfg.thresholds_source = str(file)
    elif isinstance(thresholds, dict):
        cfg.thresholds = check_thresholds(thresholds, source)
        cfg.thresholds_source = source
    else:
        raise InputError(f"{source}: 'thresholds' must be a file name or a table, got {_got(thresholds)}")
    variants = table.get("variants", [])
    if isinstance(variants, str):
        variants = [variants]
    if not isinstance(variants, list) or not all(isinstance(v, str) and v for v in variants):
        raise InputError(f"{source}: 'variants' must be a file name or a list of file names, got {_got(variants)}")
    cfg.variant_files = [root / v for v in variants]
    _read_farm(table, source, cfg)
    for key in ("baselines", "cache"):
        if key not in table:
            continue
        value = table[key]
        if not isinstance(value, str) or not value:
            raise InputError(f"{source}: '{key}' must be a folder name (a string), got {_got(value)}")
        if key == "cache" and "://" in value:  # a store URL (fxval.store), checked when the cache opens it
            cfg.cache = value
            continue
        folder = root / value
        problem = folder_problem(folder)
        if problem is not None:
            raise InputError(f"{source}: '{key}' = {value!r}: {folder} {problem}")
        setattr(cfg, key, folder)
    return cfg


def _read_farm(table: dict, source: str, cfg: ProjectConfig) -> None:
    """``cluster`` (a scheduler address, a string), ``workers`` or ``jobs`` (positive integers): one."""
    cluster, workers, jobs = table.get("cluster"), table.get("workers"), table.get("jobs")
    if cluster is not None and (not isinstance(cluster, str) or not cluster):
        raise InputError(f"{source}: 'cluster' must be a Dask scheduler address (a string), got {_got(cluster)}")
    for key, count in (("workers", workers), ("jobs", jobs)):
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise InputError(f"{source}: '{key}' must be a positive integer, got {_got(count)}")
        if count is not None and process_count_problem(count):
            raise InputError(f"{source}: '{key}' = {_got(count)}: {process_count_problem(count)}")
    given = [k for k, v in (("cluster", cluster), ("workers", workers), ("jobs", jobs)) if v is not None]
    if len(given) > 1:
        raise InputError(f"{source}: {' and '.join(repr(k) for k in given)} both given; give one of them")
    cfg.cluster, cfg.workers, cfg.jobs = cluster, workers, jobs
    for key in ("farm_metrics", "farm_realtime"):
        value = table.get(key, False)
        if not isinstance(value, bool):
            raise InputError(f"{source}: '{key}' must be true or false, got {_got(value)}")
        setattr(cfg, key, value)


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
        if plain_number(value) is None and math.isfinite(bound):  # '1_0', fullwidth digits, spaces
            raise InputError(f"threshold '{text}': bound {value!r} is not a number (a plain decimal or scientific one, e.g. 2e-4 or 0.5)")
        if not math.isfinite(bound):
            raise InputError(f"threshold '{text}': bound must be a finite number, got {value.strip()!r}")
    except ValueError:
        raise InputError(
            f"threshold '{text}': expected EFFECT/VARIANT[/SCENE]:NAME=BOUND, e.g. shading/blinn_phong:max_relmse=2e-4"
        ) from None
    from fxval.effects import parse_threshold

    try:
        parse_threshold(name.strip())
    except InputError as err:
        raise InputError(f"threshold '{text}': {err}") from None
    scene = parts[2] if len(parts) == 3 else None
    return (parts[0], parts[1], scene), name.strip(), bound


def load_variant_file(path: Path) -> list:
    """Read a file of variant declarations (layout in the module docstring).

    Returns ``(effect_name, Variant, where)`` triples, ``where`` naming the file and entry for messages.
    """
    from fxval.effects import ORIGINS, Variant

    data = _read_toml(path, "variant file")
    unknown = sorted(set(data) - {"variants"})
    if unknown:
        raise InputError(f"{path}: unknown key '{unknown[0]}' (expected [[variants]] tables)")
    entries = data.get("variants", [])
    if not isinstance(entries, list):
        raise InputError(f"{path}: 'variants' must be an array of tables ([[variants]]), got {_got(entries)}")
    out = []
    for i, entry in enumerate(entries):
        where = f"{path}: variants[{i}]"
        if not isinstance(entry, dict):
            raise InputError(f"{where}: must be a table ([[variants]]), got {_got(entry)}")
        extra = sorted(set(entry) - VARIANT_KEYS)
        if extra:
            raise InputError(f"{where}: unknown key '{extra[0]}' (known: {', '.join(sorted(VARIANT_KEYS))})")
        for key in ("effect", "name", "glsl"):
            if not isinstance(entry.get(key), str) or not entry[key]:
                raise InputError(f"{where}: '{key}' is required and must be a string")
        if not isinstance(entry.get("summary", ""), str):
            raise InputError(f"{where}: 'summary' must be a string, got {_got(entry['summary'])}")
        origin = entry.get("origin", "")
        if not isinstance(origin, str) or origin not in ORIGINS:
            raise InputError(f"{where}: 'origin' must be one of {', '.join(repr(o) for o in ORIGINS)}, "
                             f"got {_got(origin)}")
        glsl = (path.parent / entry["glsl"]).resolve()
        problem = file_problem(glsl)
        if problem is not None:
            raise InputError(f"{where}: GLSL file '{entry['glsl']}' {problem} ({glsl})")
        read_text(glsl, "GLSL file")  # UTF-8, or one line naming the file now rather than at compile time
        specs = entry.get("params", {})
        if not isinstance(specs, dict):
            raise InputError(f"{where}: 'params' must be a table of parameters, got {_got(specs)}")
        params = [_param(pname, spec, where) for pname, spec in specs.items()]
        options = entry.get("options", {})  # typed options of the effect (checked by it, at plan time)
        if not isinstance(options, dict):
            raise InputError(f"{where}: 'options' must be a table of option values, got {_got(options)}")
        out.append((entry["effect"], Variant(entry["name"], glsl, tuple(params), entry.get("summary", ""), options,
                                             origin=origin), where))
    return out


def _param(pname: str, spec, where: str):
    """One ``[variants.params.NAME]`` table of a variant declaration, checked, as a Param."""
    from fxval.effects import Param

    pwhere = f"{where}: parameter '{pname}'"
    if not isinstance(spec, dict) or "default" not in spec:
        raise InputError(f"{pwhere} needs a table with a 'default', got {_got(spec)}")
    bad = sorted(set(spec) - PARAM_KEYS)
    if bad:
        raise InputError(f"{pwhere}: unknown key '{bad[0]}' (known: {', '.join(sorted(PARAM_KEYS))})")
    for key in ("default", "minimum", "maximum"):
        value = spec.get(key)
        if value is None and key != "default":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{pwhere}: '{key}' must be a number, got {_got(value)}")
        if not math.isfinite(value):
            raise InputError(f"{pwhere}: '{key}' must be a finite number, got {value!r}")
    if not isinstance(spec.get("doc", ""), str):
        raise InputError(f"{pwhere}: 'doc' must be a string, got {_got(spec['doc'])}")
    param = Param(pname, spec["default"], spec.get("doc", ""), spec.get("minimum"), spec.get("maximum"))
    try:
        param.check(param.default, where)
    except InputError as err:
        raise InputError(f"{pwhere}: its default: {err}") from None
    return param


def register_project_variants(cfg: ProjectConfig) -> list[tuple[str, str]]:
    """Register the variants the project declares (files named in its config); returns (effect, name).

    Then checks that the project's thresholds name known effects and variants (see the module docstring).
    """
    if not cfg.variant_files and not cfg.thresholds:
        return []  # keep pytest sessions of projects without fxval variants free of fxval's heavy imports
    from fxval.effects import effects, register_variant, registered_variant

    added = []
    for path in cfg.variant_files:
        for effect_name, variant, where in load_variant_file(path):
            known = effects()
            if effect_name not in known:  # named here, with the file that declares it
                raise InputError(f"{where}: unknown effect '{effect_name}' (known: {', '.join(sorted(known))})")
            if (effect_name, variant.name) in added:
                raise InputError(f"{where}: variant '{variant.name}' of effect '{effect_name}' is declared twice")
            # A project's variant of a built-in's (or an entry point's) name would silently replace it; one
            # registered before is this project's own, read again.
            if variant.name in known[effect_name].variants and registered_variant(effect_name, variant.name) is None:
                raise InputError(f"{where}: effect '{effect_name}' already has a variant '{variant.name}' (not "
                                 "the project's); give the project's variant another name")
            register_variant(effect_name, variant)
            added.append((effect_name, variant.name))
    check_threshold_names(cfg)
    return added


def stock_table(path: Path) -> dict:
    """An effect's ``thresholds.toml``, checked: ``{variant: {name: bound, scene: {mode: {"WxH": {name: bound}}}}}``.

    The flat keys of ``[VARIANT]`` are accuracy bounds (claims that hold on every scene, mode and
    resolution), those of ``["*"]`` accuracy bounds of every variant (of fxval's reference: subject "reference", never a
    pass of the variant by itself); ``[VARIANT.SCENE.MODE."WxH"]`` holds
    the regression bounds of an embedded scene in one
    mode at one resolution (what was measured and approved there).
    """
    from fxval.case import MODES, parse_resolution

    data = _read_toml(path, "thresholds file") if Path(path).exists() else {}
    for variant, table in data.items():
        if not isinstance(table, dict):
            raise InputError(f"{path}: '{variant}' must be a table of bounds")
        for key, value in table.items():
            if not isinstance(value, dict):
                _check_bound(key, value, f"{path}: [{variant}] {key}")
                continue
            for mode, by_res in value.items():
                where = f"{path}: [{variant}.{key}.{mode}]"
                if mode not in MODES or not isinstance(by_res, dict):
                    raise InputError(f"{where}: expected a mode ({', '.join(MODES)}) holding \"WxH\" tables")
                for res, bounds in by_res.items():
                    parse_resolution(res)
                    if not isinstance(bounds, dict):
                        raise InputError(f"{where}.\"{res}\": must be a table of bounds")
                    for name, bound in bounds.items():
                        _check_bound(name, bound, f"{where}.\"{res}\" {name}")
    return data


EVERY_VARIANT = "*"  # the table of a thresholds.toml that holds bounds of every variant


def stock_bounds(case, scene: str) -> list:
    """The effect's own bounds of ``case`` on the scene named ``scene`` (``realtime/EFFECT/thresholds.toml``,
    source "effect default"): its accuracy bounds, and, when the case's scene is that embedded scene,
    the regression bounds measured on it in the case's mode at its resolution (none elsewhere)."""
    from fxval.effects import effect
    from fxval.judge import bounds_from
    from fxval.scene import scene_names

    eff = effect(case.effect)
    path = Path(eff.thresholds_file)
    stock = stock_table(path)
    table = stock.get(case.variant, {})
    # ["*"]: bounds of every variant of the effect: a claim that holds whatever the variant does is one about
    # fxval's reference of the case, an accuracy verdict on fxval that never passes the variant by itself.
    own = {k: v for k, v in table.items() if not isinstance(v, dict)}
    every = {k: v for k, v in stock.get(EVERY_VARIANT, {}).items() if not isinstance(v, dict) and k not in own}
    out = (bounds_from(every, kind="accuracy", source="effect default", where=f"{path} [\"*\"]", subject="reference")
           + bounds_from(own, kind="accuracy", source="effect default", where=str(path)))
    w, h = case.resolution
    if str(case.scene) in scene_names() and str(case.scene) == scene:
        regression = table.get(scene, {}).get(case.mode, {}).get(f"{w}x{h}", {})
        out += bounds_from(regression, kind="regression", source="effect default",
                           where=f"{path} [{case.variant}.{scene}.{case.mode}.\"{w}x{h}\"]")
    return out


def _merge_keeping_accuracy(merged: dict, bound) -> None:
    """Add ``bound`` by name, unless it would loosen an accuracy bound of the same name: a regression bound
    of the effect or of an approved file never weakens a claim that holds on every scene (the user's own
    project, command line and marker bounds still replace it, as they replace anything)."""
    held = merged.get(bound.name)
    if held is not None and held.kind == "accuracy" and bound.kind != "accuracy":
        looser = bound.value > held.value if bound.op == "<=" else bound.value < held.value
        if looser:
            return
    merged[bound.name] = bound


def resolve_bounds(case, scene: str, *, project: ProjectConfig | None = None,
                   command_line: list[str] | tuple[str, ...] = (), marker: dict | None = None,
                   strict_scenes: bool | None = None, approved=None, geometry=None) -> list:
    """The bounds of one :class:`fxval.case.Case` on the scene named ``scene``, by name, later wins:
    effect default < approved file (``approved``) < project file < command line < marker.

    ``strict_scenes``: whether the project's scene-level tables of this variant, and the scenes that
    ``command_line`` options name, must name an embedded scene or ``scene`` (default: yes, unless
    ``marker`` is given, as the pytest plugin does; see the module docstring).
    """
    from fxval.judge import Bound, bounds_from

    merged: dict = {}
    for b in stock_bounds(case, scene) + (approved.bounds(case, geometry) if approved else []):
        _merge_keeping_accuracy(merged, b)
    strict = strict_scenes if strict_scenes is not None else marker is None
    if project is not None:
        if strict:
            check_threshold_scenes(project, case.effect, case.variant, scene)
        table = bounds_from(project_bounds(project, case.effect, case.variant, scene), source="project",
                            where=project.thresholds_source or project.source)
        merged.update({b.name: b for b in table})
    parsed = check_threshold_options(command_line, scene if strict else None)
    for scene_level in (False, True):  # a scene's own bound beats the variant-wide one
        for text, ((e, v, s), name, bound) in parsed:
            if e == case.effect and v == case.variant and (s == scene if scene_level else s is None):
                merged[name] = Bound(name, bound, source="command line", where=text)
    for name, bound in (marker or {}).items():
        _check_bound(name, bound, f"pytest marker fxval({name}=...)")
        merged[name] = Bound(name, float(bound), source="marker", where=f"@pytest.mark.fxval({name}={bound!r})")
    return list(merged.values())


def resolve_thresholds(
    effect_name: str,
    variant: str,
    scene: str,
    *,
    project: ProjectConfig | None = None,
    command_line: list[str] | tuple[str, ...] = (),
    marker: dict | None = None,
    strict_scenes: bool | None = None,
    mode: str = "end_to_end",
    resolution: tuple[int, int] = (640, 360),
) -> dict[str, float]:
    """:func:`resolve_bounds` as ``{name: bound}``, for ``scene`` (its name) in ``mode`` at ``resolution``."""
    from fxval.case import Case

    case = Case(effect_name, variant, scene, mode, tuple(resolution))
    bounds = resolve_bounds(case, scene, project=project, command_line=command_line, marker=marker,
                            strict_scenes=strict_scenes)
    return {b.name: b.value for b in bounds}
