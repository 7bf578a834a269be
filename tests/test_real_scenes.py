"""Scenes as users have them (issue 15): glTF and OBJ+MTL files with their materials, textures and alpha;
one uv convention; degenerate triangles; mipmapped textures; effects that apply; ``fxval scene``.

Real renders on both sides at small resolutions; the courtyard is scenes/courtyard (scripts/make_courtyard.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from fxval.cache import RenderCache
from fxval.run import plan, run
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

ROOT = Path(__file__).resolve().parent.parent
COURTYARD = ROOT / "scenes" / "courtyard" / "courtyard.toml"


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> RenderCache:
    return RenderCache(tmp_path_factory.mktemp("real-scenes-cache"))


def _png(path: Path, rgba: np.ndarray) -> None:
    import imageio.v3 as iio

    iio.imwrite(path, rgba.astype(np.uint8))


def _red_on_top(folder: Path) -> None:
    img = np.zeros((8, 8, 3), np.uint8)
    img[:4] = (255, 0, 0)  # the top half of the image is red, the bottom half blue
    img[4:] = (0, 0, 255)
    _png(folder / "redtop.png", img)


QUAD = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)


def _obj(folder: Path) -> str:
    # OBJ's vt: v = 0 at the bottom of the image; the quad's top corners (y = 1) get v = 1 (the image's top).
    (folder / "quad.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                     "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    return "quad.obj"


def _ply(folder: Path) -> str:
    rows = "".join(f"{x} {y} {z} {(x + 1) / 2} {(y + 1) / 2}\n" for x, y, z in QUAD)
    (folder / "quad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                                     "property float z\nproperty float s\nproperty float t\nelement face 2\n"
                                     "property list uchar int vertex_indices\nend_header\n" + rows +
                                     "3 0 1 2\n3 0 2 3\n")
    return "quad.ply"


def _gltf(folder: Path, material: dict | None = None, extra: dict | None = None) -> str:
    """A one-quad glTF; uv (0, 0) at the quad's top left (glTF's v = 0 is the image's top)."""
    pos = QUAD.astype("<f4")
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], "<f4")
    idx = np.array([0, 1, 2, 0, 2, 3], "<u4")
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    (folder / "quad.bin").write_bytes(blob)
    mat = material or {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}}
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                       "material": 0}]}],
           "materials": [{"name": "quad", **mat}],
           "textures": [{"source": 0}], "images": [{"uri": "redtop.png"}],
           "buffers": [{"uri": "quad.bin", "byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                           {"buffer": 0, "byteOffset": 80, "byteLength": 24}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [-1, -1, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 2, "componentType": 5125, "count": 6, "type": "SCALAR"}],
           **(extra or {})}
    (folder / "quad.gltf").write_text(json.dumps(doc))
    return "quad.gltf"


def _quad_scene(folder: Path, file: str, *, own_material: bool, entry: dict | None = None,
                materials: dict | None = None) -> str:
    scene = {"name": "uv_quad", "camera": {"position": [0.0, 0.0, 3.0], "target": [0.0, 0.0, 0.0], "fov": 50.0},
             "lights": [{"name": "key", "position": [0.0, 0.0, 3.0], "target": [0.0, 0.0, 0.0],
                         "intensity": [20.0, 20.0, 20.0], "cutoff_angle": 60.0, "beam_width": 50.0}],
             "materials": {"redtop": {"albedo_texture": "redtop.png"}, **(materials or {})},
             "meshes": [{"name": "quad", "shape": "file", "file": file,
                         **({} if own_material else {"material": "redtop"}), **(entry or {})}]}
    (folder / "scene.toml").write_text(tomli_w.dumps(scene))
    return str(folder / "scene.toml")


@pytest.mark.parametrize("maker", [_obj, _ply, _gltf],
                         ids=["obj", "ply", "gltf"])
def test_red_on_top_of_the_image_is_on_top_of_the_quad_in_both_renderers(tmp_path, maker):
    """Fails on the previous code: trimesh's v = 0 is the image's bottom, both renderers sample v = 0 at its
    top, so OBJ, PLY and (through trimesh) glTF quads were upside down in both, and the metrics agreed."""
    from fxval.gl import session
    from fxval.mitsuba_scene import render_aovs
    from fxval.realtime.deferred import renderer_for

    _red_on_top(tmp_path)
    geometry = build_geometry(load_scene(_quad_scene(tmp_path, maker(tmp_path), own_material=maker is _gltf)))
    res = (64, 64)
    r = renderer_for(session(), geometry, res, supersample=1)
    r.render_gbuffer(frames=(0, 1))
    realtime = r.gbuffer()["albedo"]
    reference = render_aovs(geometry, res, spp=4)["albedo"]
    for albedo in (realtime, reference):
        top, bottom = albedo[20, 32], albedo[44, 32]  # row 0 is the top of the rendered image
        assert top[0] > 0.5 and top[2] < 0.1, top
        assert bottom[2] > 0.5 and bottom[0] < 0.1, bottom


def test_a_scene_entry_replaces_a_gltf_material_by_name(tmp_path):
    _red_on_top(tmp_path)
    path = _quad_scene(tmp_path, _gltf(tmp_path), own_material=True, entry={"materials": {"quad": "grey"}},
                       materials={"grey": {"albedo": [0.5, 0.5, 0.5]}})
    geometry = build_geometry(load_scene(path))
    assert [m.material for m in geometry.meshes] == ["grey"]


def test_obj_with_mtl_brings_its_materials_and_opacity_map(tmp_path):
    _red_on_top(tmp_path)
    img = np.zeros((4, 4, 4), np.uint8)
    img[:2], img[2:] = (255, 0, 0, 255), (0, 0, 255, 255)
    _png(tmp_path / "leaf.png", img)
    mask = np.zeros((4, 4), np.uint8)
    mask[:, :2] = 255
    _png(tmp_path / "mask.png", mask)
    (tmp_path / "two.mtl").write_text("newmtl leaf\nKd 1 1 1\nKs 0.1 0.1 0.1\nNs 20\nmap_Kd leaf.png\nmap_d mask.png\n"
                                      "newmtl matte\nKd 0.2 0.3 0.4\n")
    (tmp_path / "two.obj").write_text("mtllib two.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\n"
                                      "vt 1 1\nvt 0 1\nusemtl leaf\nf 1/1 2/2 3/3\nusemtl matte\nf 1/1 3/3 4/4\n")
    geometry = build_geometry(load_scene(_quad_scene(tmp_path, "two.obj", own_material=True)))
    assert sorted(m.material for m in geometry.meshes) == ["quad/leaf", "quad/matte"]
    leaf, matte = geometry.material("quad/leaf"), geometry.material("quad/matte")
    assert (leaf.exponent, leaf.specular, leaf.alpha_cutoff) == (20.0, (0.1, 0.1, 0.1), 0.5)
    assert matte.albedo == (0.2, 0.3, 0.4)
    alpha = geometry.textures["quad/leaf"].alpha
    assert alpha[:, :2].min() == 1.0 and alpha[:, 2:].max() == 0.0


def test_zero_area_triangles_are_dropped_with_one_warning_line(tmp_path, capfd):
    """Fails on the previous code, which refused the whole mesh ('degenerate or non-finite vertex normals')."""
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\n"
                                    "f 1 2 3\nf 1 3 4\nf 1 2 5\nf 2 2 3\n")
    _red_on_top(tmp_path)
    geometry = build_geometry(load_scene(_quad_scene(tmp_path, "m.obj", own_material=False)))
    assert len(geometry.meshes[0].indices) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dropped 2 zero-area triangles of 4" in err[0] and "mesh 'quad'" in err[0], err


