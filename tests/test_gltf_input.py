"""A glTF is untrusted input: every hostile value is one line naming the file and its JSON path.

Each case takes a small valid glTF (one triangle in a .bin, with a texture) and makes one thing hostile: an
index out of range, a negative or huge stride, offset or count, a value of the wrong type, a URI that
leaves the glTF's folder, a damaged .glb container. The loader is called in-process (``read_file_mesh``,
what every command uses); the examples of the issue also go through the CLI (``fxval scene``), where the
contract is the exit status and one stderr line.
"""

from __future__ import annotations

import base64
import copy
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.errors import InputError
from fxval.scene.files import read_file_mesh
from fxval.scene.load import load_scene
from scene_texts import scene_toml

POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
UVS = np.array([[0, 0], [1, 0], [0, 1]], "<f4")
INDICES = np.array([0, 1, 2], "<u4")
BLOB = POSITIONS.tobytes() + UVS.tobytes() + INDICES.tobytes()  # 36 + 24 + 12 bytes

# A 2x2 RGB PNG, so that a texture can be read without the image library writing one in every test.
PNG = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAIAAAACCAIAAAD91JpzAAAAFklEQVR4nGP4z8DA8J+BkYHh////"
                       "DAAe9gT9Ce00PgAAAABJRU5ErkJggg==")

