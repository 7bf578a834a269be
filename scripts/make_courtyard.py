"""Make the Sponza-like test courtyard: one glTF 2.0 file (.gltf + .bin + PNG textures) and its scene TOML.

    .venv/bin/python scripts/make_courtyard.py [OUT_DIR] [--sections N]

    .venv/bin/python scripts/make_courtyard.py OUT_DIR --sponza [--sections N] [--texture-size N]

OUT_DIR defaults to scenes/courtyard. The file is what a user brings: 100+ primitives under a node tree
(translations, rotations), nine metallic-roughness materials, a tiled floor texture (REPEAT sampler) with a
metallic-roughness texture and a normal map (with a TANGENT attribute), plaster walls with a
metallic-roughness texture whose blue channel is about 0.002 and no factors (the Khronos Sponza's case) and a
normal map without tangents (generated), fabric textures, alpha-masked ivy (a leaf texture with alpha,
alphaMode MASK), a leaded window of alphaMode BLEND (glass-ish: panes of alpha 0.3 composited over the wall behind),
an emissive lantern globe (KHR_materials_emissive_strength), vertex normals on some primitives and none on
others. The scene file adds a fur rug (a box declared with ``fur``). ``--sections`` sets the columns'
tessellation (the benchmark's 300k-triangle scene uses it). ``--sponza`` writes a Sponza-class scene instead
(:func:`build_sponza`: 260k+ triangles, 45 textures of 1024x1024), never committed: benchmarks and tests make
it where they keep their files (:func:`sponza_folder`). Deterministic: the same bytes on every run.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np

MATERIALS = [  # name, base colour (linear), metallic, roughness (None: absent), texture, alpha mode, more
    ("floor_tiles", (1.0, 1.0, 1.0), None, None, "tiles.png", "OPAQUE",
     {"metallicRoughnessTexture": "tiles_mr.png", "normalTexture": "tiles_normal.png"}),
    ("stone", (0.62, 0.57, 0.5), 0.0, 0.8, None, "OPAQUE", {}),
    ("plaster", (0.9, 0.85, 0.8), None, None, "plaster.png", "OPAQUE",
     {"metallicRoughnessTexture": "plaster_mr.png", "normalTexture": "plaster_normal.png"}),
    ("fabric", (1.0, 1.0, 1.0), 0.0, 0.7, "fabric.png", "OPAQUE", {}),
    ("ivy", (1.0, 1.0, 1.0), 0.0, 0.6, "leaves.png", "MASK", {}),
    ("bronze", (0.75, 0.5, 0.25), 1.0, 0.35, None, "OPAQUE", {}),
    ("terracotta", (0.6, 0.3, 0.18), 0.0, 0.5, None, "OPAQUE", {}),
    ("window", (1.0, 1.0, 1.0), 0.0, 0.3, "window.png", "BLEND", {}),
    ("lantern", (0.9, 0.85, 0.7), 0.0, 0.4, None, "OPAQUE",
     {"emissiveFactor": [1.0, 0.8, 0.5], "emissiveStrength": 3.0}),
]
FLOOR, PLASTER, FABRIC, IVY, BRONZE, TERRACOTTA, STONE, WINDOW, LANTERN = (0, 2, 3, 4, 5, 6, 1, 7, 8)


def _png(pixels: np.ndarray, level: int = 9) -> bytes:
    """A PNG (8-bit RGB or RGBA) written with zlib only, so the bytes never depend on an image library."""
    h, w, c = pixels.shape
    raw = b"".join(b"\x00" + pixels[y].tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, 8, 6 if c == 4 else 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, level)) + chunk(b"IEND", b"")


def textures() -> dict[str, np.ndarray]:
    n = 256
    y, x = np.mgrid[0:n, 0:n] / n
    rng = np.random.default_rng(7)
    tile = (np.floor(x * 4) + 3 * np.floor(y * 4)) % 4
    grout = np.minimum((x * 4) % 1, (y * 4) % 1) < 0.05
    tiles = np.stack([180 - 12 * tile, 160 - 9 * tile, 130 - 6 * tile], axis=-1)
    tiles[grout] = (80, 72, 64)
    plaster = 200 + 20 * np.sin(2 * np.pi * (3 * x + 0.3 * np.sin(2 * np.pi * 2 * y)))[..., None] * np.array([1, 0.9, 0.8])
    fabric = np.where((np.sin(2 * np.pi * 8 * x) > 0.2)[..., None], np.array([150, 30, 40]), np.array([200, 160, 60]))
    leaves = np.zeros((n, n, 4))
    for cx, cy, r, a in zip(rng.uniform(0, 1, 40), rng.uniform(0, 1, 40), rng.uniform(0.06, 0.12, 40),
                            rng.uniform(0, np.pi, 40)):
        dx, dy = (x - cx + 0.5) % 1 - 0.5, (y - cy + 0.5) % 1 - 0.5  # tiles seamlessly
        u, v = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
        inside = (u / r) ** 2 + (v / (0.45 * r)) ** 2 < 1.0
        shade = 0.75 + 0.25 * math.cos(3 * a)
        leaves[inside] = (60 * shade, 120 * shade, 40 * shade, 255)
    # Metallic-roughness: green roughness, blue metallic (about 0.002: a dielectric, as Sponza's are).
    tiles_mr = np.stack([np.full((n, n), 255.0), 90 + 25 * tile, (rng.random((n, n)) < 0.5) * 1.0], axis=-1)
    tiles_mr[grout] = (255, 230, 0)
    m = 64
    plaster_mr = np.stack([np.full((m, m), 255.0), np.full((m, m), 230.0), (rng.random((m, m)) < 0.5) * 1.0], -1)
    # Normal maps (tangent space: x right, y up the image), from height fields: grooves along the grout, and
    # the plaster's waves.
    groove = np.clip(np.minimum(np.minimum((x * 4) % 1, 1 - (x * 4) % 1), np.minimum((y * 4) % 1, 1 - (y * 4) % 1))
                     / 0.05, 0.0, 1.0)
    tiles_normal = _normal_map(groove, 6.0)
    plaster_normal = _normal_map(np.sin(2 * np.pi * (3 * x + 0.3 * np.sin(2 * np.pi * 2 * y))), 0.6)
    # A leaded window: lead cames (opaque) around panes of alpha 0.3 (BLEND: 30 % pane over the wall behind).
    k = 64
    wy, wx = np.mgrid[0:k, 0:k] / k
    came = (np.minimum((wx * 4) % 1, (wy * 6) % 1) < 0.08)
    window = np.zeros((k, k, 4))
    window[...] = (150, 180, 170, 77)
    window[came] = (40, 40, 45, 255)
    return {"tiles.png": tiles, "plaster.png": plaster, "fabric.png": fabric, "leaves.png": leaves,
            "tiles_mr.png": tiles_mr, "plaster_mr.png": plaster_mr, "tiles_normal.png": tiles_normal,
            "plaster_normal.png": plaster_normal, "window.png": window}


def _normal_map(height: np.ndarray, strength: float) -> np.ndarray:
    """A tangent-space normal map (8-bit values) of a tileable height field whose rows run down the image:
    x along the columns, y up the image (the rows' opposite), as glTF's normal textures are."""
    d_col = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) / 2  # per texel
    d_up = -(np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) / 2
    v = np.stack([-strength * d_col, -strength * d_up, np.ones_like(height)], axis=-1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return np.round((v + 1.0) / 2.0 * 255.0)


class Builder:
    """Accumulates one binary buffer, its views and accessors, meshes and nodes."""

    def __init__(self):
        self.blob = bytearray()
        self.views, self.accessors, self.meshes, self.nodes = [], [], [], []

    def _accessor(self, array: np.ndarray, kind: str, component: int, target: int) -> int:
        while len(self.blob) % 4:
            self.blob += b"\x00"
        data = np.ascontiguousarray(array).tobytes()
        self.views.append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data), "target": target})
        self.blob += data
        acc = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(len(array)), "type": kind}
        if kind == "VEC3" and component == 5126:
            acc["min"], acc["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def mesh(self, name: str, parts, translation=(0.0, 0.0, 0.0), rotation=None) -> None:
        """A node with one mesh of primitives ``parts``: (positions, faces, uvs or None, normals or None,
        material index[, tangents])."""
        prims = []
        for pos, faces, uv, normals, material, *tangents in parts:
            attrs = {"POSITION": self._accessor(pos.astype("<f4"), "VEC3", 5126, 34962)}
            if normals is not None:
                attrs["NORMAL"] = self._accessor(normals.astype("<f4"), "VEC3", 5126, 34962)
            if uv is not None:
                attrs["TEXCOORD_0"] = self._accessor(uv.astype("<f4"), "VEC2", 5126, 34962)
            if tangents:
                attrs["TANGENT"] = self._accessor(tangents[0].astype("<f4"), "VEC4", 5126, 34962)
            index = self._accessor(faces.astype("<u4").ravel(), "SCALAR", 5125, 34963)
            prims.append({"attributes": attrs, "indices": index, "material": material})
        self.meshes.append({"name": name, "primitives": prims})
        node = {"name": name, "mesh": len(self.meshes) - 1, "translation": list(map(float, translation))}
        if rotation is not None:
            node["rotation"] = list(map(float, rotation))
        self.nodes.append(node)


def _box(size):
    import trimesh

    m = trimesh.creation.box(extents=size)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _quad(w: float, h: float, uv_scale=(1.0, 1.0)):
    """A quad in the XY plane, y from 0 to h, facing +Z, uv (0, 0) at its top left (glTF's convention)."""
    pos = np.array([[-w / 2, 0, 0], [w / 2, 0, 0], [w / 2, h, 0], [-w / 2, h, 0]], dtype=np.float64)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float64) * uv_scale
    return pos, np.array([[0, 1, 2], [0, 2, 3]]), uv, np.tile([0.0, 0.0, 1.0], (4, 1))


def _column(radius: float, height: float, sections: int):
    import trimesh

    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    return np.asarray(m.vertices) + [0, height / 2, 0], np.asarray(m.faces)


def _arch(r0: float, r1: float, depth: float, sections: int):
    import trimesh

    profile = np.array([[r0, -depth / 2], [r1, -depth / 2], [r1, depth / 2], [r0, depth / 2], [r0, -depth / 2]])
    m = trimesh.creation.revolve(profile, angle=math.pi, sections=sections)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _sphere(radius: float):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    v = np.asarray(m.vertices)
    return v, np.asarray(m.faces), v / radius


Y_TO_Z = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # quaternion (x, y, z, w): +90 deg about X
FACE_X = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))  # +90 deg about Y: +Z turns to +X
FACE_MX = (0.0, -math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))


