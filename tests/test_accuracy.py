"""Accuracy bounds are claims about fxval: they hold on scenes it was never tuned on.

The scenes come from :mod:`fxval.scenegen`: random convex and concave objects (spheres, boxes,
cylinders, tori, arches, lumpy scanned-looking OBJ meshes), random materials and spotlights, at 0.01 m,
1 m and 100 m scale and resolutions from 160x90 to 1280x720, plus a scanned-looking mesh on a plane.
Each claim is also shown to bite: a deliberately broken variant fails it on the same scenes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from fxval.cache import RenderCache
from fxval.run import CaseSpec, plan, run
from fxval.scenegen import SHAPES, metallic_roughness_scene, random_scene, scaled_scene, scan_scene

# (seed, scale in metres, resolution): every seed at one scale/resolution pairing, the extremes crossed.
GENERATED = [(seed, scale, res) for seed, (scale, res) in enumerate(
    [(0.01, (160, 90)), (1.0, (320, 180)), (100.0, (640, 360)), (0.01, (640, 360)), (100.0, (160, 90)),
     (1.0, (1280, 720)), (0.01, (320, 180)), (100.0, (320, 180))])]


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> RenderCache:
    return RenderCache(tmp_path_factory.mktemp("accuracy-cache"))


def _write(scene: dict, folder: Path) -> str:
    path = folder / "scene.toml"
    path.write_text(tomli_w.dumps(scene))
    return str(path)


def _shading(scene_path: str, res, cache, variant: str = "blinn_phong"):
    (case,) = run(plan(["shading"], scene=scene_path, variants=[variant], resolution=res), None, cache=cache,
                  quiet=True).cases
    return case


@pytest.mark.parametrize("seed, scale, res", GENERATED, ids=[f"seed{s}-{m:g}m-{r[0]}x{r[1]}" for s, m, r in GENERATED])
def test_direct_shading_equals_mitsuba_on_generated_scenes(tmp_path, cache, seed, scale, res):
    case = _shading(_write(random_scene(seed, scale=scale, folder=tmp_path), tmp_path), res, cache)
    bounds = {b.name: b for b in case.bounds}
    assert bounds["max_relmse"].kind == "accuracy" and bounds["max_relmse"].value == 1e-4
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.1  # the claim is about most of the picture, not a few pixels


@pytest.mark.parametrize("scale", [0.01, 1.0, 100.0])
def test_direct_shading_equals_mitsuba_on_a_scanned_mesh(tmp_path, cache, scale):
    case = _shading(_write(scan_scene(tmp_path, scale=scale), tmp_path), (320, 180), cache)
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.3


def test_the_claim_bites_on_generated_scenes(tmp_path, cache, broken_variant):
    name = broken_variant.linear_distance_falloff()
    from fxval.testing import failed_metrics, judged_as

    for seed, scale, res in GENERATED[:3]:
        folder = tmp_path / str(seed)
        folder.mkdir()
        case = judged_as(_shading(_write(random_scene(seed, scale=scale, folder=folder), folder), res, cache, name),
                         "blinn_phong", "shading")
        assert "relmse" in failed_metrics(case), case.metrics


# glTF's metallic-roughness model: random factors, textured metallic, roughness and normal maps (seeds the
# Blinn-Phong cases do not use), at both ends of the scale range and between.
METALLIC_ROUGHNESS = [(20, 0.01, (320, 180)), (21, 1.0, (320, 180)), (22, 100.0, (320, 180)), (23, 1.0, (160, 90))]


@pytest.mark.parametrize("seed, scale, res", METALLIC_ROUGHNESS,
                         ids=[f"seed{s}-{m:g}m-{r[0]}x{r[1]}" for s, m, r in METALLIC_ROUGHNESS])
def test_metallic_roughness_shading_equals_mitsuba_on_generated_scenes(tmp_path, cache, seed, scale, res):
    scene = metallic_roughness_scene(seed, scale=scale, folder=tmp_path)
    case = _shading(_write(scene, tmp_path), res, cache)
    bounds = {b.name: b for b in case.bounds}
    assert bounds["max_relmse"].kind == "accuracy" and bounds["max_relmse"].value == 1e-4
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.1


def test_the_claim_bites_on_metallic_roughness(tmp_path, monkeypatch):
    """The glTF BRDF with its commonest slip, the perceptual roughness taken as GGX's alpha (not squared),
    fails the same bound on a generated scene (a fresh cache: the broken frame is not the cached one)."""
    import fxval.realtime.deferred as deferred
    import fxval.realtime.shading as shading
    source = deferred.METALLIC_ROUGHNESS.read_text()
    assert "float a = r * r;" in source
    broken = tmp_path / "metallic_roughness_alpha_is_r.glsl"
    broken.write_text(source.replace("float a = r * r;", "float a = r;"))
    lighting = dataclasses.replace(deferred.LIGHTING, fragment=(deferred.LIGHTING.fragment[0], broken))
    monkeypatch.setattr(shading, "UNSHADOWED_LIGHTING", lighting.bind("shadow_visibility", deferred.UNSHADOWED))
    folder = tmp_path / "scene"
    folder.mkdir()
    case = _shading(_write(metallic_roughness_scene(21, scale=1.0, folder=folder), folder), (160, 90),
                    RenderCache(tmp_path / "cache"))
    from fxval.testing import failed_metrics

    assert case.status == "fail" and "relmse" in failed_metrics(case), case.metrics


def _grooves_normal_map(size: int, width: float) -> np.ndarray:
    """A tangent-space normal map (uint8 RGB) of flat tiles between narrow grooves at its edges (a mortar
    joint, ``width`` of the tile on each side), whose walls tilt the normal by about 27 degrees."""
    y, x = np.mgrid[0:size, 0:size] / size
    height = np.clip(np.minimum(np.minimum(x, 1 - x), np.minimum(y, 1 - y)) / width, 0.0, 1.0)
    slope = 0.5 * width * size  # per texel, times the height's 1 / (width * size) on a groove's wall
    d_col = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) / 2
    d_up = -(np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) / 2
    v = np.stack([-slope * d_col, -slope * d_up, np.ones_like(height)], axis=-1)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return np.round((v + 1.0) / 2.0 * 255.0).astype(np.uint8)


def _grooved_wall_scene(folder: Path) -> dict:
    """A glossy wall whose grooved normal map is minified about 3 texels to a sub-sample at 160x90 (its
    grooves narrower than a pixel), under a spotlight whose highlight it shows, before a plain floor and box."""
    from PIL import Image

    Image.fromarray(_grooves_normal_map(512, 0.004)).save(folder / "grooves.png")
    return {
        "name": "grooved_wall",
        "camera": {"position": [0.0, 1.5, 5.0], "target": [0.0, 1.3, 0.0], "fov": 45.0},
        "ambient": {"radiance": [0.02, 0.02, 0.02]},
        "lights": [{"name": "key", "position": [0.6, 2.6, 3.0], "target": [0.0, 1.2, 0.0],
                    "intensity": [30.0, 30.0, 30.0], "cutoff_angle": 50.0, "beam_width": 40.0}],
        "materials": {
            "wall": {"model": "metallic_roughness", "base_color": [0.7, 0.65, 0.6], "metallic": 0.0,
                     "roughness": 0.3, "texture_scale": 0.7, "normal_texture": {"image": "grooves.png"}},
            "plain": {"model": "metallic_roughness", "base_color": [0.5, 0.5, 0.55], "metallic": 0.0,
                      "roughness": 0.5},
        },
        "meshes": [{"name": "wall", "shape": "plane", "size": [10.0, 6.0], "material": "wall",
                    "transform": {"translate": [0.0, 3.0, 0.0], "rotate": [90.0, 0.0, 0.0]}},
                   {"name": "floor", "shape": "plane", "size": [10.0, 8.0], "material": "plain",
                    "transform": {"translate": [0.0, 0.0, 4.0]}},
                   {"name": "box", "shape": "box", "size": [0.6, 0.6, 0.6], "material": "plain",
                    "transform": {"translate": [-1.0, 0.3, 1.5], "rotate": [0.0, 30.0, 0.0]}}],
    }


def test_a_minified_normal_map_s_grooves_are_left_out_of_the_interior_mask(tmp_path, cache):
    """GL shades a strongly minified normal map with its mip-filtered (averaged) normal, the reference each
    ray with its own texel's: the footprints differ where shading is not linear in the normal. The claim
    holds on the interior mask, which leaves those footprints out, and fails on the mask that does not
    (the same G-buffer without its normal-map coherence), while the mask keeps the flat tiles between."""
    from fxval.compare import compute_metrics
    from fxval.imageio import read_image
    from fxval.realtime.deferred import interior_mask

    scene = _grooved_wall_scene(tmp_path)
    out = tmp_path / "out"
    (case,) = run(plan(["shading"], scene=_write(scene, tmp_path), variants=["blinn_phong"], resolution=(160, 90)),
                  out, cache=cache, quiet=True, exr=True).cases
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.5
    g = _gbuffer(scene, (160, 90), base_dir=tmp_path)
    coherence = g["normal_coherence"]
    assert coherence.min() < 0.95 and np.any((coherence > 0.999) & (g["ids"] > 0))  # grooves and flat tiles
    blind = interior_mask({k: v for k, v in g.items() if k != "normal_coherence"}, 4)
    assert np.array_equal(interior_mask(g, 4), interior_mask(g, 4) & blind) and blind.mean() > case.mask_fraction
    realtime = read_image(out / case.images["realtime"])[..., :3]
    reference = read_image(out / case.images["reference"])[..., :3]
    metrics, _ = compute_metrics(reference, realtime, mask=blind)
    bounds = {b.name: b.value for b in case.bounds}
    assert metrics.relmse > bounds["max_relmse"] or metrics.ssim < bounds["min_ssim"], metrics


def _gbuffer_mask(scene: dict, res):
    from fxval.realtime.deferred import interior_mask

    g = _gbuffer(scene, res)
    return interior_mask(g, 4)


def _gbuffer(scene: dict, res, base_dir: Path | None = None) -> dict:
    from fxval.gl import session
    from fxval.realtime.deferred import renderer_for
    from fxval.scene.geometry import build_geometry
    from fxval.scene.load import scene_from_dict

    r = renderer_for(session(), build_geometry(scene_from_dict(scene, source="test", base_dir=base_dir)), res)
    assert r.supersample == 4
    r.render_gbuffer(frames=(0, 1))
    return r.gbuffer()


def _tiled_floor(tiles: int) -> dict:
    scene = random_scene(3, shapes=("sphere", "box"))
    size = 8.0 / tiles
    floor = [{"name": f"tile_{i}_{j}", "shape": "plane", "size": [size, size], "material": "floor",
              "transform": {"translate": [-4.0 + (i + 0.5) * size, 0.0, -4.0 + (j + 0.5) * size]}}
             for i in range(tiles) for j in range(tiles)]
    scene["meshes"] = floor + scene["meshes"][1:]
    scene["materials"]["floor"] = {"albedo": [0.5, 0.5, 0.5]}  # planar uvs differ per tile origin: no texture
    return scene


def test_interior_mask_does_not_depend_on_how_the_scene_is_cut_into_meshes():
    one, hundred = _gbuffer_mask(_tiled_floor(1), (320, 180)), _gbuffer_mask(_tiled_floor(10), (320, 180))
    assert one.mean() > 0.3
    assert np.array_equal(one, hundred)


def test_interior_mask_leaves_out_creases_and_silhouettes_inside_one_mesh():
    scene = random_scene(0, shapes=("box",))
    box = next(m for m in scene["meshes"] if m["shape"] == "box")
    scene["meshes"] = [box]  # one mesh: only geometry can tell its edges
    scene["materials"][box["material"]] = {"albedo": [0.6, 0.6, 0.6]}
    mask = _gbuffer_mask(scene, (320, 180))
    g = _gbuffer(scene, (320, 180))
    covered = (g["ids"] > 0).reshape(180, 4, 320, 4).all(axis=(1, 3))
    normals = g["normal"].reshape(180, 4, 320, 4, 3)
    # A pixel whose sub-samples see two faces of the box (a crease) is never in the mask.
    spread = np.linalg.norm(normals.max(axis=(1, 3)) - normals.min(axis=(1, 3)), axis=-1)
    crease = covered & (spread > 0.5)
    assert crease.sum() > 20  # the box is in view and shows its edges
    assert not np.any(mask & crease)
    assert mask[covered].mean() > 0.5


def _whole_image_breaks_and_edges(g: dict) -> tuple[np.ndarray, np.ndarray]:
    """The masks' definition as first written (whole-image numpy over (H, W, 3) arrays), which
    fxval.realtime.deferred computes in bands of planes: kept here as the specification it must equal."""
    from fxval.realtime.deferred import MAX_ALBEDO_STEP, MAX_STEP_OUT, MAX_TURN_DEG

    normal, position, albedo, covered = g["normal"], g["position"], g["albedo"], g["ids"] > 0
    broken, edges = ~covered, np.zeros(covered.shape, dtype=bool)
    for axis in (0, 1):
        a, b = [slice(None)] * 2, [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        na, nb = normal[a], normal[b]
        step = position[b] - position[a]
        length = np.linalg.norm(step, axis=-1) + 1e-30
        out_a = np.abs(np.sum(na * step, axis=-1)) / length
        out_b = np.abs(np.sum(nb * step, axis=-1)) / length
        cos = np.sum(na * nb, axis=-1) / (np.linalg.norm(na, axis=-1) * np.linalg.norm(nb, axis=-1) + 1e-30)
        pair = ((cos < np.cos(np.radians(MAX_TURN_DEG))) | (out_a > MAX_STEP_OUT) | (out_b > MAX_STEP_OUT)
                | ~covered[a] | ~covered[b])
        broken[a] |= pair
        broken[b] |= pair
        aa, ab = albedo[a], albedo[b]
        brighter = np.maximum(aa.max(axis=-1), ab.max(axis=-1))
        pair = np.abs(aa - ab).max(axis=-1) > MAX_ALBEDO_STEP * np.maximum(brighter, 1e-3)
        edges[a] |= pair
        edges[b] |= pair
    return broken, edges


@pytest.mark.parametrize("seed, scale, res", [(0, 0.01, (160, 90)), (1, 1.0, (331, 187)), (2, 100.0, (320, 180))])
def test_banded_masks_equal_their_whole_image_definition(seed, scale, res):
    """The interior mask's breaks and texture edges, computed fast, are bit for bit the definition's, on
    generated scenes (textured, at three scales, a height that is not a multiple of the band)."""
    from fxval.realtime.deferred import BAND_ROWS, surface_breaks, texture_edges

    assert (187 * 4) % BAND_ROWS != 0
    g = _gbuffer(random_scene(seed, scale=scale, shapes=tuple(s for s in SHAPES if s != "scan")), res)
    broken, edges = _whole_image_breaks_and_edges(g)
    assert 0.01 < broken.mean() < 0.9 and edges.any()  # the scene shows both, so equality says something
    assert np.array_equal(surface_breaks(g["normal"], g["position"], g["ids"] > 0), broken)
    assert np.array_equal(texture_edges(g["albedo"]), edges)


@pytest.mark.parametrize("variant", ["hard", "pcf"])
def test_shadow_bias_holds_at_every_scale(tmp_path, cache, variant):
    """The shadow lookup's offsets are in shadow-map texels: the same picture at 0.01x, 1x and 100x."""
    from fxval.scene.embedded import EMBEDDED

    figures = {}
    for factor in (0.01, 1.0, 100.0):
        folder = tmp_path / f"x{factor:g}"
        folder.mkdir()
        path = _write(scaled_scene(EMBEDDED["atrium"](), factor), folder)
        (case,) = run([CaseSpec("shadows", variant, path, "end_to_end", (320, 180))], None, cache=cache,
                      quiet=True).cases
        figures[factor] = case.figures
        # The bounds measured on the atrium at 640x360 hold at every scale.
        assert case.metrics["relmse"] <= 1e-3 and case.figures["shadow_mismatch"] <= 0.01, (factor, case.figures)
    for factor in (0.01, 100.0):
        assert abs(figures[factor]["visibility_mae"] - figures[1.0]["visibility_mae"]) < 0.002, figures