def _pairwise_crease_normals(positions: np.ndarray, faces: np.ndarray, angle: float) -> np.ndarray:
    """The definition, corner by corner: the area-weighted normals of the faces at the corner's vertex that
    lie within ``angle`` of its own face, normalised (M, 3, 3)."""
    cross = np.cross(positions[faces[:, 1]] - positions[faces[:, 0]], positions[faces[:, 2]] - positions[faces[:, 0]])
    unit = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    out = np.zeros((len(faces), 3, 3))
    for f, face in enumerate(faces):
        for k, v in enumerate(face):
            around = np.nonzero(np.any(faces == v, axis=1))[0]
            near = around[unit[around] @ unit[f] >= np.cos(angle)]
            total = cross[near].sum(axis=0)
            out[f, k] = total / np.linalg.norm(total)
    return out


@pytest.mark.parametrize("chunk", [7, 1 << 20], ids=["small-chunks", "default-chunks"])
def test_crease_normals_equal_their_pairwise_definition(monkeypatch, chunk):
    """The bake's normals, found per corner and group of equal face normals at a vertex (a 300k-triangle
    bake: 36 s per pair of corners, 2 s so), equal the definition on fans, cones, boxes and noisy spheres."""
    import trimesh

    from fxval.scene import geometry

    monkeypatch.setattr(geometry, "PAIRS_PER_CHUNK", chunk)
    bumpy = trimesh.creation.icosphere(subdivisions=2)
    bumpy.vertices += np.random.default_rng(1).normal(0.0, 0.04, bumpy.vertices.shape)
    for mesh in (trimesh.creation.cylinder(radius=0.3, height=1.0, sections=300),
                 trimesh.creation.cone(radius=0.5, height=1.0, sections=64), trimesh.creation.box(), bumpy):
        positions, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
        welded, normals, _, indices = geometry.crease_normals(positions, faces, geometry.SMOOTHING_ANGLE)
        np.testing.assert_allclose(welded[indices], positions[faces], atol=1e-12)
        np.testing.assert_allclose(normals[indices], _pairwise_crease_normals(positions, faces,
                                                                              geometry.SMOOTHING_ANGLE), atol=1e-9)


