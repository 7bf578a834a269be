"""Reading a ``results.json`` of any schema age (:mod:`fxval.results`) as untrusted input.

One reader for every command that reads an earlier run (``fxval diff``, ``fxval run --compare-to``): the
file may come from another machine, an old fxval or a hand edit. It is read only when it is a regular
file (a FIFO or a device such as ``/dev/zero`` is refused without blocking), of at most
:data:`RESULTS_SIZE_LIMIT` bytes holding at most :data:`RESULTS_CONTAINER_LIMIT` objects and arrays,
nested at most :data:`RESULTS_DEPTH_LIMIT` deep, and every field that
fxval uses is checked against a schema (pydantic) of what any schema_version wrote. Anything else is one
:class:`fxval.errors.InputError` that names the file and the JSON path of the bad value
(``cases[3].status``).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, StrictStr, ValidationError

from fxval.errors import InputError

__all__ = ["RESULTS_SIZE_LIMIT", "RESULTS_CONTAINER_LIMIT", "RESULTS_DEPTH_LIMIT", "read_regular_file", "results_file", "read_results",
           "check_results"]

# A results.json holds about 5 kB and 25 objects and arrays per case (one case of shading at 64x36: 4.6 kB,
# 23): the bounds take some 14,000 cases, and keep a hostile or wrong file from filling memory when parsed.
RESULTS_SIZE_LIMIT = 64 * 2**20
RESULTS_CONTAINER_LIMIT = 1_000_000  # objects and arrays ('{' and '[' counted before parsing)
# What fxval writes is nested about 6 deep; a deeper file is not one of fxval's.
RESULTS_DEPTH_LIMIT = 64

Number = StrictFloat | None  # null: a value that was not finite or not measured


class _Model(BaseModel):
    # Fields fxval does not read are kept as they are: an old or newer file may hold others.
    model_config = ConfigDict(extra="allow")


class BoundEntry(_Model):
    name: StrictStr
    value: Number = None


class CaseEntry(_Model):
    effect: StrictStr
    variant: StrictStr
    scene: StrictStr
    mode: StrictStr
    resolution: tuple[StrictInt, StrictInt]
    quality: StrictStr = "draft"
    overrides: StrictStr = ""
    metrics: dict[StrictStr, Number] | None = None
    noise_floor: dict[StrictStr, Number] | None = None
    figures: dict[StrictStr, Number] | None = None
    thresholds: dict[StrictStr, Number] | None = None
    bounds: list[BoundEntry] | None = None
    images: dict[StrictStr, StrictStr | None] | None = None
    # Schema 1 and 2 had no status: it follows ``passed`` then.
    status: Literal["pass", "fail", "unjudged", "error"] | None = None
    passed: StrictBool | None = None
    # Absent from a file written before skill was measured (fxval.skill): no skill then, not a zero.
    skill: dict[StrictStr, Number] | None = None
    skill_noise_share: dict[StrictStr, Number] | None = None
    skill_grade: Literal["better", "mixed", "no_difference", "worse", "identity", "not_measurable"] | None = None
    skill_identity: StrictStr | None = None
    skill_reason: StrictStr | None = None
    origin: StrictStr = ""


class SharedPassEntry(_Model):
    """One render of a realtime product that cases read, reported once (``shared_passes``)."""

    key: StrictStr
    product: StrictStr
    ms: dict[StrictStr, Number] | None = None
    cases: list[StrictStr] | None = None


class ResultsEntry(_Model):
    schema_version: StrictInt = Field(ge=1)
    cases: list[CaseEntry]
    # Absent from a file written before the products' passes were reported apart from the cases' own.
    shared_passes: list[SharedPassEntry] | None = None
    environment: dict[StrictStr, Any] | None = None
    command: StrictStr | None = None


def read_regular_file(path: Path, limit: int, what: str = "file") -> bytes:
    """The bytes of ``path``, which must be a regular file of at most ``limit`` bytes.

    Opened with ``O_NONBLOCK`` and checked on the open descriptor, so that a FIFO (which would wait for a
    writer) or a device (``/dev/zero``, which never ends) is refused at once, and a file swapped after a
    check cannot slip through; at most ``limit + 1`` bytes are read whatever the file claims its size is.

    Raises
    ------
    InputError
        Naming ``path`` and why it cannot be read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file or folder") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read {what} ({err.strerror})") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise InputError(f"{path}: {what} is a folder, not a file")
        if not stat.S_ISREG(info.st_mode):
            raise InputError(f"{path}: {what} is not a regular file (a device, pipe or socket)")
        if info.st_size > limit:
            raise InputError(f"{path}: {what} is {info.st_size} bytes, more than the {limit} fxval reads")
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(limit + 1 - size, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as err:
        raise InputError(f"{path}: cannot read {what} ({err.strerror})") from None
    finally:
        os.close(fd)
    if size > limit:
        raise InputError(f"{path}: {what} is more than the {limit} bytes fxval reads")
    return b"".join(chunks)


def results_file(path: Path) -> Path:
    """The results.json that ``path`` names: the file itself, or the one in a report folder."""
    path = Path(path)
    if path.is_dir():
        inside = path / "results.json"
        if not (inside.exists() or inside.is_symlink()):
            raise InputError(f"{path}: no results.json in this folder (give a report folder of fxval "
                             "or a results.json)")
        return inside
    return path


def _json_path(loc: tuple) -> str:
    """('cases', 0, 'status') -> 'cases[0].status'."""
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif str(part).isidentifier():
            text += f".{part}" if text else str(part)
        else:
            text += f"[{json.dumps(str(part))}]"
    return text or "(top level)"


def _shown(value) -> str:
    text = json.dumps(value, default=repr) if not isinstance(value, (dict, list)) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _too_deep(doc, limit: int) -> bool:
    stack = [(doc, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            if depth > limit:
                return True
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict) else value))
    return False


