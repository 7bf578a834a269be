"""Generated glTF 2.0 test assets with known answers (issue 28): pure Python, written into a given folder.

Each asset function writes a .gltf, its .bin and PNG textures (Pillow) and a scene TOML (a camera, one
spotlight, no ``[materials]`` table: the file brings its own), and returns the scene's path and the asset's
known answers, worked out here from the glTF 2.0 specification, not from fxval:

* :func:`metal_rough_spheres`: a grid of spheres over metallic x roughness, factors only (like Khronos'
  MetalRoughSpheres);
* :func:`textured_metal_rough`: a quad whose metallic and roughness come only from its
  metallicRoughnessTexture (blue: metallic, green: roughness), the factors absent (default 1);
* :func:`normal_mapped`: quads with one constant tilted tangent-space normal, with a TANGENT attribute
  (under a rotated node, and under a mirroring one) and without one (tangents to be generated);
* :func:`emissive`: a quad with an emissive texture, emissiveFactor and KHR_materials_emissive_strength;
* :func:`texture_transform`: a quad whose base colour texture has KHR_texture_transform (the extension's
  own example: the lower left quadrant, rotated clockwise 90 degrees);
* :func:`sponza_trap`: baseColorTexture and a metallicRoughnessTexture whose blue channel is about 0.002,
  with no metallicFactor (the Khronos Sponza's materials: metal by the factor's default, dielectric by the
  texture);
* :func:`unused_parts`: what fxval does not use, one of each kind (extensions, a second texture
  coordinate set, sampler filters, cameras, animations, skins, morph targets, doubleSided false; BLEND is rendered, not warned about).

The answers (``answers["points"][NAME]``) are the values the renderers must see at named points of the
surface: ``uv`` (TEXCOORD_0), ``position`` (world space, on the surface), ``material`` (the file's name),
and per slot the texel decoded as the contract says, factors applied: ``base_color`` (linear),
``metallic``, ``roughness``, ``emissive`` (W/(m^2 sr)), ``normal`` (the world-space shading normal of
rule 2, for a viewer on the +Z side). Textures are uniform around every named point (at least a texel on
each side), so any filtering gives these values.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

FLOAT, UINT = 5126, 5125


def srgb_to_linear(c):
    """The sRGB transfer function's inverse (IEC 61966-2-1), for 8-bit values ``c`` / 255."""
    c = np.asarray(c, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def unorm(q):
    return np.asarray(q, dtype=np.float64) / 255.0


def _png(path: Path, pixels: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(pixels, dtype=np.uint8)).save(path)


class Gltf:
    """One glTF document and its buffer, built up item by item."""

    def __init__(self, name: str):
        self.name = name
        self.blob = bytearray()
        self.doc: dict = {"asset": {"version": "2.0", "generator": "fxval tests/gltf_assets.py"}, "scene": 0,
                          "scenes": [{"nodes": []}], "nodes": [], "meshes": [], "materials": [], "accessors": [],
                          "bufferViews": [], "textures": [], "images": [], "samplers": []}
        self.pngs: dict[str, np.ndarray] = {}

    def accessor(self, array, kind: str, component: int = FLOAT) -> int:
        array = np.ascontiguousarray(array, dtype="<f4" if component == FLOAT else "<u4")
        while len(self.blob) % 4:
            self.blob += b"\x00"
        data = array.tobytes()
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)})
        self.blob += data
        acc = {"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": component,
               "count": int(len(array)), "type": kind}
        if kind == "VEC3" and component == FLOAT:
            acc["min"], acc["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def material(self, material: dict) -> int:
        self.doc["materials"].append({"doubleSided": True, **material})
        return len(self.doc["materials"]) - 1

    def texture(self, pixels: np.ndarray, *, sampler: dict | None = None) -> int:
        """A texture of ``pixels`` (uint8 RGB or RGBA), its own PNG, with ``sampler`` (default: REPEAT and no
        filters)."""
        file = f"{self.name}_{len(self.doc['images'])}.png"
        self.pngs[file] = pixels
        self.doc["images"].append({"uri": file})
        self.doc["samplers"].append(sampler or {"wrapS": 10497, "wrapT": 10497})
        self.doc["textures"].append({"source": len(self.doc["images"]) - 1,
                                     "sampler": len(self.doc["samplers"]) - 1})
        return len(self.doc["textures"]) - 1

    def mesh(self, name: str, positions, faces, material: int, *, normals=None, uvs=None, tangents=None,
             node: dict | None = None, primitive: dict | None = None) -> None:
        attrs = {"POSITION": self.accessor(positions, "VEC3")}
        if normals is not None:
            attrs["NORMAL"] = self.accessor(normals, "VEC3")
        if uvs is not None:
            attrs["TEXCOORD_0"] = self.accessor(uvs, "VEC2")
        if tangents is not None:
            attrs["TANGENT"] = self.accessor(tangents, "VEC4")
        prim = {"attributes": attrs, "indices": self.accessor(np.ravel(faces), "SCALAR", UINT),
                "material": material, **(primitive or {})}
        self.doc["meshes"].append({"name": name, "primitives": [prim]})
        self.doc["nodes"].append({"name": name, "mesh": len(self.doc["meshes"]) - 1, **(node or {})})
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)

    def write(self, folder: Path, *, camera=((0.0, 0.0, 4.0), (0.0, 0.0, 0.0)), fov: float = 50.0,
              light=((0.0, 0.5, 4.0), (0.0, 0.0, 0.0)), intensity: float = 20.0) -> Path:
        """The .gltf, .bin and PNGs in ``folder``, and a scene TOML of a camera, one spotlight and the file;
        returns the scene's path."""
        folder.mkdir(parents=True, exist_ok=True)
        for key in ("textures", "images", "samplers"):
            if not self.doc[key]:
                del self.doc[key]
        if not self.doc["materials"]:
            del self.doc["materials"]
        self.doc["buffers"] = [{"uri": f"{self.name}.bin", "byteLength": len(self.blob)}]
        (folder / f"{self.name}.bin").write_bytes(bytes(self.blob))
        for file, pixels in self.pngs.items():
            _png(folder / file, pixels)
        (folder / f"{self.name}.gltf").write_text(json.dumps(self.doc, indent=1) + "\n")
        (position, target), (light_position, light_target) = camera, light
        scene = (f'name = "{self.name}"\ndescription = "generated glTF known-answer asset (tests/gltf_assets.py)"\n\n'
                 f"[camera]\nposition = {list(position)}\ntarget = {list(target)}\nfov = {fov}\n\n"
                 f"[ambient]\nradiance = [0.02, 0.02, 0.02]\n\n"
                 f'[[lights]]\nname = "key"\nposition = {list(light_position)}\ntarget = {list(light_target)}\n'
                 f"intensity = [{intensity}, {intensity}, {intensity}]\ncutoff_angle = 60.0\nbeam_width = 50.0\n\n"
                 f'[[meshes]]\nname = "{self.name}"\nshape = "file"\nfile = "{self.name}.gltf"\n')
        path = folder / f"{self.name}.toml"
        path.write_text(scene)
        return path


