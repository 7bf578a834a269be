"""glTF 2.0 (.gltf with .bin, .glb) as primitives with their materials, read and checked as untrusted input
by :mod:`fxval.scene.gltf_input`.

Every primitive of every mesh of the default scene's node tree (node transforms applied) is one
:class:`~fxval.scene.files.Primitive`, with its TANGENT attribute where it has one and normals (xyz
transformed as a direction and renormalised, w the sign of the bitangent, flipped where the node's matrix
mirrors; ignored without normals, as the specification says). Every material is glTF's own metallic-roughness
model, :class:`~fxval.scene.model.MetallicRoughness` (never Blinn-Phong), with the specification's default
for every absent value: ``baseColorFactor`` [1, 1, 1, 1], ``metallicFactor`` 1, ``roughnessFactor`` 1 (a
factor multiplies its texture: an absent one means "what the texture says"), normal ``scale`` 1, occlusion
``strength`` 1, ``emissiveFactor`` 0 (an emissive texture without a factor emits nothing, so it is not
read), ``alphaMode`` OPAQUE and ``alphaCutoff`` 0.5 (for MASK). Each texture is a
:class:`~fxval.scene.model.TextureSlot` (``FILE#images[N]``, its sampler's wrap, its KHR_texture_transform)
whose stored pixels are the :class:`~fxval.scene.files.FileMaterial`'s ``slot_images``.

Implemented: KHR_texture_transform, KHR_materials_emissive_strength, KHR_mesh_quantization. What else a
file holds is ONE warning line per kind at load (:class:`~fxval.scene.files.FileNote`, naming the materials
it concerns): each other extension it uses, textures on texture coordinate sets other than 0 (not read: the
factors alone apply), sampler filters (fxval's are its own: trilinear, anisotropic), cameras, animations,
skins, morph targets and ``doubleSided`` false (every face is shaded on both sides).

``alphaMode`` BLEND is rendered as transparency, the same on both sides: the surface is composited "over" what
lies behind it with coverage alpha = the base colour's alpha (texture alpha x ``baseColorFactor``'s alpha,
linear), pixel = alpha x its own shading + (1 - alpha) x what lies behind. A BLEND surface casts no shadow and
occludes no AO ray; it is not in the realtime G-buffer (SSAO, the interior mask and the G-buffer product see
what is behind it). The realtime side sorts BLEND meshes back to front per object, by the distance of each
mesh's bounding-box centre from the camera, and within a mesh puts the triangles that face the camera over
those that face away (exact for a convex closed mesh; interleaved meshes and a non-convex mesh's own
overlaps are the approximation); the reference is exact (stochastic transparency, which converges to the
composite in any order). See :class:`~fxval.scene.model.MetallicRoughness`.

Refused, with one line naming the file and what: an extension in ``extensionsRequired`` that fxval does
not implement, compressed geometry or images, mirrored or mixed wrap modes, sparse accessors, points and
lines.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from fxval.errors import InputError
from fxval.imageio import read_pixels
from fxval.scene.files import MASK_FROM_OPACITY, FileMaterial, FileNote, Primitive, note_read, note_unused, where_of
from fxval.scene.gltf_input import (MAX_INSTANCED_PRIMITIVES, EmissiveStrength, GltfFile, TextureTransform,
                                    first_problem, quoted)
from fxval.scene.limits import TRIANGLES as TRIANGLE_LIMIT

COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
WRAPS = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
TRANSFORM, EMISSIVE_STRENGTH, QUANTIZATION = ("KHR_texture_transform", "KHR_materials_emissive_strength",
                                              "KHR_mesh_quantization")
SUPPORTED_EXTENSIONS = (TRANSFORM, EMISSIVE_STRENGTH, QUANTIZATION)
# What an extension fxval does not implement changes, for its warning line (others: "ignored").
IGNORED_BECAUSE = {"KHR_lights_punctual": "the scene file's spotlights light the scene",
                   "KHR_materials_unlit": "shaded as lit metallic-roughness materials",
                   "KHR_texture_basisu": "its textures' fallback images are read",
                   "EXT_texture_webp": "its textures' fallback images are read",
                   "KHR_draco_mesh_compression": "its primitives' uncompressed accessors are read",
                   "EXT_meshopt_compression": "its uncompressed fallback buffers are read"}
SHOWN_NAMES = 3  # materials named in a warning line, then "and N more"
SLOT_KEYS = {"base_color": "pbrMetallicRoughness.baseColorTexture",
             "metallic_roughness": "pbrMetallicRoughness.metallicRoughnessTexture",
             "normal": "normalTexture", "occlusion": "occlusionTexture", "emissive": "emissiveTexture"}


def named(names) -> str:
    """A few names in quotes, then "and N more": ``'a', 'b', 'c' and 4 more``."""
    names = list(dict.fromkeys(names))
    shown = ", ".join(f"'{n}'" for n in names[:SHOWN_NAMES])
    return shown + (f" and {len(names) - SHOWN_NAMES} more" if len(names) > SHOWN_NAMES else "")


def extensions_of(obj) -> dict:
    """The ``extensions`` object of a glTF object (kept unchecked by :mod:`fxval.scene.gltf_input`), or {}
    when it has none or it is not an object."""
    value = (getattr(obj, "model_extra", None) or {}).get("extensions") if obj is not None else None
    return value if isinstance(value, dict) else {}


class _Reader:
    def __init__(self, path: Path, spec):
        self.path, self.spec, self.where = path, spec, where_of(spec)
        note_read(path)
        self.file = GltfFile(path, self.where)  # every index, accessor and bufferView checked here
        self.gltf = self.file.doc
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}
        self._images: dict[int, np.ndarray] = {}
        self.unused: dict[str, tuple[str, list[str]]] = {}  # kind -> (text, names), in the order found
        self._check_extensions()

    def fail(self, what: str) -> InputError:
        return InputError(f"{self.where}: {what}")

    def _check_extensions(self) -> None:
        refused = [e for e in self.gltf.extensionsRequired if e not in SUPPORTED_EXTENSIONS]
        if refused:
            raise self.fail(f"requires the extension {refused[0]} (extensionsRequired), which fxval does not "
                            f"implement (it implements {', '.join(SUPPORTED_EXTENSIONS)} on core glTF 2.0)")

    def note(self, kind: str, text: str, name: str | None = None) -> None:
        """Note that the file holds ``kind`` (``text`` says what fxval does instead), for material or mesh
        ``name``; :meth:`warn_unused` prints one line per kind."""
        names = self.unused.setdefault(kind, (text, []))[1]
        if name is not None:
            names.append(name)

    def warn_unused(self) -> list[FileNote]:
        """One :class:`~fxval.scene.files.FileNote` per kind noted (:func:`~fxval.scene.files.note_unused`)."""
        notes = []
        for kind, (text, names) in self.unused.items():
            names = list(dict.fromkeys(names))
            on = f" (materials {named(names)})" if names else ""
            note = FileNote(self.where, kind, text.format(names=named(names), on=on), tuple(names))
            note_unused(note)
            notes.append(note)
        return notes

    def buffer(self, index: int) -> bytes:
        """Buffer ``index``'s declared bytes (a file or data URI shorter than its byteLength is refused)."""
        if index not in self._buffers:
            buf = self.gltf.buffers[index]
            if buf.uri is None:
                data = self.file.binary_chunk  # checked against byteLength with the document
            else:
                data = self.file.uri_bytes(buf.uri, f"buffers[{index}].uri", length=buf.byteLength)
                if len(data) < buf.byteLength:
                    raise self.fail(f"buffers[{index}].byteLength: {buf.byteLength} bytes, but {quoted(buf.uri, 40)} has "
                                    f"{len(data)}")
            self._buffers[index] = data[: buf.byteLength]
        return self._buffers[index]

    def view_bytes(self, index: int) -> tuple[bytes, int, int | None]:
        view = self.gltf.bufferViews[index]
        return self.buffer(view.buffer), view.byteOffset, view.byteStride

    def accessor(self, index: int) -> np.ndarray:
        """An accessor's elements as a read-only (count, width) array (float64 where normalized or float),
        decoded once per file: the primitives of every instance of a mesh share it. Its offsets, stride and
        bounds were checked with the document."""
        if index not in self._accessors:
            values = self._decode_accessor(index)
            values.flags.writeable = False
            self._accessors[index] = values
        return self._accessors[index]

    def _decode_accessor(self, index: int) -> np.ndarray:
        acc = self.gltf.accessors[index]
        where = f"accessors[{index}]"
        if acc.sparse is not None:
            raise self.fail(f"{where} is sparse, which fxval does not read")
        if acc.type not in WIDTHS:
            raise self.fail(f"{where} has component type {acc.componentType} / type {acc.type}")
        dtype, width = np.dtype(COMPONENTS[acc.componentType]).newbyteorder("<"), WIDTHS[acc.type]
        if acc.bufferView is None:
            return np.zeros((acc.count, width), dtype=np.float64)
        data, offset, stride = self.view_bytes(acc.bufferView)
        offset += acc.byteOffset
        element = dtype.itemsize * width
        stride = stride or element
        end = offset + stride * (acc.count - 1) + element
        raw = np.lib.stride_tricks.as_strided(np.frombuffer(data, dtype=np.uint8, count=end - offset, offset=offset),
                                              shape=(acc.count, element), strides=(stride, 1))
        out = np.ascontiguousarray(raw).view(dtype).reshape(acc.count, width)
        if dtype.kind == "f" and not np.all(np.isfinite(out)):
            raise self.fail(f"{where}: holds a NaN or infinite value")
        if acc.normalized and dtype.kind in "iu":
            top = float(np.iinfo(dtype).max)
            return np.maximum(out / top, -1.0)
        return out.astype(np.float64) if dtype.kind == "f" else out

    def image(self, index: int) -> np.ndarray:
        """The samples of image ``index``, as stored, read within the pixel budget
        (:func:`fxval.imageio.read_pixels`)."""
        img = self.gltf.images[index]
        what = f"images[{index}]"
        if img.uri is not None:
            data = self.file.uri_bytes(img.uri, f"{what}.uri")
        elif img.bufferView is not None:
            buf, offset, _ = self.view_bytes(img.bufferView)
            data = buf[offset:offset + self.gltf.bufferViews[img.bufferView].byteLength]
        else:
            raise self.fail(f"{what} has neither a uri nor a bufferView")
        label = what if img.uri is None else f"{what} ({'a data uri' if img.uri.startswith('data:') else img.uri})"
        return read_pixels(data, f"{self.where}: {label}")

    def image_once(self, index: int) -> np.ndarray:
        """:meth:`image`, read once per file (slots and materials share images; each is counted once in the
        pixel budget)."""
        if index not in self._images:
            self._images[index] = self.image(index)
        return self._images[index]


