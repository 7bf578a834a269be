"""Embedded scenes, generated in code and deterministic (no downloads, no random state).

* ``calibration``: convex objects in front of a black background, lit by two spotlights that stand near the
  camera, so no surface the camera sees is shadowed. Exactness checks of camera, units, falloff and colour.
* ``atrium``: a Sponza-like courtyard: two storeys of columns and arches around an open court, walls, a tiled
  floor, hanging drapes and a few props, lit by 8 spotlights as in the seed paper's figures.
"""

from __future__ import annotations

from typing import Callable


def calibration() -> dict:
    return {
        "name": "calibration",
        "description": "Convex objects, no visible shadow: exactness of camera, units, falloff and colour.",
        "camera": {"position": [0.0, 1.15, 5.6], "target": [0.0, 1.05, 0.0], "fov": 48.0, "fov_axis": "x",
                   "near": 0.1, "far": 50.0, "focus_distance": 6.0},
        "ambient": {"radiance": [0.03, 0.03, 0.035]},
        "lights": [
            {"name": "key", "position": [-1.2, 2.6, 6.6], "target": [-0.6, 0.8, 0.0],
             "intensity": [90.0, 82.0, 70.0], "cutoff_angle": 16.0, "beam_width": 9.0},
            {"name": "fill", "position": [1.6, 0.4, 5.8], "target": [1.0, 1.0, 0.0],
             "intensity": [30.0, 40.0, 60.0], "cutoff_angle": 14.0, "beam_width": 4.0},
        ],
        "materials": {
            "red_gloss": {"albedo": [0.7, 0.12, 0.1], "specular": [0.4, 0.4, 0.4], "exponent": 60.0},
            "checker": {"albedo_texture": "builtin:checker", "texture_scale": 1.0, "specular": [0.05, 0.05, 0.05],
                        "exponent": 16.0},
            "green_matte": {"albedo": [0.15, 0.6, 0.2]},
            "white_satin": {"albedo": [0.8, 0.8, 0.78], "specular": [0.15, 0.15, 0.15], "exponent": 12.0},
        },
        "meshes": [
            {"name": "gloss_sphere", "shape": "sphere", "radius": 0.6, "subdivisions": 5, "material": "red_gloss",
             "transform": {"translate": [-1.55, 0.75, 0.0]}},
            {"name": "checker_box", "shape": "box", "size": [0.9, 0.9, 0.9], "material": "checker",
             "transform": {"translate": [0.0, 0.7, 0.3], "rotate": [20.0, 35.0, 0.0]}},
            {"name": "matte_cylinder", "shape": "cylinder", "radius": 0.4, "height": 1.2, "sections": 96,
             "material": "green_matte", "transform": {"translate": [1.55, 0.8, 0.0], "rotate": [0.0, 0.0, 12.0]}},
            {"name": "far_sphere", "shape": "sphere", "radius": 0.5, "subdivisions": 5, "material": "white_satin",
             "transform": {"translate": [-0.6, 2.45, -3.0]}},
        ],
    }


def _atrium_arcades(half_length: float, bay: float, column_x: float) -> list[dict]:
    """Both sides' two storeys of columns and arches, their cornices, the galleries and the walls."""
    meshes: list[dict] = []
    zs = [-half_length + bay * i for i in range(int(2 * half_length / bay) + 1)]
    storeys = [(0.0, 3.0), (4.6, 2.4)]  # (floor level, column height)
    for side, sx in (("west", -1.0), ("east", 1.0)):
        x = sx * column_x
        for level, (y0, height) in enumerate(storeys):
            for i, z in enumerate(zs):
                meshes.append({"name": f"column_{side}_{level}_{i}", "shape": "cylinder", "radius": 0.22,
                               "height": height, "sections": 40, "material": "stone",
                               "transform": {"translate": [x, y0 + height / 2, z]}})
            for i in range(len(zs) - 1):
                zc = (zs[i] + zs[i + 1]) / 2
                meshes.append({"name": f"arch_{side}_{level}_{i}", "shape": "arch", "inner_radius": bay / 2 - 0.22,
                               "outer_radius": bay / 2 + 0.05, "depth": 0.44, "sections": 24, "material": "stone",
                               "transform": {"translate": [x, y0 + height, zc], "rotate": [0.0, 90.0, 0.0]}})
            # The entablature above the arches, and the gallery floor behind it.
            top = y0 + height + bay / 2 + 0.05
            meshes.append({"name": f"cornice_{side}_{level}", "shape": "box", "size": [0.6, 0.35, 2 * half_length],
                           "material": "stone", "transform": {"translate": [x, top + 0.17, 0.0]}})
        meshes.append({"name": f"gallery_floor_{side}", "shape": "box", "size": [2.4, 0.25, 2 * half_length],
                       "material": "stone", "transform": {"translate": [sx * 4.3, 4.45, 0.0]}})
        meshes.append({"name": f"wall_{side}", "shape": "box", "size": [0.4, 9.5, 2 * half_length + 1.0],
                       "material": "wall", "transform": {"translate": [sx * 5.7, 4.75, 0.0]}})
    return meshes


