"""glTF's materials read right, not only consistently (issue 28): the reader gives the known answers of the
generated assets of :mod:`gltf_assets` (worked out there from the glTF 2.0 specification), reports what it
does not use as one warning line per kind, and refuses a file that requires an extension fxval lacks.

The answers are checked at the reader's level (``read_file_mesh``: the material fields and the slot
images' texels decoded as the shared contract says, factors applied), independent of both renderers.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gltf_assets as assets
import numpy as np
import pytest

from fxval.errors import InputError
from fxval.scene.files import print_notes, read_file_mesh, recording_notes
from fxval.scene.load import load_scene
from fxval.scene.model import MetallicRoughness

SRGB_SLOTS = ("base_color", "emissive")


def read(scene_path: Path):
    scene = load_scene(scene_path)
    prims, materials = read_file_mesh(scene, scene.meshes[0])
    return {p.name.split(".")[0]: p for p in prims}, materials


def texel(fm, slot: str, uv) -> np.ndarray:
    """The slot's texel at mesh texture coordinates ``uv`` (rule 1: through the slot's uv matrix), decoded
    as the contract says (sRGB for base colour and emission, linear otherwise), the nearest texel."""
    image = fm.slot_images[slot]
    rows = getattr(fm.material, f"{slot}_texture").uv_matrix()
    u, v = (r[0] * uv[0] + r[1] * uv[1] + r[2] for r in rows)
    h, w = image.shape[:2]
    q = image[int((v % 1.0) * h), int((u % 1.0) * w)][:3]
    return assets.srgb_to_linear(q) if slot in SRGB_SLOTS else assets.unorm(q)


def effective(fm, point: dict) -> dict:
    """What a renderer sees at ``point``: the material's values times its textures' (the contract)."""
    m, uv = fm.material, point.get("uv")
    out = {"base_color": np.array(m.base_color), "metallic": m.metallic, "roughness": m.roughness,
           "emissive": np.array(m.emissive)}
    if m.base_color_texture is not None:
        out["base_color"] = out["base_color"] * texel(fm, "base_color", uv)
    if m.metallic_roughness_texture is not None:
        t = texel(fm, "metallic_roughness", uv)
        out["roughness"], out["metallic"] = m.roughness * t[1], m.metallic * t[2]
    if m.emissive_texture is not None:
        out["emissive"] = out["emissive"] * texel(fm, "emissive", uv)
    return out


def test_a_grid_of_spheres_gives_its_factors(tmp_path, capfd):
    path, answers = assets.metal_rough_spheres(tmp_path)
    prims, materials = read(path)
    assert sorted(materials) == sorted(answers["materials"])
    for name, want in answers["materials"].items():
        m = materials[name].material
        assert isinstance(m, MetallicRoughness) and m.model == "metallic_roughness"
        assert (m.metallic, m.roughness) == (want["metallic"], want["roughness"])
        assert m.base_color == pytest.approx(want["base_color"]) and m.base_alpha == 1.0
        assert m.slots() == {} and materials[name].slot_images == {}
        assert (m.alpha_mode, m.alpha_cutoff, m.emissive, m.emits) == ("OPAQUE", None, (0.0, 0.0, 0.0), False)
    box = prims["metal2_rough0"].positions
    centre = (box.min(axis=0) + box.max(axis=0)) / 2
    assert centre == pytest.approx(answers["points"]["metal2_rough0"]["position"][:2] + (0.0,), abs=1e-6)
    assert capfd.readouterr().err == ""  # nothing unused: no warning


def test_metallic_and_roughness_come_from_the_texture_when_the_factors_are_absent(tmp_path, capfd):
    path, answers = assets.textured_metal_rough(tmp_path)
    _, materials = read(path)
    fm = materials["mr_texture"]
    assert (fm.material.metallic, fm.material.roughness) == (1.0, 1.0)  # the specification's defaults
    assert fm.material.metallic_roughness_texture.wrap == "clamp"
    assert fm.material.metallic_roughness_texture.image == "mr_texture.gltf#images[0]"
    for name, want in answers["points"].items():
        got = effective(fm, want)
        assert got["metallic"] == pytest.approx(want["metallic"]) and got["roughness"] == pytest.approx(
            want["roughness"]), name
        assert got["base_color"] == pytest.approx(want["base_color"])
    assert capfd.readouterr().err == ""


def _rule2(n, tangent, c, scale: float) -> np.ndarray:
    """The contract's rule 2 at one vertex: the shading normal from normal n, tangent (xyz, w), texel c."""
    n = np.asarray(n) / np.linalg.norm(n)
    t = np.asarray(tangent[:3]) - n * np.dot(n, tangent[:3])
    t /= np.linalg.norm(t)
    b = (1.0 if tangent[3] >= 0 else -1.0) * np.cross(n, t)
    c = np.array([c[0] * scale, c[1] * scale, c[2]])
    v = t * c[0] + b * c[1] + n * c[2]
    return v / np.linalg.norm(v)