def _node_matrix(node) -> np.ndarray:
    if node.matrix is not None and len(node.matrix) == 16:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major in glTF
    import trimesh

    m = trimesh.transformations.translation_matrix(node.translation or (0.0, 0.0, 0.0))
    if node.rotation is not None:
        x, y, z, w = node.rotation
        m = m @ trimesh.transformations.quaternion_matrix([w, x, y, z])
    if node.scale is not None:
        m = m @ np.diag([*node.scale, 1.0])
    return m


def _mesh_instances(reader: _Reader) -> list[tuple[int, np.ndarray]]:
    """(mesh index, world matrix) of every node of the default scene (all root nodes if there is none); the
    node hierarchy was checked to be trees, and each scene to list a root once, so each node is visited once."""
    gltf = reader.gltf
    if gltf.scenes:
        roots = list(gltf.scenes[gltf.scene or 0].nodes or [])
    else:
        children = {c for n in gltf.nodes for c in (n.children or [])}
        roots = [i for i in range(len(gltf.nodes)) if i not in children]
    out, stack = [], [(i, np.identity(4)) for i in roots]
    while stack:
        index, parent = stack.pop()
        node = gltf.nodes[index]
        if node.matrix is None and node.translation is None and node.rotation is None and node.scale is None:
            m = parent  # no transform of its own: most nodes of a large hierarchy
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                m = parent @ _node_matrix(node)
            if not np.all(np.isfinite(m)):
                raise reader.fail(f"nodes[{index}]: its transform, with its parents', is not finite (it overflows)")
        if node.mesh is not None:
            out.append((node.mesh, m))
        stack.extend((c, m) for c in (node.children or []))
    return out


