"""Mesh files as primitives with their materials: OBJ (with MTL), PLY and the other formats trimesh reads;
glTF through :mod:`fxval.scene.gltf`.

Each primitive is one material's triangles in the object space of the scene's mesh entry (the file's own
node transforms applied; the entry's ``transform`` is applied later, with the procedural shapes'). Texture
coordinates follow the renderers' convention, v = 0 at the top row of the image (glTF's): OBJ and PLY put
v = 0 at the bottom, so their v is flipped here, once.

OBJ materials (MTL) map onto fxval's model directly: ``Kd`` is the albedo (the factor of ``map_Kd`` when
there is one), ``Ks`` the specular colour, ``Ns`` the Blinn-Phong exponent (clamped to [1, 10000]). Opacity
(``map_d``, else ``map_Kd``'s alpha, times ``d``) is an alpha test at 0.5: a Blinn-Phong material has no
transparency on either side (only glTF's BLEND, a metallic-roughness material, is blended), so a dissolve
below 1/2 removes the surface and one above keeps it whole.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.imageio import pillow_pixels
from fxval.inputfiles import file_problem, path_inside

GLTF_SUFFIXES = (".gltf", ".glb")
MAX_NAMED_FILE_BYTES = 2**30  # an MTL file or a texture an OBJ's MTL names (a glTF's images have the same bound)
MASK_FROM_OPACITY = 0.5  # the alpha test of MTL opacity (a documented approximation) and glTF MASK's default


@dataclass
class Primitive:
    """Triangles of one material: positions (V, 3) float64, faces (M, 3), uvs (V, 2) or per corner
    (M, 3, 2) or None (planar ones are made), normals (V, 3) or None (creased ones are made), the file's
    material name (None: the entry's ``material``)."""

    name: str
    positions: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    normals: np.ndarray | None = None
    material: str | None = None
    tangents: np.ndarray | None = None  # (V, 4): xyz and the bitangent's sign w (glTF's TANGENT), or None


@dataclass
class FileMaterial:
    """A material a file declares, in fxval's model, and its textures' pixels (as stored).

    A :class:`~fxval.scene.model.Material`'s texture is ``image`` (with ``alpha_image`` and ``dissolve``); a
    :class:`~fxval.scene.model.MetallicRoughness`'s are ``slot_images``, by slot name
    (:data:`~fxval.scene.model.TEXTURE_SLOTS`), one for each slot the material has.
    """

    material: object  # fxval.scene.model.Material or MetallicRoughness
    image: np.ndarray | None = None
    alpha_image: np.ndarray | None = None  # a separate opacity image (MTL map_d)
    dissolve: float = 1.0  # a uniform opacity factor (MTL d)
    slot_images: dict[str, np.ndarray] = field(default_factory=dict)


_READS: ContextVar[list[Path] | None] = ContextVar("fxval_scene_reads", default=None)


def note_read(path) -> None:
    """Note that the bake read the file ``path``: the baked scene's cache (:mod:`fxval.scene.baked`) checks
    the content of every such file before it trusts an entry."""
    reads = _READS.get()
    if reads is not None:
        reads.append(Path(path).resolve())


@contextlib.contextmanager
def recording_reads() -> Iterator[list[Path]]:
    """The files noted by :func:`note_read` while the block runs (mesh files, their buffers, MTL files and
    textures), in the order read."""
    reads: list[Path] = []
    token = _READS.set(reads)
    try:
        yield reads
    finally:
        _READS.reset(token)


@dataclass(frozen=True)
class FileNote:
    """Something of a mesh file that fxval does not use, one per kind and file (printed once at load as
    ``fxval: warning: WHERE: TEXT``): ``kind`` names it briefly (``"extension KHR_materials_clearcoat"``,
    ``"texture coordinate sets"``, ``"doubleSided false"``...), ``names`` the materials (or meshes) it
    concerns, all of them (the line shows a few)."""

    where: str
    kind: str
    text: str
    names: tuple[str, ...] = ()

    @property
    def line(self) -> str:
        return f"fxval: warning: {self.where}: {self.text}"


_NOTES: ContextVar[list[FileNote] | None] = ContextVar("fxval_scene_notes", default=None)


def note_unused(note: FileNote) -> None:
    """Keep ``note`` for the :func:`recording_notes` block that runs, or, outside one, print its warning
    line on stderr now."""
    notes = _NOTES.get()
    if notes is not None:
        notes.append(note)
    else:
        print_notes([note])


def print_notes(notes: list[FileNote]) -> None:
    """Each note's warning line on stderr, in order."""
    import sys

    for note in notes:
        print(note.line, file=sys.stderr)


@contextlib.contextmanager
def recording_notes() -> Iterator[list[FileNote]]:
    """The :class:`FileNote` s of the mesh files read while the block runs, in the order noted, kept and not
    printed: the caller prints them (:func:`print_notes`) once the whole scene has loaded, so that bad input
    found later is still one line, and keeps them with the bake (``fxval scene`` lists them; a scene loaded
    from the baked cache reads no file)."""
    notes: list[FileNote] = []
    token = _NOTES.set(notes)
    try:
        yield notes
    finally:
        _NOTES.reset(token)


def confined_file(folder: Path, name: str, where: str) -> Path:
    """The regular file ``name`` (as a mesh file writes it: a path relative to its folder) names inside
    ``folder`` (a real path), within :data:`MAX_NAMED_FILE_BYTES`, or an :class:`InputError` starting with
    ``where``: an absolute path, a path whose real path (symbolic links followed) leaves ``folder``, a
    missing file, a folder, a pipe or device, or a file too large. The same rule as a glTF's URIs."""
    real = path_inside(folder, name, where, owner="mesh file")
    problem = file_problem(real)
    if problem is not None:
        raise InputError(f"{where}: {problem}")
    size = real.stat().st_size
    if size > MAX_NAMED_FILE_BYTES:
        raise InputError(f"{where}: {size} bytes, more than fxval's limit of {MAX_NAMED_FILE_BYTES}")
    return real


def _confined_resolver(path: Path, where: str):
    """trimesh's resolver of the files a mesh file names (an OBJ's MTL, the MTL's textures), reading only
    what :func:`confined_file` allows and noting each file read. trimesh swallows every exception its
    resolver raises (it renders the mesh without the material), so the first refusal is kept in
    ``refusal`` for the caller to raise (trimesh is imported here, not at the top: a run whose scenes are
    baked never loads it)."""
    import trimesh

    class ConfinedResolver(trimesh.resolvers.FilePathResolver):
        refusal: InputError | None = None
        mtl: str | None = None

        def __getitem__(self, name: str):  # how trimesh asks for the OBJ's mtllib
            data = self.fetch(name, f"{where}: mtllib '{name}'")
            self.mtl = name
            return data

        def get(self, name: str):  # how trimesh asks for an MTL's map_Kd
            return self.fetch(name, f"{where}: its MTL '{self.mtl}' map_Kd '{name}'")

        def fetch(self, name: str, what: str) -> bytes:
            try:
                file = confined_file(Path(os.path.realpath(self.parent)), name.strip(), what)
                with open(file, "rb") as f:
                    data = f.read(MAX_NAMED_FILE_BYTES)
            except InputError as err:
                self.refusal = self.refusal or err
                raise FileNotFoundError(name) from None
            except OSError as err:
                self.refusal = self.refusal or InputError(f"{what}: cannot be read ({err.strerror})")
                raise FileNotFoundError(name) from None
            note_read(file)
            return data

    return ConfinedResolver(str(path))


def where_of(spec) -> str:
    return f"mesh '{spec.name}' file '{spec.file}'"


def read_file_mesh(scene, spec) -> tuple[list[Primitive], dict[str, FileMaterial]]:
    """The primitives and materials of a file mesh entry."""
    path = scene.resolve(spec.file)
    problem = file_problem(path)
    if problem is not None:
        raise InputError(f"{where_of(spec)}: {problem} ({path})")
    if path.suffix.lower() in GLTF_SUFFIXES:
        from fxval.scene.gltf import read_gltf

        return read_gltf(path, spec)
    return _read_trimesh(path, spec)


def _trimesh_load(path: Path, spec):
    import trimesh

    note_read(path)
    resolver = _confined_resolver(path, where_of(spec))
    try:
        loaded = trimesh.load(str(path), force="scene", process=False, resolver=resolver)
    except Exception as err:  # trimesh raises many kinds; the user needs the file and the reason
        reason = f"{type(err).__name__}: {' '.join(str(err).split())}"  # one line, whatever trimesh says
        if isinstance(err, ImportError) and not _is_utf8(path):
            # trimesh reaches for charset_normalizer (not installed) to guess the encoding of non-UTF-8 text
            reason = "binary data or text that is not UTF-8"
        raise InputError(f"{where_of(spec)}: cannot be read as a mesh ({reason})") from None
    if resolver.refusal is not None:
        raise resolver.refusal
    return loaded


def _is_utf8(path: Path) -> bool:
    try:
        path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return True


def _read_trimesh(path: Path, spec) -> tuple[list[Primitive], dict[str, FileMaterial]]:
    import trimesh

    loaded = _trimesh_load(path, spec)
    prims, materials = [], {}
    for node in loaded.graph.nodes_geometry:
        transform, geom_name = loaded.graph[node]
        geom = loaded.geometry[geom_name]
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        verts = np.asarray(geom.vertices, dtype=np.float64)
        if verts.ndim == 2 and verts.shape[1] == 3 and not np.allclose(transform, np.identity(4)):
            verts = trimesh.transformations.transform_points(verts, transform)
        uv = getattr(geom.visual, "uv", None)
        uvs = None
        if uv is not None and len(uv) == len(verts):
            uvs = np.asarray(uv, dtype=np.float64)
            if uvs.ndim == 2 and uvs.shape[1] == 2:
                uvs = np.stack([uvs[:, 0], 1.0 - uvs[:, 1]], axis=1)  # v = 0 at the image's top (see above)
        mat = getattr(geom.visual, "material", None)
        name = _mtl_material(mat, path, spec, materials) if hasattr(mat, "kwargs") and "kd" in mat.kwargs else None
        prims.append(Primitive(str(geom_name), verts, np.asarray(geom.faces), uvs, None, name))
    if not prims:
        raise InputError(f"{where_of(spec)}: holds no triangles")
    return prims, materials


def _mtl_material(mat, path: Path, spec, materials: dict) -> str:
    """An MTL material (trimesh's SimpleMaterial, its MTL keys in ``kwargs``) in fxval's model."""
    from fxval.scene.load import validated
    from fxval.scene.model import Material

    name = str(mat.name)
    if name in materials:
        return name
    kw = mat.kwargs
    kd = [float(c) for c in np.ravel(kw["kd"])[:3]]
    image = None
    if getattr(mat, "image", None) is not None:
        image = pillow_pixels(mat.image, f"{where_of(spec)} material '{name}' texture")
    alpha_image = None
    if "map_d" in kw:
        from fxval.scene.textures import read_image

        map_d = " ".join(kw["map_d"])
        where = f"{where_of(spec)} material '{name}' map_d '{map_d}'"
        alpha_image = read_image(confined_file(Path(os.path.realpath(path.parent)), map_d, where), where)
    dissolve = float(np.ravel(kw.get("d", [1.0]))[0])
    masked = image is not None and (alpha_image is not None or dissolve < 1.0 or _has_alpha(image))
    fields = {"specular": [float(c) for c in np.ravel(kw.get("ks", [0.0, 0.0, 0.0]))[:3]],
              "exponent": float(np.clip(float(np.ravel(kw.get("ns", [32.0]))[0]), 1.0, 10000.0))}
    if image is not None:
        fields.update(albedo_texture=f"{spec.file}#{name}", albedo_factor=kd)
        if masked:
            fields["alpha_cutoff"] = MASK_FROM_OPACITY
    else:
        fields["albedo"] = kd
    materials[name] = FileMaterial(validated(Material, fields, f"{where_of(spec)} material '{name}'"),
                                   image, alpha_image, dissolve)
    return name


def _has_alpha(image: np.ndarray) -> bool:
    return image.ndim == 3 and image.shape[2] in (2, 4) and bool(np.any(image[..., -1] < np.iinfo(image.dtype).max))
