"""Content-addressed cache of renders.

A key is the SHA-256 of everything that determines a render (scene content, effect parameters, resolution,
spp, seed, renderer versions and the source of the code that renders it). An entry is kept in a content store
(:mod:`fxval.store`: a local folder, or an fsspec URL such as ``s3://bucket/prefix``); in a folder, two
files written atomically (temporary file, then ``os.replace``): the arrays (``.npz``) and, last, a small
JSON record that holds the arrays' digest (:data:`fxval.store.DIGEST`) and the entry's own key. An entry is trusted only when the record is a JSON
object, names this key (a record copied or filed under another key is a miss) and the digest matches, so
a run killed halfway, or a damaged cache, never leaves something a later run would believe.

The store is checked when the cache is made (a write probe): a read-only folder, or a file where the
folder (or one above it) should be, is one line naming the folder before anything renders (a remote store
that cannot be reached too; one that denies writes is read only).
"""

from __future__ import annotations

import hashlib
import io
import contextlib
import fcntl
import json
import os
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.store import check_cache_folder


def default_cache_location() -> Path | str:
    """``FXVAL_CACHE_DIR`` (a folder or a store URL, see :mod:`fxval.store`), else the user cache folder."""
    env = os.environ.get("FXVAL_CACHE_DIR")
    return env if env and "://" in env else default_cache_dir()


def default_cache_dir() -> Path:
    """The local cache folder: ``FXVAL_CACHE_DIR`` when it is a folder, else the user cache folder (also
    the folder a remote store is read through, and where the Mitsuba probe's result is kept)."""
    env = os.environ.get("FXVAL_CACHE_DIR")
    if env and "://" not in env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("fxval"))


def local_cache_root(location: Path | str | None = None) -> Path:
    """The folder on this machine that holds the entries of the cache at ``location`` (``--cache``; None:
    :func:`default_cache_location`): the folder itself, or the one a store URL is read through. Nothing is
    created: what other options are checked against before anything is written."""
    from fxval.store import is_url

    location = location if location is not None else default_cache_location()
    return default_cache_dir() if is_url(location) else Path(location)


def is_number(value) -> bool:
    """A real number (not a bool), as a cache entry's info holds timings."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def content_key(parts: dict) -> str:
    blob = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


_HELD: set[str] = set()  # the keys this process holds a claim on (RenderCache.claim)


class RenderCache:
    """Renders by key, in the content store at ``root`` (:mod:`fxval.store`): a local folder (default:
    :func:`default_cache_location`) or an fsspec URL, read through the local folder
    :func:`default_cache_dir` (or ``read_through``); ``storage_options`` go to fsspec."""

    def __init__(self, root: Path | str | None = None, *, refresh: bool = False, read_through: Path | None = None,
                 storage_options: dict | None = None):
        from fxval.store import is_url, open_store

        location = root if root is not None else default_cache_location()
        self.location = str(location) if is_url(location) else Path(location)
        self.refresh = refresh  # render again even when an entry exists (and replace it)
        self.hits = 0
        self.misses = 0
        self.backend = open_store(self.location, local=Path(read_through or default_cache_dir()),
                                 storage_options=storage_options)
        # The folder that holds entries on this machine: the store itself, or the one it is read through.
        self.root = getattr(self.backend, "local", self.backend).root

    def load(self, key: str, *, valid=None) -> tuple[dict[str, np.ndarray], dict] | None:
        """The arrays and info of the entry of ``key``, or None (a miss). ``valid(arrays, info)``: whether
        they have the shape the caller reads (the record's info is not covered by the arrays' digest, so a
        damaged one is a miss, not a KeyError later)."""
        if self.refresh:
            return None
        entry = self.backend.read(key)
        if entry is None:
            return None
        try:
            with np.load(io.BytesIO(entry.data), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception:  # the digest matched, but the arrays are not an npz fxval wrote: a miss
            return None
        if valid is not None and not valid(arrays, entry.info):
            return None
        self.hits += 1
        return arrays, entry.info

    def store(self, key: str, arrays: dict[str, np.ndarray], info: dict) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        self.backend.write(key, buf.getvalue(), info, replace=self.refresh)
        self.misses += 1

    @contextlib.contextmanager
    def claim(self, key: str):
        """Hold ``key`` for rendering: another process (an xdist worker, a second run) claiming the same key
        waits here until this one's block ends, then finds the entry stored. A ``flock`` of a lock file in
        the local folder (``claims/``), as :mod:`fxval.outdir` locks a folder; the kernel releases it when
        the process dies, so a killed renderer never blocks the others. A key this process already holds
        is not waited for (flock would wait on itself)."""
        if key in _HELD:
            yield
            return
        folder = Path(self.root) / "claims" / key[:2]
        check_cache_folder(folder, Path(self.root))
        folder.mkdir(parents=True, exist_ok=True)
        fd = _open_lock(folder / f"{key}.lock")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            _HELD.add(key)
            yield
        finally:
            _HELD.discard(key)
            os.close(fd)  # closing the descriptor releases the lock


def _open_lock(path: Path) -> int:
    """A descriptor to ``flock`` for a claim: the lock file, made when missing. It is never followed where
    it is a link (a link could make it create a file elsewhere): the link is replaced by the lock file. A
    folder there (damage) is locked as it is, since flock locks any open file."""
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        try:
            return os.open(path, flags, 0o666)
        except IsADirectoryError:
            return os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        except OSError:
            if not path.is_symlink():
                raise
            path.unlink()  # the link's name is fxval's lock file; what it points to is left alone
            return os.open(path, flags, 0o666)
    except OSError as err:
        raise InputError(f"render cache folder {path.parent.parent.parent}: {path} cannot be used as a claim's "
                         f"lock file ({err.strerror}); not a cache of fxval (set --cache or FXVAL_CACHE_DIR to "
                         "another folder)") from None
