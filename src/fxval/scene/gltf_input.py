"""A glTF file as untrusted input: its container, JSON and URIs checked before any buffer is read.

A glTF downloaded from the internet is the normal case, so nothing in it is trusted. :class:`GltfFile`
reads a .gltf or .glb file within documented limits, parses its JSON and checks it against the glTF 2.0
rules fxval relies on, in one pass, before any buffer is touched: the types and ranges of every value fxval
reads (pydantic models of that subset), every index into another array, the node hierarchy (disjoint trees,
no cycles), and every accessor and bufferView (component types, strides, alignment, bounds inside its
buffer). A problem is one :class:`~fxval.errors.InputError` that names the file and the JSON path of the bad
value, e.g. ``meshes[3].primitives[0].attributes.POSITION: accessor 912 does not exist``.

URIs (:func:`resolve_uri`) resolve inside the glTF's own folder only: relative references, percent-decoded,
whose real path (symbolic links followed) stays inside the real path of that folder. ``data:`` URIs are
decoded base64 within the buffer limit; any other scheme (``file:``, ``http:``, ...) and absolute paths are
refused.

Limits, each checked before what it bounds is read: the JSON at most :data:`MAX_JSON_BYTES` (a .gltf file
or a .glb's JSON chunk) with at most :data:`MAX_JSON_CONTAINERS` objects and arrays and
:data:`MAX_JSON_SEPARATORS` commas; all buffers together at most :data:`MAX_BUFFER_BYTES` (each read only
up to its ``byteLength``), and an image file as large at most; an accessor at most
:data:`MAX_ACCESSOR_COUNT` elements; each top-level array (nodes, meshes, materials, textures, images,
accessors, ...) at most :data:`MAX_ARRAY_ITEMS` items and the meshes at most :data:`MAX_PRIMITIVES`
primitives together, counted before the document's values are checked. The mesh instances of the scene
(:mod:`fxval.scene.gltf`) hold at most :data:`MAX_INSTANCED_PRIMITIVES` primitives together and are bounded
by ``FXVAL_MAX_TRIANGLES``
(:data:`fxval.scene.limits.TRIANGLES`), counted from the accessors' counts before any buffer is decoded.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import re
import reprlib
import struct
from pathlib import Path
from typing import Annotated, Literal
from urllib.parse import unquote

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from fxval.errors import InputError
from fxval.inputfiles import file_problem, path_inside
from fxval.scene.files import note_read

MAX_JSON_BYTES = 64 * 2**20  # a .gltf file, or the JSON chunk of a .glb
MAX_JSON_CONTAINERS = 500_000  # objects and arrays in the JSON ('{' and '[' counted before parsing)
MAX_JSON_SEPARATORS = 5_000_000  # commas in the JSON: a bound on the number of values it holds
MAX_BUFFER_BYTES = 2**30  # all buffers together (.bin files, data URIs, a .glb's binary chunk), or one image
MAX_ACCESSOR_COUNT = 2**24  # elements of one accessor
MAX_ARRAY_ITEMS = 65_536  # items of each top-level array (nodes, meshes, materials, images, ...)
MAX_PRIMITIVES = 65_536  # primitives of all meshes together
# Primitives of all mesh instances of the scene together: each instance of each is a mesh baked and drawn on
# its own, so this bounds that work whatever the node tree multiplies.
MAX_INSTANCED_PRIMITIVES = 16_384

COMPONENT_SIZES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
FLOAT, UNSIGNED_INT = 5126, 5125
UNSIGNED_INDICES = (5121, 5123, 5125)
QUANTIZED = (5120, 5121, 5122, 5123)  # the integer components KHR_mesh_quantization allows for attributes
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
GLB_MAGIC, GLB_JSON, GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942
MAX_GLB_CHUNKS = 64  # JSON, binary, and chunks of extensions (ignored): a bound on the headers walked
URI_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")


class Strict(BaseModel):
    """A glTF object: the values fxval reads are typed and ranged strictly (no string for a number, no
    NaN); the keys fxval does not read (``extras``, ``extensions``, animation data) are kept unchecked."""

    model_config = ConfigDict(strict=True, extra="allow", allow_inf_nan=False)


Index = Annotated[int, Field(ge=0)]
Unit = Annotated[float, Field(ge=0.0, le=1.0)]


def fixed(item, n: int):
    return Annotated[list[item], Field(min_length=n, max_length=n)]


class Asset(Strict):
    version: str


class Scene(Strict):
    nodes: list[Index] = []
    name: str | None = None


class Node(Strict):
    mesh: Index | None = None
    children: list[Index] = []
    matrix: fixed(float, 16) | None = None
    translation: fixed(float, 3) | None = None
    rotation: fixed(float, 4) | None = None
    scale: fixed(float, 3) | None = None
    name: str | None = None


class MeshPrimitive(Strict):
    attributes: dict[str, Index]
    indices: Index | None = None
    material: Index | None = None
    mode: Annotated[int, Field(ge=0, le=6)] | None = None


class Mesh(Strict):
    primitives: Annotated[list[MeshPrimitive], Field(min_length=1)]
    name: str | None = None


class Accessor(Strict):
    bufferView: Index | None = None
    byteOffset: Index = 0
    componentType: Literal[5120, 5121, 5122, 5123, 5125, 5126]
    normalized: bool = False
    count: Annotated[int, Field(ge=1)]
    type: Literal["SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"]
    sparse: dict | None = None
    name: str | None = None


class BufferView(Strict):
    buffer: Index
    byteOffset: Index = 0
    byteLength: Annotated[int, Field(ge=1)]
    byteStride: Annotated[int, Field(ge=4, le=252, multiple_of=4)] | None = None
    name: str | None = None


class Buffer(Strict):
    uri: str | None = None
    byteLength: Annotated[int, Field(ge=1)]
    name: str | None = None


class TextureInfo(Strict):
    index: Index
    texCoord: Index = 0


class NormalTextureInfo(TextureInfo):
    scale: float = 1.0  # glTF 2.0: any number, default 1


class OcclusionTextureInfo(TextureInfo):
    strength: Unit = 1.0  # glTF 2.0: in [0, 1], default 1


class PbrMetallicRoughness(Strict):
    baseColorFactor: fixed(Unit, 4) = [1.0, 1.0, 1.0, 1.0]
    metallicFactor: Unit = 1.0
    roughnessFactor: Unit = 1.0
    baseColorTexture: TextureInfo | None = None
    metallicRoughnessTexture: TextureInfo | None = None


class Material(Strict):
    name: str | None = None
    pbrMetallicRoughness: PbrMetallicRoughness | None = None
    normalTexture: NormalTextureInfo | None = None
    occlusionTexture: OcclusionTextureInfo | None = None
    emissiveTexture: TextureInfo | None = None
    emissiveFactor: fixed(Unit, 3) = [0.0, 0.0, 0.0]
    alphaMode: Literal["OPAQUE", "MASK", "BLEND"] = "OPAQUE"
    alphaCutoff: Annotated[float, Field(ge=0.0)] | None = None
    doubleSided: bool = False


class TextureTransform(Strict):
    """``KHR_texture_transform`` on a textureInfo (its ``extensions`` object, checked when fxval reads it)."""

    offset: fixed(float, 2) = [0.0, 0.0]
    rotation: float = 0.0
    scale: fixed(float, 2) = [1.0, 1.0]
    texCoord: Index | None = None


class EmissiveStrength(Strict):
    """``KHR_materials_emissive_strength`` on a material."""

    emissiveStrength: Annotated[float, Field(ge=0.0)] = 1.0


class Texture(Strict):
    sampler: Index | None = None
    source: Index | None = None
    name: str | None = None


class Sampler(Strict):
    magFilter: Literal[9728, 9729] | None = None
    minFilter: Literal[9728, 9729, 9984, 9985, 9986, 9987] | None = None
    wrapS: Literal[33071, 33648, 10497] = 10497
    wrapT: Literal[33071, 33648, 10497] = 10497
    name: str | None = None


class Image(Strict):
    uri: str | None = None
    mimeType: str | None = None
    bufferView: Index | None = None
    name: str | None = None


class Document(Strict):
    """The glTF subset fxval reads, checked (see the module)."""

    asset: Asset | None = None
    extensionsUsed: list[str] = []
    extensionsRequired: list[str] = []
    scene: Index | None = None
    scenes: list[Scene] = []
    nodes: list[Node] = []
    meshes: list[Mesh] = []
    accessors: list[Accessor] = []
    bufferViews: list[BufferView] = []
    buffers: list[Buffer] = []
    materials: list[Material] = []
    textures: list[Texture] = []
    samplers: list[Sampler] = []
    images: list[Image] = []


FREE_KEYS = ("extras", "extensions")  # application data and extensions' own objects: any JSON


def null_path(data) -> str | None:
    """The JSON path of the first null in ``data`` outside ``extras`` and ``extensions`` (whose content is
    free), or None. glTF's schema allows null nowhere; the models would read it as an absent key."""
    stack = [((), data)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in FREE_KEYS}
            for key, item in value.items():
                if item is None:
                    return json_path((*loc, key))
            children = [(k, v) for k, v in value.items() if isinstance(v, (dict, list))]
        else:
            if None in value:  # a list: searched at C speed, as most lists are long lists of numbers
                return json_path((*loc, value.index(None)))
            children = [(i, v) for i, v in enumerate(value) if isinstance(v, (dict, list))]
        stack.extend(((*loc, k), v) for k, v in reversed(children))
    return None


