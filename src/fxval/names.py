"""User-controlled names (scenes, materials, lights, variants, parameters) as safe file names.

A scene's ``name`` comes from its TOML file and can be anything: ``../../evil``, ``a/b``, ``my studio``,
300 characters, ``naïve ☃``, even NUL (``"\\u0000"``). Every place where such a name becomes part of a path
goes through :func:`safe_filename`, so nothing is ever written outside the folder fxval was given, and the
paths need no quoting anywhere (HTML, URLs, shells).
"""

from __future__ import annotations

import hashlib
import re

__all__ = ["safe_filename", "MAX_LENGTH"]

MAX_LENGTH = 80  # characters of one path component made from a name (file systems allow 255 bytes)
HASH_LENGTH = 8

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_HASHED = re.compile(r"-[0-9a-f]{%d}$" % HASH_LENGTH)
# Names Windows reserves for devices, with any extension.
_RESERVED = re.compile(r"^(con|prn|aux|nul|com[0-9]|lpt[0-9])(\..*)?$", re.IGNORECASE)


def _digest(name: str) -> str:
    return hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:HASH_LENGTH]


def safe_filename(name, *, max_length: int = MAX_LENGTH) -> str:
    """``name`` as one path component of ``[A-Za-z0-9._-]``, never empty, ``.``, ``..`` or hidden.

    A name that is already safe (and short enough) is returned as it is: ``calibration``,
    ``shading-blinn_phong-calibration-end_to_end``. Any other name becomes its slug (each run of other
    characters replaced by ``_``, leading dots dropped, cut to ``max_length``) plus ``-`` and a short
    SHA-256 of the name itself, so two distinct names never give one file name: ``my studio`` ->
    ``my_studio-1a2b3c4d``, ``../../evil`` -> ``evil-...``. A safe name that itself ends like a hash
    (``-`` and 8 hex digits) is hashed too, so it cannot meet another name's hashed form.
    """
    text = str(name)
    if max_length < HASH_LENGTH + 2:
        raise ValueError(f"max_length {max_length} leaves no room for the hash")
    slug = _UNSAFE.sub("_", text).lstrip(".").rstrip(".")
    if (slug == text and 0 < len(text) <= max_length and not _HASHED.search(text)
            and not _RESERVED.match(text)):
        return text
    slug = slug[: max_length - HASH_LENGTH - 1].rstrip(".")
    return f"{slug or 'name'}-{_digest(text)}"
