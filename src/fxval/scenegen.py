"""Scenes fxval was not tuned on: procedurally generated, deterministic from a seed.

A claim about fxval itself (an accuracy bound: realtime direct light equals Mitsuba's, the reference's
own CoC error, an exact variant's energy) must hold on any scene, at any scale and resolution. These
generators make such scenes from a seed, as plain scene dicts (``fxval.scene.scene_from_dict``):

* :func:`random_scene`: a floor and 2-6 objects, convex (spheres, boxes, cylinders) and concave (tori,
  arches, lumpy "scans" written as OBJ files), random materials, 1-4 spotlights aimed into the scene,
  a camera looking at it from a random side; every length times ``scale`` (0.01 m to 100 m), the light
  intensities times ``scale**2`` so that irradiance stays in the same range;
* :func:`scan_mesh`: a scanned-looking closed mesh (an icosphere displaced by smooth noise at several
  frequencies: bumps, dents and folds, about 20k triangles), deterministic from its seed, and
  :func:`scan_scene`: that mesh lying on a plane under two spotlights, the "bunny on a plane" case.

Nothing is downloaded; file meshes are written into the folder the caller gives.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

SHAPES = ("sphere", "box", "cylinder", "torus", "arch", "scan")


def scan_mesh(seed: int = 0, *, subdivisions: int = 5, radius: float = 0.5):
    """A lumpy closed mesh (trimesh.Trimesh) that looks scanned: smooth bumps and dents at 3 scales."""
    import trimesh

    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = mesh.vertices
    offset = np.zeros(len(v))
    for frequency, amplitude in ((1.5, 0.22), (4.0, 0.07), (11.0, 0.015)):
        for _ in range(4):
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            phase = rng.uniform(0, 2 * math.pi)
            offset += amplitude * np.sin(frequency * (v @ direction) * math.pi + phase)
    squash = np.array([1.0, rng.uniform(0.6, 0.9), rng.uniform(0.8, 1.1)])  # not a ball: a crouching shape
    vertices = v * (1.0 + offset)[:, None] * squash * radius
    vertices[:, 1] -= vertices[:, 1].min()  # resting on y = 0
    return trimesh.Trimesh(vertices=vertices, faces=mesh.faces, process=False)


def _material(rng, scale: float) -> dict:
    """A random material; textures repeat per metre (planar uvs), so ``scale`` keeps their look at any scale
    (``scale=1`` for shapes with parametric uvs, the torus)."""
    if rng.random() < 0.15:
        return {"albedo_texture": "builtin:checker", "texture_scale": float(rng.uniform(0.5, 3.0)) / scale,
                "specular": [float(rng.uniform(0, 0.2))] * 3, "exponent": float(rng.uniform(4, 80))}
    albedo = rng.uniform(0.05, 0.85, size=3)
    ks = float(rng.uniform(0.0, min(0.6, 1.0 - albedo.max())))
    return {"albedo": [float(a) for a in albedo], "specular": [ks] * 3, "exponent": float(rng.uniform(2, 300))}


def _object(rng, index: int, shape: str, scale: float, folder: Path | None) -> dict:
    size = float(rng.uniform(0.3, 0.9)) * scale
    x, z = (float(c) for c in rng.uniform(-1.6, 1.6, size=2) * scale)
    rotate = [float(a) for a in rng.uniform(-40, 40, size=3)]
    rotate[1] = float(rng.uniform(0, 360))
    mesh: dict = {"name": f"{shape}_{index}", "material": f"m{index}"}
    if shape == "sphere":
        mesh.update(shape="sphere", radius=size / 2, subdivisions=int(rng.integers(3, 6)))
        y, rotate = size / 2, [0.0, 0.0, 0.0]
    elif shape == "box":
        dims = [float(d) for d in rng.uniform(0.4, 1.0, size=3) * size]
        mesh.update(shape="box", size=dims)
        y = max(dims) / 2 + 0.2 * size
    elif shape == "cylinder":
        mesh.update(shape="cylinder", radius=size / 3, height=size, sections=int(rng.integers(16, 96)))
        y = size * 0.7
    elif shape == "torus":
        mesh.update(shape="torus", major_radius=size / 2, minor_radius=size * float(rng.uniform(0.1, 0.25)),
                    major_sections=64, minor_sections=32)
        y = size * 0.6
    elif shape == "arch":
        mesh.update(shape="arch", inner_radius=size * 0.45, outer_radius=size * 0.6, depth=size * 0.4,
                    sections=int(rng.integers(12, 40)))
        y, rotate = 0.0, [0.0, rotate[1], 0.0]
    else:  # a scanned-looking mesh from a file
        if folder is None:
            raise ValueError("a 'scan' object needs a folder to write its mesh file into")
        path = Path(folder) / f"scan_{index}.obj"
        scan_mesh(int(rng.integers(0, 2**31)), subdivisions=4, radius=size / 2).export(path)
        mesh.update(shape="file", file=path.name)
        y, rotate = 0.0, [0.0, rotate[1], 0.0]
    mesh["transform"] = {"translate": [x, y, z], "rotate": rotate}
    return mesh


def _spotlight(rng, index: int, scale: float, aim: np.ndarray) -> dict:
    azimuth, elevation = rng.uniform(0, 2 * math.pi), rng.uniform(math.radians(20), math.radians(75))
    distance = float(rng.uniform(3.0, 7.0)) * scale
    position = aim + distance * np.array([math.cos(elevation) * math.cos(azimuth), math.sin(elevation),
                                          math.cos(elevation) * math.sin(azimuth)])
    target = aim + rng.uniform(-0.8, 0.8, size=3) * scale * np.array([1.0, 0.3, 1.0])
    cutoff = float(rng.uniform(12, 45))
    colour = rng.uniform(0.5, 1.0, size=3)
    power = float(rng.uniform(20, 120)) * (distance / scale / 5.0) ** 2 * scale**2  # W/sr: irradiance ~ 1
    return {"name": f"spot_{index}", "position": [float(p) for p in position], "target": [float(t) for t in target],
            "intensity": [float(power * c) for c in colour], "cutoff_angle": cutoff,
            "beam_width": float(cutoff * rng.uniform(0.2, 0.9))}


def random_scene(seed: int, *, scale: float = 1.0, folder: Path | None = None,
                 shapes: tuple[str, ...] = SHAPES) -> dict:
    """A random scene dict (see the module docstring); ``folder`` receives its mesh files, if any."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 7))
    chosen = [str(rng.choice(shapes)) for _ in range(count)]
    meshes = [{"name": "floor", "shape": "plane", "size": [8.0 * scale, 8.0 * scale], "material": "floor"}]
    meshes += [_object(rng, i, shape, scale, folder) for i, shape in enumerate(chosen)]
    materials = {"floor": _material(rng, scale),
                 **{f"m{i}": _material(rng, 1.0 if shape == "torus" else scale) for i, shape in enumerate(chosen)}}
    aim = np.array([0.0, 0.3 * scale, 0.0])
    azimuth, elevation = rng.uniform(0, 2 * math.pi), rng.uniform(math.radians(10), math.radians(50))
    distance = float(rng.uniform(4.0, 7.0)) * scale
    eye = aim + distance * np.array([math.cos(elevation) * math.cos(azimuth), math.sin(elevation),
                                     math.cos(elevation) * math.sin(azimuth)])
    fov = float(rng.uniform(30, 70))  # the order of the draws is that of the scenes before the lens
    lights = [_spotlight(rng, i, scale, aim) for i in range(int(rng.integers(1, 5)))]
    # Drawn last, so that the scenes of earlier seeds stay what they were: a lens for depth of field,
    # focused somewhere between the nearest and the farthest object.
    aperture, focus = float(rng.uniform(0.01, 0.06)) * scale, float(rng.uniform(0.6, 1.4)) * distance
    return {
        "name": f"generated_{seed}_{scale:g}m",
        "description": f"generated from seed {seed} at {scale:g} m scale: {', '.join(chosen)}",
        "camera": {"position": [float(e) for e in eye], "target": [float(a) for a in aim],
                   "fov": fov, "near": 0.02 * scale, "far": 40.0 * scale,
                   "aperture_radius": aperture, "focus_distance": focus},
        "ambient": {"radiance": [0.02, 0.02, 0.02]},
        "lights": lights,
        "materials": materials,
        "meshes": meshes,
    }


