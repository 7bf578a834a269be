"""Approved realtime baselines: regression checks for effects that have no ground truth yet.

A user approves the realtime output of one case (effect, variant, scene, resolution, parameters) as a
*baseline*; a later :func:`check` renders the case again and fails when the output drifts from the baseline
by more than a bound (relMSE). A baseline is two small files in a folder the user chooses::

    NAME.exr    the approved image: half floats (float32 where a value would not fit a half), ZIP-compressed
    NAME.json   what was approved and where: effect, variant, scene, resolution, params, the GL renderer,
                vendor and version, fxval's version and the approval time (UTC)

with ``NAME`` = :func:`baseline_name`. Both are written atomically (temporary file, then ``os.replace``),
the JSON last; a baseline whose JSON is missing is incomplete and is never compared. A baseline approved
on one GL renderer is never compared with another renderer's output: :func:`check` raises
:class:`~fxval.errors.InputError` and asks for a new approval on this renderer.

Realtime renders here are never cached: every call renders the current GLSL afresh.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.inputfiles import plain_number
from fxval.files import atomic_target, atomic_write_bytes
from fxval.imageio import read_exr_channels

DEFAULT_RESOLUTION = (320, 180)
DEFAULT_MAX_RELMSE = 1e-4
DEFAULT_FOLDER = "baselines"
_HALF_MAX = float(np.finfo(np.float16).max)
EXR_MARK = "fxval_baseline"  # a string attribute in the header of every baseline image fxval writes


# --------------------------------------------------------------------------
# Names and rendering
# --------------------------------------------------------------------------


def baseline_name(effect: str, variant: str, scene_name: str, resolution: tuple[int, int]) -> str:
    """``shading-blinn_phong-calibration-320x180``: the file stem of a baseline.

    A safe file name whatever the scene or variant is called (:func:`fxval.names.safe_filename`: a slug
    and a short hash where the name is not already one), so a baseline never lands outside its folder.
    """
    from fxval.names import safe_filename

    w, h = resolution
    return safe_filename(f"{effect}-{variant}-{scene_name}-{int(w)}x{int(h)}", max_length=120)


@dataclass
class _Render:
    image: np.ndarray
    timings_ms: dict
    scene_name: str
    params: dict


def _render(effect_name: str, variant_name: str, scene, resolution, params, quality: str) -> _Render:
    from fxval.case import make_case
    from fxval.effects import RealtimeRequest, effect
    from fxval.run import FRAMES
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    eff = effect(effect_name)
    if "end_to_end" not in eff.modes:
        raise InputError(f"effect '{effect_name}' has no 'end_to_end' mode (modes: {', '.join(eff.modes)}); "
                         "baselines need a realtime render that uses no reference images")
    case = make_case(effect_name, variant_name, scene, mode="end_to_end",
                     resolution=(int(resolution[0]), int(resolution[1])), quality=quality, params=params)
    variant = eff.variant(variant_name)
    resolved = variant.resolve_params(dict(case.params), where=f"{effect_name}/{variant_name}")
    geometry = build_geometry(load_scene(case.scene))
    out = eff.render(RealtimeRequest(geometry, case.resolution, variant, resolved, "end_to_end",
                                     FRAMES[case.quality], reference=None))
    image = np.ascontiguousarray(out.image, dtype=np.float32)
    return _Render(image, dict(out.timings_ms), geometry.scene.name, resolved)


def render_realtime(effect_name: str, variant_name: str, scene, resolution: tuple[int, int], *,
                    params: dict | None = None, quality: str = "draft") -> tuple[np.ndarray, dict]:
    """The effect's realtime output now (end-to-end, no reference images, no cache).

    Returns the linear HDR ``float32`` ``(H, W, 3)`` image and the GPU timings (ms per pass and 'total').
    ``scene`` is an embedded scene name or a scene ``.toml`` path.
    """
    r = _render(effect_name, variant_name, scene, resolution, params, quality)
    return r.image, r.timings_ms


# --------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------


def _stored_precision(image: np.ndarray) -> type:
    """float16 when every value fits a half float, else float32 (HDR values beyond 65504)."""
    return np.float16 if float(np.max(np.abs(image), initial=0.0)) <= _HALF_MAX else np.float32


def write_baseline_image(path: Path, image) -> str:
    """Write ``image`` (HxWx3) to a ZIP-compressed OpenEXR file, atomically; returns 'half' or 'float'.

    Half floats keep a baseline small; an image with a value beyond half range is stored as float32.
    """
    import OpenEXR

    path = Path(path)
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or 0 in arr.shape:
        raise ValueError(f"a baseline image must be a non-empty HxWx3 array, got shape {arr.shape}")
    arr = arr.astype(np.float32)
    if not np.isfinite(arr).all():
        raise InputError(f"{path}: the image has non-finite pixels (NaN or Inf); it cannot be a baseline")
    dtype = _stored_precision(arr)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              EXR_MARK: path.stem}  # lets a later approval tell its own image from a user's file
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(path) as tmp, OpenEXR.File(header, {"RGB": np.ascontiguousarray(arr, dtype=dtype)}) as exr:
        exr.write(str(tmp))
    return "half" if dtype is np.float16 else "float"


def read_baseline_image(path: Path) -> tuple[np.ndarray, type]:
    """A baseline's image as ``float32`` HxWx3, and the precision it was stored in (float16 or float32)."""
    path = Path(path)
    channels = read_exr_channels(path, f"{path} (the baseline image)")
    if not all(k in channels for k in "RGB"):
        raise InputError(f"{path}: the baseline image has no R, G, B channels (found: "
                         f"{', '.join(sorted(channels)) or 'none'})")
    planes = [channels[k] for k in "RGB"]
    if any(p.dtype == object or p.ndim != 2 for p in planes):
        raise InputError(f"{path}: the baseline image holds deep data, not a flat image")
    precision = np.float16 if all(p.dtype == np.float16 for p in planes) else np.float32
    return np.ascontiguousarray(np.stack(planes, axis=-1), dtype=np.float32), precision


