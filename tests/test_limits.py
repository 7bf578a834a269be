"""Input limits: images are decoded within a pixel budget and a memory bound, scenes are refused before
rendering when they exceed the documented size limits, and ``--exposure`` is one validated option.

Each case runs the real CLI in a subprocess (the behaviour under test is the CLI's: exit status 2 and one
line on stderr); the image bombs run under an address-space limit, so an unbounded decode fails the test
with a MemoryError instead of exhausting the machine.
"""

from __future__ import annotations

import os
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from scene_texts import scene_toml

EXIT_BAD_INPUT = 2

SCENE = scene_toml("tiny")


def _fxval(tmp_path: Path, *args: str, env: dict | None = None, memory_limit: int | None = None,
           timeout: float = 120) -> subprocess.CompletedProcess:
    """``fxval ARGS`` in a subprocess in ``tmp_path``; ``memory_limit`` bytes of address space if given."""

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    full_env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), **(env or {})}
    return subprocess.run([sys.executable, "-m", "fxval.cli", *args], capture_output=True, text=True,
                          env=full_env, cwd=tmp_path, timeout=timeout,
                          preexec_fn=limit_memory if memory_limit else None)


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The one-line, exit-2 contract; returns the message after the ``fxval: error: `` prefix."""
    detail = f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert proc.returncode == EXIT_BAD_INPUT, detail
    assert "Traceback" not in proc.stderr + proc.stdout, detail
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), detail
    message = lines[0][len("fxval: error: "):]
    for needle in needles:
        assert needle.lower() in message.lower(), f"{needle!r} not in {message!r}"
    return message


# ---- --exposure -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["scene", "compare"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "2000", "-129", "bright"])
def test_exposure_is_validated_before_anything_runs(command, value, tmp_path):
    """``scene`` and ``compare`` share one validator: the same values are refused, in the same words."""
    (tmp_path / "s.toml").write_text(SCENE)
    inputs = ["s.toml"] if command == "scene" else ["missing-a.png", "missing-b.png"]
    proc = _fxval(tmp_path, command, *inputs, "--res", "64x36", f"--exposure={value}") if command == "scene" \
        else _fxval(tmp_path, command, *inputs, f"--exposure={value}")
    message = _one_line_error(proc, "--exposure", value)
    assert "stops" in message
    assert not (tmp_path / "scene-preview.png").exists()


# ---- decompression bombs --------------------------------------------------------------------------------

# Address space for a CLI process that reads a bomb: a few hundred MB above what it takes to start and to
# load a tiny scene (an unbounded decode of any bomb below needs 1.5 to 2.3 GB).
BOMB_MEMORY_LIMIT = 1200 * 2**20


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _zeros_deflated(size: int) -> bytes:
    """A zlib stream of ``size`` zero bytes, made in milliseconds whatever ``size`` is: one block of
    zeros, compressed once after a full flush (so it refers to nothing before it), repeated."""
    chunk = 1 << 20
    deflate = zlib.compressobj(9)
    first = deflate.compress(bytes(min(size, chunk))) + deflate.flush(zlib.Z_FULL_FLUSH)
    block = deflate.compress(bytes(chunk)) + deflate.flush(zlib.Z_FULL_FLUSH)
    full, rest = divmod(max(size - chunk, 0), chunk)
    tail = deflate.compress(bytes(rest)) + deflate.flush(zlib.Z_FULL_FLUSH)
    adler32 = ((size % 65521) << 16) | 1  # of zeros: A stays 1, B adds A once a byte
    return first + block * full + tail + b"\x03\x00" + struct.pack(">I", adler32)  # 03 00: the final, empty block


def _png(width: int, height: int, *, depth: int = 8, colour_type: int = 2, data_bytes: int | None = None) -> bytes:
    """A PNG of zero pixels that declares ``width`` x ``height``; its image data inflates to ``data_bytes``
    (default: what the declared size needs; more makes a stream that inflates far beyond the image)."""
    samples = {0: 1, 2: 3, 4: 2, 6: 4}[colour_type]
    needed = height * (1 + width * samples * depth // 8)
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", _zeros_deflated(data_bytes or needed))
            + _chunk(b"IEND", b""))


def test_the_bombs_are_what_they_say():
    """The stream builder's output inflates to exactly the zeros it stands for."""
    for size in (1, 1000, (1 << 20) + 7, 5 * (1 << 20)):
        assert zlib.decompress(_zeros_deflated(size)) == bytes(size)