def scan_scene(folder: Path, *, seed: int = 7, scale: float = 1.0) -> dict:
    """A scanned-looking mesh on a plane under a key and a fill spotlight (its mesh is written to folder)."""
    path = Path(folder) / "scan.obj"
    scan_mesh(seed, radius=0.5 * scale).export(path)
    s = scale
    return {
        "name": f"scan_{seed}",
        "description": "a scanned-looking mesh (displaced icosphere, 20k triangles) on a plane",
        "camera": {"position": [0.9 * s, 0.9 * s, 1.9 * s], "target": [0.0, 0.3 * s, 0.0], "fov": 40.0,
                   "near": 0.02 * s, "far": 20.0 * s, "focus_distance": 2.2 * s},
        "ambient": {"radiance": [0.02, 0.02, 0.02]},
        "lights": [
            {"name": "key", "position": [-1.5 * s, 2.5 * s, 1.5 * s], "target": [0.0, 0.2 * s, 0.0],
             "intensity": [60.0 * s * s, 55.0 * s * s, 50.0 * s * s], "cutoff_angle": 35.0, "beam_width": 25.0},
            {"name": "fill", "position": [2.0 * s, 1.2 * s, 1.0 * s], "target": [0.0, 0.3 * s, 0.0],
             "intensity": [10.0 * s * s, 12.0 * s * s, 16.0 * s * s], "cutoff_angle": 40.0, "beam_width": 20.0},
        ],
        "materials": {"clay": {"albedo": [0.62, 0.55, 0.48], "specular": [0.08, 0.08, 0.08], "exponent": 30.0},
                      "ground": {"albedo_texture": "builtin:checker", "texture_scale": 4.0 / s}},
        "meshes": [
            {"name": "ground", "shape": "plane", "size": [4.0 * s, 4.0 * s], "material": "ground"},
            {"name": "scan", "shape": "file", "file": path.name, "material": "clay"},
        ],
    }


