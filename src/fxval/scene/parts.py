"""What a case reads of its scene, as digests of the scene's parts.

A scene is split into leaves (``lights.key.intensity``, ``camera.fov``, ``materials.stone.roughness``, and
the baked geometry and textures as ``meshes.#geometry`` and ``materials.NAME.#texture``), each digested on
its own. A case reads some of the scene's top-level parts (:data:`PARTS`): ray-traced ambient occlusion and
the screen-space AO measured on its inputs read no light, every lit image reads them all. The digest of the
leaves a case reads keys what was approved of it (:mod:`fxval.approved`), so that an edit the case cannot
see (a light for AO, the scene's description for any case) keeps its approval, and an edit it can see is
named by its leaves.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

from fxval.cache import content_key

# Every part of a scene that a renderer may read. The scene's name is part of an approval's key on its own
# and its description is read by no renderer: neither is here.
PARTS = ("camera", "ambient", "lights", "materials", "meshes")
GEOMETRY_LEAF = "meshes.#geometry"
TEXTURE_LEAF = "#texture"
_DIGEST_CHARS = 16
_MEMO: OrderedDict = OrderedDict()  # geometry digest -> leaf digests (a run asks once per case)
_MEMO_SIZE = 8


def _short(value) -> str:
    return content_key({"value": value})[:_DIGEST_CHARS]


def _leaves(prefix: str, value, out: dict) -> None:
    """``value``'s leaves under ``prefix``: dicts by key, lists of named items by name, other values whole."""
    if isinstance(value, dict) and value:
        for key in sorted(value):
            _leaves(f"{prefix}.{key}", value[key], out)
    elif (isinstance(value, list) and value and all(isinstance(v, dict) and isinstance(v.get("name"), str)
                                                   for v in value)
          and len({v["name"] for v in value}) == len(value)):
        for item in value:
            _leaves(f"{prefix}.{item['name']}", {k: v for k, v in item.items() if k != "name"}, out)
    else:
        out[prefix] = _short(value)


def part_digests(geometry) -> dict[str, str]:
    """Every leaf of ``geometry``'s scene (a :class:`fxval.scene.geometry.SceneGeometry`) in :data:`PARTS`,
    leaf -> digest: the scene's own fields, the materials its files bring, its baked geometry (one leaf) and
    each material's texture."""
    memo = _MEMO.get(geometry.digest)
    if memo is not None:
        _MEMO.move_to_end(geometry.digest)
        return memo
    model = geometry.scene.model_dump(mode="json")
    leaves: dict[str, str] = {}
    for part in PARTS:
        _leaves(part, model.get(part), leaves)
    for name in sorted(set(geometry.materials) - set(geometry.scene.materials)):
        leaves[f"materials.{name}"] = _short(geometry.materials[name].model_dump(mode="json"))
    h = hashlib.sha256()
    for mesh in geometry.meshes:
        for arr in (mesh.positions, mesh.normals, mesh.uvs, mesh.indices, mesh.tangents):
            h.update(b"-" if arr is None else arr.tobytes())
    leaves[GEOMETRY_LEAF] = h.hexdigest()[:_DIGEST_CHARS]
    for name, tex in sorted(geometry.textures.items()):
        arrays = (tex.image,) if tex.compact else (tex.texels, tex.alpha)
        th = hashlib.sha256(repr((tex.compact, tex.srgb if tex.compact else None, tex.wrap, tex.uv_matrix,
                                  tex.image_alpha if tex.compact else None)).encode())
        for arr in arrays:
            th.update(b"-" if arr is None else arr.tobytes())
        leaves[f"materials.{name}.{TEXTURE_LEAF}"] = th.hexdigest()[:_DIGEST_CHARS]
    _MEMO[geometry.digest] = leaves
    while len(_MEMO) > _MEMO_SIZE:
        _MEMO.popitem(last=False)
    return leaves


def part_of(leaf: str) -> str:
    return leaf.split(".", 1)[0]


def read_leaves(leaves: dict[str, str], reads) -> dict[str, str]:
    """The leaves of the parts in ``reads``."""
    wanted = set(reads)
    return {leaf: d for leaf, d in leaves.items() if part_of(leaf) in wanted}


def read_digest(leaves: dict[str, str], reads) -> str:
    """The digest of what reads ``reads`` (parts) see of a scene whose leaves are ``leaves``."""
    return content_key({"reads": sorted(set(reads)), "leaves": read_leaves(leaves, reads)})


def changed_leaves(before: dict[str, str], after: dict[str, str], reads) -> list[str]:
    """The leaves in ``reads`` added, removed or changed from ``before`` to ``after``, sorted."""
    a, b = read_leaves(before, reads), read_leaves(after, reads)
    return sorted(leaf for leaf in set(a) | set(b) if a.get(leaf) != b.get(leaf))