def _atrium_props() -> list[dict]:
    """The props in the court."""
    return [
        {"name": "fountain_base", "shape": "cylinder", "radius": 1.1, "height": 0.5, "sections": 64,
         "material": "stone", "transform": {"translate": [0.0, 0.25, -2.5]}},
        {"name": "fountain_bowl", "shape": "sphere", "radius": 0.55, "subdivisions": 4, "material": "bronze",
         "transform": {"translate": [0.0, 0.95, -2.5], "scale": [1.0, 0.6, 1.0]}},
        {"name": "urn_near", "shape": "sphere", "radius": 0.35, "subdivisions": 4, "material": "urn",
         "transform": {"translate": [0.75, 0.95, 6.2]}},
        {"name": "urn_near_plinth", "shape": "box", "size": [0.5, 0.6, 0.5], "material": "stone",
         "transform": {"translate": [0.75, 0.3, 6.2]}},
        {"name": "crate_0", "shape": "box", "size": [0.8, 0.8, 0.8], "material": "wall",
         "transform": {"translate": [-1.8, 0.4, 2.0], "rotate": [0.0, 25.0, 0.0]}},
        {"name": "crate_1", "shape": "box", "size": [0.5, 0.5, 0.5], "material": "wall",
         "transform": {"translate": [-1.6, 1.05, 2.1], "rotate": [0.0, -10.0, 0.0]}},
        {"name": "ball", "shape": "sphere", "radius": 0.4, "subdivisions": 4, "material": "urn",
         "transform": {"translate": [1.7, 0.4, -6.5]}},
    ]


def _atrium_lights() -> list[dict]:
    """8 spotlights along the arcades, warm and cool in turn."""
    warm, cool = [140.0, 115.0, 80.0], [80.0, 95.0, 130.0]
    lights = []
    for i, z in enumerate((-7.5, -2.5, 2.5, 7.5)):
        for side, sx in (("w", -1.0), ("e", 1.0)):
            lights.append({"name": f"spot_{side}{i}", "position": [sx * 2.4, 7.2, z],
                           "target": [-sx * 0.6, 0.0, z + 0.6], "intensity": warm if (i + (sx > 0)) % 2 else cool,
                           "cutoff_angle": 32.0, "beam_width": 18.0})
    return lights


