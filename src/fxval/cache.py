"""Content-addressed cache of renders.

A key is the SHA-256 of everything that determines a render (scene content, effect parameters, resolution,
spp, seed, renderer versions and the source of the code that renders it). An entry is two files written
atomically (temporary file, then ``os.replace``): the arrays (``.npz``) and, last, a small JSON record that
holds the arrays' SHA-256. An entry is trusted only when the record exists and the digest matches, so a run
killed halfway never leaves something a later run would believe.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from fxval.files import atomic_write_bytes  # noqa: F401  (re-exported: the one atomic writer)


def default_cache_dir() -> Path:
    env = os.environ.get("FXVAL_CACHE_DIR")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("fxval"))


def content_key(parts: dict) -> str:
    blob = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


class RenderCache:
    def __init__(self, root: Path | None = None, *, refresh: bool = False):
        self.root = Path(root) if root is not None else default_cache_dir()
        self.refresh = refresh  # render again even when an entry exists (and replace it)
        self.hits = 0
        self.misses = 0

    def _paths(self, key: str) -> tuple[Path, Path]:
        folder = self.root / "renders" / key[:2]
        return folder / f"{key}.npz", folder / f"{key}.json"

    def load(self, key: str) -> tuple[dict[str, np.ndarray], dict] | None:
        if self.refresh:
            return None
        data_path, meta_path = self._paths(key)
        try:
            meta = json.loads(meta_path.read_text())
            blob = data_path.read_bytes()
        except (OSError, ValueError):
            return None
        if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
            return None
        with np.load(io.BytesIO(blob)) as npz:
            arrays = {k: npz[k] for k in npz.files}
        self.hits += 1
        return arrays, meta.get("info", {})

    def store(self, key: str, arrays: dict[str, np.ndarray], info: dict) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        blob = buf.getvalue()
        data_path, meta_path = self._paths(key)
        atomic_write_bytes(data_path, blob)
        record = {"sha256": hashlib.sha256(blob).hexdigest(), "info": info}
        atomic_write_bytes(meta_path, json.dumps(record, indent=1).encode())
        self.misses += 1