def quad(size: float = 2.0):
    """A square in the XY plane facing +Z, centred on the origin: positions, faces, normals, and uvs with
    (0, 0) at its top left (u along +X, v along -Y: glTF's v = 0 is the image's top)."""
    h = size / 2
    positions = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], dtype=np.float64)
    uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float64)
    return positions, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0.0, 1.0], (4, 1)), uvs


def on_quad(uv, size: float = 2.0, offset=(0.0, 0.0, 0.0)) -> tuple:
    """The point of :func:`quad` (moved by ``offset``) at texture coordinates ``uv``."""
    h = size / 2
    return (offset[0] - h + size * uv[0], offset[1] + h - size * uv[1], offset[2])


def halves(n: int, left, right) -> np.ndarray:
    """An n x n image whose left half (u < 0.5) is ``left`` and right half ``right``."""
    img = np.zeros((n, n, len(left)), np.uint8)
    img[:, : n // 2], img[:, n // 2:] = left, right
    return img


# ---- (a) a grid of spheres over metallic x roughness --------------------------------------------------------

SPHERE_METALLIC = (0.0, 0.5, 1.0)
SPHERE_ROUGHNESS = (0.2, 0.5, 1.0)
SPHERE_BASE = (0.9, 0.5, 0.2, 1.0)


def _sphere(radius: float, rings: int = 12, segments: int = 24):
    theta = np.linspace(0.0, math.pi, rings + 1)
    phi = np.linspace(0.0, 2 * math.pi, segments + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    normals = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * (segments + 1) + j, (i + 1) * (segments + 1) + j
            faces += [[a, b, a + 1], [a + 1, b, b + 1]]
    faces = np.array(faces)
    positions = normals * radius
    area = np.linalg.norm(np.cross(positions[faces[:, 1]] - positions[faces[:, 0]],
                                   positions[faces[:, 2]] - positions[faces[:, 0]]), axis=1)
    return positions, faces[area > 1e-12], normals


def metal_rough_spheres(folder: Path) -> tuple[Path, dict]:
    """Nine spheres (radius 0.4, 1 m apart) in a grid: metallic varies along X, roughness along Y; factors
    only, no textures. Answers: each sphere's material values, at the point nearest the camera."""
    g = Gltf("spheres")
    positions, faces, normals = _sphere(0.4, rings=48, segments=96)  # facets finer than a lobe
    points = {}
    for i, metallic in enumerate(SPHERE_METALLIC):
        for j, roughness in enumerate(SPHERE_ROUGHNESS):
            name = f"metal{i}_rough{j}"
            m = g.material({"name": name, "pbrMetallicRoughness": {"baseColorFactor": list(SPHERE_BASE),
                                                                   "metallicFactor": metallic,
                                                                   "roughnessFactor": roughness}})
            centre = ((i - 1) * 1.0, (j - 1) * 1.0, 0.0)
            g.mesh(name, positions, faces, m, normals=normals, node={"translation": list(centre)})
            points[name] = {"material": name, "position": (centre[0], centre[1], 0.4), "normal": (0.0, 0.0, 1.0),
                            "base_color": SPHERE_BASE[:3], "metallic": metallic, "roughness": roughness}
    path = g.write(folder, camera=((0.0, 0.0, 5.0), (0.0, 0.0, 0.0)), light=((0.5, 1.0, 5.0), (0.0, 0.0, 0.0)))
    return path, {"points": points, "materials": {p["material"]: p for p in points.values()}}


# ---- (b) metallic and roughness from the texture only -------------------------------------------------------

MR_LEFT, MR_RIGHT = (0, 51, 255), (0, 204, 0)  # (unused, roughness 0.2, metallic 1) | (-, 0.8, dielectric)
MR_BASE = (0.9, 0.6, 0.2, 1.0)


def textured_metal_rough(folder: Path) -> tuple[Path, dict]:
    """A quad whose metallicRoughnessTexture's left half is metal of roughness 0.2 and right half a
    dielectric of roughness 0.8; metallicFactor and roughnessFactor are absent (1 by default)."""
    g = Gltf("mr_texture")
    tex = g.texture(halves(8, MR_LEFT, MR_RIGHT), sampler={"wrapS": 33071, "wrapT": 33071})
    m = g.material({"name": "mr_texture", "pbrMetallicRoughness": {"baseColorFactor": list(MR_BASE),
                                                                   "metallicRoughnessTexture": {"index": tex}}})
    pos, faces, normals, uvs = quad()
    g.mesh("mr_texture", pos, faces, m, normals=normals, uvs=uvs)
    points = {}
    for name, uv, texel in (("left", (0.25, 0.5), MR_LEFT), ("right", (0.75, 0.5), MR_RIGHT)):
        points[name] = {"material": "mr_texture", "uv": uv, "position": on_quad(uv), "normal": (0.0, 0.0, 1.0),
                        "base_color": MR_BASE[:3], "roughness": float(unorm(texel[1])),
                        "metallic": float(unorm(texel[2]))}
    return g.write(folder), {"points": points, "factors": {"metallic": 1.0, "roughness": 1.0}}


# ---- (c) a normal map with and without tangents -------------------------------------------------------------

TILT = np.array([0.3, 0.4, math.sqrt(1 - 0.25)])  # the tangent-space normal (x right, y up the image, z out)
NORMAL_TEXEL = tuple(int(q) for q in np.round((TILT + 1.0) / 2.0 * 255.0))
NORMAL_SCALE = 0.8


def decoded_normal_texel() -> np.ndarray:
    """The tangent-space normal of :data:`NORMAL_TEXEL` as rule 2 decodes it, before ``normal_scale``."""
    return 2.0 * unorm(NORMAL_TEXEL) - 1.0


def shading_normal(t, b, n, scale: float = 1.0) -> tuple:
    """Rule 2: normalize(t c.x + b c.y + n c.z) with c = 2 texel - 1, c.xy scaled."""
    c = decoded_normal_texel() * np.array([scale, scale, 1.0])
    v = c[0] * np.asarray(t, float) + c[1] * np.asarray(b, float) + c[2] * np.asarray(n, float)
    return tuple(float(x) for x in v / np.linalg.norm(v))


def normal_mapped(folder: Path) -> tuple[Path, dict]:
    """Three normal-mapped quads (1 m) of one constant tilted normal: ``tangents`` with a TANGENT attribute
    under a node turned 30 degrees about Y, ``generated`` without one (tangents from its uvs: u along +X,
    the image's up along +Y), ``mirrored`` with a TANGENT attribute under a node of scale (-1, 1, 1) (its
    w flips). ``tangents`` has normal scale 0.8, the others none (1)."""
    g = Gltf("normal_map")
    tex = g.texture(np.full((4, 4, 3), NORMAL_TEXEL, np.uint8))
    pos, faces, normals, uvs = quad(1.0)
    tangent = np.tile([1.0, 0.0, 0.0, 1.0], (4, 1))
    a = math.radians(30.0)
    turn = (0.0, math.sin(a / 2), 0.0, math.cos(a / 2))
    points = {}
    for name, offset, node, tangents, scale in (
            ("tangents", (-1.2, 0.0, 0.0), {"rotation": list(turn)}, tangent, NORMAL_SCALE),
            ("generated", (0.0, 0.0, 0.0), {}, None, None),
            ("mirrored", (1.2, 0.0, 0.0), {"scale": [-1.0, 1.0, 1.0]}, tangent, None)):
        normal_texture = {"index": tex, **({} if scale is None else {"scale": scale})}
        m = g.material({"name": name, "normalTexture": normal_texture,
                        "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
                                                 "roughnessFactor": 0.5}})
        g.mesh(name, pos, faces, m, normals=normals, uvs=uvs, tangents=tangents,
               node={"translation": list(offset), **node})
        if name == "tangents":
            t, n = (math.cos(a), 0.0, -math.sin(a)), (math.sin(a), 0.0, math.cos(a))
            w = 1.0
        elif name == "mirrored":
            t, n, w = (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), -1.0
        else:
            t, n, w = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), 1.0
        b = tuple(w * np.cross(n, t))
        centre = np.array(offset)
        points[name] = {"material": name, "uv": (0.5, 0.5), "position": tuple(centre.tolist()),
                        "tangent": (*t, w), "geometric_normal": n, "bitangent": b,
                        "normal_scale": 1.0 if scale is None else scale,
                        "normal": shading_normal(t, b, n, 1.0 if scale is None else scale)}
    return g.write(folder, camera=((0.0, 0.0, 4.0), (0.0, 0.0, 0.0))), {
        "points": points, "texel": NORMAL_TEXEL, "tangent_space_normal": tuple(decoded_normal_texel())}


