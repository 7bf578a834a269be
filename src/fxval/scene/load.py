"""Finding and validating scenes: embedded ones by name, or TOML files by path."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from fxval.errors import InputError
from fxval.inputfiles import file_problem, parse_toml
from fxval.scene.limits import check_scene_entries
from fxval.scene.model import Scene


UNION_TAGS = frozenset({"sphere", "box", "cylinder", "plane", "torus", "tetrahedron", "arch", "file",
                        "blinn_phong", "metallic_roughness"})


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _first_error(source: str, err: ValidationError) -> InputError:
    """One line naming the file, the key and the reason (the first problem found)."""
    e = err.errors()[0]
    # Discriminated unions add the tag ('sphere', 'box', ...) to the location: drop it, it is not a key.
    loc = tuple(p for p in e["loc"] if p not in UNION_TAGS)
    key = _format_location(loc)
    msg = e["msg"]
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    elif e["type"] == "missing":
        msg = "required key is missing"
    elif msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if "input" in e and e["type"] not in ("missing", "extra_forbidden", "value_error") and not isinstance(
        e["input"], (dict, list)
    ):
        msg += f" (got {e['input']!r})"
    more = len(err.errors()) - 1
    suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    where = f"key '{key}'" if key else "scene"
    return InputError(f"{source}: {where}: {msg}{suffix}")


def validated(model, data: dict, source: str):
    """``model`` (a pydantic model) from ``data``, or the first problem as one line naming ``source``."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise _first_error(source, err) from None


def scene_from_dict(data: dict, *, source: str, base_dir: Path | None = None) -> Scene:
    """The validated scene of ``data``, within the scene size limits its entries alone can show
    (:func:`fxval.scene.limits.check_scene_entries`); an InputError naming ``source`` otherwise."""
    try:
        scene = Scene.model_validate({**data, "base_dir": base_dir})
    except ValidationError as err:
        raise _first_error(source, err) from None
    check_scene_entries(scene, source)
    return scene


def scene_names() -> list[str]:
    from fxval.scene.embedded import EMBEDDED

    return sorted(EMBEDDED)


def load_scene(name_or_path: str | Path) -> Scene:
    """An embedded scene by name (``atrium``, ``calibration``) or a TOML scene file by path."""
    from fxval.scene.embedded import EMBEDDED

    text = str(name_or_path)
    if text in EMBEDDED:
        return scene_from_dict(EMBEDDED[text](), source=f"embedded scene '{text}'")
    path = Path(text)
    if path.suffix != ".toml" and not path.exists():
        raise InputError(f"unknown scene '{text}': not an embedded scene ({', '.join(scene_names())}) nor a .toml file")
    problem = file_problem(path)
    if problem is not None:
        raise InputError(f"{path}: scene file {problem}")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise InputError(f"{path}: cannot read scene file ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    data = parse_toml(text, path)
    return scene_from_dict(data, source=str(path), base_dir=path.resolve().parent)