def scaled_scene(scene: dict, factor: float) -> dict:
    """``scene`` (a scene dict) with every length times ``factor``: the same picture at another scale.

    Positions, sizes (through each mesh's transform), the camera's clip planes, aperture and focus,
    and the lights' intensities times ``factor**2`` (W/sr: the same irradiance at the scaled distances);
    textures keep their look (``texture_scale`` is per metre for planar uvs; see :func:`random_scene`).
    """
    import copy

    out = copy.deepcopy(scene)
    out["name"] = f"{scene['name']}_x{factor:g}"
    cam = out["camera"]
    for key in ("position", "target"):
        cam[key] = [float(c) * factor for c in cam[key]]
    for key in ("near", "far", "aperture_radius", "focus_distance"):
        if key in cam:
            cam[key] = float(cam[key]) * factor
    cam.setdefault("near", 0.05 * factor)
    cam.setdefault("far", 100.0 * factor)
    for light in out.get("lights", []):
        light["position"] = [float(c) * factor for c in light["position"]]
        light["target"] = [float(c) * factor for c in light["target"]]
        light["intensity"] = [float(i) * factor**2 for i in light["intensity"]]
    for mesh in out["meshes"]:
        t = mesh.setdefault("transform", {})
        t["translate"] = [float(c) * factor for c in t.get("translate", (0.0, 0.0, 0.0))]
        old = t.get("scale", 1.0)
        t["scale"] = [float(v) * factor for v in old] if isinstance(old, (list, tuple)) else float(old) * factor
    planar = {m["material"] for m in out["meshes"] if m["shape"] not in ("torus", "file")}
    for name, material in out["materials"].items():
        if "albedo_texture" in material and name in planar:
            material["texture_scale"] = float(material.get("texture_scale", 1.0)) / factor
    return out