TRIANGLES, STRIP, FAN = 4, 5, 6


def _faces(mode: int, idx: np.ndarray, where: str, reader) -> np.ndarray:
    if mode == TRIANGLES:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    if mode == STRIP and len(idx) >= 3:
        k = np.arange(len(idx) - 2)
        even = (k % 2 == 0)[:, None]
        return np.where(even, np.stack([idx[k], idx[k + 1], idx[k + 2]], 1), np.stack([idx[k + 1], idx[k], idx[k + 2]], 1))
    if mode == FAN and len(idx) >= 3:
        k = np.arange(1, len(idx) - 1)
        return np.stack([np.full_like(k, idx[0]), idx[k], idx[k + 1]], axis=1)
    raise reader.fail(f"{where} has mode {mode} (points or lines); fxval renders triangles only")


def _primitive(reader: _Reader, mesh_index: int, p_index: int, prim, matrix: np.ndarray) -> Primitive:
    where = f"meshes[{mesh_index}].primitives[{p_index}]"
    attrs = prim.attributes
    if "POSITION" not in attrs:
        raise reader.fail(f"{where}.attributes: has no POSITION")
    positions = reader.accessor(attrs["POSITION"])[:, :3]
    count = len(positions)
    idx = reader.accessor(prim.indices)[:, 0].astype(np.int64) if prim.indices is not None else np.arange(count)
    if len(idx) and idx.max() >= count:
        raise reader.fail(f"{where}.indices: accessor {prim.indices} holds the index {idx.max()}, out of range "
                          f"(vertices: {count})")
    faces = _faces(TRIANGLES if prim.mode is None else prim.mode, idx, where, reader)
    with np.errstate(over="ignore", invalid="ignore"):
        positions = positions @ matrix[:3, :3].T + matrix[:3, 3]
    if not np.all(np.isfinite(positions)):
        raise reader.fail(f"{where}: its positions overflow under its nodes' transforms")
    normals = None
    det = np.linalg.det(matrix[:3, :3])
    if "NORMAL" in attrs:
        normals = reader.accessor(attrs["NORMAL"])[:, :3]
        if det == 0.0:  # a zero scale: no direction survives, so the renderers make creased normals
            normals = None
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                normals = normals @ np.linalg.inv(matrix[:3, :3])
            if not np.all(np.isfinite(normals)):
                normals = None
        if det < 0:
            faces = faces[:, ::-1]
    uvs = reader.accessor(attrs["TEXCOORD_0"])[:, :2] if "TEXCOORD_0" in attrs else None  # v = 0 at the top
    name = reader.gltf.meshes[mesh_index].name or f"mesh{mesh_index}"
    tangents = None
    if "TANGENT" in attrs and normals is not None:  # without normals, the file's tangents are ignored (spec)
        tangents = file_tangents(reader.accessor(attrs["TANGENT"]), matrix[:3, :3], det)
        if tangents is None:
            reader.note("tangents", "primitives {names} have zero-length tangents: ignored (tangents are "
                        "generated from their normals and texture coordinates)", f"{name}.{p_index}")
    if (getattr(prim, "model_extra", None) or {}).get("targets"):
        reader.note("morph targets", "morph targets of meshes {names} are ignored (the base shape is drawn)", name)
    return Primitive(f"{name}.{p_index}", positions, faces, uvs, normals,
                     None if prim.material is None else material_name(reader.gltf, prim.material), tangents)


