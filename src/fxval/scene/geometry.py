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
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from fxval.errors import InputError
from fxval.inputfiles import file_problem
from fxval.scene.model import (
    FLOAT32_MAX,
    ArchMesh,
    BoxMesh,
    CylinderMesh,
    FileMesh,
    PlaneMesh,
    Scene,
    SphereMesh,
    TorusMesh,
    Transform,
)

# Faces meeting at more than this angle keep separate normals (box corners, cylinder caps).
SMOOTHING_ANGLE = math.radians(40.0)


@dataclass(frozen=True)
class TriangleMesh:
    """World-space triangles. positions/normals (N, 3) float32, uvs (N, 2) float32, indices (M, 3) uint32."""

    name: str
    material: str
    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    indices: np.ndarray


def transform_matrix(t: Transform) -> np.ndarray:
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
    w, d = size[0] / 2, size[1] / 2
    v = np.array([[-w, 0, -d], [w, 0, -d], [w, 0, d], [-w, 0, d]], dtype=np.float64)
    return trimesh.Trimesh(v, np.array([[0, 2, 1], [0, 3, 2]]), process=False)


def _procedural(spec) -> trimesh.Trimesh:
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


def _load_file(scene: Scene, spec: FileMesh) -> trimesh.Trimesh:
    path = scene.resolve(spec.file)
    where = f"mesh '{spec.name}' file '{spec.file}'"
    problem = file_problem(path)
    if problem is not None:
        raise InputError(f"{where}: {problem} ({path})")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as err:  # trimesh raises many kinds; the user needs the file and the reason
        reason = f"{type(err).__name__}: {' '.join(str(err).split())}"  # one line, whatever trimesh says
        if isinstance(err, ImportError) and not _is_utf8(path):
            # trimesh reaches for charset_normalizer (not installed) to guess the encoding of non-UTF-8 text
            reason = "binary data or text that is not UTF-8"
        raise InputError(f"{where}: cannot be read as a mesh ({reason})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{where}: holds no triangles")
    return loaded


def _is_utf8(path: Path) -> bool:
    try:
        path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return True