@pytest.fixture(scope="module")
def bombs(tmp_path_factory) -> dict[str, Path]:
    """The bombs of each kind, made once: a few hundred KB each on disk."""
    folder = tmp_path_factory.mktemp("bombs")
    made = {
        "huge8": _png(12000, 12000),  # 430 KB, 1.5 GB as Pillow holds it
        "huge16": _png(9000, 9000, depth=16),  # 2.3 GB decoded
        "deep4096": _png(4096, 4096, depth=16),  # within the budget: decoded, within a memory bound
        "stream8": _png(16, 16, data_bytes=1536 * 2**20),  # 16x16 of 1.5 MB whose data inflates to 1.5 GB
        "stream16": _png(16, 16, depth=16, data_bytes=1536 * 2**20),
        "small16": _png(16, 16, depth=16),
        "small8": _png(16, 16),
    }
    paths = {}
    for name, data in made.items():
        paths[name] = folder / f"{name}.png"
        paths[name].write_bytes(data)
    return paths


def _quad_gltf(folder: Path, image_uri: str) -> str:
    """A one-quad glTF whose material's base colour texture is ``image_uri``."""
    import json

    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], "<f4")
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], "<f4")
    idx = np.array([0, 1, 2, 0, 2, 3], "<u4")
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    (folder / "quad.bin").write_bytes(blob)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                       "material": 0}]}],
           "materials": [{"name": "quad", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                                   "metallicFactor": 0.0},
                          "doubleSided": True}],  # single-sided is a warning line, not what is tested here
           "textures": [{"source": 0}], "images": [{"uri": image_uri}],
           "buffers": [{"uri": "quad.bin", "byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                           {"buffer": 0, "byteOffset": 80, "byteLength": 24}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [-1, -1, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 2, "componentType": 5125, "count": 6, "type": "SCALAR"}]}
    (folder / "quad.gltf").write_text(json.dumps(doc))
    return "quad.gltf"


def _textured_scene(folder: Path, image: Path, entry: str) -> Path:
    """A scene whose one texture is ``image``: as a material's ``albedo_texture`` (``entry`` "toml") or as
    the image of a glTF mesh ("gltf")."""
    (folder / "texture.png").write_bytes(image.read_bytes())
    if entry == "toml":
        text = SCENE.replace("albedo = [0.7, 0.2, 0.2]", 'albedo_texture = "texture.png"')
    else:
        gltf = _quad_gltf(folder, "texture.png")
        text = SCENE.replace('shape = "sphere"\nradius = 1.0\nsubdivisions = 2\nmaterial = "red"\n',
                             f'shape = "file"\nfile = "{gltf}"\n')
    path = folder / "scene.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("entry", ["toml", "gltf"])
@pytest.mark.parametrize("bomb, size", [("huge8", "12000x12000"), ("huge16", "9000x9000")])
def test_a_texture_beyond_the_pixel_budget_is_refused_before_it_is_decoded(bombs, tmp_path, bomb, size, entry):
    _textured_scene(tmp_path, bombs[bomb], entry)
    proc = _fxval(tmp_path, "scene", "scene.toml", "--res", "64x36", memory_limit=BOMB_MEMORY_LIMIT, timeout=60)
    _one_line_error(proc, "texture.png", size, "budget", "FXVAL_MAX_PIXELS")
    assert not (tmp_path / "scene-preview.png").exists()


def test_fxval_run_refuses_a_texture_bomb_before_rendering(bombs, tmp_path):
    _textured_scene(tmp_path, bombs["huge8"], "toml")
    proc = _fxval(tmp_path, "run", "--scene", "scene.toml", "--effects", "shading", "--res", "64x36",
                  "--out", "out", "--quiet", memory_limit=BOMB_MEMORY_LIMIT, timeout=60)
    _one_line_error(proc, "albedo_texture 'texture.png'", "12000x12000", "FXVAL_MAX_PIXELS")
    assert not (tmp_path / "out").exists()


def test_compare_refuses_an_image_beyond_the_pixel_budget(bombs, tmp_path):
    proc = _fxval(tmp_path, "compare", str(bombs["huge16"]), str(bombs["small16"]), memory_limit=BOMB_MEMORY_LIMIT)
    _one_line_error(proc, "huge16.png", "9000x9000", "budget", "FXVAL_MAX_PIXELS")


def test_compare_refuses_images_of_different_sizes_before_decoding_either(bombs, tmp_path):
    """A 98 KB 16-bit 4096x4096 PNG against a small one: the headers say they cannot be compared."""
    proc = _fxval(tmp_path, "compare", str(bombs["deep4096"]), str(bombs["small16"]), memory_limit=600 * 2**20)
    _one_line_error(proc, "differ in size", "4096x4096", "16x16")


def _read_in_subprocess(path: Path, memory_limit: int) -> subprocess.CompletedProcess:
    """``fxval.imageio.read_image(path)`` in a fresh interpreter under ``memory_limit`` bytes of address
    space; prints the shape and the largest value."""

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    code = ("import sys; from fxval.imageio import read_image; image = read_image(sys.argv[1]); "
            "print(image.shape, image.dtype, float(image.max()))")
    return subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60,
                          preexec_fn=limit_memory)


def test_a_16bit_image_within_the_budget_decodes_within_a_memory_bound(bombs):
    """A 16-bit RGB 4096x4096 PNG (100 MB of samples) decodes within 500 MB of address space, the
    interpreter and numpy included: its float32 RGB is 200 MB."""
    proc = _read_in_subprocess(bombs["deep4096"], 500 * 2**20)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["(4096,", "4096,", "3)", "float32", "0.0"]


@pytest.mark.parametrize("bomb, small", [("stream8", "small8"), ("stream16", "small16")])
def test_image_data_beyond_the_declared_size_is_never_inflated(bombs, bomb, small):
    """A 1.5 MB PNG that declares 16x16 but whose data inflates to 1.5 GB reads as its 16x16 pixels, in
    the memory a 16x16 image takes."""
    proc = _read_in_subprocess(bombs[bomb], 400 * 2**20)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["(16,", "16,", "3)", "float32", "0.0"]
    assert bombs[bomb].stat().st_size > 1_000_000 and bombs[small].stat().st_size < 200


def _exr_declaring(path: Path, width: int, height: int) -> None:
    """A small OpenEXR file whose header's data window is then made to declare ``width`` x ``height``."""
    from fxval.imageio import write_exr

    write_exr(path, np.full((4, 4, 3), 0.5, np.float32))
    data = bytearray(path.read_bytes())
    at = data.index(b"dataWindow\x00box2i\x00") + len(b"dataWindow\x00box2i\x00") + 4  # past the size field
    data[at:at + 16] = struct.pack("<4i", 0, 0, width - 1, height - 1)
    path.write_bytes(bytes(data))


def test_an_exr_is_checked_against_the_budget_from_its_header(tmp_path):
    _exr_declaring(tmp_path / "big.exr", 100_000, 100_000)
    _exr_declaring(tmp_path / "small.exr", 4, 4)
    proc = _fxval(tmp_path, "compare", "big.exr", "small.exr", memory_limit=BOMB_MEMORY_LIMIT)
    _one_line_error(proc, "big.exr", "100000x100000", "budget", "FXVAL_MAX_PIXELS")


def _grey_png(path: Path, width: int, height: int, value: int) -> None:
    from PIL import Image

    Image.fromarray(np.full((height, width), value, np.uint8)).save(path)


def test_the_pixel_budget_is_set_by_fxval_max_pixels(tmp_path):
    _grey_png(tmp_path / "a.png", 16, 16, 100)
    _grey_png(tmp_path / "b.png", 16, 16, 110)
    proc = _fxval(tmp_path, "compare", "a.png", "b.png", env={"FXVAL_MAX_PIXELS": "255"})
    _one_line_error(proc, "a.png", "16x16 = 256 pixels", "budget of 255 pixels", "FXVAL_MAX_PIXELS")
    proc = _fxval(tmp_path, "compare", "a.png", "b.png", "--json", env={"FXVAL_MAX_PIXELS": "256"})
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("value", ["lots", "0", "-5", "1e9"])
def test_a_bad_fxval_max_pixels_is_one_line(tmp_path, value):
    _grey_png(tmp_path / "a.png", 16, 16, 100)
    proc = _fxval(tmp_path, "compare", "a.png", "a.png", env={"FXVAL_MAX_PIXELS": value})
    _one_line_error(proc, "FXVAL_MAX_PIXELS", value, "positive whole number")


# ---- scene size limits ----------------------------------------------------------------------------------


def _lights(count: int) -> str:
    """``count`` dim spotlights in a row above the camera, as TOML."""
    return "".join(f'[[lights]]\nname = "l{k}"\nposition = [{(k % 10) / 5 - 1:.2f}, 1.0, 4.0]\n'
                   f"target = [0.0, 0.0, 0.0]\nintensity = [0.2, 0.2, 0.2]\n\n" for k in range(count))


def _scene_with(lights: int = 1, meshes: str | None = None) -> str:
    start, end = SCENE.index("[[lights]]"), SCENE.index("[materials.red]")
    text = SCENE[:start] + _lights(lights) + SCENE[end:]
    if meshes is not None:
        text = text[:text.index("[[meshes]]")] + meshes
    return text


@pytest.mark.parametrize("command", ["scene", "run"])
def test_a_scene_with_thousands_of_lights_is_refused_before_rendering(tmp_path, command):
    (tmp_path / "s.toml").write_text(_scene_with(lights=10_000))
    args = ["scene", "s.toml", "--res", "64x36"] if command == "scene" else \
        ["run", "--scene", "s.toml", "--effects", "shading", "--res", "64x36", "--out", "out", "--quiet"]
    proc = _fxval(tmp_path, *args, timeout=60)
    _one_line_error(proc, "s.toml", "'lights'", "10000 lights", "limit of 64", "FXVAL_MAX_LIGHTS")
    assert not (tmp_path / "out").exists() and not (tmp_path / "scene-preview.png").exists()


def test_the_light_limit_is_set_by_fxval_max_lights(tmp_path):
    (tmp_path / "s.toml").write_text(_scene_with(lights=3))
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={"FXVAL_MAX_LIGHTS": "2"})
    _one_line_error(proc, "3 lights", "limit of 2", "FXVAL_MAX_LIGHTS")
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={"FXVAL_MAX_LIGHTS": "3"})
    assert proc.returncode == 0, proc.stderr
    assert "lights: 3" in proc.stdout