def file_tangents(raw: np.ndarray, linear: np.ndarray, det: float) -> np.ndarray | None:
    """A TANGENT accessor's (V, 4) values in world space: xyz transformed by the node's ``linear`` part as
    a direction and renormalised, w the bitangent's sign (+1 or -1), flipped where ``det`` < 0 (a mirror
    turns the frame's handedness); None where a tangent is zero or does not survive the transform."""
    if det == 0.0:
        return None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        xyz = raw[:, :3] @ linear.T
        length = np.linalg.norm(xyz, axis=1, keepdims=True)
        unit = xyz / length
    if not np.all(np.isfinite(unit)) or np.any(length < 1e-30):
        return None
    w = np.where(raw[:, 3] >= 0.0, 1.0, -1.0) * (-1.0 if det < 0 else 1.0)
    return np.concatenate([unit, w[:, None]], axis=1)


def material_name(gltf, index: int) -> str:
    return gltf.materials[index].name or f"material{index}"


def _slot(reader: _Reader, ref, key: str, where: str, material: str):
    """The :class:`~fxval.scene.model.TextureSlot` fields and stored pixels of textureInfo ``ref`` (at
    ``where.key``), or None where it samples a texture coordinate set other than 0 (noted, not read)."""
    path = f"{where}.{key}"
    transform = _extension(reader, ref, TRANSFORM, TextureTransform, path)
    tex_coord = ref.texCoord if transform is None or transform.texCoord is None else transform.texCoord
    if tex_coord != 0:
        reader.note("texture coordinate sets", "textures of materials {names} on texture coordinate sets other "
                    "than 0 are ignored (fxval reads TEXCOORD_0 only; their factors alone apply)", material)
        return None
    tex = reader.gltf.textures[ref.index]
    if tex.source is None:
        raise reader.fail(f"{path}: textures[{ref.index}] has no image source")
    fields = {"image": f"{reader.spec.file}#images[{tex.source}]", "wrap": "repeat"}
    if tex.sampler is not None:
        s = reader.gltf.samplers[tex.sampler]
        ws, wt = WRAPS.get(s.wrapS or 10497), WRAPS.get(s.wrapT or 10497)
        if ws != wt or ws == "mirror" or ws is None:
            raise reader.fail(f"{path}: sampler wrap modes ({s.wrapS}, {s.wrapT}) are not supported (fxval "
                              "takes REPEAT or CLAMP_TO_EDGE, the same on both axes)")
        fields["wrap"] = ws
        if s.magFilter is not None or s.minFilter is not None:
            reader.note("sampler filters", "sampler filters of materials {names} are ignored (fxval filters "
                        "every texture its own way: trilinear, anisotropic)", material)
    if transform is not None:
        fields.update(offset=list(transform.offset), rotation=transform.rotation, scale=list(transform.scale))
    return fields, reader.image_once(tex.source)