def _planar_uvs(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Box-projected texture coordinates in world units (one texture repeat per metre)."""
    axis = np.argmax(np.abs(normals), axis=1)
    u = np.where(axis == 0, positions[:, 2], positions[:, 0])
    v = np.where(axis == 1, positions[:, 2], positions[:, 1])
    return np.stack([u, v], axis=1)


def crease_normals(mesh: trimesh.Trimesh, angle: float = SMOOTHING_ANGLE, uv: np.ndarray | None = None):
    """Per-corner normals that are smooth across edges flatter than ``angle`` and sharp across the others.

    Each corner averages the (area-weighted) normals of the faces around its vertex that lie within
    ``angle`` of its own face; corners are then welded back where position, normal and uv agree.
    Returns (positions, normals, uvs or None, indices).
    """
    faces = np.asarray(mesh.faces)
    face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    vertex_faces = np.asarray(mesh.vertex_faces)  # (V, max degree), padded with -1
    adjacent = vertex_faces[faces]  # (M, 3, D)
    valid = adjacent >= 0
    adj = np.where(valid, adjacent, 0)
    cos = np.einsum("mc,mkdc->mkd", face_normals, face_normals[adj])
    weight = np.where(valid & (cos >= math.cos(angle)), area[adj], 0.0)
    normals = np.einsum("mkd,mkdc->mkc", weight, face_normals[adj])
    lengths = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = np.where(lengths > 1e-20, normals / np.maximum(lengths, 1e-20), face_normals[:, None, :])
    positions = np.asarray(mesh.vertices, dtype=np.float64)[faces].reshape(-1, 3)
    normals = normals.reshape(-1, 3)
    if uv is not None and uv.ndim == 3:  # already per corner (M, 3, 2)
        corner_uv = uv.reshape(-1, 2)
    else:
        corner_uv = uv[faces].reshape(-1, 2) if uv is not None else None
    key = np.hstack([positions, normals] + ([corner_uv] if corner_uv is not None else []))
    _, first, inverse = np.unique(np.round(key, 6), axis=0, return_index=True, return_inverse=True)
    indices = inverse.reshape(-1, 3)
    return positions[first], normals[first], (corner_uv[first] if corner_uv is not None else None), indices


@contextlib.contextmanager
def _quiet():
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


def build_mesh(scene: Scene, spec) -> TriangleMesh:
    with _quiet():
        return _build_mesh(scene, spec)


def _build_mesh(scene: Scene, spec) -> TriangleMesh:
    raw = _load_file(scene, spec) if isinstance(spec, FileMesh) else _procedural(spec)
    label = f"mesh '{spec.name}'" + (f" file '{spec.file}'" if isinstance(spec, FileMesh) else "")
    file_uv = getattr(getattr(raw, "visual", None), "uv", None)
    verts = np.asarray(raw.vertices, dtype=np.float64)
    if verts.ndim != 2 or verts.shape[1] != 3:
        width = verts.shape[1] if verts.ndim == 2 else "?"
        raise InputError(f"{label}: vertices have {width} coordinates, expected 3 (x y z)")
    if not np.all(np.isfinite(verts)):
        bad = int(np.sum(~np.all(np.isfinite(verts), axis=1)))
        raise InputError(f"{label}: {bad} vertices with non-finite coordinates")
    if np.any(np.abs(verts) > FLOAT32_MAX):
        raise InputError(f"{label}: vertex coordinates beyond float32's range ({FLOAT32_MAX:.6g})")
    uv_in = None
    if file_uv is not None and len(file_uv) == len(verts):
        uv_in = np.asarray(file_uv, dtype=np.float64)
        if uv_in.ndim != 2 or uv_in.shape[1] != 2:
            raise InputError(f"{label}: texture coordinates have shape {uv_in.shape}, expected (N, 2)")
        if not np.all(np.isfinite(uv_in)) or np.any(np.abs(uv_in) > FLOAT32_MAX):
            bad = int(np.sum(~np.all(np.isfinite(uv_in) & (np.abs(uv_in) <= FLOAT32_MAX), axis=1)))
            raise InputError(f"{label}: {bad} texture coordinates that are not finite (in float32)")
    if isinstance(spec, TorusMesh):
        uv_in = torus_corner_uvs(raw, spec.major_radius)
    # Normals are always derived from the triangles (the same for both renderers): smooth within
    # SMOOTHING_ANGLE, creased beyond it, so a box stays flat-faced and a sphere stays round.
    positions, normals, uv_obj, indices = crease_normals(raw, SMOOTHING_ANGLE, uv_in)
    m = transform_matrix(spec.transform)
    positions = trimesh.transformations.transform_points(positions, m)
    normal_matrix = np.linalg.inv(m[:3, :3]).T
    normals = normals @ normal_matrix.T
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    if not np.all(np.isfinite(normals)) or np.any(lengths < 1e-12):
        raise InputError(f"{label}: degenerate or non-finite vertex normals")
    normals /= lengths
    uvs = uv_obj if uv_obj is not None else _planar_uvs(positions, normals)
    uvs = uvs * scene.materials[spec.material].texture_scale
    for what, values in (("world-space positions", positions), ("texture coordinates", uvs)):
        if not np.all(np.abs(values) <= FLOAT32_MAX):  # also false for NaN
            raise InputError(f"{label}: {what} not finite in float32 after its transform "
                             f"(at most {FLOAT32_MAX:.6g})")
    return TriangleMesh(
        name=spec.name,
        material=spec.material,
        positions=np.ascontiguousarray(positions, dtype=np.float32),
        normals=np.ascontiguousarray(normals, dtype=np.float32),
        uvs=np.ascontiguousarray(uvs, dtype=np.float32),
        indices=np.ascontiguousarray(indices, dtype=np.uint32),
    )


@dataclass(frozen=True)
class Texture:
    """Linear-RGB float32 texels (H, W, 3); row 0 is the top of the image, as Mitsuba's bitmap expects."""

    name: str
    texels: np.ndarray


def _builtin_texture(name: str) -> np.ndarray:
    """Deterministic procedural sRGB textures (uint8) for the embedded scenes."""
    n = 256
    y, x = np.mgrid[0:n, 0:n] / n
    if name == "tiles":
        # Stone tiles with darker grout and a per-tile tint.
        tile = (np.floor(x * 4) + 7 * np.floor(y * 4)) % 5
        grout = (np.minimum((x * 4) % 1, (y * 4) % 1) < 0.06)
        base = np.stack([190 - 9 * tile, 170 - 7 * tile, 140 - 5 * tile], axis=-1)
        base[grout] = (90, 80, 70)
        return base.astype(np.uint8)
    if name == "checker":
        c = ((np.floor(x * 8) + np.floor(y * 8)) % 2).astype(bool)
        img = np.where(c[..., None], np.array([230, 210, 60]), np.array([40, 90, 200]))
        return img.astype(np.uint8)
    if name == "fabric":
        stripe = (np.sin(2 * np.pi * 12 * x) > 0.3)
        img = np.where(stripe[..., None], np.array([170, 30, 35]), np.array([120, 20, 25]))
        return img.astype(np.uint8)
    if name == "fur":
        # Two-tone pelt: ginger with dark brown patches (two colours only: strands take one each).
        patches = (np.sin(2 * np.pi * 3 * x) * np.sin(2 * np.pi * 2 * y + 1.3) > 0.35)
        img = np.where(patches[..., None], np.array([70, 45, 30]), np.array([205, 120, 55]))
        return img.astype(np.uint8)
    raise KeyError(name)


BUILTIN_TEXTURES = ("tiles", "checker", "fabric", "fur")


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    c = encoded.astype(np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def load_texture(scene: Scene, material_name: str, ref: str) -> Texture:
    where = f"material '{material_name}' albedo_texture '{ref}'"
    if ref.startswith("builtin:"):
        name = ref.split(":", 1)[1]
        if name not in BUILTIN_TEXTURES:
            raise InputError(f"{where}: unknown builtin texture (known: {', '.join(BUILTIN_TEXTURES)})")
        data = _builtin_texture(name)
    else:
        import imageio.v3 as iio

        path = scene.resolve(ref)
        problem = file_problem(path)
        if problem is not None:
            raise InputError(f"{where}: {problem} ({path})")
        try:
            with _quiet():
                data = np.asarray(iio.imread(path))
        except Exception as err:
            raise InputError(f"{where}: cannot be read as an image ({type(err).__name__})") from None
        if data.ndim == 2:
            data = np.repeat(data[..., None], 3, axis=2)
        if data.ndim != 3 or data.shape[2] < 3 or data.dtype not in (np.uint8, np.uint16):
            raise InputError(f"{where}: expected an 8- or 16-bit RGB image, got {data.dtype} {data.shape}")
        data = data[..., :3]
    scale = 255.0 if data.dtype == np.uint8 else 65535.0
    linear = srgb_to_linear(data / scale).astype(np.float32)
    return Texture(name=ref, texels=np.ascontiguousarray(linear))


@dataclass(frozen=True)
class SceneGeometry:
    scene: Scene
    meshes: tuple[TriangleMesh, ...]
    textures: dict[str, Texture]  # by material name
    digest: str  # content hash of everything the renderers see

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.min([m.positions.min(axis=0) for m in self.meshes], axis=0)
        hi = np.max([m.positions.max(axis=0) for m in self.meshes], axis=0)
        return lo, hi


def _digest(scene: Scene, meshes, textures) -> str:
    h = hashlib.sha256(scene.model_dump_json().encode())
    for m in meshes:
        for arr in (m.positions, m.normals, m.uvs, m.indices):
            h.update(arr.tobytes())
    for name in sorted(textures):
        h.update(name.encode())
        h.update(textures[name].texels.tobytes())
    return h.hexdigest()


_GEOMETRY_CACHE: dict[tuple[str, str], SceneGeometry] = {}


def build_geometry(scene: Scene) -> SceneGeometry:
    """Bake every mesh and texture of the scene (cached: both renderers of a process share one copy)."""
    key = (scene.model_dump_json(), str(scene.base_dir))
    if key not in _GEOMETRY_CACHE:
        if len(_GEOMETRY_CACHE) >= 8:
            _GEOMETRY_CACHE.pop(next(iter(_GEOMETRY_CACHE)))
        _GEOMETRY_CACHE[key] = _build(scene)
    return _GEOMETRY_CACHE[key]


def _build(scene: Scene) -> SceneGeometry:
    meshes = tuple(build_mesh(scene, spec) for spec in scene.meshes)
    textures = {
        name: load_texture(scene, name, mat.albedo_texture)
        for name, mat in scene.materials.items()
        if mat.albedo_texture is not None
    }
    return SceneGeometry(scene=scene, meshes=meshes, textures=textures, digest=_digest(scene, meshes, textures))