def _court(b: Builder, sections: int) -> None:
    hw, hl, bay = 6.0, 12.0, 2.4
    pos, faces, uv, nrm = _quad(2 * hw, 2 * hl, (hw, hl))  # 2 m tiles, the sampler repeats
    tangents = np.tile([1.0, 0.0, 0.0, 1.0], (len(pos), 1))  # u runs along +X, the image's up along +Y
    b.mesh("floor", [(pos, faces, uv, nrm, FLOOR, tangents)], translation=(0.0, 0.0, hl),
           rotation=(-Y_TO_Z[0], 0, 0, Y_TO_Z[3]))
    for side, sx, facing in (("west", -1.0, FACE_X), ("east", 1.0, FACE_MX)):
        wall, wf, wuv, wn = _quad(2 * hl, 8.0, (6.0, 2.0))
        b.mesh(f"wall_{side}", [(wall, wf, wuv, wn, PLASTER)], translation=(sx * hw, 0.0, 0.0), rotation=facing)
    back, bf, buv, bn = _quad(2 * hw, 8.0, (3.0, 2.0))
    b.mesh("wall_north", [(back, bf, buv, bn, PLASTER)], translation=(0.0, 0.0, -hl))
    zs = [-hl + 1.2 + bay * i for i in range(10)]
    for side, sx in (("west", -1.0), ("east", 1.0)):
        for level, (y0, height) in enumerate([(0.0, 3.0), (4.4, 2.4)]):
            for i, z in enumerate(zs):
                p, f = _column(0.22, height, sections)
                b.mesh(f"column_{side}_{level}_{i}", [(p, f, None, None, 1)], translation=(sx * 4.2, y0, z))
            for i in range(len(zs) - 1):
                p, f = _arch(bay / 2 - 0.22, bay / 2 + 0.05, 0.44, 24)
                b.mesh(f"arch_{side}_{level}_{i}", [(p, f, None, None, 1)],
                       translation=(sx * 4.2, y0 + height, (zs[i] + zs[i + 1]) / 2), rotation=FACE_X)
            p, f = _box((0.6, 0.3, 2 * hl))
            b.mesh(f"cornice_{side}_{level}", [(p, f, None, None, 1)],
                   translation=(sx * 4.2, y0 + height + bay / 2 + 0.2, 0.0))
    _dressing(b, zs, hw)
    p, f, uv, n = _quad(2.0, 3.0)  # a leaded window in the north wall, 5 cm in front of the plaster
    b.mesh("window", [(p, f, uv, n, WINDOW)], translation=(0.0, 3.5, -hl + 0.05))
    sp, sf, sn = _sphere(0.18)  # a lantern globe hanging over the court
    b.mesh("lantern", [(sp, sf, None, sn, LANTERN)], translation=(0.0, 3.2, 1.5))