def test_built_in_shapes_are_counted_before_any_mesh_is_made(tmp_path):
    """Spheres and tori of millions of triangles together: refused from their keys, before one is made."""
    shapes = "".join(f'[[meshes]]\nname = "s{k}"\nshape = "sphere"\nsubdivisions = 7\nmaterial = "red"\n\n'
                     for k in range(10))
    shapes += "".join(f'[[meshes]]\nname = "t{k}"\nshape = "torus"\nmajor_sections = 1024\n'
                      f'minor_sections = 1024\nmaterial = "red"\n\n' for k in range(3))
    (tmp_path / "big.toml").write_text(_scene_with(meshes=shapes))
    proc = _fxval(tmp_path, "scene", "big.toml", "--res", "64x36", memory_limit=BOMB_MEMORY_LIMIT, timeout=60)
    total = 10 * 20 * 4**7 + 3 * 2 * 1024 * 1024
    _one_line_error(proc, "big.toml", "'meshes'", f"{total} triangles", "limit of 4000000", "FXVAL_MAX_TRIANGLES")


def test_the_procedural_triangle_counts_are_those_of_the_meshes_made():
    from fxval.scene.geometry import build_mesh
    from fxval.scene.limits import procedural_triangles
    from fxval.scene.load import scene_from_dict

    shapes = [{"shape": "sphere", "subdivisions": 3}, {"shape": "box"}, {"shape": "cylinder", "sections": 7},
              {"shape": "plane"}, {"shape": "torus", "major_sections": 9, "minor_sections": 5},
              {"shape": "tetrahedron"}, {"shape": "arch", "sections": 11}]
    for shape in shapes:
        scene = scene_from_dict({"name": "s", "camera": {"position": [0, 0, 4], "target": [0, 0, 0]},
                                 "materials": {"m": {"albedo": [0.5, 0.5, 0.5]}},
                                 "meshes": [{"name": "x", "material": "m", **shape}]}, source="test")
        assert len(build_mesh(scene, scene.meshes[0]).indices) == procedural_triangles(scene.meshes[0]), shape