def test_a_baked_scene_is_loaded_from_the_cache_until_a_file_it_read_changes(tmp_path):
    """A later run loads the baked scene (the same arrays, textures and materials); a change to any file the
    bake read (the glTF's texture, its buffer; an OBJ's MTL and its texture) is a miss."""
    from fxval.scene.baked import keep_baked, load_baked

    _red_on_top(tmp_path)
    cache = RenderCache(tmp_path / "cache")
    gltf_scene = load_scene(_quad_scene(tmp_path, _gltf(tmp_path), own_material=True))
    baked = build_geometry(gltf_scene, cache=cache)
    assert load_baked(cache, gltf_scene) is None  # stored only once a run's input is checked
    keep_baked(cache, [baked])
    loaded = load_baked(cache, gltf_scene)
    assert loaded is not None and loaded.digest == baked.digest and loaded.materials == baked.materials
    for a, b in zip(loaded.meshes, baked.meshes, strict=True):
        assert (a.name, a.material) == (b.name, b.material)
        assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("positions", "normals", "uvs", "indices"))
    assert np.array_equal(loaded.textures["quad/quad"].texels, baked.textures["quad/quad"].texels)
    for changed in ("redtop.png", "quad.bin"):
        original = (tmp_path / changed).read_bytes()
        (tmp_path / changed).write_bytes(original + b"\0")  # the same image and buffer to a reader, other bytes
        assert load_baked(cache, gltf_scene) is None, changed
        (tmp_path / changed).write_bytes(original)
        assert load_baked(cache, gltf_scene) is not None, changed

    img = np.zeros((4, 4, 3), np.uint8)
    _png(tmp_path / "leaf.png", img)
    (tmp_path / "one.mtl").write_text("newmtl leaf\nKd 1 1 1\nmap_Kd leaf.png\n")
    (tmp_path / "one.obj").write_text("mtllib one.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                                      "usemtl leaf\nf 1/1 2/2 3/3\n")
    obj_scene = load_scene(_quad_scene(tmp_path, "one.obj", own_material=True))
    keep_baked(cache, [build_geometry(obj_scene, cache=cache)])
    for changed in ("one.mtl", "leaf.png"):
        original = (tmp_path / changed).read_bytes()
        assert load_baked(cache, obj_scene) is not None, changed
        (tmp_path / changed).write_bytes(original + (b"\n" if changed.endswith(".mtl") else b"\0"))
        assert load_baked(cache, obj_scene) is None, changed
        (tmp_path / changed).write_bytes(original)


def _alpha_scene(folder: Path) -> str:
    """Ivy-like alpha-tested quads in front of a textured wall, lit from the side: leaf shadows on the wall."""
    rng = np.random.default_rng(3)
    leaf = np.zeros((64, 64, 4), np.uint8)
    y, x = np.mgrid[0:64, 0:64]
    for cx, cy in rng.uniform(0, 64, (25, 2)):
        leaf[(x - cx) ** 2 + (y - cy) ** 2 < 36] = (50, 140, 40, 255)
    _png(folder / "leaf.png", leaf)
    scene = {"name": "alpha_wall", "camera": {"position": [0.0, 1.0, 4.0], "target": [0.0, 1.0, 0.0], "fov": 50.0},
             "lights": [{"name": "side", "position": [2.5, 2.5, 3.0], "target": [0.0, 1.0, 0.0],
                         "intensity": [60.0, 60.0, 60.0], "cutoff_angle": 40.0, "beam_width": 30.0}],
             "materials": {"wall": {"albedo_texture": "builtin:tiles", "texture_scale": 0.5},
                           "ivy": {"albedo_texture": "leaf.png", "alpha_cutoff": 0.5, "specular": [0.05] * 3}},
             "meshes": [{"name": "wall", "shape": "plane", "size": [6.0, 4.0], "material": "wall",
                         "transform": {"rotate": [90.0, 0.0, 0.0], "translate": [0.0, 1.0, -0.3]}},
                        {"name": "ivy", "shape": "plane", "size": [1.6, 1.6], "material": "ivy",
                         "transform": {"rotate": [90.0, 0.0, 0.0], "translate": [0.0, 1.0, 0.0]}}]}
    (folder / "scene.toml").write_text(tomli_w.dumps(scene))
    return str(folder / "scene.toml")


def test_the_calibration_bound_holds_on_an_alpha_tested_textured_scene(tmp_path, cache):
    path = _alpha_scene(tmp_path)
    (case,) = run(plan(["shading"], scene=path, resolution=(320, 180)), None, cache=cache, quiet=True).cases
    bounds = {b.name: b for b in case.bounds}
    assert bounds["max_relmse"].kind == "accuracy" and bounds["max_relmse"].value == 1e-4
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.2


def test_shadows_of_alpha_tested_geometry_agree_with_ray_traced_ones(tmp_path, cache):
    """The leaves' shadows on the wall: the shadow map discards by the same lookup as Mitsuba's shadow rays.
    Treated as opaque on the realtime side (the quad's whole square shadow), the same case is far off."""
    import fxval.realtime.deferred as deferred

    path = _alpha_scene(tmp_path)
    (case,) = run(plan(["shadows"], scene=path, variants=["hard"], resolution=(320, 180)), None, cache=cache,
                  quiet=True).cases
    assert case.metrics["relmse"] < 2e-3 and case.metrics["ssim"] > 0.98, case.metrics
    geometry = build_geometry(load_scene(path))
    from fxval.gl import session

    r = deferred.renderer_for(session(), geometry, (320, 180))
    assert r.draws[1][4].program is r.shadow_alpha_prog and r.draws[0][4].program is r.shadow_prog


def _grazing_scene(folder: Path) -> str:
    scene = {"name": "grazing_floor", "camera": {"position": [0.0, 0.35, 6.0], "target": [0.0, 0.0, -4.0],
                                                 "fov": 60.0, "far": 60.0},
             "lights": [{"name": "key", "position": [0.0, 3.0, 7.0], "target": [0.0, 0.0, -6.0],
                         "intensity": [400.0, 400.0, 400.0], "cutoff_angle": 40.0, "beam_width": 35.0}],
             "materials": {"tiles": {"albedo_texture": "builtin:tiles", "texture_scale": 2.0}},
             "meshes": [{"name": "floor", "shape": "plane", "size": [30.0, 30.0], "material": "tiles"}]}
    (folder / "scene.toml").write_text(tomli_w.dumps(scene))
    return str(folder / "scene.toml")


def test_a_tiled_floor_at_a_grazing_angle_stays_within_the_calibration_bound(tmp_path, cache):
    """Fails on the previous code (bilinear, no mipmaps: relMSE 1.2e-4 here, the 4x4 sub-samples alias
    where texels shrink below them); trilinear alone overblurs (9e-4); mipmapped anisotropic: 2.9e-5."""
    (case,) = run(plan(["shading"], scene=_grazing_scene(tmp_path), resolution=(320, 180)), None, cache=cache,
                  quiet=True).cases
    assert case.status == "pass", (case.failures, case.metrics)


def test_effects_that_do_not_apply_are_skipped_with_the_reason(tmp_path):
    from fxval.applies import skipped_effects
    from fxval.errors import InputError

    skipped = skipped_effects(load_scene("calibration"))
    assert "pinhole" in skipped["dof"] and "no mesh declares fur" in skipped["fur"]
    assert "fur" not in skipped_effects(load_scene("torus"))
    specs = plan(None, scene="calibration", resolution=(160, 90))
    assert {s.effect for s in specs}.isdisjoint({"dof", "fur"}) and "shading" in {s.effect for s in specs}
    with pytest.raises(InputError, match="effect 'fur' does not apply to scene 'calibration'"):
        plan(["fur"], scene="calibration")


def test_fxval_run_lists_the_skipped_effects(tmp_path, capsys):
    """Fails on the previous code: fur was planned on any scene and crashed (StopIteration) without a torus.
    (A bad --threshold stops the run after planning, before anything renders.)"""
    from fxval.cli import main

    assert main(["run", "--scene", "calibration", "--out", str(tmp_path / "out"), "--threshold", "x"]) == 2
    out = capsys.readouterr().out
    assert "skipped: fur (needs a fur-bearing surface" in out and "skipped: dof (needs an aperture" in out, out


def test_fxval_scene_describes_the_courtyard_and_writes_a_preview(tmp_path):
    import os

    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-m", "fxval.cli", "scene", str(COURTYARD), "--preview",
                          str(tmp_path / "p.png"), "--res", "320x180"], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    # The bake is kept, so the user's next `fxval run` (or `fxval scene`) of it loads instead of baking.
    from fxval.cache import RenderCache
    from fxval.scene import load_scene
    from fxval.scene.baked import load_baked

    assert load_baked(RenderCache(tmp_path / "cache"), load_scene(str(COURTYARD))) is not None
    text = out.stdout
    assert "109 primitives" in text and "10 used" in text and "courtyard/ivy: 256x256, repeat, with alpha" in text
    assert "sun_west: lights" in text and "effects that apply: bloom, dof, fur, phong, shading, shadows, ssao" in text
    import imageio.v3 as iio

    assert iio.imread(tmp_path / "p.png").shape[:2] == (180, 320)