def test_a_normal_map_with_and_without_tangents(tmp_path, capfd):
    path, answers = assets.normal_mapped(tmp_path)
    prims, materials = read(path)
    c = np.array(answers["tangent_space_normal"])
    for name, want in answers["points"].items():
        fm, prim = materials[name], prims[name]
        assert fm.material.normal_scale == want["normal_scale"]
        assert np.array_equal(fm.slot_images["normal"][0, 0], answers["texel"])
        assert texel(fm, "normal", want["uv"]) * 2 - 1 == pytest.approx(c)
        normal = prim.normals[0] / np.linalg.norm(prim.normals[0])
        assert normal == pytest.approx(want["geometric_normal"], abs=1e-6), name
        if name == "generated":
            assert prim.tangents is None  # the lead's bake generates them (MikkTSpace): u along +X here
            assert prim.uvs[1, 0] - prim.uvs[0, 0] > 0 and prim.positions[1, 0] - prim.positions[0, 0] > 0
            continue
        assert prim.tangents.shape == (4, 4)
        assert prim.tangents[:, :3] == pytest.approx(np.tile(want["tangent"][:3], (4, 1)), abs=1e-6), name
        assert np.all(prim.tangents[:, 3] == want["tangent"][3]), name
        shading = _rule2(normal, prim.tangents[0], c, fm.material.normal_scale)
        assert shading == pytest.approx(want["normal"], abs=1e-6), name
    assert capfd.readouterr().err == ""


def test_emission_is_its_texture_times_the_factor_times_the_strength(tmp_path, capfd):
    path, answers = assets.emissive(tmp_path)
    _, materials = read(path)
    fm = materials["lamp"]
    assert fm.material.emissive == pytest.approx(answers["emissive"]) and fm.material.emits
    for name, want in answers["points"].items():
        assert effective(fm, want)["emissive"] == pytest.approx(want["emissive"]), name
    assert capfd.readouterr().err == ""  # KHR_materials_emissive_strength is implemented: no warning


def test_the_texture_transform_is_the_extensions_own_example(tmp_path, capfd):
    path, answers = assets.texture_transform(tmp_path)
    _, materials = read(path)
    fm = materials["atlas"]
    slot, t = fm.material.base_color_texture, answers["transform"]
    assert (slot.offset, slot.rotation, slot.scale) == (tuple(t["offset"]), t["rotation"], tuple(t["scale"]))
    rows = slot.uv_matrix()
    for corner in ((0, 0), (1, 0), (0, 1), (1, 1)):  # "only the lower left quadrant of the source image"
        u, v = (r[0] * corner[0] + r[1] * corner[1] + r[2] for r in rows)
        assert -1e-9 <= u <= 0.5 + 1e-9 and 0.5 - 1e-9 <= v <= 1 + 1e-9, (corner, u, v)
    for name, want in answers["points"].items():
        u, v = (r[0] * want["uv"][0] + r[1] * want["uv"][1] + r[2] for r in rows)
        assert (u, v) == pytest.approx(want["sampled_uv"]), name
        assert effective(fm, want)["base_color"] == pytest.approx(want["base_color"]), name
    assert len({tuple(p["base_color"]) for p in answers["points"].values()}) == 4  # the rotation is seen
    assert capfd.readouterr().err == ""


def test_the_sponza_trap_is_a_textured_dielectric(tmp_path, capfd):
    """Fails on the previous code: the absent metallicFactor was taken as the metallic value (1), so the
    material's diffuse albedo was base colour x (1 - 1) = 0 though its texture says about 0.002."""
    path, answers = assets.sponza_trap(tmp_path)
    _, materials = read(path)
    fm = materials["sponza_stone"]
    want = answers["points"]["centre"]
    got = effective(fm, want)
    assert fm.material.metallic == 1.0 and got["metallic"] <= want["metallic_at_most"]
    assert got["roughness"] == pytest.approx(want["roughness"])
    assert got["base_color"] == pytest.approx(want["base_color"])
    assert np.all(got["base_color"] * (1 - got["metallic"]) >= np.array(answers["diffuse_albedo_at_least"]) - 1e-12)
    blue = fm.slot_images["metallic_roughness"][..., 2] / 255.0 * fm.material.metallic
    assert blue.mean() == pytest.approx(answers["metallic_mean"]) and blue.mean() < 0.004
    assert capfd.readouterr().err == ""


