"""Content-addressed cache of renders.

A key is the SHA-256 of everything that determines a render (scene content, effect parameters, resolution,
spp, seed, renderer versions and the source of the code that renders it). An entry is two files written
atomically (temporary file, then ``os.replace``): the arrays (``.npz``) and, last, a small JSON record that
holds the arrays' SHA-256 and the entry's own key. An entry is trusted only when the record is a JSON
object, names this key (a record copied or filed under another key is a miss) and the digest matches, so
a run killed halfway, or a damaged cache, never leaves something a later run would believe.

The folder is checked when the cache is made (a write probe): a read-only folder, or a file where the
folder (or one above it) should be, is one line naming the folder before anything renders.
"""

from __future__ import annotations

import hashlib
import io
import contextlib
import fcntl
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.files import atomic_write_bytes


def default_cache_dir() -> Path:
    env = os.environ.get("FXVAL_CACHE_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("fxval"))


def content_key(parts: dict) -> str:
    blob = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


_HELD: set[str] = set()  # the keys this process holds a claim on (RenderCache.claim)


class RenderCache:
    def __init__(self, root: Path | None = None, *, refresh: bool = False):
        self.root = Path(root) if root is not None else default_cache_dir()
        self.refresh = refresh  # render again even when an entry exists (and replace it)
        self.hits = 0
        self.misses = 0
        self._probe()

    def _probe(self) -> None:
        """Make the folder and write (and remove) a file in it, so that a cache that cannot be written is
        found now, with its name, rather than after the first render."""
        where = f"render cache folder {self.root}"
        for p in [self.root, *self.root.parents]:
            if p.exists() or p.is_symlink():
                if not p.is_dir():
                    what = "is" if p == self.root else f"cannot be made: {p} is"
                    kind = "a file" if p.is_file() else "something else"
                    raise InputError(f"{where}: {what} {kind}, not a folder (set --cache or FXVAL_CACHE_DIR)")
                break
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".fxval-probe-", dir=self.root)
            os.close(fd)
            os.unlink(probe)
        except OSError as err:
            reason = "is read-only" if err.errno in (13, 30) else f"cannot be written ({err.strerror or err})"
            raise InputError(f"{where}: {reason} (set --cache or FXVAL_CACHE_DIR to a writable folder)") from None

    def _paths(self, key: str) -> tuple[Path, Path]:
        folder = self.root / "renders" / key[:2]
        return folder / f"{key}.npz", folder / f"{key}.json"

    def load(self, key: str) -> tuple[dict[str, np.ndarray], dict] | None:
        if self.refresh:
            return None
        data_path, meta_path = self._paths(key)
        try:
            meta = json.loads(meta_path.read_bytes())
        except (OSError, ValueError):
            return None
        # A record that is not ours (null, a list, another entry's record copied here) is a miss.
        if not isinstance(meta, dict) or meta.get("key") != key or not isinstance(meta.get("info", {}), dict):
            return None
        try:
            blob = data_path.read_bytes()
        except OSError:
            return None
        if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
            return None
        try:
            with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception:  # the digest matched, but the arrays are not an npz fxval wrote: a miss
            return None
        self.hits += 1
        return arrays, meta.get("info", {})

    def store(self, key: str, arrays: dict[str, np.ndarray], info: dict) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        blob = buf.getvalue()
        data_path, meta_path = self._paths(key)
        atomic_write_bytes(data_path, blob)
        record = {"key": key, "sha256": hashlib.sha256(blob).hexdigest(), "info": info}
        atomic_write_bytes(meta_path, json.dumps(record, indent=1).encode())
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
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / f"{key}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            _HELD.add(key)
            yield
        finally:
            _HELD.discard(key)
            os.close(fd)  # closing the descriptor releases the lock
