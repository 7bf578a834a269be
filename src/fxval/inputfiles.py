"""Reading the user's input files: one line that says why a path cannot be read, before it is opened.

Light on purpose (standard library only): the pytest plugin reads a project's configuration through it at
the start of every session.
"""

from __future__ import annotations

import os
import re
import stat
import tomllib
from pathlib import Path

from fxval.errors import InputError

# A number as the command line takes it: ASCII digits, an optional sign, point and exponent; no
# underscores (float('1_0') is 10), no other scripts' digits, no spaces, no inf or nan.
PLAIN_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def file_problem(path: Path) -> str | None:
    """Why ``path`` cannot be read as a file (None when it can): not found, a folder, or not a regular file.

    Checked before opening: reading a device such as ``/dev/zero`` would never end, and "not found" is the
    wrong thing to say about a folder.
    """
    try:
        mode = Path(path).stat().st_mode
    except FileNotFoundError:
        return "not found"
    except NotADirectoryError:
        return "not found (a part of the path is a file, not a folder)"
    except OSError as err:
        return f"cannot be read ({err.strerror})"
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(mode):
        return "is not a regular file (a device, pipe or socket)"
    return None


def path_inside(folder: Path, name: str, where: str, *, owner: str) -> Path:
    """The real path (symbolic links followed) of the file that ``name``, a path relative to ``folder`` (a
    real path), names there, or an :class:`InputError` starting with ``where``: an empty name, an absolute
    path, or one whose real path leaves ``folder``. ``owner`` names the file that gave the name ("glTF",
    "mesh file"): the one rule by which every file a scene's own files name is confined to their folder."""
    if not name or "\x00" in name:
        raise InputError(f"{where}: not a file name")
    if name.startswith(("/", "\\")) or os.path.isabs(name):
        raise InputError(f"{where}: an absolute path; a {owner} names files by paths relative to its own folder")
    real = Path(os.path.realpath(folder / name))
    if not real.is_relative_to(folder):
        raise InputError(f"{where}: leaves the {owner}'s folder ({folder}); fxval reads only files inside it")
    return real


def folder_problem(path: Path) -> str | None:
    """Why ``path`` cannot be used as a folder fxval may create (None when it can)."""
    for p in [Path(path), *Path(path).parents]:
        try:
            mode = p.stat().st_mode
        except FileNotFoundError:
            continue
        except OSError as err:
            return f"cannot be used ({p}: {err.strerror})"
        if not stat.S_ISDIR(mode):
            return "is a file, not a folder" if p == Path(path) else f"cannot be created: {p} is a file, not a folder"
        return None
    return None


def read_text(path: Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; an :class:`InputError` naming the file when it cannot be read as such."""
    problem = file_problem(path)
    if problem is not None:
        raise InputError(f"{path}: {what} {problem}")
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise InputError(f"{path}: cannot read {what} ({err.strerror})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise InputError(f"{path}: {what} is not UTF-8 text (line {line}, byte {err.start})") from None


def parse_toml(text: str, source) -> dict:
    """``text`` (the contents of the TOML file ``source``) parsed; malformed TOML, or tables and arrays
    nested deeper than the parser's recursion allows, is an :class:`InputError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: malformed TOML: {err}") from None
    except RecursionError:
        raise InputError(f"{source}: malformed TOML: arrays or tables nested too deep") from None


def plain_number(text: str) -> float | None:
    """``text`` as a float when it is a plain decimal or scientific number (:data:`PLAIN_NUMBER`), else None."""
    return float(text) if PLAIN_NUMBER.fullmatch(text) else None