def _dressing(b: Builder, zs, hw: float) -> None:
    for k, z in enumerate(zs[1:-1:2]):  # ivy on both walls, 5 cm off the plaster: it casts shadows on it
        for side, sx, facing in (("west", -1.0, FACE_X), ("east", 1.0, FACE_MX)):
            p, f, uv, n = _quad(1.6, 2.6, (2.0, 3.0))
            b.mesh(f"ivy_{side}_{k}", [(p, f, uv, n, 4)], translation=(sx * (hw - 0.05), 0.3 + 0.4 * k, z),
                   rotation=facing)
    for k, z in enumerate(zs[2:-1:3]):  # drapes hanging between the upper columns
        for side, sx, facing in (("west", -1.0, FACE_X), ("east", 1.0, FACE_MX)):
            p, f, uv, n = _quad(1.5, 2.2)
            b.mesh(f"drape_{side}_{k}", [(p, f, uv, n, 3)], translation=(sx * 3.9, 4.6, z + 1.2), rotation=facing)
    for k, z in enumerate(zs[1:-1:2]):  # urns on plinths along the court's axis
        p, f = _box((0.6, 0.8, 0.6))
        sp, sf, sn = _sphere(0.35)
        b.mesh(f"urn_{k}", [(p + [0, 0.4, 0], f, None, None, 1), (sp + [0, 1.15, 0], sf, None, sn, 6 if k % 2 else 5)],
               translation=(1.6 * (-1) ** k, 0.0, z))