BASE = {
    "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
    "nodes": [{"children": [1]}, {"mesh": 0, "translation": [0.0, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0, 1.0],
                                  "scale": [1.0, 1.0, 1.0]}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
    "materials": [{"name": "paint", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                             "metallicFactor": 0.0}}],
    "textures": [{"source": 0, "sampler": 0}], "images": [{"uri": "t.png"}], "samplers": [{"wrapS": 10497}],
    "buffers": [{"uri": "m.bin", "byteLength": len(BLOB)}],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                    {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                    {"buffer": 0, "byteOffset": 60, "byteLength": 12}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                  {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
                  {"bufferView": 2, "componentType": 5125, "count": 3, "type": "SCALAR"}],
}

SCENE = scene_toml("gltf_input", materials="[materials.grey]\nalbedo = [0.5, 0.5, 0.5]\n",
                   meshes='[[meshes]]\nname = "tri"\nshape = "file"\nfile = "{file}"\n', separator="")


def set_path(doc: dict, path: str, value) -> dict:
    """``doc`` with the value at ``path`` (dotted keys, integer list indices) set; ``DELETE`` removes it."""
    doc = copy.deepcopy(doc)
    *parents, last = [int(p) if p.isdigit() else p for p in path.split(".")]
    node = doc
    for part in parents:
        node = node[part]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return doc


DELETE = object()


def write(folder: Path, doc: dict, name: str = "m.gltf", text: str | None = None) -> Path:
    """The glTF ``doc`` (or ``text``) with its buffer and texture in ``folder``, and a scene that reads it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.bin").write_bytes(BLOB)
    (folder / "t.png").write_bytes(PNG)
    (folder / name).write_text(json.dumps(doc) if text is None else text)
    (folder / "scene.toml").write_text(SCENE.format(file=name))
    return folder / "scene.toml"


def glb(doc: dict, binary: bytes | None) -> bytes:
    """A .glb of ``doc`` (its buffer 0 without a uri) and ``binary`` as its binary chunk."""
    body = json.dumps(doc).encode()
    body += b" " * (-len(body) % 4)
    chunks = struct.pack("<II", len(body), 0x4E4F534A) + body
    if binary is not None:
        binary += b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<II", len(binary), 0x004E4942) + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def glb_doc() -> dict:
    return set_path(BASE, "buffers.0", {"byteLength": len(BLOB)})


def load(scene_path: Path):
    scene = load_scene(scene_path)
    return read_file_mesh(scene, scene.meshes[0])


def refused(scene_path: Path, *needles: str) -> str:
    with pytest.raises(InputError) as info:
        load(scene_path)
    message = str(info.value)
    assert "\n" not in message, message
    assert "m.gl" in message, message  # names the file
    for needle in needles:
        assert needle.lower() in message.lower(), f"{needle!r} not in {message!r}"
    return message


def test_the_valid_gltf_and_glb_load(tmp_path):
    """The positive control; ``extras`` and ``extensions`` hold any JSON, null included."""
    prims, materials = load(write(tmp_path / "gltf", {**BASE, "extras": {"free": None, "list": [None]}}))
    assert np.array_equal(prims[0].positions, POSITIONS) and prims[0].faces.tolist() == [[0, 1, 2]]
    assert np.array_equal(prims[0].uvs, UVS) and materials["paint"].slot_images["base_color"].shape == (2, 2, 3)
    folder = tmp_path / "glb"
    write(folder, BASE)
    (folder / "m.glb").write_bytes(glb(glb_doc(), BLOB))
    (folder / "scene.toml").write_text(SCENE.format(file="m.glb"))
    prims, _ = load(folder / "scene.toml")
    assert np.array_equal(prims[0].positions, POSITIONS)


STRUCTURE = [  # (JSON path, hostile value, what the message must name)
    ("bufferViews.0.byteStride", -1000000000000, ["bufferViews[0].byteStride"]),
    ("bufferViews.0.byteStride", -12, ["bufferViews[0].byteStride"]),
    ("bufferViews.0.byteStride", 2, ["bufferViews[0].byteStride"]),
    ("bufferViews.0.byteStride", 8, ["bufferViews[0].byteStride", "less than the 12-byte"]),
    ("bufferViews.0.byteStride", 14, ["bufferViews[0].byteStride", "multiple of 4"]),
    ("bufferViews.0.byteStride", 256, ["bufferViews[0].byteStride"]),
    ("bufferViews.0.byteStride", 24, ["accessors[0]", "past"]),
    ("bufferViews.0.byteOffset", -12, ["bufferViews[0].byteOffset"]),
    ("bufferViews.0.byteLength", 10**6, ["bufferViews[0]", "past the end of buffer 0"]),
    ("bufferViews.0.byteLength", 0, ["bufferViews[0].byteLength"]),
    ("bufferViews.0.buffer", 3, ["bufferViews[0].buffer", "buffer 3 does not exist"]),
    ("accessors.0.byteOffset", -4, ["accessors[0].byteOffset"]),
    ("accessors.0.byteOffset", 2, ["accessors[0].byteOffset", "aligned"]),
    ("accessors.0.byteOffset", 4, ["accessors[0]", "past"]),
    ("accessors.0.count", 0, ["accessors[0].count"]),
    ("accessors.0.count", -3, ["accessors[0].count"]),
    ("accessors.0.count", 10**9, ["accessors[0].count", "limit"]),
    ("accessors.0.count", 4, ["accessors[0]", "past"]),
    ("accessors.0.count", "3", ["accessors[0].count", "integer"]),
    ("accessors.0.count", None, ["accessors[0].count"]),
    ("accessors.0.count", 3.0, ["accessors[0].count"]),
    ("accessors.0.count", True, ["accessors[0].count"]),
    ("accessors.0.count", DELETE, ["accessors[0].count", "missing"]),
    ("accessors.0.componentType", 9999, ["accessors[0].componentType"]),
    ("accessors.0.type", "VEC7", ["accessors[0].type"]),
    ("accessors.0.type", "VEC2", ["attributes.POSITION", "VEC3"]),
    ("accessors.0.componentType", 5121, ["attributes.POSITION", "VEC3 of floats"]),
    ("accessors.0.normalized", True, ["accessors[0].normalized"]),
    ("accessors.0.bufferView", 7, ["accessors[0].bufferView", "bufferView 7 does not exist"]),
    ("accessors.2.componentType", 5126, ["primitives[0].indices", "unsigned"]),
    ("accessors.2", {"bufferView": 2, "componentType": 5125, "count": 1, "type": "VEC3"}, ["primitives[0].indices"]),
    ("accessors.1.count", 2, ["meshes[0].primitives[0].attributes", "count"]),
    ("meshes.0.primitives.0.attributes.POSITION", 912,
     ["meshes[0].primitives[0].attributes.POSITION: accessor 912 does not exist"]),
    ("meshes.0.primitives.0.attributes.POSITION", -1, ["meshes[0].primitives[0].attributes.POSITION"]),
    ("meshes.0.primitives.0.attributes.POSITION", "0", ["meshes[0].primitives[0].attributes.POSITION"]),
    ("meshes.0.primitives.0.indices", 99, ["meshes[0].primitives[0].indices: accessor 99 does not exist"]),
    ("meshes.0.primitives.0.material", 5, ["meshes[0].primitives[0].material: material 5 does not exist"]),
    ("meshes.0.primitives.0.mode", 9, ["meshes[0].primitives[0].mode"]),
    ("meshes.0.primitives", [], ["meshes[0].primitives"]),
    ("meshes.0.primitives", [[1]], ["meshes[0].primitives[0]"]),
    ("nodes.1.mesh", 3, ["nodes[1].mesh: mesh 3 does not exist"]),
    ("nodes.1.mesh", -1, ["nodes[1].mesh"]),
    ("nodes.0.children", [7], ["nodes[0].children[0]: node 7 does not exist"]),
    ("nodes.0.children", [0], ["cycle"]),
    ("nodes.1.children", [0], ["cycle"]),
    ("nodes.0.children", [1, 1], ["nodes[0].children[1]", "already a child"]),
    ("nodes.0.children", [[1]], ["nodes[0].children[0]"]),
    ("nodes.1.rotation", [0.0, 1.0], ["nodes[1].rotation"]),
    ("nodes.1.translation", [0.0, [1.0], 0.0], ["nodes[1].translation[1]"]),
    ("nodes.1.translation", None, ["nodes[1].translation"]),
    ("nodes.1.scale", [1.0, 1.0, "big"], ["nodes[1].scale[2]"]),
    ("nodes.1.matrix", [1.0] * 15, ["nodes[1].matrix"]),
    ("nodes.1.matrix", [1.0] * 17, ["nodes[1].matrix"]),
    ("nodes", [{"children": [1], "scale": [1e200] * 3}, {"mesh": 0, "scale": [1e200] * 3}], ["nodes[1]", "overflow"]),
    ("nodes.1.mesh", None, ["nodes[1].mesh", "null"]),
    ("accessors.0.bufferView", None, ["accessors[0].bufferView", "null"]),
    ("scene", 4, ["scene: scene 4 does not exist"]),
    ("scene", "0", ["scene"]),
    ("scenes.0.nodes", [9], ["scenes[0].nodes[0]: node 9 does not exist"]),
    ("scenes.0.nodes", [1], ["scenes[0].nodes[0]", "not a root"]),
    ("scenes.0.nodes", [0, 0], ["scenes[0].nodes[1]", "listed twice"]),
    ("nodes", [{"children": [1]}, {"mesh": 0}] + [{"children": [2 + (i + 1) % 8]} for i in range(8)],
     ["a cycle in the node hierarchy of 8 nodes", "..."]),
    ("materials.0.pbrMetallicRoughness.baseColorTexture.index", 5,
     ["materials[0].pbrMetallicRoughness.baseColorTexture.index: texture 5 does not exist"]),
    ("materials.0.pbrMetallicRoughness.baseColorTexture.texCoord", -1, ["texCoord"]),
    ("materials.0.pbrMetallicRoughness.baseColorFactor", [1.0, 1.0], ["baseColorFactor"]),
    ("materials.0.pbrMetallicRoughness.metallicFactor", "shiny", ["metallicFactor"]),
    ("materials.0.alphaMode", "SOMETIMES", ["materials[0].alphaMode"]),
    ("textures.0.source", 5, ["textures[0].source: image 5 does not exist"]),
    ("textures.0.sampler", 5, ["textures[0].sampler: sampler 5 does not exist"]),
    ("images.0.bufferView", 9, ["images[0]"]),
    ("images.0", {}, ["images[0]", "one of uri and bufferView"]),
    ("buffers.0.byteLength", 10**12, ["buffers[0].byteLength", "limit"]),
    ("buffers", [{"uri": "m.bin", "byteLength": len(BLOB)}] + [{"uri": "m.bin", "byteLength": 2**29}] * 2,
     ["buffers[2].byteLength", "all buffers together"]),
    ("samplers.0.wrapS", 0, ["samplers[0].wrapS"]),
    ("samplers.0.minFilter", 1, ["samplers[0].minFilter"]),
    ("buffers.0.byteLength", 100, ["buffers[0].byteLength", "72"]),
    ("buffers.0.uri", DELETE, ["buffers[0]", "no uri"]),
    ("buffers.0.uri", 5, ["buffers[0].uri"]),
    ("asset.version", "1.0", ["asset.version"]),
    ("nodes", {"0": {}}, ["nodes"]),
]


@pytest.mark.parametrize("path, value, needles", STRUCTURE,
                         ids=[f"{p}={'DELETE' if v is DELETE else str(v)[:20]}" for p, v, _ in STRUCTURE])
def test_a_hostile_value_is_one_line_with_its_json_path(tmp_path, path, value, needles):
    refused(write(tmp_path, set_path(BASE, path, value)), *needles)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_a_non_finite_number_is_refused_at_its_path(tmp_path, literal):
    text = json.dumps(BASE).replace('"translation": [0.0, 0.0, 0.0]', f'"translation": [0.0, {literal}, 0.0]')
    refused(write(tmp_path, BASE, text=text), "nodes[1].translation[1]", "finite")


def test_nan_in_a_float_buffer_is_refused(tmp_path):
    scene = write(tmp_path, BASE)
    positions = POSITIONS.copy()
    positions[1, 1] = np.nan
    (tmp_path / "m.bin").write_bytes(positions.tobytes() + BLOB[36:])
    refused(scene, "accessors[0]", "NaN")


@pytest.mark.parametrize("text, needle", [
    ("[" * 100_000 + "]" * 100_000, "nested"),
    ("[1, 2]", "not a glTF document"),
    ('{"asset": {"version": "2.0"}, "scene": 1' + "0" * 5000 + "}", "valid glTF JSON"),
    ('{"asset": ', "not valid JSON"),
    ("[" * 600_000, "more JSON values"),
])
def test_malformed_or_hostile_json_is_one_line(tmp_path, text, needle):
    refused(write(tmp_path, BASE, text=text), needle)


def test_json_that_is_not_utf8(tmp_path):
    scene = write(tmp_path, BASE)
    (tmp_path / "m.gltf").write_bytes(json.dumps(BASE).encode().replace(b'"paint"', b'"p\xffint"'))
    refused(scene, "UTF-8")


def test_an_index_value_out_of_range_names_its_accessor(tmp_path):
    scene = write(tmp_path, BASE)
    (tmp_path / "m.bin").write_bytes(BLOB[:60] + np.array([0, 1, 7], "<u4").tobytes())
    refused(scene, "meshes[0].primitives[0].indices: accessor 2 holds the index 7")


def test_a_zero_scale_with_normals_loads(tmp_path):
    """A node scaled to zero (glTF's way to hide one) has no inverse for its normals: it loads without them."""
    doc = set_path(BASE, "meshes.0.primitives.0.attributes.NORMAL", 0)
    prims, _ = load(write(tmp_path, set_path(doc, "nodes.1.scale", [0.0, 0.0, 0.0])))
    assert prims[0].normals is None and not np.any(prims[0].positions)


def test_a_glb_of_many_empty_chunks_is_refused_without_walking_them(tmp_path):
    good = glb(glb_doc(), BLOB)
    data = good + struct.pack("<II", 0, 0x12345678) * 10**5
    data = data[:8] + struct.pack("<I", len(data)) + data[12:]
    write(tmp_path, BASE)
    (tmp_path / "m.glb").write_bytes(data)
    (tmp_path / "scene.toml").write_text(SCENE.format(file="m.glb"))
    refused(tmp_path / "scene.toml", "more than 64 chunks")


# ---- URIs -------------------------------------------------------------------------------------------------


@pytest.fixture()
def secret(tmp_path) -> Path:
    """A private image and buffer outside the glTF's folder (``tmp_path/model``)."""
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "private.png").write_bytes(PNG)
    (tmp_path / "secret" / "private.bin").write_bytes(BLOB)
    return tmp_path / "secret"


@pytest.mark.parametrize("key", ["images.0.uri", "buffers.0.uri"])
@pytest.mark.parametrize("uri, needle", [
    ("../secret/private.{ext}", "leaves the glTF's folder"),
    ("../../secret/private.{ext}", "leaves the glTF's folder"),
    ("sub/../../secret/private.{ext}", "leaves the glTF's folder"),
    ("%2E%2E/secret/private.{ext}", "leaves the glTF's folder"),
    ("..%2Fsecret%2Fprivate.{ext}", "leaves the glTF's folder"),
    ("{secret}/private.{ext}", "absolute path"),
    ("%2F{secret_rel}/private.{ext}", "absolute path"),
    ("/etc/passwd", "absolute path"),
    ("file://{secret}/private.{ext}", "scheme 'file'"),
    ("http://example.com/private.{ext}", "scheme 'http'"),
    ("https://example.com/private.{ext}", "scheme 'https'"),
    ("C:/private.{ext}", "scheme 'C'"),
    ("a%00b", "not a file name"),
    ("%ff%fe", "not UTF-8"),
    ("data:application/octet-stream,notbase64", "base64"),
    ("data:application/octet-stream;base64,@@@@", "malformed"),
])
def test_a_uri_that_leaves_the_gltf_folder_is_refused(tmp_path, secret, key, uri, needle):
    ext = "png" if key.startswith("images") else "bin"
    uri = uri.format(ext=ext, secret=secret, secret_rel=str(secret).lstrip("/"))
    message = refused(write(tmp_path / "model", set_path(BASE, key, uri)), key.replace(".0.", "[0]."), needle)
    assert uri[:30] in message  # names the uri


@pytest.mark.parametrize("key, target", [("images.0.uri", "private.png"), ("buffers.0.uri", "private.bin")])
def test_a_symlink_that_leaves_the_gltf_folder_is_refused(tmp_path, secret, key, target):
    scene = write(tmp_path / "model", set_path(BASE, key, "link/" + target))
    (tmp_path / "model" / "link").symlink_to(secret, target_is_directory=True)
    refused(scene, "link/" + target, "leaves the glTF's folder")
    (tmp_path / "model" / "file").symlink_to(secret / target)
    refused(write(tmp_path / "model", set_path(BASE, key, "file")), "leaves the glTF's folder")


@pytest.mark.parametrize("uri", ["../" * 10_000 + "x.bin", "data:application/octet-stream;base64," + "A" * 10**6 + "@"])
def test_a_long_uri_is_cut_in_its_message(tmp_path, uri):
    message = refused(write(tmp_path, set_path(BASE, "buffers.0.uri", uri)), "buffers[0].uri", uri[:40])
    assert len(message) < 500, len(message)


def test_uris_inside_the_folder_are_read(tmp_path):
    """Percent-encoded names, sub-folders, ``..`` that stays inside, a symlink inside and data URIs."""
    folder = tmp_path / "model"
    doc = set_path(BASE, "buffers.0.uri", "sub/../my%20mesh.bin")
    doc = set_path(doc, "images.0.uri", "data:image/png;base64," + base64.b64encode(PNG).decode())
    scene = write(folder, doc)
    (folder / "sub").mkdir()
    (folder / "my mesh.bin").write_bytes(BLOB)
    prims, materials = load(scene)
    assert np.array_equal(prims[0].positions, POSITIONS) and materials["paint"].slot_images["base_color"].shape == (2, 2, 3)
    (folder / "inner.bin").symlink_to(folder / "my mesh.bin")
    doc = set_path(doc, "buffers.0.uri", "data:application/octet-stream;base64," + base64.b64encode(BLOB).decode())
    doc = set_path(doc, "images.0.uri", "t.png")
    prims, _ = load(write(folder, doc))
    assert np.array_equal(prims[0].faces, [[0, 1, 2]])
    prims, _ = load(write(folder, set_path(BASE, "buffers.0.uri", "inner.bin")))
    assert np.array_equal(prims[0].positions, POSITIONS)


def test_files_are_read_only_as_far_as_declared(tmp_path):
    """A buffer's file is read up to its byteLength; an image file over the buffer limit is not read at all
    (both are sparse files of 4 GiB here: reading them whole would take that much memory)."""
    scene = write(tmp_path, BASE)
    with open(tmp_path / "m.bin", "r+b") as f:
        f.truncate(4 * 2**30)
    prims, _ = load(scene)
    assert np.array_equal(prims[0].positions, POSITIONS)
    (tmp_path / "m.bin").write_bytes(BLOB)
    with open(tmp_path / "t.png", "r+b") as f:
        f.truncate(4 * 2**30)
    refused(scene, "images[0].uri 't.png'", "more than fxval's limit")


# ---- .glb containers --------------------------------------------------------------------------------------


def glb_cases() -> list[tuple[str, bytes, str]]:
    good = glb(glb_doc(), BLOB)
    json_length = struct.unpack("<I", good[12:16])[0]
    bin_header = 20 + json_length
    return [
        ("truncated header", good[:10], "truncated"),
        ("truncated file", good[:-8], "header says"),
        ("header length", good[:8] + struct.pack("<I", 10**9) + good[12:], "header says"),
        ("version", good[:4] + struct.pack("<I", 1) + good[8:], "version 1"),
        ("json chunk too long", good[:12] + struct.pack("<I", 10**9) + good[16:], "past the end"),
        ("json chunk misaligned", good[:12] + struct.pack("<I", json_length - 2) + good[16:], "multiple of 4"),
        ("bin chunk too long", good[:bin_header] + struct.pack("<I", 10**9) + good[bin_header + 4:], "past the end"),
        ("bin chunk first", good[:16] + struct.pack("<I", 0x004E4942) + good[20:], "first chunk is not JSON"),
        ("no bin chunk", glb(glb_doc(), None), "no uri"),
        ("short bin chunk", glb(glb_doc(), BLOB[:40]), "binary chunk has 40"),
        ("chunk header cut", good + b"\0" * 4, "header says"),
    ]


@pytest.mark.parametrize("name, data, needle", glb_cases(), ids=[c[0] for c in glb_cases()])
def test_a_damaged_glb_is_one_line(tmp_path, name, data, needle):
    write(tmp_path, BASE)
    (tmp_path / "m.glb").write_bytes(data)
    (tmp_path / "scene.toml").write_text(SCENE.format(file="m.glb"))
    refused(tmp_path / "scene.toml", needle)


def test_the_scene_elements_are_bounded_before_reading(tmp_path):
    """Many instances of a mesh would multiply its vertices: their total is checked before any is read."""
    from fxval.scene import gltf_input

    big = set_path(BASE, "accessors.0", {"componentType": 5126, "count": gltf_input.MAX_ACCESSOR_COUNT,
                                         "type": "VEC3"})
    big = set_path(big, "meshes.0.primitives.0.attributes", {"POSITION": 0})
    big = set_path(big, "nodes", [{"children": [1, 2, 3]}] + [{"mesh": 0}] * 3)
    refused(write(tmp_path, big), "mesh instances hold", "FXVAL_MAX_TRIANGLES")


# ---- the issue's examples through the CLI ------------------------------------------------------------------


def fxval_scene(tmp_path: Path, scene: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    return subprocess.run([sys.executable, "-m", "fxval.cli", "scene", str(scene), "--preview",
                           str(tmp_path / "preview.png")], capture_output=True, text=True, env=env, timeout=120,
                          cwd=tmp_path)


@pytest.mark.parametrize("path, value, needle", [
    ("bufferViews.0.byteStride", -1000000000000, "bufferViews[0].byteStride"),
    ("accessors.0", {"componentType": 5126, "count": 10**9, "type": "VEC3"}, "accessors[0].count"),
    ("images.0.uri", "../../secret/private.png", "images[0].uri '../../secret/private.png'"),
    ("buffers.0.uri", "/etc/passwd", "buffers[0].uri '/etc/passwd'"),
    ("meshes.0.primitives.0.attributes.POSITION", 912,
     "meshes[0].primitives[0].attributes.POSITION: accessor 912 does not exist"),
    ("nodes.1.rotation", [0.0, 1.0], "nodes[1].rotation"),
], ids=["stride", "count", "image-uri", "buffer-uri", "accessor-index", "rotation"])
def test_the_issue_examples_through_fxval_scene(tmp_path, path, value, needle):
    """``fxval scene`` exits 2 with one line before anything renders (no preview is written)."""
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "private.png").write_bytes(PNG)
    scene = write(tmp_path / "a" / "b", set_path(BASE, path, value))
    proc = fxval_scene(tmp_path, scene)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert "mesh 'tri' file 'm.gltf'" in lines[0] and needle in lines[0], lines[0]
    assert not (tmp_path / "preview.png").exists()


def test_an_image_outside_the_folder_is_not_rendered_by_fxval_run(tmp_path):
    """The image read through ``../../secret`` was rendered into the report: now the run stops before it."""
    (tmp_path / "secret").mkdir()
    (tmp_path / "secret" / "private.png").write_bytes(PNG)
    scene = write(tmp_path / "a" / "b", set_path(BASE, "images.0.uri", "../../secret/private.png"))
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--scene", str(scene), "--effects", "shading",
                           "--res", "64x36", "--out", str(tmp_path / "out"), "--quiet"], capture_output=True,
                          text=True, env=env, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "images[0].uri '../../secret/private.png'" in proc.stderr and "leaves the glTF's folder" in proc.stderr
    assert not (tmp_path / "out").exists()


