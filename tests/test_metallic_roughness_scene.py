"""Metallic-roughness materials as the scene bakes them for both renderers: each slot's texels with the
material's factors applied (the values both renderers read), tangent frames for normal maps (the file's,
moved by the entry's transform, or made from the mesh) and the baked cache's copy of them.

Known answers are computed here from the glTF 2.0 specification's definitions, not from fxval's code.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from fxval.cache import RenderCache
from fxval.scene.baked import load_baked, store_baked
from fxval.scene.geometry import build_geometry
from fxval.scene.load import load_scene, scene_from_dict
from fxval.scene.model import MATERIAL_ADAPTER, TextureSlot
from fxval.scene.tangents import vertex_tangents
from fxval.scene.textures import srgb_to_linear

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
QUAD_UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float64)  # v = 0 at the top: +Y is up the image
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])
UP = np.tile([0.0, 0.0, 1.0], (4, 1))


def test_made_tangents_run_along_u_with_the_bitangent_up_the_image():
    t = vertex_tangents(QUAD, UP, QUAD_UV, QUAD_FACES)
    assert np.allclose(t, [[1, 0, 0, 1]] * 4)


def test_made_tangents_of_a_mirrored_texture_have_the_other_sign():
    mirrored = QUAD_UV.copy()
    mirrored[:, 0] = 1 - mirrored[:, 0]
    t = vertex_tangents(QUAD, UP, mirrored, QUAD_FACES)
    assert np.allclose(t, [[-1, 0, 0, -1]] * 4)


def test_made_tangents_are_perpendicular_to_a_curved_normal():
    rng = np.random.default_rng(0)
    normals = UP + rng.normal(scale=0.3, size=(4, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    t = vertex_tangents(QUAD, normals, QUAD_UV, QUAD_FACES)
    assert np.allclose(np.sum(t[:, :3] * normals, axis=1), 0, atol=1e-6)
    assert np.allclose(np.linalg.norm(t[:, :3], axis=1), 1, atol=1e-6)


def test_rotated_texture_coordinates_turn_the_tangent():
    angle = np.radians(30)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    t = vertex_tangents(QUAD, UP, (QUAD_UV - 0.5) @ rot.T + 0.5, QUAD_FACES)
    # u' = cos x + sin y and v' = sin x - cos y (up to constants), so dP/du' (v' fixed) is (cos, sin).
    assert np.allclose(t[:, :3], [[np.cos(angle), np.sin(angle), 0]] * 4, atol=1e-6)
    assert np.allclose(t[:, 3], 1.0)


def _write_png(path, pixels):
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)


def _scene(tmp_path, material: dict, mesh: dict | None = None) -> dict:
    return {"name": "mr", "camera": {"position": [0, 1, 3], "target": [0, 0, 0]},
            "lights": [{"name": "l", "position": [0, 2, 1], "target": [0, 0, 0], "intensity": [10, 10, 10]}],
            "materials": {"m": material},
            "meshes": [mesh or {"name": "floor", "shape": "plane", "size": [2, 2], "material": "m"}]}


def _geometry(tmp_path, material, mesh=None):
    return build_geometry(scene_from_dict(_scene(tmp_path, material, mesh), source="test", base_dir=tmp_path))


def test_slot_texels_carry_the_factors_as_the_specification_multiplies_them(tmp_path):
    _write_png(tmp_path / "mr.png", np.full((4, 4, 3), (200, 100, 50)))
    _write_png(tmp_path / "occ.png", np.full((4, 4, 3), (64, 0, 0)))
    _write_png(tmp_path / "base.png", np.full((4, 4, 4), (128, 64, 32, 100)))
    _write_png(tmp_path / "emit.png", np.full((4, 4, 3), (255, 128, 0)))
    g = _geometry(tmp_path, {"model": "metallic_roughness", "base_color": [0.5, 1.0, 0.25], "base_alpha": 0.8,
                             "metallic": 0.5, "roughness": 0.25, "occlusion_strength": 0.5,
                             "emissive": [2.0, 1.0, 4.0], "alpha_mode": "MASK", "alpha_cutoff": 0.3,
                             "base_color_texture": {"image": "base.png"},
                             "metallic_roughness_texture": {"image": "mr.png"},
                             "occlusion_texture": {"image": "occ.png"}, "emissive_texture": {"image": "emit.png"}})
    mr = g.textures["m#metallic_roughness"].texels[0, 0]
    assert mr[1] == pytest.approx(100 / 255 * 0.25, rel=1e-6)  # green: roughness, linear
    assert mr[2] == pytest.approx(50 / 255 * 0.5, rel=1e-6)  # blue: metallic, linear
    assert g.textures["m#occlusion"].texels[0, 0] == pytest.approx([1 + 0.5 * (64 / 255 - 1)] * 3, rel=1e-6)
    base = g.textures["m"]
    assert base.texels[0, 0] == pytest.approx(srgb_to_linear(np.array([128, 64, 32]) / 255) * [0.5, 1.0, 0.25],
                                              rel=1e-6)
    assert base.alpha[0, 0] == pytest.approx(100 / 255 * 0.8, rel=1e-6)  # alpha is linear
    assert g.textures["m#emissive"].texels[0, 0] == pytest.approx(
        srgb_to_linear(np.array([255, 128, 0]) / 255) * [2.0, 1.0, 4.0], rel=1e-6)


def test_an_opaque_material_keeps_no_alpha(tmp_path):
    _write_png(tmp_path / "base.png", np.full((4, 4, 4), (128, 64, 32, 10)))
    g = _geometry(tmp_path, {"model": "metallic_roughness", "base_color_texture": {"image": "base.png"}})
    assert g.textures["m"].alpha is None


def test_a_normal_map_gets_tangents_and_other_materials_none(tmp_path):
    _write_png(tmp_path / "n.png", np.full((4, 4, 3), (128, 128, 255)))
    g = _geometry(tmp_path, {"model": "metallic_roughness", "normal_texture": {"image": "n.png"}})
    (mesh,) = g.meshes
    assert mesh.tangents is not None and mesh.tangents.shape == (len(mesh.positions), 4)
    assert np.allclose(np.sum(mesh.tangents[:, :3] * mesh.normals, axis=1), 0, atol=1e-6)
    assert g.textures["m#normal"].texels[0, 0] == pytest.approx([128 / 255, 128 / 255, 1.0])  # raw, linear
    plain = _geometry(tmp_path, {"model": "metallic_roughness"})
    assert plain.meshes[0].tangents is None


def test_texture_transform_is_kept_per_slot(tmp_path):
    _write_png(tmp_path / "n.png", np.full((4, 4, 3), (128, 128, 255)))
    slot = {"image": "n.png", "offset": [0.25, 0.5], "rotation": 0.5, "scale": [2.0, 3.0]}
    g = _geometry(tmp_path, {"model": "metallic_roughness", "normal_texture": slot})
    assert g.textures["m#normal"].uv_matrix == TextureSlot(**slot).uv_matrix()


def test_the_texture_transform_is_the_extensions_matrix():
    # KHR_texture_transform: T(offset) R(rotation) S(scale), R = mat3(cos, -sin, 0, sin, cos, 0, 0, 0, 1).
    c, s = np.cos(0.5), np.sin(0.5)
    t = np.array([[1, 0, 0.25], [0, 1, 0.5], [0, 0, 1]])
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T  # GLSL's mat3 constructor fills columns
    scale = np.diag([2.0, 3.0, 1.0])
    expected = (t @ r @ scale)[:2]
    got = TextureSlot(image="x", offset=(0.25, 0.5), rotation=0.5, scale=(2.0, 3.0)).uv_matrix()
    assert np.allclose(got, expected)


def test_baked_cache_keeps_tangents_transforms_and_the_material_model(tmp_path):
    _write_png(tmp_path / "n.png", np.full((4, 4, 3), (150, 128, 240)))
    material = {"model": "metallic_roughness", "metallic": 0.2,
                "normal_texture": {"image": "n.png", "rotation": 0.3}}
    g = _geometry(tmp_path, material)
    cache = RenderCache(tmp_path / "cache")
    store_baked(cache, g)
    loaded = load_baked(cache, g.scene)
    assert loaded is not None and loaded.digest == g.digest
    assert np.array_equal(loaded.meshes[0].tangents, g.meshes[0].tangents)
    assert loaded.textures["m#normal"].uv_matrix == g.textures["m#normal"].uv_matrix
    assert loaded.material("m") == g.material("m") == MATERIAL_ADAPTER.validate_python(material)


def test_the_digest_follows_the_texture_transform(tmp_path):
    _write_png(tmp_path / "n.png", np.full((4, 4, 3), (150, 128, 240)))
    a = _geometry(tmp_path, {"model": "metallic_roughness", "normal_texture": {"image": "n.png"}})
    b = _geometry(tmp_path, {"model": "metallic_roughness", "normal_texture": {"image": "n.png", "offset": [0.5, 0]}})
    assert a.digest != b.digest


@pytest.mark.parametrize("material, message", [
    ({"model": "pbr"}, "key 'materials.m.model': Input should be 'metallic_roughness' (got 'pbr')"),
    ({"model": "metallic_roughness", "metalic": 1.0}, "key 'materials.m.metalic': unknown key"),
    ({"model": "metallic_roughness", "roughness": 2.0}, "key 'materials.m.roughness'"),
    ({"model": "metallic_roughness", "normal_texture": {"image": "missing.png"}}, "missing.png"),
])
def test_a_bad_metallic_roughness_material_is_one_line(tmp_path, material, message):
    import tomli_w

    path = tmp_path / "scene.toml"
    path.write_text(tomli_w.dumps(_scene(tmp_path, material)))
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "scene", str(path)], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_scene_needs_no_materials_table_of_its_own(tmp_path):
    scene = _scene(tmp_path, {"albedo": [0.5, 0.5, 0.5]})
    del scene["materials"]
    scene["meshes"][0]["material"] = "nowhere"
    with pytest.raises(Exception, match="unknown material 'nowhere'"):
        scene_from_dict(scene, source="test")
    del scene["meshes"][0]["material"]
    scene["meshes"][0].update(shape="file", file="x.gltf")
    del scene["meshes"][0]["size"]
    assert scene_from_dict(scene, source="test").materials == {}