def _paths(folder: Path, name: str) -> tuple[Path, Path]:
    folder = Path(folder)
    return folder / f"{name}.exr", folder / f"{name}.json"


# --------------------------------------------------------------------------
# Approve
# --------------------------------------------------------------------------


def _written_by_fxval(exr_path: Path) -> bool:
    import OpenEXR

    try:
        with OpenEXR.File(str(exr_path), header_only=True) as exr:
            return EXR_MARK in exr.header()
    except Exception:  # not an EXR at all, or unreadable: not one of ours
        return False


def check_approvable(folder: Path, exr_path: Path, json_path: Path) -> None:
    """Raise InputError unless fxval may write this baseline: it replaces only a baseline it wrote itself."""
    from fxval.outdir import check_writable_folder

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"--baselines {folder}: is a file, not a folder")
    check_writable_folder(folder, option="--baselines")
    for path in (exr_path, json_path):
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise InputError(f"--baselines {folder}: {path.name} exists and is not a baseline file fxval wrote")
    if json_path.exists():
        try:
            record = json.loads(json_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            record = None
        if not (isinstance(record, dict) and {"effect", "variant", "gl_renderer", "fxval_version"} <= set(record)):
            raise InputError(f"--baselines {folder}: {json_path.name} is not a baseline record of fxval; "
                             "move it away or give another folder")
    elif exr_path.exists() and not _written_by_fxval(exr_path):
        raise InputError(f"--baselines {folder}: {exr_path.name} exists without the record fxval writes beside "
                         f"its baselines ({json_path.name}); move it away or give another folder")


def approve(folder: Path, effect_name: str, variant_name: str, scene, resolution: tuple[int, int], *,
            params: dict | None = None) -> Path:
    """Render the case now and store it as the baseline ``folder/NAME.exr`` + ``folder/NAME.json``.

    An existing baseline of the same name is replaced. Returns the path of the EXR file.
    """
    from fxval import __version__
    from fxval.gl import renderer_info

    from fxval.scene import load_scene

    name = baseline_name(effect_name, variant_name, load_scene(scene).name, resolution)
    exr_path, json_path = _paths(folder, name)
    check_approvable(folder, exr_path, json_path)  # before rendering: nothing of the user's is replaced
    r = _render(effect_name, variant_name, scene, resolution, params, "draft")
    check_approvable(folder, exr_path, json_path)  # again: the folder may have changed while it rendered
    gl = renderer_info()
    exr_path.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "effect": effect_name,
        "variant": variant_name,
        "scene": str(scene),
        "resolution": [int(resolution[0]), int(resolution[1])],
        "params": r.params,
        **{k: gl[k] for k in ("gl_renderer", "gl_vendor", "gl_version")},
        "fxval_version": __version__,
        "approved_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    # The old record goes first: an interruption between the two writes leaves an incomplete baseline
    # (never compared), not a new image under the old record.
    json_path.unlink(missing_ok=True)
    record["pixel_type"] = write_baseline_image(exr_path, r.image)
    from fxval.results import strict_json_dumps

    atomic_write_bytes(json_path, (strict_json_dumps(record, indent=2) + "\n").encode())  # never a NaN token
    return exr_path


# --------------------------------------------------------------------------
# Check
# --------------------------------------------------------------------------


@dataclass
class BaselineCheck:
    name: str
    passed: bool
    metrics: dict[str, float]  # compute_metrics(baseline, current), all pixels
    bound_relmse: float
    baseline_renderer: str
    current_renderer: str
    error_map: Path | None  # FLIP error map PNG, when check() was given an out_dir
    message: str
    baseline: Path | None = None  # the baseline's EXR file
    timings_ms: dict = field(default_factory=dict)  # GPU timings of the current render


def _load_record(json_path: Path, exr_path: Path, name: str) -> dict:
    if not json_path.exists():
        raise InputError(f"baseline {name} is incomplete: {exr_path} has no {json_path.name} beside it "
                         "(approve it again with `fxval approve ...`)")
    try:
        record = json.loads(json_path.read_text())
    except (OSError, ValueError) as err:
        raise InputError(f"{json_path}: cannot read the baseline record ({' '.join(str(err).split())})") from None
    if not isinstance(record, dict):
        raise InputError(f"{json_path}: the baseline record is not a JSON object")
    for key in ("gl_renderer", "resolution", "params"):
        if key not in record:
            raise InputError(f"{json_path}: the baseline record has no '{key}'")
    return record


def _approve_hint(effect_name, variant_name, scene, resolution, params, folder) -> str:
    parts = ["fxval", "approve", effect_name, variant_name, "--scene", str(scene),
             "--res", f"{int(resolution[0])}x{int(resolution[1])}", "--baselines", str(folder)]
    for k, v in sorted((params or {}).items()):
        parts += ["--param", f"{k}={v}"]
    return " ".join(parts)


def check(folder: Path, effect_name: str, variant_name: str, scene, resolution: tuple[int, int], *,
          params: dict | None = None, max_relmse: float = DEFAULT_MAX_RELMSE,
          out_dir: Path | None = None) -> BaselineCheck:
    """Render the case now and compare it with its approved baseline in ``folder``.

    Raises :class:`InputError` (never compares) when there is no baseline, when it was approved on another
    GL renderer, at another size, or with other parameters. Otherwise ``passed`` is ``relmse <= max_relmse``
    (relMSE over all pixels; SSIM and FLIP are reported too). The current render is rounded to the
    baseline's stored precision first, so an unchanged render compares as exactly equal. With ``out_dir``,
    the FLIP error map is written there as ``NAME-error.png``.
    """
    from fxval import compare
    from fxval.effects import effect
    from fxval.scene import load_scene

    if not (isinstance(max_relmse, (int, float)) and math.isfinite(max_relmse) and max_relmse >= 0):
        raise InputError(f"max_relmse must be a finite number >= 0, got {max_relmse!r}")
    resolution = (int(resolution[0]), int(resolution[1]))
    variant = effect(effect_name).variant(variant_name)
    resolved = variant.resolve_params(params, where=f"{effect_name}/{variant_name}")
    scene_name = load_scene(scene).name
    name = baseline_name(effect_name, variant_name, scene_name, resolution)
    exr_path, json_path = _paths(folder, name)
    if not exr_path.exists():
        raise InputError(f"no baseline {exr_path}: approve one with "
                         f"`{_approve_hint(effect_name, variant_name, scene, resolution, params, folder)}`")
    record = _load_record(json_path, exr_path, name)

    current_renderer, baseline_renderer = _check_record(record, name, json_path, resolution, resolved)

    baseline, precision = read_baseline_image(exr_path)
    if baseline.shape[:2] != (resolution[1], resolution[0]):
        raise InputError(f"{exr_path}: the baseline image is {baseline.shape[1]}x{baseline.shape[0]}, "
                         f"expected {resolution[0]}x{resolution[1]}")

    r = _render(effect_name, variant_name, scene, resolution, resolved, "draft")
    if r.image.shape != baseline.shape:
        raise InputError(f"{exr_path}: the baseline image is {baseline.shape[1]}x{baseline.shape[0]}, the "
                         f"realtime output {r.image.shape[1]}x{r.image.shape[0]}")
    current = r.image
    if precision is np.float16 and _stored_precision(current) is np.float16:
        current = current.astype(np.float16).astype(np.float32)
    metrics, flip_map = compare.compute_metrics(baseline, current)
    m = metrics.as_dict()

    error_map = _write_error_map(out_dir, name, flip_map)

    passed = m["relmse"] <= max_relmse
    others = f"ssim {m['ssim']:.4f}, flip {m['flip']:.4f}"
    if passed:
        message = f"relmse {m['relmse']:.3g} <= bound {max_relmse:.3g} ({others})"
    else:
        message = (f"drifted from its baseline: relmse {m['relmse']:.3g} > bound {max_relmse:.3g} ({others}); "
                   f"baseline: {exr_path}; error map: {error_map if error_map else 'not written (no out_dir)'}")
    return BaselineCheck(
        name=name, passed=passed, metrics=m, bound_relmse=float(max_relmse),
        baseline_renderer=baseline_renderer, current_renderer=current_renderer, error_map=error_map,
        message=message, baseline=exr_path, timings_ms=r.timings_ms,
    )


def _write_error_map(out_dir: Path | None, name: str, flip_map) -> Path | None:
    from fxval import compare

    if out_dir is None:
        return None
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    error_map = out_dir / f"{name}-error.png"
    compare.error_map_png(error_map, flip_map, vmax=1.0, label="FLIP")
    return error_map


def _check_record(record: dict, name: str, json_path: Path, resolution, resolved: dict) -> tuple[str, str]:
    """The record matches this renderer, size and parameters; returns (current, baseline) renderers."""
    from fxval.gl import renderer_info

    current_renderer = renderer_info()["gl_renderer"]
    baseline_renderer = str(record["gl_renderer"])
    if baseline_renderer != current_renderer:
        raise InputError(f"baseline {name} was approved on '{baseline_renderer}', this is '{current_renderer}': "
                         "approve it again on this renderer")
    recorded_res = tuple(record["resolution"]) if isinstance(record["resolution"], list) else None
    if recorded_res != resolution:
        raise InputError(f"{json_path}: baseline {name} was approved at {_res_text(record['resolution'])}, "
                         f"not {resolution[0]}x{resolution[1]}")
    if record["params"] != resolved:
        raise InputError(f"{json_path}: baseline {name} was approved with parameters {_params_text(record['params'])}, "
                         f"this check uses {_params_text(resolved)}: approve it again with these parameters")
    return current_renderer, baseline_renderer


def _res_text(res) -> str:
    try:
        return f"{int(res[0])}x{int(res[1])}"
    except (TypeError, ValueError, IndexError):
        return repr(res)


def _params_text(params) -> str:
    if not params:
        return "{} (none)"
    if not isinstance(params, dict):
        return repr(params)
    return "{" + ", ".join(f"{k}={v}" for k, v in sorted(params.items())) + "}"


def format_check(c: BaselineCheck) -> str:
    """One line for a terminal or a log: PASS/FAIL, the baseline's name, and the message."""
    return f"{'PASS' if c.passed else 'FAIL'} {c.name}: {c.message}"


# --------------------------------------------------------------------------
# A whole folder
# --------------------------------------------------------------------------


def list_baselines(folder: Path) -> list[dict]:
    """The records (``NAME.json``) in ``folder``, sorted by name, each with its 'name' added."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"baseline folder {folder} does not exist")
    records = []
    for json_path in sorted(folder.glob("*.json")):
        exr_path = json_path.with_suffix(".exr")
        if not exr_path.exists():
            raise InputError(f"{json_path}: baseline record without its image {exr_path.name}")
        record = _load_record(json_path, exr_path, json_path.stem)
        for key in ("effect", "variant", "scene"):
            if key not in record:
                raise InputError(f"{json_path}: the baseline record has no '{key}'")
        records.append({**record, "name": json_path.stem})
    return records


def check_folder(folder: Path, *, max_relmse: float = DEFAULT_MAX_RELMSE,
                 out_dir: Path | None = None) -> list[BaselineCheck]:
    """:func:`check` every baseline in ``folder``, with the case its record names."""
    return [
        check(folder, r["effect"], r["variant"], r["scene"], tuple(r["resolution"]), params=r["params"],
              max_relmse=max_relmse, out_dir=out_dir)
        for r in list_baselines(folder)
    ]


# --------------------------------------------------------------------------
# Command line: fxval approve
# --------------------------------------------------------------------------


def parse_param(text: str) -> tuple[str, int | float]:
    """'exponent=32' -> ('exponent', 32); values are numbers (int when written as one)."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise InputError(f"--param '{text}': expected NAME=VALUE, e.g. exponent=32")
    if plain_number(value) is None and value.lower().lstrip("+-") not in ("inf", "infinity", "nan"):
        raise InputError(f"--param '{text}': value '{value}' is not a number (a plain decimal or scientific one, e.g. 32 or 0.5)")
    try:
        number: int | float = int(value)
    except ValueError:
        try:
            number = float(value)
        except ValueError:
            raise InputError(f"--param '{text}': value '{value}' is not a number") from None
        if not math.isfinite(number):
            raise InputError(f"--param '{text}': value '{value}' is not a finite number")
    return name, number


def parse_params(items: list[str] | None) -> dict:
    params: dict = {}
    for item in items or []:
        name, value = parse_param(item)
        if name in params:
            raise InputError(f"--param '{item}': parameter '{name}' given twice")
        params[name] = value
    return params


def add_approve_parser(subparsers):
    """Add ``fxval approve EFFECT VARIANT [--scene] [--res] [--baselines] [--param NAME=VALUE ...]``."""
    p = subparsers.add_parser("approve", help="approve the current realtime output of a case as its baseline, "
                              "or (--metrics) the metrics of cases as their regression bounds")
    p.add_argument("effect", metavar="EFFECT", nargs="?", help="effect name (see `fxval effects`)")
    p.add_argument("variant", metavar="VARIANT", nargs="?", help="variant of the effect")
    p.add_argument("--metrics", action="store_true",
                   help="approve the metrics and figures of each case (every effect, variant and mode unless "
                   "named) into BASELINES/approved-metrics.json (see fxval.approved)")
    p.add_argument("--mode", choices=["isolated", "end_to_end"], help="with --metrics: only this mode")
    p.add_argument("--quality", default="draft", choices=["draft", "final"], help="with --metrics: reference quality")
    p.add_argument("--cache", help="with --metrics: render cache folder")
    p.add_argument("--quiet", action="store_true", help="with --metrics: no progress bars")
    p.add_argument("--scene", help="embedded scene name or a scene .toml (default: the effect's own)")
    p.add_argument("--res", default="x".join(map(str, DEFAULT_RESOLUTION)),
                   help="resolution WxH (default %(default)s)")
    p.add_argument("--baselines", default=None, help=f"baseline folder (default: [tool.fxval] baselines for "
                   f"--metrics, else {DEFAULT_FOLDER})")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a variant parameter (repeatable)")
    return p


def run_approve(args) -> int:
    from fxval.cache import local_cache_root
    from fxval.effects import effect
    from fxval.outdir import check_baselines_folder
    from fxval.run import parse_resolution

    resolution = parse_resolution(args.res)
    params = parse_params(args.param)
    scene = args.scene or effect(args.effect).default_scene
    folder = Path(args.baselines or DEFAULT_FOLDER)
    check_baselines_folder(folder, option="--baselines", cache_root=local_cache_root(args.cache))
    path = approve(folder, args.effect, args.variant, scene, resolution, params=params)
    print(path)
    return 0