def build(folder: Path, *, sections: int = 24) -> Path:
    """Write courtyard.gltf, courtyard.bin and the textures into ``folder``; returns the .gltf's path."""
    folder.mkdir(parents=True, exist_ok=True)
    b = Builder()
    _court(b, sections)
    images = textures()
    for name, pixels in images.items():
        (folder / name).write_bytes(_png(np.clip(pixels, 0, 255).astype(np.uint8)))
    tex_names = list(images)
    materials = []
    for name, base, metallic, rough, tex, mode, more in MATERIALS:
        pbr = {"baseColorFactor": [*base, 1.0]}
        if metallic is not None:  # absent: 1, times the metallic-roughness texture
            pbr.update(metallicFactor=metallic, roughnessFactor=rough)
        if tex is not None:
            pbr["baseColorTexture"] = {"index": tex_names.index(tex)}
        if "metallicRoughnessTexture" in more:
            pbr["metallicRoughnessTexture"] = {"index": tex_names.index(more["metallicRoughnessTexture"])}
        m = {"name": name, "pbrMetallicRoughness": pbr, "doubleSided": True}
        if "normalTexture" in more:
            m["normalTexture"] = {"index": tex_names.index(more["normalTexture"])}
        if "emissiveFactor" in more:
            m["emissiveFactor"] = more["emissiveFactor"]
            m["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": more["emissiveStrength"]}}
        if mode == "MASK":
            m.update(alphaMode="MASK", alphaCutoff=0.5)
        elif mode == "BLEND":
            m.update(alphaMode="BLEND")
        materials.append(m)
    (folder / "courtyard.bin").write_bytes(bytes(b.blob))
    doc = {"asset": {"version": "2.0", "generator": "fxval scripts/make_courtyard.py"},
           "extensionsUsed": ["KHR_materials_emissive_strength"], "scene": 0,
           "scenes": [{"nodes": list(range(len(b.nodes)))}], "nodes": b.nodes, "meshes": b.meshes,
           "materials": materials, "buffers": [{"uri": "courtyard.bin", "byteLength": len(b.blob)}],
           "bufferViews": b.views, "accessors": b.accessors, "samplers": [{"wrapS": 10497, "wrapT": 10497}],
           "images": [{"uri": n} for n in tex_names], "textures": [{"source": i, "sampler": 0} for i in range(len(tex_names))]}
    path = folder / "courtyard.gltf"
    path.write_text(json.dumps(doc, indent=1) + "\n")
    (folder / "courtyard.toml").write_text(SCENE_TOML)
    return path