def test_what_fxval_does_not_use_is_one_warning_per_kind_naming_the_materials(tmp_path, capfd):
    path, answers = assets.unused_parts(tmp_path)
    _, materials = read(path)  # outside a recording: printed at once
    lines = capfd.readouterr().err.strip().splitlines()
    with recording_notes() as notes:
        read(path)
    assert capfd.readouterr().err == ""  # recorded: the caller prints them once the scene has loaded
    print_notes(notes)
    assert capfd.readouterr().err.strip().splitlines() == lines
    assert len(lines) == len(answers["kinds"]) == len(notes), lines
    assert all(line.startswith("fxval: warning: mesh 'unused' file 'unused.gltf': ") for line in lines), lines
    by_kind = {note.kind: note for note in notes}
    assert sorted(by_kind) == sorted(assets.UNUSED_KINDS)
    for kind, names in answers["kinds"].items():
        note = by_kind[kind]
        assert sorted(note.names) == sorted(names), kind
        assert note.line in lines
        for name in names[:3]:
            assert f"'{name}'" in note.line, (kind, note.line)
    assert "and 2 more" in by_kind["doubleSided false"].line  # five materials: three named
    assert not any("BLEND" in line for line in lines)  # rendered as transparency: nothing to warn about
    glass = materials["glass"].material
    assert (glass.alpha_mode, glass.alpha_cutoff) == ("BLEND", None)
    assert materials["second_set"].material.occlusion_texture is None  # TEXCOORD_1: not read
    assert "occlusion" not in materials["second_set"].slot_images


def _one_quad(tmp_path: Path, material: dict, **doc) -> Path:
    g = assets.Gltf("one")
    tex = g.texture(np.full((2, 2, 4), 255, np.uint8))
    g.doc.update(doc)
    text = json.dumps(material).replace('"TEX"', str(tex))
    pos, faces, normals, uvs = assets.quad()
    g.mesh("one", pos, faces, g.material(json.loads(text)), normals=normals, uvs=uvs)
    return g.write(tmp_path)


def test_every_absent_value_takes_the_specifications_default(tmp_path):
    _, materials = read(_one_quad(tmp_path, {"name": "bare", "normalTexture": {"index": "TEX"},
                                             "occlusionTexture": {"index": "TEX"}, "alphaMode": "MASK"}))
    m = materials["bare"].material
    assert (m.base_color, m.base_alpha, m.metallic, m.roughness) == ((1.0, 1.0, 1.0), 1.0, 1.0, 1.0)
    assert (m.normal_scale, m.occlusion_strength, m.emissive) == (1.0, 1.0, (0.0, 0.0, 0.0))
    assert (m.alpha_mode, m.alpha_cutoff) == ("MASK", 0.5)
    assert set(materials["bare"].slot_images) == {"normal", "occlusion"}


def test_an_emissive_texture_without_a_factor_emits_nothing(tmp_path):
    """emissiveFactor defaults to 0, and multiplies the texture: the texture is not read."""
    _, materials = read(_one_quad(tmp_path, {"name": "unlit", "emissiveTexture": {"index": "TEX"}}))
    assert not materials["unlit"].material.emits and materials["unlit"].material.emissive_texture is None