def test_a_bias_in_metres_fails_at_another_scale(tmp_path, cache, broken_variant):
    """The same check rejects the previous bias in metres (1 cm): light leaks at 0.01x."""
    from fxval.scene.embedded import EMBEDDED

    name = broken_variant.edited("shadows", "hard", "bias_in_metres", {
        # hard's offsets (1 each) in centimetres instead of shadow-map texels
        "vec3 uvz = shadow_map_coord(s, L, normal_offset, depth_bias);":
            "vec3 p = s.position + (s.normal * normal_offset + normalize(L.position - s.position) * depth_bias) * 0.01;"
            " vec4 c = light_view_proj * vec4(p, 1.0); vec3 uvz = c.xyz / c.w * 0.5 + 0.5;"})
    folder = tmp_path / "small"
    folder.mkdir()
    path = _write(scaled_scene(EMBEDDED["atrium"](), 0.01), folder)
    (case,) = run([CaseSpec("shadows", name, path, "end_to_end", (320, 180))], None, cache=cache, quiet=True).cases
    assert case.figures["shadow_mismatch"] > 0.01 or case.metrics["relmse"] > 1e-3, case.figures


# (seed, scale, resolution) for the claims about the thin-lens reference and the energy of bloom.
LENS_SCENES = [(0, 0.01, (160, 90)), (1, 1.0, (320, 180)), (2, 100.0, (320, 180)), (5, 100.0, (160, 90))]