# ---- (d) emission ------------------------------------------------------------------------------------------

EMISSIVE_LEFT, EMISSIVE_RIGHT = (255, 128, 0), (0, 0, 0)
EMISSIVE_FACTOR, EMISSIVE_STRENGTH = (1.0, 0.5, 0.25), 4.0


def emissive(folder: Path) -> tuple[Path, dict]:
    """A dark quad whose emissive texture's left half glows orange (sRGB) and right half not, times
    emissiveFactor (1, 0.5, 0.25) and KHR_materials_emissive_strength 4."""
    g = Gltf("emissive")
    g.doc["extensionsUsed"] = ["KHR_materials_emissive_strength"]
    tex = g.texture(halves(8, EMISSIVE_LEFT, EMISSIVE_RIGHT), sampler={"wrapS": 33071, "wrapT": 33071})
    m = g.material({"name": "lamp", "emissiveTexture": {"index": tex}, "emissiveFactor": list(EMISSIVE_FACTOR),
                    "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": EMISSIVE_STRENGTH}},
                    "pbrMetallicRoughness": {"baseColorFactor": [0.05, 0.05, 0.05, 1.0], "metallicFactor": 0.0}})
    pos, faces, normals, uvs = quad()
    g.mesh("lamp", pos, faces, m, normals=normals, uvs=uvs)
    points = {}
    for name, uv, texel in (("lit", (0.25, 0.5), EMISSIVE_LEFT), ("dark", (0.75, 0.5), EMISSIVE_RIGHT)):
        radiance = srgb_to_linear(texel) * np.array(EMISSIVE_FACTOR) * EMISSIVE_STRENGTH
        points[name] = {"material": "lamp", "uv": uv, "position": on_quad(uv), "normal": (0.0, 0.0, 1.0),
                        "emissive": tuple(float(x) for x in radiance), "base_color": (0.05, 0.05, 0.05),
                        "metallic": 0.0, "roughness": 1.0}
    return g.write(folder), {"points": points,
                             "emissive": tuple(c * EMISSIVE_STRENGTH for c in EMISSIVE_FACTOR)}