def test_mesh_files_are_counted_as_they_are_read(tmp_path):
    """A glTF's triangles count against the limit too: the scene is refused at the mesh that passes it."""
    _quad_gltf(tmp_path, "texture.png")
    _grey_png(tmp_path / "texture.png", 4, 4, 128)
    quads = "".join(f'[[meshes]]\nname = "q{k}"\nshape = "file"\nfile = "quad.gltf"\n\n' for k in range(3))
    (tmp_path / "s.toml").write_text(_scene_with(meshes=quads))
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={"FXVAL_MAX_TRIANGLES": "5"})
    _one_line_error(proc, "scene 'tiny'", "mesh 'q2'", "6 triangles", "limit of 5", "FXVAL_MAX_TRIANGLES")


def test_texture_pixels_are_counted_together_before_each_is_decoded(tmp_path):
    """Every material may use the same large image: the pixels of all of them count, each image's before
    it is decoded (a thousand materials of one 1024x1024 image would be a billion texels)."""
    (tmp_path / "big.png").write_bytes(_png(1024, 1024))
    materials = "".join(f'[materials.m{k}]\nalbedo_texture = "big.png"\n\n' for k in range(1000))
    (tmp_path / "s.toml").write_text(_scene_with().replace("[materials.red]", materials + "[materials.red]"))
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={"FXVAL_MAX_TEXTURE_PIXELS": str(4 * 2**20)},
                  memory_limit=BOMB_MEMORY_LIMIT, timeout=60)
    _one_line_error(proc, "albedo_texture 'big.png'", f"{5 * 2**20} texture pixels", f"limit of {4 * 2**20}",
                    "FXVAL_MAX_TEXTURE_PIXELS")