def _checks(case, metric: str) -> list:
    return [c for c in case.checks if c.metric == metric and c.kind == "accuracy"]


@pytest.mark.parametrize("seed, scale, res", LENS_SCENES, ids=[f"seed{s}-{m:g}m" for s, m, _ in LENS_SCENES])
def test_the_thin_lens_reference_matches_the_coc_formula_on_generated_scenes(tmp_path, cache, seed, scale, res):
    path = _write(random_scene(seed, scale=scale, folder=tmp_path), tmp_path)
    (case,) = run(plan(["dof"], scene=path, variants=["physical"], mode="isolated", resolution=res), None,
                  cache=cache, quiet=True).cases
    [check] = _checks(case, "figures.reference_coc_error_px")
    assert check.outcome == "pass" and check.value <= 0.5, check.line()
    # The bound holds of fxval's reference; the variant, which nothing approved on this scene, is unjudged.
    assert check.subject == "reference" and case.status == "unjudged", case.failures


def test_the_coc_measurement_bites(tmp_path, cache):
    """The same disc measurement, of the realtime side, finds the seed's gather off by pixels: it can fail."""
    seed, scale, res = LENS_SCENES[1]
    path = _write(random_scene(seed, scale=scale, folder=tmp_path), tmp_path)
    (case,) = run(plan(["dof"], scene=path, variants=["seed"], mode="isolated", resolution=res), None,
                  cache=cache, quiet=True).cases
    assert case.figures["coc_error_px"] > 0.5
    assert "max_figures.reference_coc_error_px" in {b.name for b in case.bounds}  # every variant's claim
    # ... a claim about the reference, which never passes the seed's pixels-off gather: unjudged, not a pass.
    assert case.status == "unjudged" and not case.passed