# ---- (e) KHR_texture_transform ------------------------------------------------------------------------------

# The extension's own example: "utilizes only the lower left quadrant of the source image, rotated clockwise
# 90 degrees" (offset [0, 1], rotation pi/2, scale [0.5, 0.5]).
TRANSFORM = {"offset": [0.0, 1.0], "rotation": math.pi / 2, "scale": [0.5, 0.5]}
SUB_COLOURS = {(0, 0): (255, 0, 0), (0, 1): (0, 255, 0), (1, 0): (0, 0, 255), (1, 1): (255, 255, 0)}
GREY = (128, 128, 128)


def transformed_uv(uv, offset, rotation: float, scale) -> tuple[float, float]:
    """KHR_texture_transform: T(offset) R(rotation) S(scale) (u, v, 1), the rotation counter-clockwise in
    the (u, v) plane of the image (v down): u' = c u + s v, v' = -s u + c v (what maps the extension's
    example onto the lower left quadrant)."""
    c, s = math.cos(rotation), math.sin(rotation)
    u, v = uv[0] * scale[0], uv[1] * scale[1]
    return c * u + s * v + offset[0], -s * u + c * v + offset[1]


def _atlas(n: int = 16) -> np.ndarray:
    """Grey, but for the lower left quadrant, which holds four colours (its own 2 x 2 quadrants)."""
    img = np.full((n, n, 3), GREY, np.uint8)
    q = n // 4
    for (row, col), colour in SUB_COLOURS.items():
        img[2 * q + row * q: 2 * q + (row + 1) * q, col * q: (col + 1) * q] = colour
    return img