LIGHTS = [  # name, position, target, intensity (W/sr), cutoff angle, beam width (degrees)
    ("sun_west", (-1.5, 9.0, 6.0), (-5.5, 1.0, 2.0), (260.0, 240.0, 210.0), 35.0, 25.0),
    ("sun_east", (1.5, 9.0, -2.0), (5.5, 1.0, -6.0), (240.0, 230.0, 210.0), 35.0, 25.0),
    ("court", (0.0, 7.5, 3.0), (0.0, 0.0, -3.0), (150.0, 150.0, 160.0), 40.0, 30.0),
    ("far_end", (0.0, 5.0, -5.0), (0.0, 2.0, -12.0), (80.0, 70.0, 60.0), 45.0, 35.0),
]


def _light_toml(name: str, position, target, intensity, cutoff_angle: float, beam_width: float) -> str:
    return (f'[[lights]]\nname = "{name}"\nposition = {list(position)}\ntarget = {list(target)}\n'
            f"intensity = {list(intensity)}\ncutoff_angle = {cutoff_angle}\nbeam_width = {beam_width}\n")


SCENE_TOML = """\
# The Sponza-like test courtyard (scripts/make_courtyard.py): one glTF mesh entry brings its materials.
name = "courtyard"
description = "A glTF courtyard: 100+ primitives, 9 metallic-roughness materials, normal maps, alpha-masked ivy, a lantern"

[camera]
position = [0.0, 1.7, 11.0]
target = [0.0, 2.4, -4.0]
fov = 70.0
far = 60.0
aperture_radius = 0.05
focus_distance = 8.0

[ambient]
radiance = [0.04, 0.04, 0.045]

""" + "\n".join(_light_toml(*light) for light in LIGHTS) + """
[materials.pelt]  # the rug's: every primitive of the glTF brings its own material
albedo_texture = "builtin:fur"

[[meshes]]
name = "courtyard"
shape = "file"
file = "courtyard.gltf"

[[meshes]]  # a fur rug on the court's floor, in the light of 'court': the fur effect's surface
name = "rug"
shape = "box"
size = [1.6, 0.04, 1.0]
material = "pelt"
fur = "short_combed"
transform = { translate = [0.0, 0.02, 4.0], rotate = [0.0, 20.0, 0.0] }
"""