def check_results(doc, where: str) -> dict:
    """``doc`` (a results.json already parsed) checked against the schema, with each case's ``status``
    filled in where an old schema had none; ``where`` names it in an :class:`InputError`."""
    from fxval.results import SCHEMA_VERSION

    if _too_deep(doc, RESULTS_DEPTH_LIMIT):
        raise InputError(f"{where}: not a results.json of fxval (nested more than {RESULTS_DEPTH_LIMIT} deep)")
    if not isinstance(doc, dict) or "schema_version" not in doc or "cases" not in doc:
        raise InputError(f"{where}: not a results.json of fxval (no schema_version and cases)")
    version = doc["schema_version"]
    if isinstance(version, int) and not isinstance(version, bool) and version > SCHEMA_VERSION:
        raise InputError(f"{where}: results.json schema_version {version} is newer than this fxval reads "
                         f"({SCHEMA_VERSION}); upgrade fxval")
    try:
        checked = ResultsEntry.model_validate(doc)
    except ValidationError as err:
        first = err.errors(include_url=False)[0]
        what = "missing" if first["type"] == "missing" else f"{first['msg']} (got {_shown(first['input'])})"
        raise InputError(f"{where}: {_json_path(first['loc'])}: {what}") from None
    out = checked.model_dump()
    for case in out["cases"]:
        if case["status"] is None:
            case["status"] = "pass" if case["passed"] is True else "fail"
    return out


def read_results(path) -> dict:
    """The results.json of ``path`` (the file, or a report folder holding it), read within the limits of
    this module and checked (:func:`check_results`).

    Raises
    ------
    InputError
        One line naming the file and what is wrong (with the JSON path of a bad value).
    """
    path = results_file(Path(path))
    raw = read_regular_file(path, RESULTS_SIZE_LIMIT, "results.json")
    containers = raw.count(b"{") + raw.count(b"[")  # an over-count (brackets in strings too) errs safe
    if containers > RESULTS_CONTAINER_LIMIT:
        raise InputError(f"{path}: not a results.json of fxval ({containers} objects and arrays, at most "
                         f"{RESULTS_CONTAINER_LIMIT})")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except MemoryError:
        raise InputError(f"{path}: too large to read in this machine's memory ({len(raw)} bytes)") from None
    except RecursionError:
        raise InputError(f"{path}: not a results.json of fxval (nested too deep)") from None
    except (UnicodeDecodeError, ValueError) as err:
        raise InputError(f"{path}: not a results.json of fxval ({' '.join(str(err).split())})") from None
    return check_results(doc, str(path))