@pytest.mark.parametrize("seed, scale, res", LENS_SCENES, ids=[f"seed{s}-{m:g}m" for s, m, _ in LENS_SCENES])
def test_mipchain_bloom_conserves_energy_on_generated_scenes(tmp_path, cache, seed, scale, res):
    path = _write(random_scene(seed, scale=scale, folder=tmp_path), tmp_path)
    (case,) = run(plan(["bloom"], scene=path, variants=["mipchain"], mode="isolated", resolution=res), None,
                  cache=cache, quiet=True).cases
    checks = _checks(case, "figures.energy_ratio")
    assert len(checks) == 2 and all(c.outcome == "pass" for c in checks), [c.line() for c in checks]
    assert not [key for key in case.images if key.startswith("plot_")]  # no report folder: no plot drawn


def test_the_energy_claim_bites(tmp_path, cache, broken_variant):
    """mipchain whose upsampling drops the bloom of the image's left quarter fails the claim (a break that
    the host's fit, which normalises the pyramid on an impulse at the centre, cannot make up for)."""
    seed, scale, res = LENS_SCENES[1]
    name = broken_variant.edited("bloom", "mipchain", "mipchain_loses_light",
                                 {"return s / 16.0;": "return uv.x < 0.25 ? vec3(0.0) : s / 16.0;"})
    path = _write(random_scene(seed, scale=scale, folder=tmp_path), tmp_path)
    (case,) = run(plan(["bloom"], scene=path, variants=[name], mode="isolated", resolution=res), None,
                  cache=cache, quiet=True).cases
    from fxval.testing import failed_metrics, judged_as

    assert case.figures["energy_ratio"] < 0.99
    assert "figures.energy_ratio" in failed_metrics(judged_as(case, "mipchain"))