def json_path(loc) -> str:
    """A pydantic error location as a JSON path: ``meshes[3].primitives[0].attributes.POSITION``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out


SHOWN = reprlib.Repr()
SHOWN.maxlevel, SHOWN.maxlist, SHOWN.maxdict, SHOWN.maxstring, SHOWN.maxother, SHOWN.maxlong = 2, 4, 3, 40, 40, 40


def shown(value) -> str:
    """``value`` as a short repr for a message (a long list or string is cut, never rendered whole)."""
    return SHOWN.repr(value)


def first_problem(err: ValidationError) -> str:
    """The first problem pydantic found, as ``path: what (got value)``."""
    e = err.errors()[0]
    msg = "required key is missing" if e["type"] == "missing" else re.sub(r" or instance of \w+", "", e["msg"])
    if e["type"] != "missing" and "input" in e:
        msg += f" (got {shown(e['input'])})"
    return f"{json_path(e['loc']) or 'the document'}: {msg}"


class GltfFile:
    """A checked glTF document and the binary chunk of a .glb (None for a .gltf or a .glb without one)."""

    def __init__(self, path: Path, where: str):
        self.path, self.where = Path(path), where
        self.folder = Path(os.path.realpath(self.path.parent))
        raw_json, self.binary_chunk = self._read_container()
        self.doc = self._parse(raw_json)
        check_references(self.doc, self.binary_chunk, self.fail)

    def fail(self, what: str) -> InputError:
        return InputError(f"{self.where}: {what}")

    def _read_container(self) -> tuple[bytes, bytes | None]:
        try:
            size = self.path.stat().st_size
            with open(self.path, "rb") as f:
                head = f.read(12)
                if head[:4] != GLB_MAGIC:
                    if size > MAX_JSON_BYTES:
                        raise self.fail(f"is {size} bytes, more than the {MAX_JSON_BYTES} bytes fxval reads as "
                                        "glTF JSON (keep large data in .bin buffers or a .glb)")
                    return head + f.read(MAX_JSON_BYTES), None
                return self._read_glb(f, head, size)
        except OSError as err:
            raise self.fail(f"cannot be read ({err.strerror})") from None

    def _read_glb(self, f, head: bytes, size: int) -> tuple[bytes, bytes | None]:
        """The JSON and binary chunks of a .glb, each length checked against the file before it is read."""
        if len(head) < 12:
            raise self.fail(f"is a truncated .glb ({size} bytes, the header alone is 12)")
        version, length = struct.unpack("<II", head[4:12])
        if version != 2:
            raise self.fail(f"is a .glb of container version {version}; fxval reads glTF 2.0")
        if length != size:
            raise self.fail(f"is a .glb whose header says {length} bytes, but the file has {size}")
        chunks, offset = [], 12
        while offset < length:
            if len(chunks) == MAX_GLB_CHUNKS:
                raise self.fail(f"is a .glb of more than {MAX_GLB_CHUNKS} chunks")
            if offset + 8 > length:
                raise self.fail(f"is a .glb with a truncated chunk header at byte {offset}")
            f.seek(offset)
            chunk_length, chunk_type = struct.unpack("<II", f.read(8))
            if chunk_length % 4 or offset + 8 + chunk_length > length:
                raise self.fail(f"is a .glb whose chunk {len(chunks)} (at byte {offset}) declares {chunk_length} "
                                f"bytes: {'not a multiple of 4' if chunk_length % 4 else 'past the end of the file'}")
            chunks.append((chunk_type, offset + 8, chunk_length))
            offset += 8 + chunk_length
        if not chunks or chunks[0][0] != GLB_JSON:
            raise self.fail("is a .glb whose first chunk is not JSON")
        if any(kind == GLB_BIN for kind, _, _ in chunks[2:]) or any(kind == GLB_JSON for kind, _, _ in chunks[1:]):
            raise self.fail("is a .glb with its chunks out of order (JSON first, then at most one binary chunk)")
        _, start, json_length = chunks[0]
        if json_length > MAX_JSON_BYTES:
            raise self.fail(f"is a .glb whose JSON chunk has {json_length} bytes, more than {MAX_JSON_BYTES}")
        f.seek(start)
        raw_json = f.read(json_length).rstrip(b"\x00")  # some writers pad the JSON with NULs, not spaces
        binary = None
        if len(chunks) > 1 and chunks[1][0] == GLB_BIN:
            _, start, bin_length = chunks[1]
            if bin_length > MAX_BUFFER_BYTES + 3:
                raise self.fail(f"is a .glb whose binary chunk has {bin_length} bytes, more than {MAX_BUFFER_BYTES}")
            f.seek(start)
            binary = f.read(bin_length)
        return raw_json, binary

    def _parse(self, raw: bytes) -> Document:
        containers, separators = raw.count(b"{") + raw.count(b"["), raw.count(b",")
        if containers > MAX_JSON_CONTAINERS or separators > MAX_JSON_SEPARATORS:
            raise self.fail(f"holds more JSON values than fxval reads ({containers} objects and arrays, at most "
                            f"{MAX_JSON_CONTAINERS}; {separators} commas, at most {MAX_JSON_SEPARATORS})")
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError as err:
            raise self.fail(f"its JSON is not UTF-8 text (byte {err.start})") from None
        try:
            data = json.loads(text)  # NaN and Infinity are parsed: the models refuse them where fxval reads them
        except json.JSONDecodeError as err:
            raise self.fail(f"is not valid JSON ({err.msg}, line {err.lineno} column {err.colno})") from None
        except RecursionError:
            raise self.fail("is not valid glTF JSON (nested too deeply)") from None
        except ValueError as err:  # an integer of more digits than Python converts
            raise self.fail(f"is not valid glTF JSON ({' '.join(str(err).split())[:120]})") from None
        if not isinstance(data, dict):
            raise self.fail(f"is not a glTF document (its JSON is {type(data).__name__}, not an object)")
        check_array_sizes(data, self.fail)
        null = null_path(data) if b"null" in raw else None
        if null is not None:
            raise self.fail(f"{null}: null is not a glTF value (leave the key out)")
        try:
            doc = Document.model_validate(data)
        except ValidationError as err:
            raise self.fail(first_problem(err)) from None
        except RecursionError:
            raise self.fail("is not valid glTF JSON (nested too deeply)") from None
        if doc.asset is not None and not doc.asset.version.startswith("2."):
            raise self.fail(f"asset.version: glTF {shown(doc.asset.version)}; fxval reads glTF 2.0")
        return doc

    def uri_bytes(self, uri: str, what: str, length: int | None = None) -> bytes:
        """The bytes a buffer or image ``uri`` names (``what`` is its JSON path): the first ``length`` of them
        (a buffer's byteLength; the rest of the file is not read), or all, at most :data:`MAX_BUFFER_BYTES`."""
        if uri.startswith("data:"):
            return self._data_uri(uri, what, MAX_BUFFER_BYTES)
        what = f"{what} {quoted(uri)}"
        file = resolve_uri(self.folder, uri, f"{self.where}: {what}")
        problem = file_problem(file)
        if problem is not None:
            raise self.fail(f"{what}: {problem}")
        try:
            size = file.stat().st_size
            if length is None and size > MAX_BUFFER_BYTES:
                raise self.fail(f"{what}: {size} bytes, more than fxval's limit of {MAX_BUFFER_BYTES}")
            with open(file, "rb") as f:
                data = f.read(size if length is None else length)
        except OSError as err:
            raise self.fail(f"{what}: cannot be read ({err.strerror})") from None
        note_read(file)
        return data

    def _data_uri(self, uri: str, what: str, limit: int) -> bytes:
        head, comma, payload = uri.partition(",")
        shown_uri = quoted(uri, 40)
        if not comma or not head.endswith(";base64"):
            raise self.fail(f"{what} {shown_uri}: a data URI must be base64 (data:...;base64,...)")
        if len(payload) // 4 * 3 > limit:
            raise self.fail(f"{what} {shown_uri}: a data URI of more than {limit} bytes")
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            raise self.fail(f"{what} {shown_uri}: a malformed base64 data URI") from None


def check_array_sizes(data: dict, fail) -> None:
    """Refuse a parsed document (not yet checked) with a top-level array of more than :data:`MAX_ARRAY_ITEMS`
    items, or meshes of more than :data:`MAX_PRIMITIVES` primitives together: every later pass over the
    document is bounded by them."""
    for key, value in data.items():
        if isinstance(value, list) and len(value) > MAX_ARRAY_ITEMS:
            raise fail(f"{key}: {len(value)} items, more than fxval's limit of {MAX_ARRAY_ITEMS}")
    meshes = data.get("meshes")
    if isinstance(meshes, list):
        primitives = sum(len(mesh["primitives"]) for mesh in meshes
                         if isinstance(mesh, dict) and isinstance(mesh.get("primitives"), list))
        if primitives > MAX_PRIMITIVES:
            raise fail(f"meshes: {primitives} primitives together, more than fxval's limit of {MAX_PRIMITIVES}")


def quoted(uri: str, most: int = 200) -> str:
    """``uri`` in quotes for a message, cut after ``most`` characters (a data URI can be megabytes long)."""
    return f"'{uri[:most]}{'...' if len(uri) > most else ''}'"


def resolve_uri(folder: Path, uri: str, where: str) -> Path:
    """The file a relative ``uri`` names inside ``folder`` (a real path), or an :class:`InputError` starting
    with ``where``: a scheme, an absolute path, or a path whose real path leaves ``folder``."""
    if URI_SCHEME.match(uri):
        raise InputError(f"{where}: URIs of scheme '{uri.split(':', 1)[0]}' are not read (only files inside the "
                         "glTF's folder, by relative path, and base64 data: URIs)")
    try:
        decoded = unquote(uri, errors="strict")
        decoded.encode("utf-8")
    except UnicodeError:
        raise InputError(f"{where}: its percent-encoding is not UTF-8") from None
    return path_inside(folder, decoded, where, owner="glTF")


def element_size(acc: Accessor) -> int:
    return COMPONENT_SIZES[acc.componentType] * TYPE_WIDTHS[acc.type]


def attribute_problem(name: str, acc: Accessor, quantized: bool) -> str | None:
    """Why accessor ``acc`` cannot be the primitive attribute ``name`` (None when it can), by the glTF 2.0
    table of attribute types (widened by KHR_mesh_quantization when the file uses it)."""
    kind, normalized = acc.componentType, acc.normalized
    if name == "POSITION":
        ok = acc.type == "VEC3" and (kind == FLOAT or (quantized and kind in QUANTIZED))
        return None if ok else "must be a VEC3 of floats"
    if name == "NORMAL":
        ok = acc.type == "VEC3" and (kind == FLOAT or (quantized and kind in (5120, 5122) and normalized))
        return None if ok else "must be a VEC3 of floats"
    if name == "TANGENT":
        ok = acc.type == "VEC4" and (kind == FLOAT or (quantized and kind in (5120, 5122) and normalized))
        return None if ok else "must be a VEC4 of floats"
    if name.startswith("TEXCOORD_"):
        ok = acc.type == "VEC2" and (kind == FLOAT or (kind in (5121, 5123) and normalized)
                                     or (quantized and kind in QUANTIZED))
        return None if ok else "must be a VEC2 of floats or normalized unsigned bytes or shorts"
    return None


def check_references(doc: Document, binary_chunk: bytes | None, fail) -> None:
    """Every index, the node trees, and every bufferView and accessor of ``doc`` against the glTF 2.0 rules;
    ``fail(what)`` makes the error to raise."""
    check = References(doc, fail)
    check.nodes()
    check.buffers(binary_chunk)
    for i, acc in enumerate(doc.accessors):
        check_accessor(doc, i, acc, fail)
    check.meshes()
    check.materials()


class References:
    """The cross-references of a document whose values are typed (see :func:`check_references`)."""

    def __init__(self, doc: Document, fail):
        self.doc, self.fail = doc, fail

    def index(self, value: int | None, array: str, path: str) -> None:
        items = getattr(self.doc, array)
        if value is not None and value >= len(items):
            raise self.fail(f"{path}: {ARRAY_NOUNS[array]} {value} does not exist (the file has {len(items)})")

    def nodes(self) -> None:
        """Scenes name nodes that exist; the nodes form disjoint trees (one parent each, no cycle) whose roots
        are the scenes' nodes."""
        doc, fail = self.doc, self.fail
        self.index(doc.scene, "scenes", "scene")
        for i, scene in enumerate(doc.scenes):
            listed: set[int] = set()
            for j, node in enumerate(scene.nodes):
                self.index(node, "nodes", f"scenes[{i}].nodes[{j}]")
                if node in listed:
                    raise fail(f"scenes[{i}].nodes[{j}]: node {node} is listed twice")
                listed.add(node)
        parents: dict[int, int] = {}
        for i, node in enumerate(doc.nodes):
            self.index(node.mesh, "meshes", f"nodes[{i}].mesh")
            for j, child in enumerate(node.children):
                self.index(child, "nodes", f"nodes[{i}].children[{j}]")
                if child in parents:
                    raise fail(f"nodes[{i}].children[{j}]: node {child} is already a child of node "
                               f"{parents[child]} (glTF nodes form trees: one parent each)")
                parents[child] = i
        check_acyclic(parents, fail)
        for i, scene in enumerate(doc.scenes):
            for j, node in enumerate(scene.nodes):
                if node in parents:
                    raise fail(f"scenes[{i}].nodes[{j}]: node {node} is not a root node (it is a child of node "
                               f"{parents[node]})")

    def buffers(self, binary_chunk: bytes | None) -> None:
        """BufferViews lie inside their buffers; the buffers together are within the limit; only buffer 0 of a .glb with a
        binary chunk has no uri, and the chunk holds its byteLength (padded by 3 bytes at most)."""
        doc, fail = self.doc, self.fail
        for i, view in enumerate(doc.bufferViews):
            self.index(view.buffer, "buffers", f"bufferViews[{i}].buffer")
            length = doc.buffers[view.buffer].byteLength
            if view.byteOffset + view.byteLength > length:
                raise fail(f"bufferViews[{i}]: bytes {view.byteOffset} to {view.byteOffset + view.byteLength} are "
                           f"past the end of buffer {view.buffer} ({length} bytes)")
        total = 0
        for i, buffer in enumerate(doc.buffers):
            total += buffer.byteLength
            if total > MAX_BUFFER_BYTES:
                raise fail(f"buffers[{i}].byteLength: {buffer.byteLength} bytes, which brings the buffers to "
                           f"{total}, more than fxval's limit of {MAX_BUFFER_BYTES} for all buffers together")
            if buffer.uri is None:
                if i != 0 or binary_chunk is None:
                    raise fail(f"buffers[{i}]: has no uri, and only buffer 0 of a .glb with a binary chunk may "
                               "have none")
                if not buffer.byteLength <= len(binary_chunk) <= buffer.byteLength + 3:
                    raise fail(f"buffers[{i}].byteLength: {buffer.byteLength} bytes, but the .glb's binary chunk "
                               f"has {len(binary_chunk)}")

    def meshes(self) -> None:
        """Each primitive's attributes and indices name accessors of the types glTF allows for them, all
        attributes of one count; its material exists."""
        doc, fail = self.doc, self.fail
        quantized = "KHR_mesh_quantization" in doc.extensionsUsed
        for m, mesh in enumerate(doc.meshes):
            for p, prim in enumerate(mesh.primitives):
                where = f"meshes[{m}].primitives[{p}]"
                counts = {}
                for name, value in prim.attributes.items():
                    self.index(value, "accessors", f"{where}.attributes.{name}")
                    acc = doc.accessors[value]
                    problem = attribute_problem(name, acc, quantized)
                    if problem is not None:
                        raise fail(f"{where}.attributes.{name}: accessor {value} is a {acc.type} of component "
                                   f"type {acc.componentType}{' normalized' if acc.normalized else ''}; {name} "
                                   f"{problem}")
                    check_vertex_alignment(doc, value, f"{where}.attributes.{name}", fail)
                    counts[name] = acc.count
                if len(set(counts.values())) > 1:
                    raise fail(f"{where}.attributes: the attributes' accessors differ in count ({counts})")
                self.index(prim.indices, "accessors", f"{where}.indices")
                if prim.indices is not None:
                    acc = doc.accessors[prim.indices]
                    if acc.type != "SCALAR" or acc.componentType not in UNSIGNED_INDICES or acc.normalized:
                        raise fail(f"{where}.indices: accessor {prim.indices} is a {acc.type} of component type "
                                   f"{acc.componentType}; indices must be unsigned byte, short or int scalars")
                self.index(prim.material, "materials", f"{where}.material")

    def materials(self) -> None:
        """Materials name textures that exist, textures images and samplers that exist, and each image has
        one source (a uri, or a bufferView without a stride)."""
        doc, fail = self.doc, self.fail
        for i, material in enumerate(doc.materials):
            pbr = material.pbrMetallicRoughness
            refs = {"normalTexture": material.normalTexture, "occlusionTexture": material.occlusionTexture,
                    "emissiveTexture": material.emissiveTexture,
                    "pbrMetallicRoughness.baseColorTexture": pbr and pbr.baseColorTexture,
                    "pbrMetallicRoughness.metallicRoughnessTexture": pbr and pbr.metallicRoughnessTexture}
            for key, ref in refs.items():
                if ref is not None:
                    self.index(ref.index, "textures", f"materials[{i}].{key}.index")
        for i, texture in enumerate(doc.textures):
            self.index(texture.source, "images", f"textures[{i}].source")
            self.index(texture.sampler, "samplers", f"textures[{i}].sampler")
        for i, image in enumerate(doc.images):
            if (image.uri is None) == (image.bufferView is None):
                raise fail(f"images[{i}]: needs exactly one of uri and bufferView")
            self.index(image.bufferView, "bufferViews", f"images[{i}].bufferView")
            if image.bufferView is not None and doc.bufferViews[image.bufferView].byteStride is not None:
                raise fail(f"images[{i}].bufferView: bufferView {image.bufferView} has a byteStride (an image's "
                           "has none)")


ARRAY_NOUNS = {"scenes": "scene", "nodes": "node", "meshes": "mesh", "accessors": "accessor",
               "bufferViews": "bufferView", "buffers": "buffer", "materials": "material", "textures": "texture",
               "images": "image", "samplers": "sampler"}


def check_acyclic(parents: dict[int, int], fail) -> None:
    """Refuse a cycle in the node graph (each node has one parent at most, so following parents from any node
    must reach a root)."""
    done: set[int] = set()
    for start in parents:
        chain, on_chain, node = [], set(), start
        while node in parents and node not in done:
            if node in on_chain:
                loop = [str(n) for n in reversed(chain[chain.index(node):])]
                shown_loop = loop if len(loop) <= 6 else [*loop[:3], "...", *loop[-2:]]
                raise fail(f"nodes[{parents[node]}].children: a cycle in the node hierarchy of {len(loop)} nodes "
                           f"(nodes {' -> '.join(shown_loop)} -> {parents[node]})")
            chain.append(node)
            on_chain.add(node)
            node = parents[node]
        done.update(chain)


def check_accessor(doc: Document, i: int, acc: Accessor, fail) -> None:
    """An accessor's offsets, alignment, stride and bounds inside its bufferView (glTF 2.0, 3.6.2)."""
    where = f"accessors[{i}]"
    if acc.count > MAX_ACCESSOR_COUNT:
        raise fail(f"{where}.count: {acc.count} elements, more than fxval's limit of {MAX_ACCESSOR_COUNT} per "
                   "accessor")
    if acc.normalized and acc.componentType in (FLOAT, UNSIGNED_INT):
        raise fail(f"{where}.normalized: true for component type {acc.componentType} (only byte and short "
                   "components are normalized)")
    if acc.bufferView is None:
        if acc.byteOffset:
            raise fail(f"{where}.byteOffset: {acc.byteOffset} without a bufferView")
        return
    if acc.bufferView >= len(doc.bufferViews):
        raise fail(f"{where}.bufferView: bufferView {acc.bufferView} does not exist "
                   f"(the file has {len(doc.bufferViews)})")
    view = doc.bufferViews[acc.bufferView]
    component, size = COMPONENT_SIZES[acc.componentType], element_size(acc)
    if acc.byteOffset % component or (view.byteOffset + acc.byteOffset) % component:
        raise fail(f"{where}.byteOffset: {acc.byteOffset} (bufferView {acc.bufferView} at byte {view.byteOffset}) "
                   f"is not aligned to its {component}-byte components")
    stride = view.byteStride or size
    if stride < size:
        raise fail(f"bufferViews[{acc.bufferView}].byteStride: {stride} is less than the {size}-byte elements of "
                   f"accessor {i}")
    end = acc.byteOffset + stride * (acc.count - 1) + size
    if end > view.byteLength:
        raise fail(f"{where}: its {acc.count} elements end at byte {end} of bufferView {acc.bufferView}, past its "
                   f"{view.byteLength} bytes")


def check_vertex_alignment(doc: Document, i: int, where: str, fail) -> None:
    """A vertex attribute's elements start on 4-byte boundaries inside its bufferView (glTF 2.0, 3.6.2.4)."""
    acc = doc.accessors[i]
    if acc.bufferView is None:
        return
    view = doc.bufferViews[acc.bufferView]
    if acc.byteOffset % 4 or (view.byteOffset + acc.byteOffset) % 4 or (view.byteStride or element_size(acc)) % 4:
        raise fail(f"{where}: accessor {i}'s elements are not aligned to 4 bytes (byteOffset {acc.byteOffset}, "
                   f"bufferView {acc.bufferView} at byte {view.byteOffset}, stride "
                   f"{view.byteStride or element_size(acc)}), as a vertex attribute's must be")