def test_the_documented_defaults():
    from fxval.imageio import DEFAULT_MAX_PIXELS, MAX_PIXELS_VARIABLE
    from fxval.scene.limits import LIGHTS, TEXTURE_PIXELS, TRIANGLES

    assert (LIGHTS.variable, LIGHTS.default) == ("FXVAL_MAX_LIGHTS", 64)
    assert (TRIANGLES.variable, TRIANGLES.default) == ("FXVAL_MAX_TRIANGLES", 4_000_000)
    assert (TEXTURE_PIXELS.variable, TEXTURE_PIXELS.default) == ("FXVAL_MAX_TEXTURE_PIXELS", 16384 * 16384)
    assert (MAX_PIXELS_VARIABLE, DEFAULT_MAX_PIXELS) == ("FXVAL_MAX_PIXELS", 8192 * 8192)


def test_built_in_textures_count_too(tmp_path):
    materials = "".join(f'[materials.m{k}]\nalbedo_texture = "builtin:tiles"\n\n' for k in range(3))
    (tmp_path / "s.toml").write_text(_scene_with().replace("[materials.red]", materials + "[materials.red]"))
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={"FXVAL_MAX_TEXTURE_PIXELS": "150000"})
    _one_line_error(proc, "builtin:tiles", f"{3 * 256 * 256} texture pixels", "limit of 150000")