def _bumps_normal_map(rng, size: int = 128) -> np.ndarray:
    """A tangent-space normal map (uint8 RGB) of smooth bumps: the gradient of a sum of random waves, tilting
    the normal by at most 10-20 degrees (a brick or plaster map's range away from its edges)."""
    y, x = np.mgrid[0:size, 0:size] / size
    dx, dy = np.zeros((size, size)), np.zeros((size, size))
    for _ in range(4):
        fx, fy = (int(f) for f in rng.integers(1, 5, size=2))  # whole periods: the map tiles seamlessly
        phase, amplitude = rng.uniform(0, 2 * math.pi), rng.uniform(0.05, 0.15)
        wave = np.cos(2 * math.pi * (fx * x + fy * y) + phase) * amplitude * 2 * math.pi
        dx, dy = dx + fx * wave, dy + fy * wave
    steepest = float(np.max(np.hypot(dx, dy)))
    slope = math.tan(math.radians(rng.uniform(10.0, 20.0))) / max(steepest, 1e-12)
    dx, dy = dx * slope, dy * slope
    n = np.stack([-dx, dy, np.ones_like(dx)], axis=-1)  # +Y is up the image (the map's convention)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.round((n * 0.5 + 0.5) * 255).astype(np.uint8)


def _metallic_roughness_map(rng, size: int = 64) -> np.ndarray:
    """A metallic-roughness texture (uint8 RGB): patches of metal (blue) with varying roughness (green)."""
    y, x = np.mgrid[0:size, 0:size] / size
    metal = (np.sin(2 * math.pi * (2 * x + rng.uniform())) * np.sin(2 * math.pi * (2 * y + rng.uniform())) > 0.2)
    rough = 0.25 + 0.6 * (0.5 + 0.5 * np.sin(2 * math.pi * (3 * x + 2 * y) + rng.uniform(0, 6)))
    out = np.zeros((size, size, 3), dtype=np.uint8)
    out[..., 1] = np.round(rough * 255)
    out[..., 2] = np.where(metal, 255, 0)
    return out


def _metallic_roughness_material(rng, index: int, texture_scale: float, folder: Path) -> dict:
    """A random metallic-roughness material: factors, and (each with probability 1/2) a base colour, a
    metallic-roughness and a normal texture, written into ``folder``."""
    from PIL import Image

    material: dict = {"model": "metallic_roughness",
                      "base_color": [float(c) for c in rng.uniform(0.1, 0.9, size=3)],
                      "metallic": float(rng.choice([0.0, 1.0, rng.uniform()])),
                      "roughness": float(rng.uniform(0.15, 1.0)), "texture_scale": texture_scale}
    if rng.random() < 0.5:
        material["base_color_texture"] = {"image": "builtin:tiles"}
    if rng.random() < 0.5:
        name = f"mr_{index}.png"
        Image.fromarray(_metallic_roughness_map(rng)).save(Path(folder) / name)
        material["metallic_roughness_texture"] = {"image": name}
        material["metallic"], material["roughness"] = 1.0, 1.0  # the texture alone (the glTF defaults)
    if rng.random() < 0.5:
        name = f"normal_{index}.png"
        Image.fromarray(_bumps_normal_map(rng)).save(Path(folder) / name)
        material["normal_texture"] = {"image": name}
    return material


def metallic_roughness_scene(seed: int, *, scale: float = 1.0, folder: Path) -> dict:
    """:func:`random_scene` with glTF metallic-roughness materials (random factors, textured metallic,
    roughness and normal maps, written into ``folder``) in place of its Blinn-Phong ones."""
    scene = random_scene(seed, scale=scale, folder=folder, shapes=("sphere", "box", "cylinder", "torus", "arch"))
    rng = np.random.default_rng(seed + 1_000_003)
    torus = {m["material"] for m in scene["meshes"] if m["shape"] == "torus"}
    scene["materials"] = {name: _metallic_roughness_material(rng, i, 1.0 if name in torus else 1.0 / scale, folder)
                          for i, name in enumerate(scene["materials"])}
    scene["name"] = f"metallic_roughness_{seed}_{scale:g}m"
    return scene