# ---- sizes bounded before the work they multiply -----------------------------------------------------------

UNBUFFERED = {"componentType": 5126, "type": "VEC3"}  # an accessor of zeros: no bytes in the file at all


@pytest.mark.parametrize("array", ["materials", "nodes", "meshes", "images", "accessors"])
def test_a_top_level_array_beyond_the_limit_is_refused_before_its_items_are_checked(tmp_path, array):
    from fxval.scene import gltf_input

    doc = set_path(BASE, array, [{}] * (gltf_input.MAX_ARRAY_ITEMS + 1))
    refused(write(tmp_path, doc), f"{array}: {gltf_input.MAX_ARRAY_ITEMS + 1} items", "limit")


def test_primitives_of_all_meshes_beyond_the_limit_are_refused(tmp_path):
    from fxval.scene import gltf_input

    doc = set_path(BASE, "meshes.0.primitives", BASE["meshes"][0]["primitives"] * (gltf_input.MAX_PRIMITIVES + 1))
    refused(write(tmp_path, doc), "primitives together", "limit")


def test_mesh_instances_times_primitives_beyond_the_limit_are_refused_before_any_is_read(tmp_path):
    from fxval.scene import gltf_input

    instances = gltf_input.MAX_INSTANCED_PRIMITIVES // 2 + 1
    doc = set_path(BASE, "meshes.0.primitives", BASE["meshes"][0]["primitives"] * 2)
    doc = set_path(doc, "nodes", [{"children": list(range(1, instances + 1))}] + [{"mesh": 0}] * instances)
    refused(write(tmp_path, doc), f"{instances} mesh instances hold {2 * instances} primitives", "limit")