# The Sponza-class scene (build_sponza): the courtyard's node tree, columns tessellated to a Sponza's triangle
# count, and each primitive group given materials of its own with 1024x1024 textures, as the Khronos Sponza's
# are: 25 base-colour images (three with alpha, for MASK foliage), metallic-roughness and normal maps shared
# by several materials, and one normal map stored twice under two names (byte-identical files, as exporters
# write them).
SPONZA_KINDS = (  # material group, how many, base-colour pattern, metallic-roughness map, normal map
    ("floor", 1, "tiles", True, True), ("plaster", 3, "plaster", True, True), ("stone", 6, "bricks", True, True),
    ("arch", 4, "bricks", True, True), ("cornice", 2, "plaster", True, True), ("foliage", 3, "leaves", False, False),
    ("fabric", 3, "fabric", False, False), ("plinth", 2, "bricks", True, True), ("vase", 1, "metal", True, False))
SPONZA_MAPS = 10  # metallic-roughness maps, and normal maps (the last a byte copy of the first)
SPONZA_VERSION = 2  # of what build_sponza writes: part of its folder's name in sponza_folder


def _noise(rng, n: int, cells: int) -> np.ndarray:
    """Blocky value noise in [0, 1) at ``cells`` x ``cells`` cells, upsampled to n x n (it tiles)."""
    return np.kron(rng.random((cells, cells)), np.ones((n // cells, n // cells)))


def sponza_image(pattern: str, k: int, n: int) -> np.ndarray:
    """Base-colour texels (0-255, RGB, or RGBA for 'leaves') of pattern ``pattern``, variant ``k``."""
    rng = np.random.default_rng(1000 + k)
    y, x = np.mgrid[0:n, 0:n] / n
    tint = rng.uniform(0.75, 1.0, size=3)
    detail = (0.85 + 0.15 * _noise(rng, n, 64) + 0.05 * _noise(rng, n, 256))[..., None]
    if pattern in ("tiles", "bricks"):
        rows = 4 + k % 4
        shift = 0.5 * (np.floor(y * rows) % 2) if pattern == "bricks" else 0.0
        brick = np.floor(x * rows / 2 + shift) + 7 * np.floor(y * rows)
        mortar = np.minimum((x * rows / 2 + shift) % 1 * 2, (y * rows) % 1) < 0.06
        base = (170 + 30 * np.sin(brick * 1.7))[..., None] * tint * detail
        base[mortar] = (90, 82, 72)
    elif pattern == "plaster":
        base = (205 + 25 * np.sin(2 * np.pi * (3 * x + 0.3 * np.sin(2 * np.pi * (2 + k) * y))))[..., None] * tint * detail
    elif pattern == "fabric":
        stripe = np.sin(2 * np.pi * (6 + 2 * k) * x) > 0.2
        base = np.where(stripe[..., None], np.array([150, 30, 40]), np.array([200, 160, 60])) * tint * detail
    elif pattern == "metal":
        base = np.full((n, n, 3), 200.0) * tint * detail
    else:  # leaves: ellipses of leaf colour on transparent black
        base = np.zeros((n, n, 4))
        for cx, cy, r, a in zip(rng.uniform(0, 1, 60), rng.uniform(0, 1, 60), rng.uniform(0.04, 0.1, 60),
                                rng.uniform(0, np.pi, 60)):
            dx, dy = (x - cx + 0.5) % 1 - 0.5, (y - cy + 0.5) % 1 - 0.5
            u, v = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
            inside = (u / r) ** 2 + (v / (0.45 * r)) ** 2 < 1.0
            shade = 0.75 + 0.25 * math.cos(3 * a)
            base[inside] = (60 * shade * tint[0], 120 * shade * tint[1], 40 * shade * tint[2], 255)
    return base


def sponza_maps(k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Metallic-roughness (green roughness, blue metallic: about 0.002, a dielectric, or 1 on metal patches for
    odd ``k``) and tangent-space normal texels (0-255) of variant ``k``."""
    rng = np.random.default_rng(2000 + k)
    y, x = np.mgrid[0:n, 0:n] / n
    rough = 120 + 100 * _noise(rng, n, 32)
    metal = (_noise(rng, n, 8) > 0.7) * 254.0 if k % 2 else (rng.random((n, n)) < 0.5) * 1.0
    mr = np.stack([np.full((n, n), 255.0), rough, metal], axis=-1)
    rows = 4 + k % 4
    groove = np.clip(np.minimum(np.minimum((x * rows) % 1, 1 - (x * rows) % 1),
                                np.minimum((y * rows) % 1, 1 - (y * rows) % 1)) / 0.05, 0.0, 1.0)
    return mr, _normal_map(groove + 0.2 * np.sin(2 * np.pi * (k + 1) * x), 4.0)


def _sponza_materials(n: int) -> tuple[list[dict], list[tuple[str, np.ndarray]], dict[str, list[int]]]:
    """The materials (glTF), the images (file name, texels) and each group's material indices."""
    images: list[tuple[str, np.ndarray]] = []
    for k in range(SPONZA_MAPS):
        mr, normal = sponza_maps(k, n)
        images += [(f"mr_{k}.png", mr), (f"normal_{k}.png", normal if k < SPONZA_MAPS - 1 else images[1][1])]
    materials, groups = [], {}
    for group, count, pattern, has_mr, has_normal in SPONZA_KINDS:
        for j in range(count):
            index = len(materials)
            images.append((f"{group}_{j}.png", sponza_image(pattern, index, n)))
            pbr = {"baseColorTexture": {"index": len(images) - 1}}  # no factors: the textures' own values
            m = {"name": f"{group}_{j}", "pbrMetallicRoughness": pbr, "doubleSided": True}
            if has_mr:
                pbr["metallicRoughnessTexture"] = {"index": 2 * (index % SPONZA_MAPS)}
            else:
                pbr.update(metallicFactor=0.0, roughnessFactor=0.7)
            if has_normal:
                m["normalTexture"] = {"index": 2 * (index % SPONZA_MAPS) + 1}
            if pattern == "leaves":
                m.update(alphaMode="MASK", alphaCutoff=0.5)
            materials.append(m)
            groups.setdefault(group, []).append(index)
    groups["glass"] = [len(materials)]
    materials.append({"name": "glass", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.7, 0.65, 0.3],
                      "metallicFactor": 0.0, "roughnessFactor": 0.3}, "alphaMode": "BLEND", "doubleSided": True})
    groups["lantern"] = [len(materials)]
    materials.append({"name": "lantern", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.85, 0.7, 1.0],
                      "metallicFactor": 0.0, "roughnessFactor": 0.4}, "emissiveFactor": [1.0, 0.8, 0.5],
                      "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 3.0}}, "doubleSided": True})
    return materials, images, groups


def _sponza_group(mesh_name: str, primitive: int) -> tuple[str, int]:
    """The material group of a primitive of the courtyard's node tree, and which of the group's materials."""
    parts = mesh_name.split("_")
    number = int(parts[-1]) if parts[-1].isdigit() else 0
    if mesh_name == "floor":
        return "floor", 0
    if mesh_name.startswith("wall"):
        return "plaster", {"west": 0, "east": 1, "north": 2}[parts[1]]
    if mesh_name.startswith("column"):
        return "stone", number + 3 * int(parts[2])
    if mesh_name.startswith("arch"):
        return "arch", number + int(parts[2])
    if mesh_name.startswith("cornice"):
        return "cornice", ("west", "east").index(parts[1])
    if mesh_name.startswith("ivy"):
        return "foliage", number
    if mesh_name.startswith("drape"):
        return "fabric", number
    if mesh_name.startswith("urn"):
        return ("plinth", number) if primitive == 0 else ("vase", 0)
    return ("glass", 0) if mesh_name == "window" else ("lantern", 0)


def build_sponza(folder: Path, *, sections: int = 1600, texture_size: int = 1024) -> Path:
    """Write a Sponza-class scene into ``folder`` (sponza.gltf, sponza.bin, its PNGs and sponza.toml): the
    courtyard's 109 primitives with columns of ``sections`` sections (1600: about 265k triangles), 27
    materials and 45 images of ``texture_size`` squared (see SPONZA_KINDS); returns the .gltf's path."""
    folder.mkdir(parents=True, exist_ok=True)
    b = Builder()
    _court(b, sections)
    materials, images, groups = _sponza_materials(texture_size)
    for mesh in b.meshes:
        for p_index, prim in enumerate(mesh["primitives"]):
            group, k = _sponza_group(mesh["name"], p_index)
            prim["material"] = groups[group][k % len(groups[group])]
    for name, pixels in images:
        (folder / name).write_bytes(_png(np.clip(pixels, 0, 255).astype(np.uint8), level=6))
    (folder / "sponza.bin").write_bytes(bytes(b.blob))
    doc = {"asset": {"version": "2.0", "generator": "fxval scripts/make_courtyard.py --sponza"},
           "extensionsUsed": ["KHR_materials_emissive_strength"], "scene": 0,
           "scenes": [{"nodes": list(range(len(b.nodes)))}], "nodes": b.nodes, "meshes": b.meshes,
           "materials": materials, "buffers": [{"uri": "sponza.bin", "byteLength": len(b.blob)}],
           "bufferViews": b.views, "accessors": b.accessors, "samplers": [{"wrapS": 10497, "wrapT": 10497}],
           "images": [{"uri": name} for name, _ in images],
           "textures": [{"source": i, "sampler": 0} for i in range(len(images))]}
    path = folder / "sponza.gltf"
    path.write_text(json.dumps(doc, indent=1) + "\n")
    (folder / "sponza.toml").write_text(SPONZA_TOML)
    return path


def sponza_folder(root: Path, *, sections: int = 1600, texture_size: int = 1024) -> Path:
    """The folder under ``root`` holding the Sponza-class scene of these parameters, written once (to a
    temporary sibling, then renamed: a reader never sees half a scene); returns its sponza.toml."""
    folder = Path(root) / f"sponza-v{SPONZA_VERSION}-s{sections}-t{texture_size}"
    if not (folder / "sponza.toml").exists():
        import shutil
        import tempfile

        Path(root).mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=folder.name + ".", dir=root))
        build_sponza(tmp, sections=sections, texture_size=texture_size)
        try:
            tmp.rename(folder)
        except OSError:  # another process wrote it first
            shutil.rmtree(tmp, ignore_errors=True)
    return folder / "sponza.toml"