@pytest.mark.parametrize("variable", ["FXVAL_MAX_LIGHTS", "FXVAL_MAX_TRIANGLES", "FXVAL_MAX_TEXTURE_PIXELS"])
def test_a_bad_limit_variable_is_one_line(tmp_path, variable):
    (tmp_path / "s.toml").write_text(SCENE)
    proc = _fxval(tmp_path, "scene", "s.toml", "--res", "64x36", env={variable: "many"})
    _one_line_error(proc, variable, "'many'", "positive whole number")


@pytest.mark.parametrize("res", ["100000x100000", "1000000x10", "7681x4321"])
@pytest.mark.parametrize("command", ["scene", "run"])
def test_an_absurd_resolution_is_refused_before_anything_allocates(tmp_path, command, res):
    (tmp_path / "s.toml").write_text(SCENE)
    args = ["scene", "s.toml", "--res", res] if command == "scene" else \
        ["run", "--scene", "s.toml", "--effects", "shading", "--res", res, "--out", "out", "--quiet"]
    proc = _fxval(tmp_path, *args, memory_limit=BOMB_MEMORY_LIMIT, timeout=60)
    _one_line_error(proc, f"resolution {res}")


# ---- the longest side of an image ----------------------------------------------------------------------


def _filtered_png(width: int, height: int, depth: int, colour_type: int, row_filter: int) -> bytes:
    """A PNG of zero samples whose every row carries ``row_filter`` (4: Paeth, the slow one to undo)."""
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour_type]
    row = bytes([row_filter]) + bytes((width * channels * depth + 7) // 8)
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(row * height, 9))
            + _chunk(b"IEND", b""))


def _jpeg_declaring(width: int, height: int) -> bytes:
    """A 4x4 JPEG whose frame header is then made to declare ``width`` x ``height``."""
    import io

    from PIL import Image

    out = io.BytesIO()
    Image.new("RGB", (4, 4)).save(out, "JPEG")
    data = bytearray(out.getvalue())
    at = data.index(b"\xff\xc0")
    data[at + 5:at + 9] = struct.pack(">HH", height, width)
    return bytes(data)


PNG16_PAETH, PNG8 = (lambda w, h: _filtered_png(w, h, 16, 2, 4)), (lambda w, h: _filtered_png(w, h, 8, 0, 4))


@pytest.mark.parametrize("make, width, height", [
    pytest.param(PNG16_PAETH, 2_000_000, 1, id="png16-paeth-wide"),
    pytest.param(PNG16_PAETH, 1, 40_000, id="png16-paeth-tall"),
    pytest.param(PNG8, 2_000_000, 1, id="png8-wide"), pytest.param(PNG8, 1, 40_000, id="png8-tall"),
    pytest.param(_jpeg_declaring, 60_000, 1, id="jpeg-wide"), pytest.param(_jpeg_declaring, 1, 40_000, id="jpeg-tall")])
def test_an_image_longer_than_the_side_limit_is_refused_from_its_header(make, width, height):
    """A 16-bit PNG is unfiltered one anti-diagonal at a time, so a 2,000,000x1 one inside the pixel budget
    means 2,000,000 steps: every format is refused on its header instead."""
    from fxval.errors import InputError
    from fxval.imageio import MAX_IMAGE_SIDE, read_pixels

    with pytest.raises(InputError, match=f"{width}x{height} pixels, a side longer than fxval's limit of "
                                         f"{MAX_IMAGE_SIDE}"):
        read_pixels(make(width, height), "hostile.png")


