"""Values derived from renders (metrics, noise floors, figures, plots, viewer data), cached by content.

A derived value depends on its input images and on the code that computes it, nothing else; so it is
cached under the digest of exactly those, like a render (:mod:`fxval.cache`), in the same store. An entry's
record holds its kind, the digest of every input by name and the digest of the code, and is trusted only
when all three are what the caller has now (besides the store's own checks of the key and of the entry's
digest): a record filed under another key, or one whose inputs differ, is a miss and is computed again.

The code's digest is the provenance closure (:mod:`fxval.provenance`) of the modules that compute it,
plus the versions of the libraries that do the arithmetic (:data:`LIBRARIES`): upgrading scikit-image or
flip-evaluator recomputes every metric.

Two forms:

* :func:`cached`: a value (JSON numbers, strings, lists and dicts; floats come back bit for bit) and
  optional arrays;
* :func:`cached_files`: files a function writes into a folder (a plot, a viewer script), with the value it
  returns; a hit writes the same bytes into the folder again.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import xxhash

from fxval.cache import RenderCache, content_key
from fxval.files import atomic_write_bytes
from fxval.memo import frozen, remembered  # noqa: F401 - part of this module's interface

__all__ = ["Derived", "cached", "cached_files", "cached_later", "code_digest", "frozen", "input_digest", "remembered"]

# The libraries whose arithmetic derived values use: their versions are part of every code digest.
LIBRARIES = ("numpy", "scipy", "scikit-image", "flip-evaluator", "matplotlib", "pillow", "moderngl",
             "mitsuba", "drjit")
_FILE_PREFIX = "file:"  # arrays of an entry that hold a file's bytes, by the file's name


@dataclass
class Derived:
    """What a derived computation returns, and what a cache hit gives back.

    Attributes
    ----------
    value : object
        JSON-able: numbers (NaN and infinities too), strings, booleans, None, lists and dicts of them.
    arrays : dict of numpy.ndarray
        Arrays by name (an error map, say).
    cached : bool
        True when read from the cache.
    computed_at : float
        When it was computed (seconds since the epoch), also when read back from the cache: a timing
        inside ``value`` was measured then, not now.
    """

    value: object = None
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    cached: bool = False
    computed_at: float = 0.0


def _digest_array(array: np.ndarray) -> str:
    # XXH3-128, not SHA-256: a warm run digests every image it compares, and SHA-256 of them took seconds
    # (about 0.6 GB/s here, XXH3 about 15 GB/s). The digests guard against stale entries, not adversaries.
    def digest(value: np.ndarray) -> str:
        arr = np.ascontiguousarray(value)
        h = xxhash.xxh3_128(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.view(np.uint8).reshape(-1) if arr.size else b"")
        return h.hexdigest()

    return remembered(array, "xxh3_128", digest)


def input_digest(value) -> str:
    """The digest of one input: an array by dtype, shape and bytes (XXH3-128); a mapping by its keys and their values'
    digests (an effect's dict of images, say); anything else by its JSON (``str`` of what JSON lacks)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return hashlib.sha256(json.dumps(value, default=str).encode()).hexdigest()
    if isinstance(value, np.ndarray):
        return _digest_array(value)
    if isinstance(value, Mapping):
        return content_key({str(k): input_digest(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return content_key({"sequence": [input_digest(v) for v in value]})
    return content_key({"value": value})


@lru_cache(maxsize=1)
def _library_versions() -> dict[str, str]:
    from importlib import metadata

    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def code_digest(*modules: str, extra: tuple[Path, ...] = (), exclude: tuple[Path, ...] = (),
                parts: Mapping | None = None) -> str:
    """The digest of the code that computes a derived value.

    Parameters
    ----------
    *modules : str
        fxval modules (dotted names) whose provenance closure computes it
        (:func:`fxval.provenance.source_digest`, read now: an edit made since is seen).
    extra, exclude : tuple of Path
        Files added to, or left out of, the closure of each module (a user variant's GLSL; the other
        variants' GLSL), as in :func:`fxval.provenance.source_files`.
    parts : mapping, optional
        Further digests that belong to it (another closure already computed, the GL renderer).
    """
    from fxval.provenance import source_digest

    return content_key({
        "modules": {m: source_digest(m, extra=extra, exclude=exclude) for m in modules},
        "libraries": _library_versions(), "parts": dict(parts or {}),
    })


def _key_and_record(kind: str, inputs: Mapping, code: str) -> tuple[str, dict]:
    digests = {str(name): input_digest(value) for name, value in inputs.items()}
    identity = {"kind": kind, "inputs": digests, "code": code}
    return content_key({"derived": identity}), identity


def _hit(cache: RenderCache, key: str, identity: dict) -> Derived | None:
    hit = cache.load(key)
    if hit is None:
        return None
    arrays, info = hit
    record = info.get("derived")
    if not isinstance(record, dict) or {k: record.get(k) for k in identity} != identity or "value" not in record:
        return None  # not what these inputs and this code make: compute it again
    when = record.get("computed_at", 0.0)
    if isinstance(when, bool) or not isinstance(when, (int, float)):
        return None  # a record of the wrong shape is damage: compute it again
    return Derived(value=_thawed(record["value"]), arrays={k: frozen(v) for k, v in arrays.items()}, cached=True,
                   computed_at=float(record.get("computed_at", 0.0)))


def cached(cache: RenderCache, kind: str, *, inputs: Mapping, code: str,
           compute: Callable[[], Derived]) -> Derived:
    """The derived value of ``kind`` from ``inputs`` by ``code``: from ``cache``, or computed and stored.

    Parameters
    ----------
    cache : RenderCache
        Where entries live (the render cache; ``refresh`` computes everything again).
    kind : str
        What the value is ("metrics", "figures", ...): part of the key and of the record.
    inputs : mapping
        Everything the value is computed from, by name (arrays, dicts of arrays, numbers, strings): each
        is digested (:func:`input_digest`) and the digests go into the key and the record.
    code : str
        :func:`code_digest` of the code that computes it.
    compute : callable
        Computes the value when it is not cached; returns a :class:`Derived` (``value`` and ``arrays``).

    Returns
    -------
    Derived
        With ``cached`` True when it came from the cache.
    """
    return cached_later(cache, kind, inputs=inputs, code=code, start=lambda: compute)()


def cached_later(cache: RenderCache, kind: str, *, inputs: Mapping, code: str,
                 start: Callable[[], Callable[[], Derived]], pending: dict | None = None) -> Callable[[], Derived]:
    """:func:`cached` in two steps, for a value computed elsewhere (a worker process of ``fxval run --jobs``)
    while the caller goes on: looks it up now and, on a miss, calls ``start()``, which begins the
    computation and returns what waits for its :class:`Derived`; the function returned gives the value
    (waiting, and storing it, once).

    ``pending`` (a dict the caller keeps, by key) makes two requests for one value share one computation.
    """
    key, identity = _key_and_record(kind, inputs, code)
    if pending is not None and key in pending:
        return pending[key]
    found = _hit(cache, key, identity)
    if found is not None:
        return lambda: found
    wait = start()
    made: list[Derived] = []

    def finish() -> Derived:
        nonlocal wait
        if not made:
            value, wait = wait(), None  # let go of what computed it (a farm's future: its worker frees the value)
            value.computed_at = time.time()
            record = {**identity, "value": _frozen(value.value), "computed_at": value.computed_at}
            cache.store(key, dict(value.arrays), {"derived": record})
            value.cached = False
            made.append(value)
            if pending is not None:
                pending.pop(key, None)  # stored: a later request reads the cache
        return made[0]

    if pending is not None:
        pending[key] = finish
    return finish


def cached_files(cache: RenderCache, kind: str, *, inputs: Mapping, code: str, folder: Path,
                 write: Callable[[Path], object]) -> Derived:
    """The files ``write(scratch)`` makes in an empty scratch folder, and the value it returns, cached as
    :func:`cached` does; either way the files end up in ``folder`` (atomically, each replaced if there).

    Only files directly in the scratch folder are kept (a writer that makes sub-folders is not one of
    these); the returned :class:`Derived` has the value, and the files' bytes in ``arrays`` by
    ``"file:NAME"``.
    """
    def compute() -> Derived:
        with tempfile.TemporaryDirectory(prefix="fxval-derived-") as scratch:
            value = write(Path(scratch))
            files = {p.name: p.read_bytes() for p in sorted(Path(scratch).iterdir()) if p.is_file()}
        return Derived(value=value, arrays={_FILE_PREFIX + name: np.frombuffer(data, dtype=np.uint8)
                                            for name, data in files.items()})

    made = cached(cache, kind, inputs=inputs, code=code, compute=compute)
    for name, data in made.arrays.items():
        if name.startswith(_FILE_PREFIX):
            atomic_write_bytes(Path(folder) / Path(name[len(_FILE_PREFIX):]).name, data.tobytes())
    return made


# JSON has no NaN or infinities in its standard: numbers that are not finite are stored as tagged strings.
_NON_FINITE = "__fxval_float__:"


def _frozen(value):
    if isinstance(value, float) and not math.isfinite(value):
        return _NON_FINITE + repr(value)
    if isinstance(value, Mapping):
        return {str(k): _frozen(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_frozen(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return _frozen(value.item())
    return value


def _thawed(value):
    if isinstance(value, str) and value.startswith(_NON_FINITE):
        return float(value[len(_NON_FINITE):])
    if isinstance(value, dict):
        return {k: _thawed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_thawed(v) for v in value]
    return value