SPONZA_TOML = SCENE_TOML.split("[materials.pelt]")[0].replace(
    '"courtyard"', '"sponza_class"', 1).replace(
    "# The Sponza-like test courtyard (scripts/make_courtyard.py): one glTF mesh entry brings its materials.",
    "# A Sponza-class scene (scripts/make_courtyard.py --sponza): one glTF mesh entry brings its materials.").replace(
    'description = "A glTF courtyard: 100+ primitives, 9 metallic-roughness materials, normal maps, alpha-masked ivy, '
    'a lantern"', 'description = "A Sponza-class glTF: 260k+ triangles, 109 primitives, 27 materials, 45 textures '
    'of 1024x1024, alpha-masked foliage"') + """[[meshes]]
name = "sponza"
shape = "file"
file = "sponza.gltf"
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", nargs="?", default=str(Path(__file__).resolve().parent.parent / "scenes" / "courtyard"))
    p.add_argument("--sections", type=int, default=None, help="sections of each column (tessellation; default 24, "
                   "or 1600 with --sponza)")
    p.add_argument("--sponza", action="store_true", help="write the Sponza-class scene (build_sponza) instead")
    p.add_argument("--texture-size", type=int, default=1024, help="with --sponza: each texture's width and height")
    args = p.parse_args()
    if args.sponza:
        print(build_sponza(Path(args.out), sections=args.sections or 1600, texture_size=args.texture_size))
    else:
        print(build(Path(args.out), sections=args.sections or 24))


if __name__ == "__main__":
    main()