def _extension(reader: _Reader, obj, name: str, model, where: str):
    """Extension ``name`` of glTF object ``obj`` checked by ``model``, or None where it has none."""
    value = extensions_of(obj).get(name)
    if value is None:
        return None
    if not isinstance(value, dict):
        raise reader.fail(f"{where}.extensions.{name}: must be an object (got {type(value).__name__})")
    try:
        return model.model_validate(value)
    except ValidationError as err:
        raise reader.fail(f"{where}.extensions.{name}.{first_problem(err)}") from None


def _material(reader: _Reader, index: int) -> FileMaterial:
    """glTF material ``index`` as a :class:`~fxval.scene.model.MetallicRoughness` (see the module), with
    its textures' stored pixels by slot."""
    from fxval.scene.load import validated
    from fxval.scene.model import MetallicRoughness

    m = reader.gltf.materials[index]
    name = material_name(reader.gltf, index)
    where = f"materials[{index}]"
    pbr = m.pbrMetallicRoughness
    base = list(pbr.baseColorFactor) if pbr is not None else [1.0, 1.0, 1.0, 1.0]
    fields = {"model": "metallic_roughness", "base_color": base[:3], "base_alpha": base[3],
              "metallic": 1.0 if pbr is None else pbr.metallicFactor,
              "roughness": 1.0 if pbr is None else pbr.roughnessFactor}
    strength = _extension(reader, m, EMISSIVE_STRENGTH, EmissiveStrength, where)
    emissive = [c * (1.0 if strength is None else strength.emissiveStrength) for c in m.emissiveFactor]
    fields["emissive"] = emissive
    refs = {"base_color": pbr and pbr.baseColorTexture, "metallic_roughness": pbr and pbr.metallicRoughnessTexture,
            "normal": m.normalTexture, "occlusion": m.occlusionTexture,
            "emissive": m.emissiveTexture if any(emissive) else None}  # times a zero factor: no light
    images = {}
    for slot, ref in refs.items():
        if ref is None:
            continue
        made = _slot(reader, ref, SLOT_KEYS[slot], where, name)
        if made is not None:
            fields[f"{slot}_texture"], images[slot] = made
    if "metallic_roughness_texture" not in fields and (pbr is None or "metallicFactor" not in pbr.model_fields_set):
        reader.note("metallic by default", "materials {names} give neither a metallicFactor nor a "
                    "metallicRoughnessTexture: the specification's default (1) draws them as bare metal", name)
    if m.normalTexture is not None:
        fields["normal_scale"] = m.normalTexture.scale
    if m.occlusionTexture is not None:
        fields["occlusion_strength"] = m.occlusionTexture.strength
    mode = m.alphaMode
    fields["alpha_mode"] = mode
    if mode == "MASK":  # BLEND has no cutoff: its alpha is coverage (see the module)
        cutoff = MASK_FROM_OPACITY if m.alphaCutoff is None else float(m.alphaCutoff)
        fields["alpha_cutoff"] = min(max(cutoff, 1e-6), 1.0)
    if not m.doubleSided:
        reader.note("doubleSided false", "materials {names} are single-sided (doubleSided false): drawn "
                    "two-sided, as fxval shades every face on both sides", name)
    for ext in extensions_of(m):
        if ext not in SUPPORTED_EXTENSIONS:
            _note_extension(reader, ext, name)
    for slot, ref in refs.items():
        for ext in extensions_of(ref):
            if ext not in SUPPORTED_EXTENSIONS:
                _note_extension(reader, ext, name)
    material = validated(MetallicRoughness, fields, f"{reader.where} {where} ('{name}')")
    return FileMaterial(material, slot_images=images)