def atrium() -> dict:
    half_width, half_length = 4.0, 10.0
    bay = 2.5
    column_x = 3.0
    materials = {
        "floor": {"albedo_texture": "builtin:tiles", "texture_scale": 0.5, "specular": [0.04, 0.04, 0.04],
                  "exponent": 24.0},
        "stone": {"albedo": [0.62, 0.57, 0.5], "specular": [0.02, 0.02, 0.02], "exponent": 8.0},
        "wall": {"albedo": [0.55, 0.48, 0.4]},
        "drape": {"albedo_texture": "builtin:fabric", "texture_scale": 1.0},
        "bronze": {"albedo": [0.35, 0.22, 0.1], "specular": [0.5, 0.4, 0.25], "exponent": 80.0},
        "urn": {"albedo": [0.6, 0.3, 0.18], "specular": [0.1, 0.1, 0.1], "exponent": 20.0},
    }
    meshes: list[dict] = [
        {"name": "floor", "shape": "plane", "size": [2 * half_width + 3.5, 2 * half_length + 1.0],
         "material": "floor"},
    ]
    meshes += _atrium_arcades(half_length, bay, column_x)
    meshes.append({"name": "wall_north", "shape": "box", "size": [11.8, 9.5, 0.4], "material": "wall",
                   "transform": {"translate": [0.0, 4.75, -half_length - 0.5]}})
    # Drapes hang from the upper arches of the west side, the seed paper's Sponza banners.
    for i, z in enumerate((-6.25, -1.25, 3.75)):
        meshes.append({"name": f"drape_{i}", "shape": "box", "size": [0.03, 2.6, 1.5], "material": "drape",
                       "transform": {"translate": [-column_x + 0.35, 5.6, z], "rotate": [0.0, 0.0, 0.0]}})
    meshes += _atrium_props()  # the near urn doubles as the depth-of-field foreground object
    return {
        "name": "atrium",
        "description": "A Sponza-like courtyard with two storeys of arcades, lit by 8 spotlights.",
        "camera": {"position": [0.0, 1.6, 9.6], "target": [0.0, 2.4, -10.0], "fov": 75.0, "fov_axis": "x",
                   "near": 0.1, "far": 60.0, "aperture_radius": 0.05, "focus_distance": 3.5},
        "ambient": {"radiance": [0.06, 0.06, 0.07]},
        "lights": _atrium_lights(),
        "materials": materials,
        "meshes": meshes,
    }


def torus() -> dict:
    return {
        "name": "torus",
        "description": "A textured torus for fur (the seed's figures 7 and 8), a spotlight and ambient light.",
        "camera": {"position": [0.0, 2.7, 4.3], "target": [0.0, -0.1, 0.0], "fov": 45.0, "fov_axis": "x",
                   "near": 0.05, "far": 30.0},
        "ambient": {"radiance": [0.12, 0.12, 0.13]},
        "lights": [{"name": "key", "position": [2.2, 3.2, 2.6], "target": [0.0, 0.0, 0.0],
                    "intensity": [30.0, 28.0, 25.0], "cutoff_angle": 30.0, "beam_width": 22.0}],
        "materials": {"pelt": {"albedo_texture": "builtin:fur", "texture_scale": 1.0}},
        "meshes": [{"name": "torus", "shape": "torus", "major_radius": 1.0, "minor_radius": 0.35,
                    "major_sections": 160, "minor_sections": 64, "material": "pelt", "fur": "long_uncombed",
                    "transform": {"rotate": [-70.0, 0.0, 0.0]}}],
    }


EMBEDDED: dict[str, Callable[[], dict]] = {"atrium": atrium, "calibration": calibration, "torus": torus}


# ---- the seed paper's failure cases: scenes where its techniques are expected to break -------------------


def atrium_far_focus() -> dict:
    """``atrium`` focused far away: the seed paper's reported failure of its depth of field ("Due to the
    non-linear depth buffer, the in focus depth becomes larger far away from the camera and the effect does
    not work too good"). Focus on the fountain (12 m), a wider aperture (10 cm) so that the far court still
    blurs a few pixels and the near urn and floor a lot."""
    scene = atrium()
    scene["name"] = "atrium_far_focus"
    scene["description"] = "The atrium focused far away (12 m, on the fountain), aperture radius 10 cm."
    scene["camera"] = {**scene["camera"], "focus_distance": 12.0, "aperture_radius": 0.1}
    return scene


def _box(name: str, size, centre, material: str) -> dict:
    return {"name": name, "shape": "box", "size": list(size), "material": material,
            "transform": {"translate": list(centre)}}