def test_the_courtyard_is_a_sponza_like_gltf(tmp_path):
    import sys as _sys

    _sys.path.insert(0, str(ROOT / "scripts"))
    import make_courtyard

    path = make_courtyard.build(tmp_path / "court")
    made = sorted(f.name for f in (tmp_path / "court").iterdir())
    assert made == sorted(f.name for f in COURTYARD.parent.iterdir())
    for name in made:  # the committed output is current
        assert (tmp_path / "court" / name).read_bytes() == (COURTYARD.parent / name).read_bytes(), name
    assert sum(f.stat().st_size for f in COURTYARD.parent.iterdir()) < 1e6
    assert path.exists()


def test_the_courtyards_materials_are_textured_metallic_roughness(capfd):
    """Its glTF materials have metallic-roughness textures with absent factors (a dielectric plaster whose
    texture's blue channel is about 0.002), normal maps with and without tangents, an emissive lantern and
    a BLEND window (rendered as transparency: no warning)."""
    from fxval.scene.files import read_file_mesh

    scene = load_scene(str(COURTYARD))
    prims, materials = read_file_mesh(scene, scene.meshes[0])
    plaster, floor = materials["plaster"], materials["floor_tiles"]
    assert (plaster.material.metallic, plaster.material.roughness) == (1.0, 1.0)  # absent: the texture says
    assert plaster.slot_images["metallic_roughness"][..., 2].mean() / 255 < 0.004
    assert set(floor.slot_images) == set(plaster.slot_images) == {"base_color", "metallic_roughness", "normal"}
    assert any(p.tangents is not None and p.material == "floor_tiles" for p in prims)
    assert all(p.tangents is None for p in prims if p.material == "plaster")  # generated by the bake
    assert materials["lantern"].material.emits and materials["window"].material.alpha_mode == "BLEND"
    err = capfd.readouterr().err.strip().splitlines()
    assert err == [], err