def test_a_texture_transform_that_names_set_0_overrides_the_texcoord(tmp_path, capfd):
    ext = {"KHR_texture_transform": {"texCoord": 0, "scale": [2.0, 2.0]}}
    _, materials = read(_one_quad(tmp_path, {"name": "tiled", "pbrMetallicRoughness": {
        "metallicFactor": 0.0, "baseColorTexture": {"index": "TEX", "texCoord": 1, "extensions": ext}}}))
    assert materials["tiled"].material.base_color_texture.scale == (2.0, 2.0)
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("material, needles", [
    ({"pbrMetallicRoughness": {"baseColorTexture": {"index": "TEX", "extensions": {
        "KHR_texture_transform": {"offset": ["x", 0]}}}}},
     ["materials[0].pbrMetallicRoughness.baseColorTexture.extensions.KHR_texture_transform.offset[0]"]),
    ({"pbrMetallicRoughness": {"baseColorTexture": {"index": "TEX", "extensions": {
        "KHR_texture_transform": {"rotation": 1e39}}}}}, ["materials[0] ('bad')", "rotation", "float32"]),
    ({"pbrMetallicRoughness": {"baseColorTexture": {"index": "TEX", "extensions": {
        "KHR_texture_transform": [1, 2]}}}}, ["KHR_texture_transform: must be an object"]),
    ({"emissiveFactor": [1, 1, 1], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": -1}}},
     ["materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength"]),
    ({"normalTexture": {"index": "TEX", "scale": "big"}}, ["materials[0].normalTexture.scale"]),
    ({"occlusionTexture": {"index": "TEX", "strength": 2}}, ["materials[0].occlusionTexture.strength"]),
], ids=["offset-type", "rotation-float32", "not-an-object", "negative-strength", "normal-scale", "occlusion"])
def test_a_hostile_material_value_is_one_line_with_its_path(tmp_path, material, needles):
    with pytest.raises(InputError) as info:
        read(_one_quad(tmp_path, {"name": "bad", **material}))
    message = str(info.value)
    assert "\n" not in message and "one.gltf" in message, message
    for needle in needles:
        assert needle in message, message


def _fxval_scene(tmp_path: Path, scene: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    return subprocess.run([sys.executable, "-m", "fxval.cli", "scene", str(scene)], capture_output=True, text=True,
                          env=env, timeout=120, cwd=tmp_path)


def test_a_required_extension_fxval_lacks_is_one_line_and_exit_2(tmp_path):
    scene = _one_quad(tmp_path, {"name": "coat", "extensions": {"KHR_materials_clearcoat": {}}},
                      extensionsUsed=["KHR_materials_clearcoat"], extensionsRequired=["KHR_materials_clearcoat"])
    proc = _fxval_scene(tmp_path, scene)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert "'one.gltf'" in lines[0] and "requires the extension KHR_materials_clearcoat" in lines[0], lines[0]


def test_required_extensions_fxval_implements_are_read(tmp_path):
    ext = {"KHR_texture_transform": {"offset": [0.5, 0.0]}}
    _, materials = read(_one_quad(tmp_path, {"name": "shifted", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": "TEX", "extensions": ext}}},
        extensionsUsed=["KHR_texture_transform"], extensionsRequired=["KHR_texture_transform"]))
    assert materials["shifted"].material.base_color_texture.offset == (0.5, 0.0)


def test_the_assets_scenes_have_no_materials_table(tmp_path):
    """A scene of glTF meshes only needs no ``[materials]`` table: the scene model takes it."""
    for make in (assets.metal_rough_spheres, assets.textured_metal_rough, assets.normal_mapped, assets.emissive,
                 assets.texture_transform, assets.sponza_trap, assets.unused_parts):
        path, _ = make(tmp_path / make.__name__)
        assert "[materials" not in path.read_text()
        assert load_scene(path).materials == {}


def test_mirrored_tangents_flip_their_sign_and_follow_the_mirror():
    from fxval.scene.gltf import file_tangents

    raw = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 2.0, 0.0, -1.0]])
    mirror = np.diag([-1.0, 1.0, 1.0])
    out = file_tangents(raw, mirror, -1.0)
    assert out.tolist() == [[-1.0, 0.0, 0.0, -1.0], [0.0, 1.0, 0.0, 1.0]]
    assert file_tangents(np.array([[0.0, 0.0, 0.0, 1.0]]), np.identity(3), 1.0) is None
    turn = np.array([[math.cos(1.0), -math.sin(1.0), 0.0], [math.sin(1.0), math.cos(1.0), 0.0], [0.0, 0.0, 1.0]])
    assert file_tangents(raw[:1], 3.0 * turn, 27.0)[0, :3] == pytest.approx([math.cos(1.0), math.sin(1.0), 0.0])


def test_an_extension_name_of_braces_is_one_warning_line(tmp_path, capfd):
    """The file's own text in a warning is never read as a format string."""
    read(_one_quad(tmp_path, {"name": "odd", "doubleSided": True, "pbrMetallicRoughness": {"metallicFactor": 0.0}},
                   extensionsUsed=["EXT_{0}_{x}"]))
    lines = capfd.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "the extension EXT_{0}_{x} is not implemented" in lines[0], lines


def test_fxval_scene_takes_a_scene_of_gltf_meshes_without_a_materials_table(tmp_path):
    """Failed before issue 28 with "key 'materials': required key is missing"."""
    path, _ = assets.sponza_trap(tmp_path)
    proc = _fxval_scene(tmp_path, path)
    assert proc.returncode == 0, proc.stderr
    assert "sponza_stone" in proc.stdout


def test_a_material_metallic_only_by_the_default_is_one_warning(tmp_path, capfd):
    """Neither a metallicFactor nor a metallicRoughnessTexture: the specification makes it metal, which is
    rarely what an exporter meant; the user is told, once, with the materials' names."""
    g = assets.Gltf("bare")
    pos, faces, normals, uvs = assets.quad()
    for name, pbr in (("default_metal", {"baseColorFactor": [0.8, 0.2, 0.1, 1.0]}),
                      ("stated_metal", {"metallicFactor": 1.0}), ("dielectric", {"metallicFactor": 0.0})):
        g.mesh(name, pos, faces, g.material({"name": name, "pbrMetallicRoughness": pbr}), normals=normals, uvs=uvs)
    path = g.write(tmp_path)
    prims, materials = read(path)
    assert materials["default_metal"].material.metallic == 1.0  # the specification's default, as read
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if "metallicFactor" in line]
    assert len(lines) == 1 and "'default_metal'" in lines[0] and "stated_metal" not in lines[0], err
