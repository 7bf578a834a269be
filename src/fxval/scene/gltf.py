"""glTF 2.0 (.gltf with .bin, .glb) as primitives with their materials, read and checked as untrusted input
by :mod:`fxval.scene.gltf_input`.

Every primitive of every mesh of the default scene's node tree (node transforms applied) is one
:class:`~fxval.scene.files.Primitive`. Materials map onto fxval's Lambert + normalised Blinn-Phong model by
one rule, applied to both renderers alike (they read the same :class:`~fxval.scene.model.Material`):

* diffuse albedo = base colour x (1 - metallic) (``baseColorFactor`` times ``baseColorTexture``, sRGB);
* specular = 0.04 x (1 - metallic) + base colour factor x metallic (the texture does not tint it);
* Blinn-Phong exponent n = 2 / roughness^4 - 2, clamped to [1, 10000] (roughness^2 is the GGX alpha, and
  2 / alpha^2 - 2 the exponent whose lobe has the same width, after Walter et al. 2007);
* ``alphaMode`` MASK is an alpha test of the base colour's alpha (texture x factor) against ``alphaCutoff``
  on both sides; BLEND is approximated by the same test at 0.5 (fxval has no transparency), with a warning;
* ``doubleSided`` false is approximated as two-sided: both renderers shade every face on both sides;
* texture coordinates of set 0 with the base colour texture's sampler: REPEAT or CLAMP_TO_EDGE, the same on
  both axes (Mitsuba's bitmap has one wrap mode); its filters are fxval's own (trilinear, anisotropic);
* ignored: normal, occlusion and metallic-roughness textures (their factors are used), cameras and
  KHR_lights_punctual (a scene file's camera and spotlights are used).

Refused, with one line naming the file and what: emission, shading extensions (KHR_materials_*,
KHR_texture_transform), compressed geometry or images, other texture coordinate sets, mirrored wrap,
sparse accessors, points and lines.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.imageio import read_pixels
from fxval.scene.files import MASK_FROM_OPACITY, FileMaterial, Primitive, note_read, where_of
from fxval.scene.gltf_input import MAX_INSTANCED_PRIMITIVES, GltfFile, quoted
from fxval.scene.limits import TRIANGLES as TRIANGLE_LIMIT

COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
WRAPS = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
IGNORED_EXTENSIONS = {"KHR_lights_punctual", "KHR_mesh_quantization"}


def roughness_to_exponent(roughness: float) -> float:
    """The Blinn-Phong exponent of a metallic-roughness material (see the module's rule)."""
    r4 = max(float(roughness), 0.0) ** 4
    return 10000.0 if r4 < 2.0 / 10002.0 else float(np.clip(2.0 / r4 - 2.0, 1.0, 10000.0))


def warn(message: str) -> None:
    print(f"fxval: warning: {message}", file=sys.stderr)


class _Reader:
    def __init__(self, path: Path, spec):
        self.path, self.spec, self.where = path, spec, where_of(spec)
        note_read(path)
        self.file = GltfFile(path, self.where)  # every index, accessor and bufferView checked here
        self.gltf = self.file.doc
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}
        self._check_extensions()

    def fail(self, what: str) -> InputError:
        return InputError(f"{self.where}: {what}")

    def _check_extensions(self) -> None:
        used = set(self.gltf.extensionsUsed) | set(self.gltf.extensionsRequired)
        refused = sorted(e for e in used if e not in IGNORED_EXTENSIONS)
        if refused:
            raise self.fail(f"uses the extension {refused[0]}, which fxval does not support (it changes shading, "
                            "geometry or images; supported: core glTF 2.0, KHR_lights_punctual is ignored)")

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
        named = what if img.uri is None else f"{what} ({'a data uri' if img.uri.startswith('data:') else img.uri})"
        return read_pixels(data, f"{self.where}: {named}")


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
    if "NORMAL" in attrs:
        normals = reader.accessor(attrs["NORMAL"])[:, :3]
        det = np.linalg.det(matrix[:3, :3])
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
    return Primitive(f"{name}.{p_index}", positions, faces, uvs, normals,
                     None if prim.material is None else material_name(reader.gltf, prim.material))


def material_name(gltf, index: int) -> str:
    return gltf.materials[index].name or f"material{index}"


def _texture(reader: _Reader, ref, where: str) -> tuple[np.ndarray, str]:
    if (ref.texCoord or 0) != 0:
        raise reader.fail(f"{where} uses texture coordinate set {ref.texCoord}; fxval reads set 0 only")
    tex = reader.gltf.textures[ref.index]
    if tex.source is None:
        raise reader.fail(f"{where}: textures[{ref.index}] has no image source")
    wrap = "repeat"
    if tex.sampler is not None:
        s = reader.gltf.samplers[tex.sampler]
        ws, wt = WRAPS.get(s.wrapS or 10497), WRAPS.get(s.wrapT or 10497)
        if ws != wt or ws == "mirror" or ws is None:
            raise reader.fail(f"{where}: sampler wrap modes ({s.wrapS}, {s.wrapT}) are not supported (fxval "
                              "takes REPEAT or CLAMP_TO_EDGE, the same on both axes)")
        wrap = ws
    return reader.image(tex.source), wrap


def _material(reader: _Reader, index: int) -> FileMaterial:
    from fxval.scene.load import validated
    from fxval.scene.model import Material

    m = reader.gltf.materials[index]
    where = f"materials[{index}] ('{material_name(reader.gltf, index)}')"
    if any(m.emissiveFactor or []) or m.emissiveTexture is not None:
        raise reader.fail(f"{where} is emissive; fxval models no emission (the scene's spotlights light it)")
    pbr = m.pbrMetallicRoughness
    base = list(pbr.baseColorFactor) if pbr and pbr.baseColorFactor else [1.0, 1.0, 1.0, 1.0]
    metallic = 1.0 if pbr is None or pbr.metallicFactor is None else float(pbr.metallicFactor)
    roughness = 1.0 if pbr is None or pbr.roughnessFactor is None else float(pbr.roughnessFactor)
    diffuse = [float(np.clip(c * (1.0 - metallic), 0.0, 1.0)) for c in base[:3]]
    fields = {"specular": [float(np.clip(0.04 * (1.0 - metallic) + c * metallic, 0.0, 1.0)) for c in base[:3]],
              "exponent": roughness_to_exponent(roughness)}
    image = None
    if pbr is not None and pbr.baseColorTexture is not None:
        image, fields["wrap"] = _texture(reader, pbr.baseColorTexture, where)
        fields.update(albedo_texture=f"{reader.spec.file}#{where}", albedo_factor=diffuse)
        mode = m.alphaMode or "OPAQUE"
        if mode == "BLEND":
            warn(f"{reader.where}: {where} has alphaMode BLEND, approximated as MASK at {MASK_FROM_OPACITY}")
        if mode != "OPAQUE":
            cutoff = MASK_FROM_OPACITY if mode == "BLEND" or m.alphaCutoff is None else float(m.alphaCutoff)
            fields["alpha_cutoff"] = min(max(cutoff, 1e-6), 1.0)
    else:
        fields["albedo"] = diffuse
    return FileMaterial(validated(Material, fields, f"{reader.where} {where}"), image, None, float(base[3]))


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
    overridden = set(spec.materials)
    materials = {names[i]: _material(reader, i) for i in sorted(used) if names[i] not in overridden}
    if not prims:
        raise reader.fail("holds no triangles (no mesh in its scene's nodes)")
    return prims, materials