def test_the_instances_of_a_mesh_share_its_decoded_accessors(tmp_path):
    doc = set_path(BASE, "nodes", [{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0, "translation": [1.0, 0.0, 0.0]}])
    prims, _ = load(write(tmp_path, doc))
    assert len(prims) == 2
    assert np.shares_memory(prims[0].uvs, prims[1].uvs)
    assert not np.array_equal(prims[0].positions, prims[1].positions)


def test_the_triangles_of_all_instances_are_counted_from_the_accessors_before_any_is_decoded(tmp_path,
                                                                                            monkeypatch):
    monkeypatch.setenv("FXVAL_MAX_TRIANGLES", "10")
    doc = set_path(BASE, "accessors", [dict(UNBUFFERED, count=18)])
    doc = set_path(doc, "meshes.0.primitives.0", {"attributes": {"POSITION": 0}})
    doc = set_path(doc, "nodes", [{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0}])
    refused(write(tmp_path, doc), "2 mesh instances: 12 triangles", "FXVAL_MAX_TRIANGLES")


@pytest.mark.parametrize("mode, corners", [(5, 13), (6, 13)])
def test_strips_and_fans_are_counted_too(tmp_path, monkeypatch, mode, corners):
    monkeypatch.setenv("FXVAL_MAX_TRIANGLES", "10")
    doc = set_path(BASE, "accessors", [dict(UNBUFFERED, count=corners)])
    doc = set_path(doc, "meshes.0.primitives.0", {"attributes": {"POSITION": 0}, "mode": mode})
    refused(write(tmp_path, doc), "11 triangles", "FXVAL_MAX_TRIANGLES")


def test_vertices_beyond_three_per_allowed_triangle_are_refused_whatever_the_indices_use(tmp_path, monkeypatch):
    monkeypatch.setenv("FXVAL_MAX_TRIANGLES", "10")
    doc = set_path(BASE, "accessors.0", dict(UNBUFFERED, count=31))
    doc = set_path(doc, "accessors.1", {"componentType": 5126, "type": "VEC2", "count": 31})
    refused(write(tmp_path, doc), "31 vertices", "FXVAL_MAX_TRIANGLES")
