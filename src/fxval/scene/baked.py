"""Baked scenes on disk: a second run of a scene loads its geometry from the render cache instead of baking
it again (a 300k-triangle glTF takes seconds to bake, and well under one to load).

An entry is keyed by content and code: the scene's own description (its JSON and the folder its file names
are resolved against), the digest of the code that bakes it (:func:`fxval.provenance.source_digest` of
:mod:`fxval.scene.geometry`'s closure) and the versions of the libraries it reads files and makes shapes
with. The files the bake reads (mesh files, their buffers, MTL files, textures) are noted as they are read
(:func:`fxval.scene.files.note_read`) and their SHA-256 stored with the entry; a load re-reads and checks
every one, so an entry whose files changed since is a miss and the scene is baked again. A run stores a
new bake only once its whole input is checked (:func:`keep_baked`, from ``Runner.check``): bad input writes
nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
from importlib import metadata
from pathlib import Path

import numpy as np

from fxval.cache import RenderCache, content_key
from fxval.provenance import source_digest
from fxval.scene.model import MATERIAL_ADAPTER, Scene

LIBRARIES = ("numpy", "trimesh", "pydantic", "imageio")  # what reads the files and makes the shapes
MESH_ARRAYS = ("positions", "normals", "uvs", "indices")
# What an entry holds: 2, textures whose factors are 1 as their images' 8-bit samples, each image once.
BAKE_FORMAT = 2


def bake_key(scene: Scene) -> str:
    """The cache key of ``scene``'s baked geometry (without the files it reads: see the module)."""
    return content_key({"kind": "baked-scene", "format": BAKE_FORMAT, "scene": scene.model_dump_json(),
                        "base_dir": str(scene.base_dir),
                        "code": source_digest("fxval.scene.geometry"),
                        "libraries": {name: metadata.version(name) for name in LIBRARIES}})


def file_digests(paths: list[Path]) -> dict[str, str]:
    """SHA-256 of each file, by its resolved path."""
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in dict.fromkeys(paths)}


def _files_unchanged(recorded: dict) -> bool:
    # The record is not covered by the entry's digest: only regular files are read (a FIFO or a device
    # named there would block or never end).
    if not all(isinstance(p, str) and Path(p).is_file() for p in recorded):
        return False
    try:
        return file_digests([Path(p) for p in recorded]) == recorded
    except OSError:  # a file the bake read is gone
        return False


_KEPT: set[tuple[str, str]] = set()  # (cache, key) this process has stored: a run's scenes are stored once


def keep_baked(cache: RenderCache, geometries) -> None:
    """Store each SceneGeometry of ``geometries`` that was baked (not loaded) in ``cache``, with the digests
    of the files its bake read; a run calls it once its input is checked, so bad input writes nothing."""
    for geometry in geometries:
        key = bake_key(geometry.scene)
        if geometry.read_files is None or (str(cache.root), key) in _KEPT:
            continue
        store_baked(cache, geometry)
        _KEPT.add((str(cache.root), key))


def store_baked(cache: RenderCache, geometry) -> None:
    """Store a baked ``geometry`` (a SceneGeometry) with the digests of the files its bake read."""
    arrays = {f"mesh{i}.{k}": getattr(m, k) for i, m in enumerate(geometry.meshes) for k in MESH_ARRAYS}
    arrays.update({f"mesh{i}.tangents": m.tangents for i, m in enumerate(geometry.meshes) if m.tangents is not None})
    textures, images = [], {}  # images: id -> index, each stored once however many textures share it
    for i, (key, tex) in enumerate(sorted(geometry.textures.items())):
        record = {"key": key, "name": tex.name, "wrap": tex.wrap, "alpha": tex.has_alpha,
                  "uv_matrix": [list(row) for row in tex.uv_matrix]}
        if tex.compact:
            if id(tex.image) not in images:
                images[id(tex.image)] = len(images)
                arrays[f"image{images[id(tex.image)]}"] = tex.image
            record.update(image=images[id(tex.image)], srgb=tex.srgb)
        else:
            arrays[f"texture{i}.texels"] = tex.texels
            if tex.alpha is not None:
                arrays[f"texture{i}.alpha"] = tex.alpha
        textures.append(record)
    info = {"files": file_digests(list(geometry.read_files)), "digest": geometry.digest, "textures": textures,
            "notes": [dataclasses.asdict(note) for note in geometry.notes],
            "meshes": [{"name": m.name, "material": m.material, "tangents": m.tangents is not None}
                       for m in geometry.meshes],
            "materials": {name: m.model_dump(mode="json") for name, m in geometry.materials.items()}}
    cache.store(bake_key(geometry.scene), arrays, info)


def load_baked(cache: RenderCache, scene: Scene):
    """The SceneGeometry of ``scene`` from ``cache``, or None (no entry, or a file its bake read changed)."""
    entry = cache.load(bake_key(scene))
    if entry is None:
        return None
    files = entry[1].get("files", {})
    if not isinstance(files, dict) or not _files_unchanged(files):
        return None
    try:
        return _geometry_of(scene, *entry)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError):  # a record of the wrong shape: a miss
        return None


def _geometry_of(scene: Scene, arrays: dict, info: dict):
    """The SceneGeometry a baked entry's ``arrays`` and ``info`` hold."""
    from fxval.scene.files import FileNote
    from fxval.scene.geometry import SceneGeometry, TriangleMesh
    from fxval.scene.textures import Texture

    meshes = tuple(TriangleMesh(name=m["name"], material=m["material"],
                                tangents=np.ascontiguousarray(arrays[f"mesh{i}.tangents"]) if m["tangents"] else None,
                                **{k: np.ascontiguousarray(arrays[f"mesh{i}.{k}"]) for k in MESH_ARRAYS})
                   for i, m in enumerate(info["meshes"]))
    textures = {}
    for i, t in enumerate(info["textures"]):
        uv_matrix = tuple(tuple(float(x) for x in row) for row in t["uv_matrix"])
        if "image" in t:
            textures[t["key"]] = Texture(t["name"], image=arrays[f"image{int(t['image'])}"], srgb=bool(t["srgb"]),
                                         image_alpha=bool(t["alpha"]), wrap=t["wrap"], uv_matrix=uv_matrix)
        else:
            textures[t["key"]] = Texture(name=t["name"], texels=arrays[f"texture{i}.texels"], wrap=t["wrap"],
                                         alpha=arrays[f"texture{i}.alpha"] if t["alpha"] else None,
                                         uv_matrix=uv_matrix)
    materials = {name: MATERIAL_ADAPTER.validate_python(m) for name, m in info["materials"].items()}
    notes = tuple(FileNote(n["where"], n["kind"], n["text"], tuple(n["names"])) for n in info["notes"])
    return SceneGeometry(scene=scene, meshes=meshes, textures=textures, digest=info["digest"], materials=materials,
                         read_files=None, notes=notes)