def atlas_colour(uv) -> tuple[int, int, int]:
    """The 8-bit colour of :func:`_atlas` at ``uv`` (inside [0, 1), at a block's interior)."""
    u, v = uv[0] % 1.0, uv[1] % 1.0
    if u < 0.5 and v >= 0.5:
        return SUB_COLOURS[(int((v - 0.5) // 0.25), int(u // 0.25))]
    return GREY


def texture_transform(folder: Path) -> tuple[Path, dict]:
    """A quad whose base colour texture (an atlas) is read through the extension's example transform."""
    g = Gltf("transform")
    g.doc["extensionsUsed"] = ["KHR_texture_transform"]
    tex = g.texture(_atlas())
    m = g.material({"name": "atlas", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": tex, "extensions": {"KHR_texture_transform": TRANSFORM}},
        "metallicFactor": 0.0}})
    pos, faces, normals, uvs = quad()
    g.mesh("atlas", pos, faces, m, normals=normals, uvs=uvs)
    points = {}
    for name, uv in (("top_left", (0.25, 0.25)), ("top_right", (0.75, 0.25)), ("bottom_left", (0.25, 0.75)),
                     ("bottom_right", (0.75, 0.75))):
        sampled = transformed_uv(uv, TRANSFORM["offset"], TRANSFORM["rotation"], TRANSFORM["scale"])
        points[name] = {"material": "atlas", "uv": uv, "position": on_quad(uv), "normal": (0.0, 0.0, 1.0),
                        "sampled_uv": sampled, "base_color": tuple(float(x) for x in
                                                                   srgb_to_linear(atlas_colour(sampled))),
                        "metallic": 0.0, "roughness": 1.0}
    return g.write(folder), {"points": points, "transform": TRANSFORM}


# ---- (f) the Sponza trap ------------------------------------------------------------------------------------

SPONZA_BASE = (200, 170, 120)
SPONZA_GREEN = 153  # roughness 0.6


def sponza_trap(folder: Path) -> tuple[Path, dict]:
    """A quad with a baseColorTexture and a metallicRoughnessTexture whose blue channel is 0 or 1 (of 255) at
    random (mean about 0.002) and red 255, with no metallicFactor and no roughnessFactor: a dielectric that
    a reader taking the absent factor for the metallic value draws as black metal."""
    g = Gltf("sponza_trap")
    n = 16
    rng = np.random.default_rng(28)
    mr = np.zeros((n, n, 3), np.uint8)
    mr[..., 0], mr[..., 1] = 255, SPONZA_GREEN
    mr[..., 2] = (rng.random((n, n)) < 0.5).astype(np.uint8)
    base = g.texture(np.full((n, n, 3), SPONZA_BASE, np.uint8))
    mr_tex = g.texture(mr)
    m = g.material({"name": "sponza_stone", "pbrMetallicRoughness": {"baseColorTexture": {"index": base},
                                                                     "metallicRoughnessTexture": {"index": mr_tex}}})
    pos, faces, normals, uvs = quad()
    g.mesh("sponza_stone", pos, faces, m, normals=normals, uvs=uvs)
    colour = tuple(float(x) for x in srgb_to_linear(SPONZA_BASE))
    points = {"centre": {"material": "sponza_stone", "uv": (0.5, 0.5), "position": on_quad((0.5, 0.5)),
                         "normal": (0.0, 0.0, 1.0), "base_color": colour, "roughness": float(unorm(SPONZA_GREEN)),
                         "metallic_at_most": 1.0 / 255.0}}
    return g.write(folder), {"points": points, "metallic_mean": float(unorm(mr[..., 2]).mean()),
                             "diffuse_albedo_at_least": tuple(c * (1 - 1 / 255) for c in colour)}


# ---- (g) what fxval does not use ----------------------------------------------------------------------------

UNUSED_KINDS = ("extension KHR_materials_clearcoat", "extension KHR_lights_punctual", "texture coordinate sets",
                "sampler filters", "cameras", "animations", "skins", "morph targets", "doubleSided false")


def unused_parts(folder: Path) -> tuple[Path, dict]:
    """Six quads whose file holds one of each kind fxval does not use: KHR_materials_clearcoat on two
    materials, KHR_lights_punctual, an occlusion texture on TEXCOORD_1, sampler filters, a camera, an
    animation, a skin, a morph target, five single-sided materials and one BLEND (rendered: no warning of its own). Answers: per kind (the
    warning's ``kind``), the material (or mesh) names it concerns."""
    g = Gltf("unused")
    g.doc["extensionsUsed"] = ["KHR_materials_clearcoat", "KHR_lights_punctual"]
    g.doc["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": "point"}]}}
    g.doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]
    filtered = g.texture(np.full((4, 4, 4), 200, np.uint8), sampler={"magFilter": 9728, "minFilter": 9984})
    plain = g.texture(np.full((4, 4, 3), 255, np.uint8))
    pos, faces, normals, uvs = quad(0.5)
    clearcoat = {"KHR_materials_clearcoat": {"clearcoatFactor": 1.0}}
    specs = [("coat_a", {"extensions": clearcoat}), ("coat_b", {"extensions": clearcoat}),
             ("second_set", {"occlusionTexture": {"index": plain, "texCoord": 1}}),
             ("filtered", {"pbrMetallicRoughness": {"baseColorTexture": {"index": filtered}}}),
             ("glass", {"alphaMode": "BLEND", "pbrMetallicRoughness": {"baseColorTexture": {"index": filtered}}}),
             ("plain", {})]
    single = [name for name, _ in specs[:5]]
    for k, (name, extra) in enumerate(specs):
        pbr = {"metallicFactor": 0.0, **extra.get("pbrMetallicRoughness", {})}  # dielectrics, as stated
        m = g.material({"name": name, **extra, "pbrMetallicRoughness": pbr, "doubleSided": name not in single})
        primitive = {"targets": [{"POSITION": 0}]} if name == "plain" else None
        g.mesh(name, pos, faces, m, normals=normals, uvs=uvs, primitive=primitive,
               node={"translation": [(k % 3 - 1) * 0.6, (k // 3) * 0.6 - 0.3, 0.0]})
    g.doc["animations"] = [{"channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}],
                            "samplers": [{"input": 0, "output": 0}]}]
    g.doc["skins"] = [{"joints": [0]}]
    answers = {"extension KHR_materials_clearcoat": ["coat_a", "coat_b"], "extension KHR_lights_punctual": [],
               "texture coordinate sets": ["second_set"], "sampler filters": ["filtered", "glass"],
               "cameras": [], "animations": [], "skins": [], "morph targets": ["plain"],
               "doubleSided false": single}
    return g.write(folder), {"kinds": answers}
