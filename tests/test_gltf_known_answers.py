"""Reading a scene right, not only consistently: generated glTF assets with known answers
(tests/gltf_assets.py, values from the glTF 2.0 specification) rendered by BOTH renderers from the file, and
each named point's pixel compared with the metallic-roughness BRDF's closed form evaluated here, in float64,
from the specification's formulas and the asset's own numbers (not from fxval's code).

A reader that took an absent metallicFactor as the metallic value, ignored the metallic-roughness texture,
a normal map, emission or a texture transform, would be wrong on both sides alike; this test sees it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import gltf_assets as assets
from fxval.cache import RenderCache
from fxval.effects import RealtimeRequest, effect
from fxval.realtime.deferred import camera_matrices
from fxval.references import product, render_reference
from fxval.scene.geometry import build_geometry
from fxval.scene.load import load_scene

RESOLUTION = (96, 96)
FOOTPRINT = 8  # closed-form rays per pixel side: the pixel's mean, as both renderers integrate it
TOLERANCE = 0.01  # relative (the tessellated sphere's facets against the analytic one: under 0.5% here)
SPHERE_RADIUS = 0.4  # gltf_assets.metal_rough_spheres


def closed_form(point: dict, scene, position, normal) -> np.ndarray:
    """Reflected plus emitted radiance towards the camera at ``position`` with shading normal ``normal``,
    by the specification's BRDF."""
    p = np.asarray(position, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    v = np.asarray(scene.camera.position) - p
    v /= np.linalg.norm(v)
    out = np.asarray(point.get("emissive", (0.0, 0.0, 0.0)), dtype=np.float64).copy()
    base = np.asarray(point["base_color"], dtype=np.float64)
    metallic = float(point.get("metallic", point.get("metallic_at_most", 0.0) / 2))
    r = max(float(point.get("roughness", 1.0)), 0.045)
    a2 = r ** 4
    for light in scene.lights:
        to_light = np.asarray(light.position) - p
        d2 = float(to_light @ to_light)
        l = to_light / math.sqrt(d2)
        nl, nv = float(n @ l), float(n @ v)
        if nl <= 0 or nv <= 0:
            continue
        axis = np.subtract(light.target, light.position)
        angle = math.degrees(math.acos(float(np.clip(-l @ (axis / np.linalg.norm(axis)), -1, 1))))
        falloff = 1.0 if angle <= light.beam_width else max(0.0, (light.cutoff_angle - angle)
                                                               / (light.cutoff_angle - light.beam_width))
        h = (l + v) / np.linalg.norm(l + v)
        f0 = 0.04 * (1 - metallic) + base * metallic
        fresnel = f0 + (1 - f0) * (1 - max(float(v @ h), 0.0)) ** 5
        nh = float(n @ h)
        d = a2 / (math.pi * (nh * nh * (a2 - 1) + 1) ** 2)
        vis = 0.5 / (nl * math.sqrt(nv * nv * (1 - a2) + a2) + nv * math.sqrt(nl * nl * (1 - a2) + a2))
        brdf = (1 - fresnel) * base * (1 - metallic) / math.pi + fresnel * d * vis
        out += brdf * np.asarray(light.intensity) * falloff / d2 * nl
    return out


def pixel_of(geometry, position) -> tuple[int, int]:
    view, proj = camera_matrices(geometry, RESOLUTION)
    clip = proj @ view @ np.append(np.asarray(position, dtype=np.float64), 1.0)
    x, y = clip[:2] / clip[3]
    return int((1 - y) / 2 * RESOLUTION[1]), int((x + 1) / 2 * RESOLUTION[0])  # (row, column), row 0 at the top


def footprint_mean(point: dict, scene, geometry, row: int, col: int, *, sphere: bool) -> np.ndarray:
    """The closed form averaged over FOOTPRINT^2 camera rays through pixel (row, col), each meeting the
    point's surface: its sphere (centre one radius behind the point) or its plane (through the point,
    across its geometric normal, shaded with its constant shading normal)."""
    view, proj = camera_matrices(geometry, RESOLUTION)
    inverse = np.linalg.inv(proj @ view)
    eye = np.asarray(scene.camera.position, dtype=np.float64)
    p0 = np.asarray(point["position"], dtype=np.float64)
    shading = np.asarray(point["normal"], dtype=np.float64)
    across = np.asarray(point.get("geometric_normal", point["normal"]), dtype=np.float64)
    centre = p0 - across / np.linalg.norm(across) * SPHERE_RADIUS
    total = np.zeros(3)
    for i in range(FOOTPRINT):
        for j in range(FOOTPRINT):
            x = 2 * (col + (j + 0.5) / FOOTPRINT) / RESOLUTION[0] - 1
            y = 1 - 2 * (row + (i + 0.5) / FOOTPRINT) / RESOLUTION[1]
            far = inverse @ np.array([x, y, 1.0, 1.0])
            d = far[:3] / far[3] - eye
            d /= np.linalg.norm(d)
            if sphere:
                oc = eye - centre
                b = float(oc @ d)
                t = -b - math.sqrt(b * b - float(oc @ oc) + SPHERE_RADIUS ** 2)
                hit = eye + t * d
                normal = (hit - centre) / SPHERE_RADIUS
            else:
                hit = eye + float((p0 - eye) @ across) / float(d @ across) * d
                normal = shading
            total += closed_form(point, scene, hit, normal)
    return total / FOOTPRINT ** 2


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return RenderCache(tmp_path_factory.mktemp("known-answers"))


def both_renderers(scene_path: Path, cache) -> tuple:
    scene = load_scene(str(scene_path))
    geometry = build_geometry(scene)
    shading = effect("shading")
    variant = shading.variant("blinn_phong")
    realtime = shading.render(RealtimeRequest(geometry, RESOLUTION, variant, {}, "end_to_end", (0, 1))).image
    reference = render_reference(product("direct"), geometry, RESOLUTION, spp=256, seed=0,
                                 params={"shadows": False, "brdf": "blinn_phong"}, cache=cache).images["color"]
    return scene, geometry, realtime, reference


def with_material_values(point: dict, geometry, scene) -> dict:
    """``point`` with its material's factors where the asset names no value of its own (the normal-mapped
    quads: their answer is the normal)."""
    if "base_color" in point:
        return point
    material = geometry.material(f"{scene.meshes[0].name}/{point['material']}")
    return {**point, "base_color": material.base_color, "metallic": material.metallic,
            "roughness": material.roughness}


ASSETS = {
    "metal_rough_spheres": lambda answers: answers["materials"],
    "textured_metal_rough": lambda answers: answers["points"],
    "normal_mapped": lambda answers: answers["points"],
    "emissive": lambda answers: answers["points"],
    "texture_transform": lambda answers: answers["points"],
    "sponza_trap": lambda answers: answers["points"],
}


@pytest.mark.parametrize("asset", sorted(ASSETS))
def test_both_renderers_give_the_closed_form_at_each_known_point(tmp_path, cache, asset):
    scene_path, answers = getattr(assets, asset)(tmp_path)
    scene, geometry, realtime, reference = both_renderers(scene_path, cache)
    checked = 0
    for name, point in ASSETS[asset](answers).items():
        point = with_material_values(point, geometry, scene)
        row, col = pixel_of(geometry, point["position"])
        expected = footprint_mean(point, scene, geometry, row, col, sphere=asset == "metal_rough_spheres")
        if expected.max() < 1e-3:
            continue  # in the dark: a relative check says nothing there
        for side, image in (("realtime", realtime), ("Mitsuba", reference)):
            got = image[row, col].astype(np.float64)
            assert np.allclose(got, expected, rtol=TOLERANCE, atol=1e-4 * expected.max()), (
                f"{asset} '{name}' ({side}) at pixel {row},{col}: {got} where the closed form gives {expected}")
        checked += 1
    assert checked >= 1


def test_the_sponza_trap_is_a_dielectric_not_metal_in_both_renderers(tmp_path, cache):
    """Read as metal (the absent metallicFactor taken as the metallic value, the texture's blue ignored),
    the quad would lose its diffuse part: its pixel is the dielectric's closed form and far from the metal's."""
    scene_path, answers = assets.sponza_trap(tmp_path)
    scene, geometry, realtime, reference = both_renderers(scene_path, cache)
    point = answers["points"]["centre"]
    row, col = pixel_of(geometry, point["position"])
    dielectric = footprint_mean(point, scene, geometry, row, col, sphere=False)
    metal = footprint_mean({**point, "metallic": 1.0}, scene, geometry, row, col, sphere=False)
    assert np.max(np.abs(metal - dielectric) / dielectric) > 0.3  # the two readings are far apart here
    for image in (realtime, reference):
        assert np.allclose(image[row, col], dielectric, rtol=TOLERANCE), (image[row, col], dielectric, metal)


@pytest.mark.parametrize("misreading", [
    pytest.param(lambda p: {**p, "metallic": 1.0}, id="absent-factor-as-metallic"),
    pytest.param(lambda p: {**p, "roughness": math.sqrt(p["roughness"])}, id="roughness-as-alpha"),
    pytest.param(lambda p: {**p, "base_color": tuple(c ** (1 / 2.2) for c in p["base_color"])}, id="srgb-not-decoded"),
])
def test_the_check_tells_a_misread_material_from_the_right_one(tmp_path, cache, misreading):
    """The same comparison with the closed form of a misread material fails on the sphere grid: the check
    can tell the readings apart (it is not satisfied by any plausible image)."""
    scene_path, answers = assets.metal_rough_spheres(tmp_path)
    scene, geometry, realtime, reference = both_renderers(scene_path, cache)
    worst = 0.0
    for point in answers["materials"].values():
        row, col = pixel_of(geometry, point["position"])
        wrong = footprint_mean(misreading(point), scene, geometry, row, col, sphere=True)
        worst = max(worst, float(np.max(np.abs(reference[row, col] - wrong) / np.maximum(wrong, 1e-6))))
    assert worst > 3 * TOLERANCE