def test_the_courtyard_bakes_with_its_textures():
    geometry = build_geometry(load_scene(str(COURTYARD)))
    assert len(geometry.meshes) >= 100 and len(geometry.materials) >= 5
    assert any(t.alpha is not None for t in geometry.textures.values())


def _courtyard_cases(resolution: tuple[int, int]) -> list:
    """Per effect that applies to the courtyard, end to end (the effect on the realtime frame): its first
    variant that an accuracy bound judges on any scene, and its first that no bound judges here."""
    from fxval.applies import applicable_effects
    from fxval.case import make_case
    from fxval.config import stock_bounds
    from fxval.effects import effect

    cases = []
    for name in applicable_effects(str(COURTYARD), None):
        eff = effect(name)
        every = [make_case(name, v, str(COURTYARD), mode=eff.modes[-1], resolution=resolution) for v in eff.variants]
        judged = [c for c in every if stock_bounds(c, "courtyard")]
        cases += judged[:1] + [c for c in every if c not in judged][:1]
    return cases


def _bound(case, name: str):
    (bound,) = [b for b in case.bounds if b.name == name]
    return bound


def test_every_applicable_effect_is_judged_on_the_courtyard(tmp_path, cache):
    """The suite's run of the courtyard, a user's glTF scene, at 160x90, draft quality.

    What a user's scene is judged against: fxval's accuracy bounds, which hold on every scene (shading and
    phong: relMSE <= 1e-4 and SSIM >= 0.995 on the interior mask; dof: the thin-lens reference's CoC error
    <= 0.5 px; bloom/mipchain: its energy within 1%), and, once approved on it, regression bounds from the
    approved file (fxval approve --metrics --scene ...). A variant with neither is unjudged: listed as such,
    never a pass, and the run does not pass. DoF's bound judges fxval's reference, not the variant: a DoF
    case it alone judges is unjudged too.
    """
    from fxval.applies import applicable_effects
    from fxval.approved import ApprovedFile

    cases = _courtyard_cases((160, 90))
    assert {c.effect for c in cases} == set(applicable_effects(str(COURTYARD), None))
    assert {"bloom", "dof", "fur", "phong", "shading", "shadows", "ssao"} <= {c.effect for c in cases}
    result = run(cases, tmp_path / "out", cache=cache, quiet=True)
    judged = {c.effect: c for c in result.cases if c.bounds}
    for c in result.cases:
        kinds = {b.kind for b in c.bounds}
        assert kinds <= {"accuracy"}, (c.case_id, kinds)  # no regression bound on a scene nothing approved
        of_variant = [b for b in c.bounds if b.subject == "variant"]
        assert c.status == ("pass" if of_variant else "unjudged"), (c.case_id, c.status, c.error, c.failures)
        assert (c.effect == "dof") == any(b.subject == "reference" for b in c.bounds), c.case_id
    for effect_name, name, value in (("shading", "max_relmse", 1e-4), ("phong", "max_relmse", 1e-4),
                                     ("dof", "max_figures.reference_coc_error_px", 0.5),
                                     ("bloom", "min_figures.energy_ratio", 0.99)):
        assert _bound(judged[effect_name], name).value == value, effect_name
    assert judged["shading"].mask_fraction > 0.2  # the interior mask is most of the view
    unjudged = {c.effect for c in result.unjudged}
    assert {"bloom", "dof", "fur", "shadows", "ssao"} <= unjudged and not result.passed
    written = json.loads((tmp_path / "out" / "results.json").read_text())["cases"]
    assert [c["status"] for c in written] == [c.status for c in result.cases]

    approved = ApprovedFile(tmp_path / "baselines")  # approved on the courtyard: judged from now on
    geometry = build_geometry(load_scene(str(COURTYARD)), cache=cache)
    for spec, c in zip(cases, result.cases):
        if c.status == "unjudged":
            approved.record(spec, geometry, c)
    approved.save()
    again = run(cases, None, cache=cache, quiet=True, approved=ApprovedFile(tmp_path / "baselines"))
    assert again.passed, [(c.case_id, c.status, c.failures) for c in again.cases if c.status != "pass"]
    # Every case that had no bound is judged by its approval alone (doing nothing's cases keep their accuracy
    # bound on their own frame, and were judged by it from the start).
    was_unjudged = {c.case_id for c in result.unjudged}
    assert was_unjudged and all(b.source == "approved file" for c in again.cases if c.case_id in was_unjudged
                                for b in c.bounds if b.subject == "variant")