def sunlit_window() -> dict:
    """A dim room and a small window onto a sunlit wall, with a patch of sun on the floor: the very bright
    small source of the seed paper's bloom discussion ("sunlight coming in from a window bleeding out on the
    window frame"), about a hundred times brighter than the room."""
    wall, t = -3.0, 0.2  # the window wall's plane (z) and thickness
    meshes = [
        {"name": "floor", "shape": "plane", "size": [6.0, 12.0], "material": "floor"},
        _box("ceiling", (6.0, 0.2, 6.0), (0.0, 3.1, 0.0), "plaster"),
        _box("wall_west", (0.2, 3.0, 6.0), (-3.1, 1.5, 0.0), "plaster"),
        _box("wall_east", (0.2, 3.0, 6.0), (3.1, 1.5, 0.0), "plaster"),
        _box("wall_back", (6.0, 3.0, 0.2), (0.0, 1.5, 3.1), "plaster"),
        # The window wall around a 1.2 m x 1.0 m opening, its sill at 1.1 m.
        _box("window_left", (2.4, 3.0, t), (-1.8, 1.5, wall), "plaster"),
        _box("window_right", (2.4, 3.0, t), (1.8, 1.5, wall), "plaster"),
        _box("window_sill", (1.2, 1.1, t), (0.0, 0.55, wall), "plaster"),
        _box("window_lintel", (1.2, 0.9, t), (0.0, 2.55, wall), "plaster"),
        # Outside: a sunlit facade across the street.
        _box("facade", (10.0, 6.0, 0.2), (0.0, 2.0, -6.5), "facade"),
        _box("table", (0.8, 0.7, 0.8), (-1.2, 0.35, -0.8), "wood"),
    ]
    lights = [
        {"name": "sun_on_facade", "position": [0.0, 2.9, -3.5], "target": [0.0, 1.6, -6.4],
         "intensity": [6000.0, 5600.0, 5000.0], "cutoff_angle": 50.0, "beam_width": 40.0},
        {"name": "sun_through_window", "position": [0.0, 4.4, -6.2], "target": [0.0, 0.0, -0.4],
         "intensity": [9000.0, 8400.0, 7600.0], "cutoff_angle": 14.0, "beam_width": 10.0},
        {"name": "lamp", "position": [1.5, 2.8, 1.5], "target": [0.0, 0.8, -1.5],
         "intensity": [12.0, 10.0, 8.0], "cutoff_angle": 45.0, "beam_width": 30.0},
    ]
    return {
        "name": "sunlit_window",
        "description": "A dim room with a small window onto a sunlit facade and a patch of sun on the floor.",
        "camera": {"position": [0.6, 1.4, 2.6], "target": [0.0, 1.4, -3.0], "fov": 70.0, "fov_axis": "x",
                   "near": 0.05, "far": 30.0},
        "ambient": {"radiance": [0.01, 0.01, 0.012]},
        "lights": lights,
        "materials": {"plaster": {"albedo": [0.6, 0.58, 0.55]}, "facade": {"albedo": [0.7, 0.62, 0.5]},
                      "floor": {"albedo": [0.35, 0.25, 0.16], "specular": [0.04, 0.04, 0.04], "exponent": 30.0},
                      "wood": {"albedo": [0.3, 0.2, 0.12]}},
        "meshes": meshes,
    }


EMBEDDED["atrium_far_focus"] = atrium_far_focus
EMBEDDED["sunlit_window"] = sunlit_window


def _furred(name: str, description: str, mesh: dict) -> dict:
    """``mesh`` with the torus's fur, pelt, spotlight and ambient light, seen from nearer (it is smaller)."""
    scene = torus()
    mesh = {**mesh, "name": name, "material": "pelt", "fur": "long_uncombed"}
    scene.update(name=name, description=description, meshes=[mesh])
    scene["camera"] = {**scene["camera"], "position": [0.0, 1.5, 2.7], "target": [0.0, -0.05, 0.0]}
    return scene


def fur_cube() -> dict:
    """A furred cube turned to show three faces: the seed paper's failure case of shell fur ("This makes it
    impossible to render good fur on simple geometric objects with sharp angles such as tetras or even
    cubes"): the shells of two faces part at their edge, and the faces seen edge-on show no fur."""
    return _furred("fur_cube", "A furred cube, three faces in view: shell fur's failure case (sharp edges).",
                   {"shape": "box", "size": [1.0, 1.0, 1.0], "transform": {"rotate": [25.0, 40.0, 0.0]}})


def fur_tetra() -> dict:
    """A furred regular tetrahedron (edge 1.4 m), the paper's other sharp object ("tetras or even cubes")."""
    return _furred("fur_tetra", "A furred tetrahedron: shell fur's failure case (sharp edges and corners).",
                   {"shape": "tetrahedron", "size": 1.4, "transform": {"rotate": [-15.0, 20.0, 0.0]}})


EMBEDDED["fur_cube"] = fur_cube
EMBEDDED["fur_tetra"] = fur_tetra