def _note_extension(reader: _Reader, ext: str, name: str | None) -> None:
    shown = ext.replace("{", "{{").replace("}", "}}")  # the file's text, inside a format string
    reader.note(f"extension {ext}", f"the extension {shown} is not implemented: "
                f"{IGNORED_BECAUSE.get(ext, 'ignored')}" + "{on}", name)


def _note_document(reader: _Reader) -> None:
    """The unused kinds that are the document's, not a material's: cameras, animations, skins, and each
    extension it lists that fxval does not implement."""
    gltf = reader.gltf
    extra = gltf.model_extra or {}
    for key, text in (("cameras", "its {count} {key} {are} ignored (the scene file's camera is used)"),
                      ("animations", "its {count} {key} {are} ignored (the rest pose is drawn)"),
                      ("skins", "its {count} {key} {are} ignored (meshes are drawn unskinned, at their nodes)")):
        value = extra.get(key)
        if isinstance(value, list) and value:
            one = len(value) == 1
            reader.note(key, text.format(count=len(value), key=key[:-1] if one else key, are="is" if one else "are"))
    for ext in gltf.extensionsUsed:
        if ext not in SUPPORTED_EXTENSIONS:
            _note_extension(reader, ext, None)


def primitive_triangles(mode: int | None, corners: int) -> int:
    """The triangles a primitive of ``mode`` makes of ``corners`` indices (or vertices), as :func:`_faces`
    makes them; 0 for points and lines."""
    mode = TRIANGLES if mode is None else mode
    if mode == TRIANGLES:
        return corners // 3
    if mode in (STRIP, FAN):
        return max(corners - 2, 0)
    return 0


