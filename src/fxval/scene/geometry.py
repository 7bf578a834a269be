"""Triangle geometry of a scene, shared verbatim by both renderers.

Procedural shapes come from ``trimesh.creation``, files are read with ``trimesh.load``. Every mesh is baked
to world space once, here, so the rasterizer and Mitsuba see exactly the same triangles, vertex normals and
texture coordinates: the pairing does not depend on two implementations of a transform or a tessellation.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# trimesh (1-2 s to import) is imported by the functions that make shapes: a run whose scenes are all baked
# (fxval.scene.baked) never loads it.
from fxval.errors import InputError
from fxval.imageio import decoding_once, pixel_allowance
from fxval.scene.files import (FileMaterial, FileNote, Primitive, print_notes, read_file_mesh, recording_notes,
                               recording_reads, where_of)
from fxval.scene.model import (
    FLOAT32_MAX,
    ArchMesh,
    BoxMesh,
    CylinderMesh,
    FileMesh,
    Material,
    PlaneMesh,
    Scene,
    SphereMesh,
    TetrahedronMesh,
    TorusMesh,
    Transform,
    is_metallic_roughness,
)
from fxval.scene.limits import TEXTURE_PIXELS, TRIANGLES, TriangleCount
from fxval.scene.textures import (  # noqa: F401  (Texture and the texture helpers were defined here)
    BUILTIN_TEXTURES,
    IDENTITY_UV,
    Texture,
    decode_image,
    load_texture,
    make_texture,
    srgb_to_linear,
    load_slot_textures,
    texture_from_pixels,
)
from fxval.scene.tangents import vertex_tangents

# Faces meeting at more than this angle keep separate normals (box corners, cylinder caps).
SMOOTHING_ANGLE = math.radians(40.0)


@dataclass(frozen=True)
class TriangleMesh:
    """World-space triangles. positions/normals (N, 3) float32, uvs (N, 2) float32, indices (M, 3) uint32;
    tangents (N, 4) float32 (xyz, and w the sign of the bitangent b = w n x t, MikkTSpace's convention) where
    the material has a normal map, else None."""

    name: str
    material: str
    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    indices: np.ndarray
    tangents: np.ndarray | None = None


def transform_matrix(t: Transform) -> np.ndarray:
    import trimesh

    scale = np.asarray(t.scale if isinstance(t.scale, tuple) else (t.scale,) * 3, dtype=np.float64)
    rx, ry, rz = (math.radians(a) for a in t.rotate)
    rot = (
        trimesh.transformations.rotation_matrix(rz, [0, 0, 1])
        @ trimesh.transformations.rotation_matrix(ry, [0, 1, 0])
        @ trimesh.transformations.rotation_matrix(rx, [1, 0, 0])
    )
    m = trimesh.transformations.translation_matrix(t.translate) @ rot
    m[:3, :3] = m[:3, :3] @ np.diag(scale)
    return m


def _plane(size: tuple[float, float]) -> trimesh.Trimesh:
    import trimesh

    w, d = size[0] / 2, size[1] / 2
    v = np.array([[-w, 0, -d], [w, 0, -d], [w, 0, d], [-w, 0, d]], dtype=np.float64)
    return trimesh.Trimesh(v, np.array([[0, 2, 1], [0, 3, 2]]), process=False)


def _tetrahedron(edge: float) -> trimesh.Trimesh:
    """A regular tetrahedron of edge ``edge``, centroid at the origin, one vertex on +Y, faces outwards."""
    import trimesh

    top = np.array([0.0, 1.0, 0.0])
    base = [np.array([math.sqrt(8 / 9) * math.cos(a), -1 / 3, math.sqrt(8 / 9) * math.sin(a)])
            for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    v = np.array([top, *base]) * (edge / math.sqrt(8 / 3))  # circumradius sqrt(3/8) x edge
    m = trimesh.Trimesh(v, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]]), process=False)
    m.fix_normals()
    return m


def _procedural(spec) -> trimesh.Trimesh:
    import trimesh

    if isinstance(spec, SphereMesh):
        return trimesh.creation.icosphere(subdivisions=spec.subdivisions, radius=spec.radius)
    if isinstance(spec, BoxMesh):
        return trimesh.creation.box(extents=spec.size)
    if isinstance(spec, CylinderMesh):
        # trimesh's cylinder stands on Z; scene convention is Y up.
        m = trimesh.creation.cylinder(radius=spec.radius, height=spec.height, sections=spec.sections)
        m.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
        return m
    if isinstance(spec, PlaneMesh):
        return _plane(spec.size)
    if isinstance(spec, TorusMesh):
        return trimesh.creation.torus(
            major_radius=spec.major_radius,
            minor_radius=spec.minor_radius,
            major_sections=spec.major_sections,
            minor_sections=spec.minor_sections,
        )
    if isinstance(spec, TetrahedronMesh):
        return _tetrahedron(spec.size)
    if isinstance(spec, ArchMesh):
        r0, r1, d = spec.inner_radius, spec.outer_radius, spec.depth
        profile = np.array([[r0, -d / 2], [r1, -d / 2], [r1, d / 2], [r0, d / 2], [r0, -d / 2]])
        return trimesh.creation.revolve(profile, angle=math.pi, sections=spec.sections)
    raise AssertionError(f"unhandled shape {type(spec).__name__}")


def torus_uv(points: np.ndarray, major_radius: float) -> np.ndarray:
    """(u, v) in [0, 1) of points on trimesh's torus (around Z): u around the axis, v around the tube."""
    u = np.arctan2(points[:, 1], points[:, 0]) / (2 * np.pi) % 1.0
    rho = np.hypot(points[:, 0], points[:, 1]) - major_radius
    v = np.arctan2(points[:, 2], rho) / (2 * np.pi) % 1.0
    return np.stack([u, v], axis=1)


def torus_corner_uvs(mesh: trimesh.Trimesh, major_radius: float) -> np.ndarray:
    """Per-corner torus uvs (M, 3, 2), unwrapped across the seams so no triangle spans the whole range."""
    uv = torus_uv(np.asarray(mesh.vertices, dtype=np.float64), major_radius)[np.asarray(mesh.faces)]
    for axis in (0, 1):
        c = uv[..., axis]
        wraps = (c.max(axis=1) - c.min(axis=1)) > 0.5
        c[wraps] = np.where(c[wraps] < 0.5, c[wraps] + 1.0, c[wraps])
    return uv


def _planar_uvs(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Box-projected texture coordinates in world units (one texture repeat per metre)."""
    axis = np.argmax(np.abs(normals), axis=1)
    u = np.where(axis == 0, positions[:, 2], positions[:, 0])
    v = np.where(axis == 1, positions[:, 2], positions[:, 1])
    return np.stack([u, v], axis=1)


# (corner, normal group) pairs formed at once by crease_normals: bounds its memory (about 100 bytes a pair)
# whatever the mesh's size or the valence of its vertices.
PAIRS_PER_CHUNK = 1 << 20
# Faces at a vertex whose unit normals agree to this many decimals are one group: a fan of 1800 coplanar
# triangles round a cylinder cap's centre is then one group, not 1800^2 pairs of corners.
NORMAL_GROUP_DECIMALS = 9


def face_frames(positions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(twice the area, unit normal) of every face; the normal is 0 where the area is 0."""
    p0, p1, p2 = (positions[faces[:, k]] for k in range(3))
    cross = np.cross(p1 - p0, p2 - p0)
    area2 = np.linalg.norm(cross, axis=1)
    return area2, cross / np.where(area2 > 0, area2, 1.0)[:, None]


@dataclass(frozen=True)
class _NormalGroups:
    """The faces round each vertex grouped by their normal: per group its area-weighted normal sum and one
    member's unit normal (the crease test's); per corner the first group of its vertex and how many."""

    weighted_sum: np.ndarray  # (G, 3)
    test_normal: np.ndarray  # (G, 3)
    first: np.ndarray  # (C,) per corner
    count: np.ndarray  # (C,) per corner


def _normal_groups(corner_vertex: np.ndarray, area2: np.ndarray, face_normals: np.ndarray) -> _NormalGroups:
    corner_face = np.arange(len(corner_vertex)) // 3
    quantised = np.round(face_normals * 10.0 ** NORMAL_GROUP_DECIMALS).astype(np.int64)[corner_face]
    order = np.lexsort((quantised[:, 2], quantised[:, 1], quantised[:, 0], corner_vertex))
    key = np.column_stack([corner_vertex[order], quantised[order]])
    starts = np.concatenate([[True], np.any(key[1:] != key[:-1], axis=1)])
    group = np.cumsum(starts) - 1
    weighted = area2[corner_face[order], None] * face_normals[corner_face[order]]
    weighted_sum = np.stack([np.bincount(group, weights=weighted[:, k]) for k in range(3)], axis=1)
    group_vertex = corner_vertex[order][starts]
    first = np.searchsorted(group_vertex, corner_vertex, side="left")
    count = np.searchsorted(group_vertex, corner_vertex, side="right") - first
    return _NormalGroups(weighted_sum, face_normals[corner_face[order][starts]], first, count)


def _crease_sums(face_normals: np.ndarray, groups: _NormalGroups, cos_min: float) -> np.ndarray:
    """Per corner, the sum of its vertex's groups that lie within the crease angle of its own face."""
    corners = len(groups.first)
    normals = np.zeros((corners, 3))
    ends, i = np.cumsum(groups.count), 0
    while i < corners:
        j = max(int(np.searchsorted(ends, ends[i] - groups.count[i] + PAIRS_PER_CHUNK, side="right")), i + 1)
        count = groups.count[i:j]
        corner = np.repeat(np.arange(i, j), count)
        offset = np.arange(len(corner)) - np.repeat(np.cumsum(count) - count, count)
        g = np.repeat(groups.first[i:j], count) + offset
        smooth = np.einsum("ij,ij->i", face_normals[corner // 3], groups.test_normal[g]) >= cos_min
        for k in range(3):
            normals[i:j, k] = np.bincount(corner - i, weights=smooth * groups.weighted_sum[g, k], minlength=j - i)
        i = j
    return normals


def crease_normals(positions: np.ndarray, faces: np.ndarray, angle: float = SMOOTHING_ANGLE,
                   uv: np.ndarray | None = None):
    """Per-corner normals that are smooth across edges flatter than ``angle`` and sharp across the others.

    Each corner averages the (area-weighted) normals of the faces around its vertex that lie within
    ``angle`` of its own face; corners are then welded back where position, normal and uv agree. The faces
    round a vertex are grouped by normal first (:data:`NORMAL_GROUP_DECIMALS`), so the work is per corner
    and group, not per pair of corners, and the pairs are formed in chunks (:data:`PAIRS_PER_CHUNK`), so
    memory stays flat. Returns (positions, normals, uvs or None, indices).
    """
    area2, face_normals = face_frames(positions, faces)
    groups = _normal_groups(faces.ravel(), area2, face_normals)
    normals = _crease_sums(face_normals, groups, math.cos(angle)).reshape(len(faces), 3, 3)
    lengths = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = np.where(lengths > 1e-20, normals / np.maximum(lengths, 1e-20), face_normals[:, None, :])
    corner_pos = positions[faces].reshape(-1, 3)
    normals = normals.reshape(-1, 3)
    corner_uv = None
    if uv is not None:
        corner_uv = uv.reshape(-1, 2) if uv.ndim == 3 else uv[faces].reshape(-1, 2)
    first, inverse = _weld(np.hstack([corner_pos, normals] + ([corner_uv] if corner_uv is not None else [])))
    indices = inverse.reshape(-1, 3)
    return corner_pos[first], normals[first], (corner_uv[first] if corner_uv is not None else None), indices


def _weld(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first row of each distinct row of ``key`` rounded to 6 decimals, in sorted order; every row's index
    into them): ``np.unique(axis=0, return_index=True, return_inverse=True)``'s result, from a lexsort of
    the columns, which is twice as fast as unique's sort of whole rows."""
    rounded = np.round(key, 6)
    order = np.lexsort(rounded.T[::-1])
    ordered = rounded[order]
    starts = np.concatenate([[True], np.any(ordered[1:] != ordered[:-1], axis=1)])
    inverse = np.empty(len(key), dtype=np.int64)
    inverse[order] = np.cumsum(starts) - 1
    return order[starts], inverse


@contextlib.contextmanager
def quiet():
    """No numpy/trimesh warning or log line reaches stderr while a mesh is loaded and baked.

    Bad input must be one line (``fxval: error: ...``), and what a warning points at (non-finite or
    degenerate data) is checked explicitly and reported as such. Only fxval's own loading is silenced:
    the process-wide warning filters are restored on exit.
    """
    log = logging.getLogger("trimesh")
    level, propagate = log.level, log.propagate
    log.setLevel(logging.CRITICAL + 1)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            yield
    finally:
        log.setLevel(level)
        log.propagate = propagate


_quiet = quiet


def _check_vertices(label: str, verts: np.ndarray, uv: np.ndarray | None) -> None:
    if verts.ndim != 2 or verts.shape[1] != 3:
        width = verts.shape[1] if verts.ndim == 2 else "?"
        raise InputError(f"{label}: vertices have {width} coordinates, expected 3 (x y z)")
    if not np.all(np.isfinite(verts)):
        bad = int(np.sum(~np.all(np.isfinite(verts), axis=1)))
        raise InputError(f"{label}: {bad} vertices with non-finite coordinates")
    if np.any(np.abs(verts) > FLOAT32_MAX):
        raise InputError(f"{label}: vertex coordinates beyond float32's range ({FLOAT32_MAX:.6g})")
    if uv is not None:
        if uv.shape[-1] != 2 or uv.ndim not in (2, 3):
            raise InputError(f"{label}: texture coordinates have shape {uv.shape}, expected (N, 2)")
        if not np.all(np.isfinite(uv)) or np.any(np.abs(uv) > FLOAT32_MAX):
            bad = int(np.sum(~np.all(np.isfinite(uv) & (np.abs(uv) <= FLOAT32_MAX), axis=-1)))
            raise InputError(f"{label}: {bad} texture coordinates that are not finite (in float32)")


def drop_degenerate(label: str, prim: Primitive) -> Primitive | None:
    """``prim`` without its zero-area faces (one warning line counts them); None when none remain."""
    faces = np.asarray(prim.faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or (len(faces) and (faces.min() < 0 or faces.max() >= len(prim.positions))):
        raise InputError(f"{label}: face indices out of range (vertices: {len(prim.positions)})")
    area2, _ = face_frames(prim.positions, faces)
    p = prim.positions[faces]
    longest = np.max(np.sum((p - np.roll(p, 1, axis=1)) ** 2, axis=-1), axis=1)
    keep = np.isfinite(area2) & (area2 > 1e-12 * longest)
    dropped = int(len(faces) - np.count_nonzero(keep))
    if dropped == len(faces):
        return None
    if dropped:
        print(f"fxval: warning: {label}: dropped {dropped} zero-area triangle{'s' if dropped > 1 else ''} "
              f"of {len(faces)}", file=sys.stderr)
        uvs = prim.uvs[keep] if prim.uvs is not None and prim.uvs.ndim == 3 else prim.uvs
        prim = Primitive(prim.name, prim.positions, faces[keep], uvs, prim.normals, prim.material)
    return prim


def _given_normals(prim: Primitive) -> np.ndarray | None:
    """A primitive's own vertex normals, unit length, or None where there are none (or a bad one)."""
    if prim.normals is None or prim.normals.shape != prim.positions.shape:
        return None
    lengths = np.linalg.norm(prim.normals, axis=1, keepdims=True)
    if not np.all(np.isfinite(lengths)) or np.any(lengths < 1e-12):
        return None  # creased normals of the triangles instead: the same on both sides
    return prim.normals / lengths


def _bake(spec, prim: Primitive, material: tuple[str, Material], label: str) -> TriangleMesh:
    """One primitive in world space: normals (its own, else creased), uvs (its own, else planar), checked."""
    normals = _given_normals(prim)
    given_tangents = None
    if normals is not None and (prim.uvs is None or prim.uvs.ndim == 2):
        positions, uv_obj, indices = prim.positions, prim.uvs, prim.faces
        given_tangents = prim.tangents
    else:
        positions, normals, uv_obj, indices = crease_normals(prim.positions, prim.faces, SMOOTHING_ANGLE, prim.uvs)
    m = transform_matrix(spec.transform)
    positions = positions @ m[:3, :3].T + m[:3, 3]
    normals = normals @ np.linalg.inv(m[:3, :3])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    if not np.all(np.isfinite(normals)) or np.any(lengths < 1e-12):
        bad = int(np.sum(~np.isfinite(lengths) | (lengths < 1e-12)))
        raise InputError(f"{label}: {bad} degenerate or non-finite vertex normals")
    normals /= lengths
    uvs = uv_obj if uv_obj is not None else _planar_uvs(positions, normals)
    uvs = uvs * material[1].texture_scale
    for what, values in (("world-space positions", positions), ("texture coordinates", uvs)):
        if not np.all(np.abs(values) <= FLOAT32_MAX):  # also false for NaN
            raise InputError(f"{label}: {what} not finite in float32 after its transform "
                             f"(at most {FLOAT32_MAX:.6g})")
    tangents = None
    if is_metallic_roughness(material[1]) and material[1].normal_texture is not None:
        tangents = _world_tangents(given_tangents, m, positions, normals, uvs, indices)
    return TriangleMesh(
        name=label_name(spec, prim), material=material[0],
        positions=np.ascontiguousarray(positions, dtype=np.float32),
        normals=np.ascontiguousarray(normals, dtype=np.float32),
        uvs=np.ascontiguousarray(uvs, dtype=np.float32),
        indices=np.ascontiguousarray(indices, dtype=np.uint32), tangents=tangents)


def _world_tangents(given: np.ndarray | None, m: np.ndarray, positions, normals, uvs, indices) -> np.ndarray:
    """A normal-mapped primitive's tangents in world space: its file's (directions under the entry's
    transform, the sign flipped where it mirrors) where they are usable, else made from the world-space
    mesh (:func:`fxval.scene.tangents.vertex_tangents`)."""
    if given is not None and given.shape == (len(positions), 4):
        xyz = given[:, :3] @ m[:3, :3].T
        xyz = xyz - normals * np.sum(xyz * normals, axis=1, keepdims=True)
        length = np.linalg.norm(xyz, axis=1, keepdims=True)
        if np.all(np.isfinite(length)) and np.all(length > 1e-12):
            sign = np.where(given[:, 3] < 0, -1.0, 1.0) * (1.0 if np.linalg.det(m[:3, :3]) > 0 else -1.0)
            return np.ascontiguousarray(np.column_stack([xyz / length, sign]), dtype=np.float32)
    return vertex_tangents(positions, normals, uvs, indices)


def label_name(spec, prim: Primitive) -> str:
    return spec.name if prim.name == "" else f"{spec.name}/{prim.name}"


def _primitives(scene: Scene, spec) -> tuple[list[Primitive], dict[str, FileMaterial]]:
    if not isinstance(spec, FileMesh):
        raw = _procedural(spec)
        uv = torus_corner_uvs(raw, spec.major_radius) if isinstance(spec, TorusMesh) else None
        return [Primitive("", np.asarray(raw.vertices, dtype=np.float64), np.asarray(raw.faces), uv)], {}
    prims, materials = read_file_mesh(scene, spec)
    if len(prims) == 1:
        prims[0].name = ""
    missing = sorted(set(spec.materials) - {p.material for p in prims})
    if missing:
        raise InputError(f"{where_of(spec)}: key 'materials' replaces '{missing[0]}', which the file does not "
                         f"have (its materials: {', '.join(sorted({str(p.material) for p in prims}))})")
    return prims, materials


def material_of(spec, prim: Primitive) -> str:
    """The scene material name a primitive is drawn with: the entry's ``material``, a replacement named in
    its ``materials``, or the file's own (as ``MESH/MATERIAL``)."""
    if spec.material is not None:
        return spec.material
    if prim.material is None:
        raise InputError(f"{where_of(spec)}: primitive '{prim.name}' has no material: give the mesh entry "
                         "a 'material'")
    return spec.materials.get(prim.material, f"{spec.name}/{prim.material}")


def build_meshes(scene: Scene, spec) -> tuple[list[TriangleMesh], dict[str, Material], dict[str, Texture]]:
    """The baked primitives of one mesh entry, and the materials (with textures) it brings from its file."""
    with quiet():
        prims, file_materials = _primitives(scene, spec)
    materials, textures = {}, {}
    for name, fm in file_materials.items():
        full = f"{spec.name}/{name}"
        materials[full] = fm.material
        if is_metallic_roughness(fm.material):
            textures.update(load_slot_textures(scene, full, fm.material, fm.slot_images,
                                               f"{where_of(spec)} material '{name}'"))
        elif fm.image is not None:
            textures[full] = _file_texture(fm, f"{where_of(spec)} material '{name}'")
    label = f"mesh '{spec.name}'" + (f" file '{spec.file}'" if isinstance(spec, FileMesh) else "")
    meshes = []
    with quiet():
        for prim in prims:
            where = label if prim.name == "" else f"{label} primitive '{prim.name}'"
            _check_vertices(where, prim.positions, prim.uvs)
            kept = drop_degenerate(where, prim)
            if kept is not None:
                name = material_of(spec, kept)
                material = scene.materials[name] if name in scene.materials else materials[name]
                meshes.append(_bake(spec, kept, (name, material), where))
    if not meshes:
        raise InputError(f"{label}: holds no triangles of non-zero area")
    return meshes, materials, textures


def _file_texture(fm: FileMaterial, where: str) -> Texture:
    return texture_from_pixels(fm.material.albedo_texture, fm.image, fm.material, where, opacity=fm.alpha_image,
                               dissolve=fm.dissolve)


@dataclass(frozen=True)
class SceneGeometry:
    scene: Scene
    meshes: tuple[TriangleMesh, ...]
    textures: dict[str, Texture]  # by material name
    digest: str  # content hash of everything the renderers see
    # Every material a mesh is drawn with: the scene's, and those its files bring ('MESH/MATERIAL').
    materials: dict[str, Material] = field(default_factory=dict)
    # The files its bake read (fxval.scene.baked keeps it by them), or None: loaded from the cache.
    read_files: tuple[Path, ...] | None = field(default=(), compare=False, repr=False)
    # What of its files fxval does not use, one note per kind and file (each printed once, as a warning).
    notes: tuple[FileNote, ...] = field(default=(), compare=False, repr=False)

    def material(self, name: str) -> Material:
        return self.materials[name] if name in self.materials else self.scene.materials[name]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.min([m.positions.min(axis=0) for m in self.meshes], axis=0)
        hi = np.max([m.positions.max(axis=0) for m in self.meshes], axis=0)
        return lo, hi


def _digest(scene: Scene, meshes, textures, materials) -> str:
    h = hashlib.sha256(scene.model_dump_json().encode())
    for name in sorted(set(materials) - set(scene.materials)):  # imported: not in the scene's own JSON
        h.update(f"{name}={materials[name].model_dump_json()}".encode())
    for m in meshes:
        for arr in (m.positions, m.normals, m.uvs, m.indices) + ((m.tangents,) if m.tangents is not None else ()):
            h.update(arr.tobytes())
    images: dict[int, bytes] = {}  # id -> digest: an image several textures share is hashed once
    for name in sorted(textures):
        tex = textures[name]
        h.update(name.encode())
        if tex.compact:
            if id(tex.image) not in images:
                images[id(tex.image)] = hashlib.sha256(tex.image.tobytes()).digest()
            h.update(b"image" + images[id(tex.image)] + repr((tex.image.shape, tex.srgb, tex.image_alpha)).encode()
                     + tex.wrap.encode())
        else:
            h.update(tex.texels.tobytes())
            if tex.alpha is not None:
                h.update(tex.alpha.tobytes() + tex.wrap.encode())
        if tex.uv_matrix != IDENTITY_UV:
            h.update(repr(tex.uv_matrix).encode())
    return h.hexdigest()


_GEOMETRY_CACHE: dict[tuple[str, str], SceneGeometry] = {}


def build_geometry(scene: Scene, *, cache=None) -> SceneGeometry:
    """Bake every mesh and texture of the scene, or load them from ``cache``.

    Parameters
    ----------
    scene : Scene
        The scene.
    cache : fxval.cache.RenderCache, optional
        Where an earlier run kept this scene baked, by content and code (:mod:`fxval.scene.baked`): read
        only; :func:`fxval.scene.baked.keep_baked` stores a new bake there once a run's input is checked.
        Within a process, both renderers share one copy either way.

    Returns
    -------
    SceneGeometry
    """
    key = (scene.model_dump_json(), str(scene.base_dir))
    if key not in _GEOMETRY_CACHE:
        if len(_GEOMETRY_CACHE) >= 8:
            _GEOMETRY_CACHE.pop(next(iter(_GEOMETRY_CACHE)))
        loaded = None
        if cache is not None:
            from fxval.scene.baked import load_baked

            loaded = load_baked(cache, scene)
        if loaded is not None:
            check_geometry(loaded)
        geometry = loaded if loaded is not None else _build(scene)
        print_notes(list(geometry.notes))  # once the whole scene has loaded: bad input is still one line
        _GEOMETRY_CACHE[key] = geometry
    return _GEOMETRY_CACHE[key]


def check_geometry(geometry: SceneGeometry) -> None:
    """Refuse a baked scene (one loaded from the cache, whose bake counted them under other limits) whose
    triangles or texture pixels exceed the limits in force (:mod:`fxval.scene.limits`)."""
    source = f"scene '{geometry.scene.name}'"
    TRIANGLES.check(sum(len(m.indices) for m in geometry.meshes), f"{source}: its meshes hold")
    TEXTURE_PIXELS.check(sum(t.shape[0] * t.shape[1] for t in geometry.textures.values()),
                         f"{source}: its textures hold")


def _build(scene: Scene) -> SceneGeometry:
    meshes, materials, textures = [], dict(scene.materials), {}
    source = f"scene '{scene.name}'"
    triangles = TriangleCount(source)
    allowance = pixel_allowance(TEXTURE_PIXELS.value(), f"{TEXTURE_PIXELS.what} in the scene's textures",
                                TEXTURE_PIXELS.variable)
    with recording_reads() as files, recording_notes() as notes, allowance, decoding_once():
        for spec in scene.meshes:
            baked, imported, imported_textures = build_meshes(scene, spec)
            triangles.add(sum(len(m.indices) for m in baked), f"mesh '{spec.name}'")
            meshes += baked
            materials.update(imported)
            textures.update(imported_textures)
        for name, mat in scene.materials.items():
            if is_metallic_roughness(mat):
                textures.update(load_slot_textures(scene, name, mat))
            elif mat.albedo_texture is not None:
                textures[name] = load_texture(scene, name, mat.albedo_texture)
    return SceneGeometry(scene=scene, meshes=tuple(meshes), textures=textures,
                         digest=_digest(scene, meshes, textures, materials), materials=materials,
                         read_files=tuple(files), notes=tuple(notes))


def build_mesh(scene: Scene, spec) -> TriangleMesh:
    """The one baked mesh of a procedural mesh entry (or of a file with one primitive)."""
    meshes, _, _ = build_meshes(scene, spec)
    return meshes[0]