def test_an_image_as_long_as_the_side_limit_is_read():
    from fxval.imageio import MAX_IMAGE_SIDE, read_pixels

    assert read_pixels(_filtered_png(MAX_IMAGE_SIDE, 1, 8, 0, 4), "long.png").shape == (1, MAX_IMAGE_SIDE)


# ---- the memory a texture takes ----------------------------------------------------------------------


def test_a_texture_is_made_within_about_16_bytes_a_pixel(tmp_path):
    """A 4096x4096 RGB texture (16.8 Mpixel) is made within 700 MB of address space, the interpreter and
    numpy included: its float32 texels are 200 MB (in float64, one copy alone would be 400 MB)."""
    from PIL import Image

    Image.new("RGB", (4096, 4096), (200, 100, 50)).save(tmp_path / "big.png")
    (tmp_path / "scene.toml").write_text(scene_toml("big_texture", materials=(
        '[materials.red]\nalbedo_texture = "big.png"\nalbedo_factor = [0.5, 0.25, 1.0]\n')))
    code = ("import sys; from fxval.scene.load import load_scene; from fxval.scene.textures import load_texture; "
            "t = load_texture(load_scene(sys.argv[1]), 'red', 'big.png'); print(t.texels.shape, t.texels.dtype)")

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (700 * 2**20, 700 * 2**20))

    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "scene.toml")], capture_output=True,
                          text=True, timeout=120, preexec_fn=limit_memory)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["(4096,", "4096,", "3)", "float32"]


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("dissolve", [1.0, 0.6])
def test_texels_are_the_float64_srgb_formula_rounded_once_to_float32(dtype, channels, dissolve):
    """The texels and alpha are float32 of the float64 formula (sRGB decode of code / top, times the
    factor; alpha code / top times the dissolve), whichever way the texture is made."""
    from fxval.scene.model import Material
    from fxval.scene.textures import srgb_to_linear, texture_from_pixels

    top = np.iinfo(dtype).max
    pixels = np.random.default_rng(channels).integers(0, top + 1, (7, 5, channels), dtype=dtype)
    material = Material(albedo_texture="t.png", albedo_factor=[0.3, 0.77, 1.0], alpha_cutoff=0.5)
    texture = texture_from_pixels("t.png", pixels, material, "test", dissolve=dissolve)
    colour = pixels[..., :3] if channels >= 3 else np.repeat(pixels[..., :1], 3, axis=2)
    expected = (srgb_to_linear(colour / float(top)) * np.array([0.3, 0.77, 1.0])).astype(np.float32)
    assert texture.texels.tobytes() == expected.tobytes()
    if channels in (2, 4):
        assert texture.alpha.tobytes() == ((pixels[..., -1] / float(top)) * dissolve).astype(np.float32).tobytes()
    elif dissolve < 1.0:
        assert np.all(texture.alpha == np.float32(dissolve))
    else:
        assert texture.alpha is None


def test_an_image_within_the_budget_that_does_not_fit_the_memory_is_one_line(tmp_path):
    """An 8000x8000 PNG is within the pixel budget, but its float32 RGB (768 MB) does not fit 600 MB of
    address space: one line naming the image and FXVAL_MAX_PIXELS, not a MemoryError traceback."""
    (tmp_path / "a.png").write_bytes(_png(8000, 8000, colour_type=0))
    (tmp_path / "b.png").write_bytes(_png(8000, 8000, colour_type=0))
    proc = _fxval(tmp_path, "compare", "a.png", "b.png", memory_limit=600 * 2**20)
    _one_line_error(proc, "a.png", "not enough memory", "FXVAL_MAX_PIXELS")