def check_instance_sizes(reader: _Reader, instances: list[tuple[int, np.ndarray]]) -> None:
    """Refuse, from the accessors' counts before any buffer is decoded, a scene whose mesh instances hold
    more than :data:`~fxval.scene.gltf_input.MAX_INSTANCED_PRIMITIVES` primitives, more triangles than
    ``FXVAL_MAX_TRIANGLES``, or more than three vertices per allowed triangle (each attribute of a vertex
    is decoded and transformed per instance: unused vertices cost as much as used ones)."""
    gltf = reader.gltf
    primitives = sum(len(gltf.meshes[mesh_index].primitives) for mesh_index, _ in instances)
    if primitives > MAX_INSTANCED_PRIMITIVES:
        raise reader.fail(f"its scene's {len(instances)} mesh instances hold {primitives} primitives, more than "
                          f"fxval's limit of {MAX_INSTANCED_PRIMITIVES}")
    per_mesh = []
    for mesh in gltf.meshes:
        vertices = triangles = 0
        for prim in mesh.primitives:
            count = gltf.accessors[prim.attributes["POSITION"]].count if "POSITION" in prim.attributes else 0
            corners = count if prim.indices is None else gltf.accessors[prim.indices].count
            vertices += count
            triangles += primitive_triangles(prim.mode, corners)
        per_mesh.append((vertices, triangles))
    vertices = sum(per_mesh[mesh_index][0] for mesh_index, _ in instances)
    triangles = sum(per_mesh[mesh_index][1] for mesh_index, _ in instances)
    TRIANGLE_LIMIT.check(triangles, f"{reader.where}: its scene's {len(instances)} mesh instances")
    limit = TRIANGLE_LIMIT.value()
    if vertices > 3 * limit:
        raise reader.fail(f"its scene's {len(instances)} mesh instances hold {vertices} vertices, more than three "
                          f"for each of the {limit} triangles allowed (set {TRIANGLE_LIMIT.variable} to raise it)")


def read_gltf(path: Path, spec) -> tuple[list[Primitive], dict[str, FileMaterial]]:
    """The primitives and materials of glTF file ``path`` of mesh entry ``spec``; what of the file fxval
    does not use is one warning line per kind (:func:`fxval.scene.files.recording_notes` keeps them)."""
    reader = _Reader(path, spec)
    gltf = reader.gltf
    instances = _mesh_instances(reader)
    check_instance_sizes(reader, instances)
    prims, used = [], set()
    for mesh_index, matrix in instances:
        for p_index, prim in enumerate(gltf.meshes[mesh_index].primitives):
            prims.append(_primitive(reader, mesh_index, p_index, prim, matrix))
            if prim.material is not None:
                used.add(prim.material)
    names = [material_name(gltf, i) for i in range(len(gltf.materials or []))]
    dupes = sorted(n for n, times in Counter(names).items() if times > 1)
    if dupes:
        raise reader.fail(f"two materials are named '{dupes[0]}' (a scene entry replaces materials by name)")
    overridden = set(spec.materials) if spec.material is None else set(names)  # an entry's material: all
    materials = {names[i]: _material(reader, i) for i in sorted(used) if names[i] not in overridden}
    if not prims:
        raise reader.fail("holds no triangles (no mesh in its scene's nodes)")
    _note_document(reader)
    reader.warn_unused()
    return prims, materials
