"""Shell fur against explicit strands, on any mesh: the fur flag of a scene, the strand field both sides share
(roots area-uniform over the triangles), every variant's bounds on the torus and on the seed paper's failure
cases (a cube, a tetrahedron), fins at the silhouette of any mesh, and variants that fail."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.effects import effect
from fxval.errors import InputError
from fxval.testing import assert_passes, failed_metrics

RES = (320, 180)
FUR = Path(__file__).parent.parent / "realtime" / "fur"
VARIANTS = ("seed", "seed_fins", "shells", "shells_fins", "shells_lit")


def _geometry(scene: str):
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    return build_geometry(load_scene(scene))


def _scene_with_fur(fur) -> dict:
    from fxval.scene.embedded import fur_cube

    scene = fur_cube()
    scene["meshes"][0]["fur"] = fur
    return scene


# ---- the fur flag -------------------------------------------------------------------------------------------

def test_fur_flag_is_a_preset_or_a_table():
    from fxval.scene.load import scene_from_dict

    short = scene_from_dict(_scene_with_fur("short_combed"), source="test").meshes[0].fur
    table = scene_from_dict(_scene_with_fur({"preset": "short_combed", "seed": 7}), source="test").meshes[0].fur
    assert (short.preset, short.seed) == ("short_combed", 0)
    assert (table.preset, table.seed) == ("short_combed", 7)


@pytest.mark.parametrize("fur, message", [
    ({"preset": "long_uncombed", "sede": 1}, "meshes[0].fur.sede': unknown key"),
    ("long_uncombd", "meshes[0].fur.preset'"),
    ({"preset": "long_uncombed", "seed": -1}, "meshes[0].fur.seed'"),
    ({"seed": 3}, "meshes[0].fur.preset'"),
    (True, "meshes[0].fur'"),
])
def test_a_bad_fur_flag_names_its_key(fur, message):
    from fxval.scene.load import scene_from_dict

    with pytest.raises(InputError, match=message.replace("[", r"\[").replace(".", r"\.")):
        scene_from_dict(_scene_with_fur(fur), source="test")


def test_a_misspelt_fur_key_in_a_scene_file_is_one_line_and_exit_2(tmp_path):
    path = tmp_path / "cube.toml"
    path.write_text('name = "cube"\n[camera]\nposition = [0.0, 1.5, 2.7]\ntarget = [0.0, 0.0, 0.0]\n'
                    '[[lights]]\nname = "key"\nposition = [2.0, 3.0, 2.0]\ntarget = [0.0, 0.0, 0.0]\n'
                    'intensity = [30.0, 30.0, 30.0]\n[materials.pelt]\nalbedo = [0.5, 0.4, 0.3]\n'
                    '[[meshes]]\nname = "cube"\nshape = "box"\nmaterial = "pelt"\n'
                    'fur = { preset = "long_uncombed", seeed = 2 }\n')
    run = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", "fur", "--scene", str(path),
                          "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "meshes[0].fur.seeed" in lines[0] and str(path) in lines[0], run.stderr
    assert not (tmp_path / "out").exists()


def test_fur_applies_where_one_mesh_declares_it():
    from fxval.realtime.fur import fur_need
    from fxval.scene import load_scene
    from fxval.scene.load import scene_from_dict

    for name in ("torus", "fur_cube", "fur_tetra"):
        assert fur_need(load_scene(name)) is None, name
    two = _scene_with_fur("long_uncombed")
    two["meshes"].append({**two["meshes"][0], "name": "second"})
    assert "2 meshes" in fur_need(scene_from_dict(two, source="test"))
    dark = _scene_with_fur("long_uncombed")
    dark["lights"] = []
    assert "no lights" in fur_need(scene_from_dict(dark, source="test"))
    assert "no mesh declares fur" in fur_need(load_scene("calibration"))


# ---- the strand field ---------------------------------------------------------------------------------------

def _strands(scene: str, seed: int | None = None):
    from fxval.fur_strands import PRESETS, fur_mesh, fur_skin, grow, skin_texels

    geometry = _geometry(scene)
    skin = fur_skin(geometry)
    spec = fur_mesh(geometry.scene)
    seed = spec.fur.seed if seed is None else seed
    return skin, grow(PRESETS[spec.fur.preset], skin, skin_texels(geometry, skin.material), seed=seed)


@pytest.mark.parametrize("scene", ["torus", "fur_cube", "fur_tetra"])
def test_strands_grow_from_the_skins_triangles(scene):
    from fxval.fur_strands import PRESETS, skin_area

    skin, strands = _strands(scene)
    preset = PRESETS["long_uncombed"]
    assert len(strands.length) == round(preset.coverage * skin_area(skin) / preset.spacing**2)
    # Each root lies on its triangle: in its plane, with barycentric weights in [0, 1].
    p = skin.positions[skin.indices[strands.triangle]].astype(np.float64)
    e1, e2, d = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], strands.root - p[:, 0]
    n = np.cross(e1, e2)
    assert np.max(np.abs(np.einsum("ij,ij->i", d, n)) / np.linalg.norm(n, axis=1)) < 1e-5
    gram = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2), np.einsum("ij,ij->i", e2, e2)], 1)
    rhs = np.stack([np.einsum("ij,ij->i", d, e1), np.einsum("ij,ij->i", d, e2)], 1)
    det = gram[:, 0] * gram[:, 2] - gram[:, 1] ** 2
    b1 = (gram[:, 2] * rhs[:, 0] - gram[:, 1] * rhs[:, 1]) / det
    b2 = (gram[:, 0] * rhs[:, 1] - gram[:, 1] * rhs[:, 0]) / det
    assert b1.min() >= -1e-6 and b2.min() >= -1e-6 and (b1 + b2).max() <= 1 + 1e-6
    # Each rises along its unit normal, with a unit tangent orthogonal to it; arc lengths are bounded by the
    # bend's speed (at most 2 (comb + gravity) per unit of height).
    assert np.allclose(np.linalg.norm(strands.normal, axis=1), 1) and np.allclose(np.linalg.norm(strands.tangent, axis=1), 1)
    assert np.max(np.abs(np.einsum("ij,ij->i", strands.normal, strands.tangent))) < 1e-6
    length = np.linalg.norm(np.diff(strands.points, axis=1), axis=2).sum(axis=1)
    assert length.min() >= preset.length * 0.6 * max(0.0, 1 - 2 * (preset.comb + preset.gravity)) - 1e-9
    assert length.max() <= preset.length * (1 + 2 * (preset.comb + preset.gravity))


def test_roots_are_area_uniform():
    """Counts per triangle follow the triangles' areas (the torus's inner triangles are about half as large
    as its outer ones), and roots are uniform within a triangle; sampling triangles uniformly (ignoring their
    areas) fails the same test."""
    from scipy.stats import chisquare

    from fxval.fur_strands import _roots

    skin, strands = _strands("torus")
    p = skin.positions[skin.indices].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    bins = np.digitize(area, np.quantile(area, np.linspace(0, 1, 11)[1:-1]))

    def p_value(triangles):
        observed = np.bincount(bins[triangles], minlength=10)
        expected = np.bincount(bins, weights=area, minlength=10) / area.sum() * len(triangles)
        return chisquare(observed, expected).pvalue

    assert p_value(strands.triangle) > 1e-3
    assert p_value(np.random.default_rng(0).integers(0, len(area), len(strands.triangle))) < 1e-6
    _, w = _roots(skin, 40000, np.random.default_rng(1))  # within a triangle: the corner quarter holds 1/4
    assert abs(np.mean(w[:, 0] > 0.5) - 0.25) < 0.01


def test_the_seed_of_the_fur_chooses_the_roots():
    _, a = _strands("fur_cube", seed=0)
    _, b = _strands("fur_cube", seed=0)
    _, c = _strands("fur_cube", seed=1)
    assert np.array_equal(a.root, b.root) and np.array_equal(a.colour, b.colour)
    assert len(a.root) == len(c.root) and not np.allclose(a.root, c.root)


def _strand_at(strands, points: np.ndarray, half_side: float) -> np.ndarray:
    """The lowest-index strand whose square (at height 0) holds each point, -1 where none: fur_common.glsl's
    in_strand, brute force over every strand within reach."""
    from scipy.spatial import cKDTree

    found = np.full(len(points), -1)
    near = cKDTree(strands.root).query_ball_point(points, np.sqrt(3) * half_side)
    for i, candidates in enumerate(near):
        for k in sorted(candidates):
            d = points[i] - strands.root[k]
            n, t = strands.normal[k], strands.tangent[k]
            if (abs(d @ n) <= half_side and abs(d @ t) <= half_side and abs(d @ np.cross(n, t)) <= half_side):
                found[i] = k
                break
    return found


_PROBE = ("uniform sampler2D points; uniform float half_side; out vec4 o;\n"
          "void main() { vec3 S = texelFetch(points, ivec2(gl_FragCoord.xy), 0).xyz; Strand s;\n"
          "  bool hit = in_strand(S, 0.0, half_side, s);\n"
          "  o = hit ? vec4(s.root, 1.0) : vec4(0.0);\n"
          "  if (gl_FragCoord.y > 1.0) o = vec4(float(strand_bucket(S, half_side)));\n}\n")


def _probe_lookup(shells, points: np.ndarray, half_side: float) -> np.ndarray:
    """fur_common.glsl's in_strand and strand_bucket at ``points`` (n, 3), run by the GPU on ``shells``'s own
    buffers and grid uniforms: (2, n, 4), row 0 the strand found (root, 1) or 0, row 1 the bucket."""
    from fxval.gl import build_program, context, fullscreen_vertex, read_glsl, set_uniforms

    ctx, n = context(), len(points)
    prog = build_program(vertex=fullscreen_vertex(), fragment_parts=[
        ("fur_common.glsl", read_glsl(FUR / "fur_common.glsl")), ("probe", _PROBE)],
        host_uniforms={"points", "half_side", "grid_origin", "grid_cell", "grid_mask", "grid_base",
                       "grid_half_side"}, label="strand probe")
    tex = ctx.texture((n, 2), 3, np.concatenate([points, points]).astype("f4").tobytes(), dtype="f4")
    target = ctx.texture((n, 2), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[target])
    for binding, buffer in enumerate(shells.buffers):
        buffer.bind_to_storage_buffer(binding)
    fbo.use()
    ctx.viewport = (0, 0, n, 2)
    tex.use(location=0)
    set_uniforms(prog, {"points": 0, "half_side": half_side})
    shells.set_grid_uniforms(prog)
    ctx.vertex_array(prog, []).render(vertices=3)
    out = np.frombuffer(target.read(), dtype="f4").reshape(2, n, 4)
    for thing in (fbo, target, tex, prog):
        thing.release()
    return out


def _points_near_roots(strands, half_side: float, seed: int) -> np.ndarray:
    """4096 points in the tangent planes of random strands' roots, up to 1.2 half-sides away along each side."""
    rng = np.random.default_rng(seed)
    n = 4096
    pick = rng.integers(0, len(strands.root), n)
    offset = (rng.uniform(-1.2, 1.2, (n, 1)) * strands.tangent[pick]
              + rng.uniform(-1.2, 1.2, (n, 1)) * np.cross(strands.normal[pick], strands.tangent[pick]))
    return (strands.root[pick] + half_side * offset).astype(np.float32)


def _lookup_misses(strands, points: np.ndarray, found: np.ndarray, half_side: float) -> tuple[float, float]:
    """Where the shells' lookup (``found``, row 0 of :func:`_probe_lookup`) and a brute-force search disagree:
    the fraction of ``points`` where one finds a square holding the point and the other none, and where both
    find one but not the same strand."""
    expected = _strand_at(strands, points.astype(np.float64), half_side)
    hit = found[:, 3] > 0
    both = hit & (expected >= 0)
    wrong = np.zeros(len(points), bool)
    wrong[both] = np.any(np.abs(found[both, :3] - strands.root[expected[both]]) > 1e-6, axis=1)
    return float(np.mean(hit != (expected >= 0))), float(np.mean(wrong))


@pytest.mark.parametrize("scene", ["torus", "fur_cube"])
@pytest.mark.parametrize("square", ["strand", "seed"])
def test_the_shells_find_the_references_strands(scene, square):
    """Both sides have one strand field: the shells' storage buffers hold the reference's very strands, and the
    shells' lookup (fur_common.glsl's in_strand, through the spatial hash) finds at points of the skin the
    strand that a brute-force search of those strands finds, bit for bit where the hash is concerned: for the
    preset's strands' squares (the narrow grid) and the seed's squares a spacing wide (the wide one)."""
    from fxval.fur_strands import PRESETS, strand_table
    from fxval.gl import session
    from fxval.realtime.fur import FurRenderer
    from fxval.realtime.fur.grid import cell_bucket
    from fxval.reference.fur import fur_geometry

    geometry = _geometry(scene)
    _, reference = fur_geometry(geometry, "mesh")
    preset = PRESETS["long_uncombed"]
    shells = FurRenderer(session(), geometry, (32, 18), preset, 0)
    assert np.array_equal(strand_table(shells.strands), strand_table(reference))
    g = 0 if square == "strand" else 1
    grid = shells.grids[g]
    half_side = 0.5 * (preset.thickness if square == "strand" else 1.0) * reference.spacing
    assert shells.grids[0].half_side < shells.grids[1].half_side and half_side == pytest.approx(grid.half_side)
    points = _points_near_roots(reference, half_side, 3)
    out = _probe_lookup(shells, points, half_side)
    cells = np.floor((points - grid.origin) / np.float32(grid.cell))
    assert np.array_equal(out[1, :, 0], (shells.grid_base[g] + cell_bucket(cells, grid.mask)).astype(np.float32))
    hit = out[0, :, 3] > 0
    assert 0.3 < hit.mean() < 0.95, hit.mean()  # the probe's points fall both in and out of squares
    expected = _strand_at(reference, points.astype(np.float64), half_side)
    # Where the two disagree, the point lies within float32 rounding of a square's side.
    for i in np.nonzero(hit != (expected >= 0))[0]:
        d = points[i].astype(np.float64) - reference.root
        n_, t_ = reference.normal, reference.tangent
        extent = np.max(np.abs(np.stack([np.einsum("ij,ij->i", d, n_), np.einsum("ij,ij->i", d, t_),
                                         np.einsum("ij,ij->i", d, np.cross(n_, t_))], 1)), axis=1)
        assert np.min(np.abs(extent - half_side)) < 1e-6, i
    missed, wrong = _lookup_misses(reference, points, out[0], half_side)
    assert missed < 0.002 and wrong == 0.0, (missed, wrong)
    shells.release()


def test_a_grid_narrower_than_its_squares_misses_strands():
    """What the brute-force comparison above catches: the seed's squares looked up in the narrow grid (its
    half-side declared the seed's) miss the strands beyond the narrow grid's reach, and fail that test's
    criterion (measured on fur_tetra: 2.4% of the points see no strand or one where none is, 2.1% another
    strand than the lowest-index one)."""
    import dataclasses

    from fxval.fur_strands import PRESETS
    from fxval.gl import session
    from fxval.realtime.fur import FurRenderer

    shells = FurRenderer(session(), _geometry("fur_tetra"), (32, 18), PRESETS["long_uncombed"], 0)
    narrow, wide = shells.grids
    points = _points_near_roots(shells.strands, wide.half_side, 5)
    missed, wrong = _lookup_misses(shells.strands, points, _probe_lookup(shells, points, wide.half_side)[0],
                                   wide.half_side)
    assert missed < 0.002 and wrong == 0.0, (missed, wrong)
    shells.grids = (dataclasses.replace(narrow, half_side=wide.half_side), wide)
    missed, wrong = _lookup_misses(shells.strands, points, _probe_lookup(shells, points, wide.half_side)[0],
                                   wide.half_side)
    assert missed >= 0.002 and wrong > 0.0, (missed, wrong)
    shells.release()


# ---- bounds on the torus and on the failure cases ---------------------------------------------------------------

@pytest.mark.parametrize("variant", VARIANTS)
def test_variant_meets_its_thresholds_on_the_torus(fxval_case, variant):
    case = fxval_case("fur", variant, resolution=RES)
    assert_passes(case)
    # The shell-count sweep is a picture for a report: a session without --fxval-report does not render it.
    assert "plot_shell_count_sweep" not in case.images


@pytest.mark.parametrize("scene", ["fur_cube", "fur_tetra"])
@pytest.mark.parametrize("variant", ["seed", "shells_fins"])
def test_fur_on_sharp_objects_renders_and_is_judged(fxval_case, scene, variant):
    """The paper's failure case: fur on a cube and a tetrahedron renders on both sides and meets the bounds
    approved there (the other variants' bounds there are run by `fxval run --scene`)."""
    case = fxval_case("fur", variant, scene, resolution=RES)
    assert case.verdict.status != "unjudged"
    assert_passes(case)


def test_fins_reduce_the_coverage_error_at_the_silhouette(fxval_case):
    shells = fxval_case("fur", "shells", resolution=RES).figures
    fins = fxval_case("fur", "shells_fins", resolution=RES).figures
    assert fins["silhouette_coverage_error"] < shells["silhouette_coverage_error"]
    assert fins["coverage_error"] < shells["coverage_error"]


def test_too_few_shells_fail(fxval_case):
    case = fxval_case("fur", "shells", resolution=RES, params={"shell_count": 2})
    failed = failed_metrics(case)
    assert {"figures.coverage_error", "figures.coverage_iou"} <= failed, failed


def test_strands_half_as_thick_fail(fxval_case, broken_variant):
    """Squares of the wrong side fail the shells' bounds: half as thick, relMSE (measured 0.436 against the
    shells' 0.339, bound 0.361) and the coverage figures (coverage error 0.456, IoU 0.144). Twice as thick,
    the former test, no longer fails at 320x180 since the strands' roots are area-uniform: relMSE 0.359 is
    within its bound 0.361 and its coverage is nearer the reference's (coverage error 0.085 against the
    shells' 0.102: the shells' squares cover less than the reference's round strands seen from the side)."""
    name = broken_variant.edited("fur", "shells", "thin", {"0.5 * thickness * spacing": "0.25 * thickness * spacing"})
    case = fxval_case("fur", name, resolution=RES)
    failed = broken_variant.failures(case, "fur", "shells")
    assert {"relmse", "figures.coverage_error", "figures.coverage_iou"} <= failed, failed


@pytest.mark.parametrize("scene", [None, "fur_cube"])
def test_the_seed_with_strands_narrower_than_their_squares_fails(fxval_case, broken_variant, scene):
    """The seed's square is the strand: squares of half the side (the former sub-square reading) fail the
    seed's coverage bounds, on the torus (measured: coverage error and its silhouette's) and on the cube."""
    name = broken_variant.edited("fur", "seed", "seed_sub_square", {"0.5 * spacing": "0.25 * spacing"})
    case = fxval_case("fur", name, scene, resolution=RES)
    failed = broken_variant.failures(case, "fur", "seed")
    assert "figures.coverage_error" in failed, failed


def test_the_seed_darkened_by_each_strands_length_fails(fxval_case, broken_variant):
    """The seed darkens and fades by layer, the same for every strand: by each strand's own height over its
    length instead (the former reading), its bounds fail."""
    name = broken_variant.edited("fur", "seed", "seed_by_strand", {"float layer = z / fur_length;":
                                                                   "float layer = z / s.len;"})
    case = fxval_case("fur", name, resolution=RES)
    assert broken_variant.failures(case, "fur", "seed"), case.metrics


def test_strands_lit_as_strands_beat_the_seeds_lighting(fxval_case):
    seed = fxval_case("fur", "shells_fins", resolution=RES)
    lit = fxval_case("fur", "shells_lit", resolution=RES)
    assert lit.metrics["relmse"] < 0.25 * seed.metrics["relmse"]
    assert lit.metrics["ssim"] > seed.metrics["ssim"] + 0.1
    assert lit.metrics["flip"] < seed.metrics["flip"] - 0.08


def test_strands_lit_without_fur_shadows_fail(fxval_case, broken_variant):
    """shells_lit with the light reaching every strand unattenuated: its own bounds catch it."""
    name = broken_variant.edited("fur", "shells_lit", "unshadowed_fur",
                                 {"float shadow = through_fur(depth, dot(N, l));": "float shadow = 1.0;"})
    case = fxval_case("fur", name, resolution=RES)
    failed = broken_variant.failures(case, "fur", "shells_lit")
    assert {"relmse", "ssim"} <= failed, failed


def test_short_combed_preset_renders_on_both_sides(tmp_path):
    from fxval.cache import RenderCache
    from fxval.effects import RealtimeRequest
    from fxval.realtime.fur import coverage_figures
    from fxval.references import product, render_reference

    geometry = _geometry("torus")
    res = (160, 90)
    ref = render_reference(product("fur"), geometry, res, spp=16, seed=0, params={"preset": "short_combed"},
                           cache=RenderCache(tmp_path))
    variant = effect("fur").variant("shells")
    out = effect("fur").render(RealtimeRequest(geometry, res, variant, variant.resolve_params(None, where="fur"),
                                               "end_to_end", (0, 1), effect_params={"preset": "short_combed"}))
    figures = coverage_figures(ref.images["coverage"], out.extras["coverage"])
    assert figures["coverage_iou"] > 0.7, figures


def test_hair_bsdf_option_changes_shading_not_coverage(tmp_path):
    from fxval.cache import RenderCache
    from fxval.references import product, render_reference

    geometry = _geometry("torus")
    cache = RenderCache(tmp_path)
    renders = {bsdf: render_reference(product("fur"), geometry, (160, 90), spp=16, seed=0, cache=cache,
                                      params={"strand_bsdf": bsdf}).images for bsdf in ("diffuse", "hair")}
    assert np.array_equal(renders["diffuse"]["coverage"], renders["hair"]["coverage"])
    assert not np.allclose(renders["diffuse"]["color"], renders["hair"]["color"], atol=1e-3)
    assert np.all(np.isfinite(renders["hair"]["color"]))


@pytest.mark.parametrize("variant_name", ["seed", "shells_fins"])
def test_a_fur_frame_carries_the_coverage_a_coverage_only_pass_draws(variant_name):
    """The lit frame's alpha blends as transmittance, so the realtime output's coverage needs no pass of its
    own: it is, to the bit, what the unlit coverage-only pass draws (fins too)."""
    from fxval.effects import RealtimeRequest
    from fxval.gl import session
    from fxval.realtime.fur import EFFECT, renderer_of

    geometry = _geometry("torus")
    variant = EFFECT.variant(variant_name)
    params = variant.resolve_params(None, where="fur")
    request = RealtimeRequest(geometry, (96, 54), variant, params, "end_to_end", (0, 1), session=session())
    options = EFFECT.options_of(variant)
    lit, _ = renderer_of(request).render(variant, params, (0, 1), options=options)
    alone, _ = renderer_of(request).render(variant, params, (0, 1), options=options, coverage_only=True)
    np.testing.assert_array_equal(lit[..., 3], alone[..., 3])
    assert 0.05 < float(np.mean(1.0 - alone[..., 3])) < 0.95  # fur and background both in view
    out = EFFECT.render(request)
    np.testing.assert_array_equal(out.extras["coverage"], 1.0 - alone[..., 3])


def test_the_shells_write_depth_where_they_draw_a_strand():
    """The shells write depth (the renderer relies on it: a shell's far crossing behind nearer strands is hidden,
    not blended over them): beyond the skin's silhouette, where only strands are drawn, the depth buffer holds
    them; where no strand is drawn it stays clear."""
    from fxval.effects import RealtimeRequest
    from fxval.gl import session
    from fxval.realtime.fur import EFFECT, renderer_of

    geometry = _geometry("torus")
    variant = EFFECT.variant("shells")
    params = variant.resolve_params(None, where="fur")
    options = EFFECT.options_of(variant)
    renderer = renderer_of(RealtimeRequest(geometry, (96, 54), variant, params, "end_to_end", (0, 1),
                                           session=session()))
    renderer.render(variant, params, (0, 1), options=options, skin_only=True)
    skin_depth = renderer.read_depth_samples()
    frame, _ = renderer.render(variant, params, (0, 1), options=options)
    depth = renderer.read_depth_samples()
    beyond_skin = skin_depth >= 1.0
    assert np.count_nonzero(beyond_skin & (depth < 1.0)) > 100  # strands beyond the silhouette
    assert np.all(depth[beyond_skin & (depth < 1.0)] > 0.0)
    assert np.any(beyond_skin & (depth >= 1.0))  # the background stays clear
    assert np.all(depth <= skin_depth)

# ---- fins on any mesh ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("scene", ["torus", "fur_cube", "fur_tetra"])
def test_fins_are_chosen_per_frame_on_the_gpu(scene):
    """The fin pass's vertex buffer holds a quad on every edge of the mesh (a closed mesh: 3/2 edges a face,
    seams and a box's split corners closed by position), found once and the same from any camera; which quads
    are silhouettes is fins.vert's per-frame test, inside the timed frame. That test, run here in numpy on the
    buffer's own attributes, keeps the edges whose two faces face the camera differently, as a CPU search of
    the mesh's silhouette edges does; and the timed frame has the fin pass."""
    from fxval.effects import RealtimeRequest
    from fxval.gl import session
    from fxval.realtime.fur import EFFECT, renderer_of

    geometry = _geometry(scene)
    variant = EFFECT.variant("shells_fins")
    request = RealtimeRequest(geometry, (64, 36), variant, variant.resolve_params(None, where="fur"), "end_to_end",
                              (0, 1), session=session())
    r = renderer_of(request)  # render's own
    m = r.mesh
    quads = r.fin_vertices()
    assert len(quads) == 6 * (3 * len(m.indices) // 2)
    eye = np.asarray(geometry.scene.camera.position, dtype=np.float32)
    corner, face_a, face_b = quads[::6, 0:3], quads[::6, 12:15], quads[::6, 15:18]
    towards = lambda n, at: np.einsum("ij,ij->i", n, eye - at) > 0  # noqa: E731
    kept = int(np.sum(towards(face_a, corner) != towards(face_b, corner)))
    p = m.positions[m.indices]
    facing = towards(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 0])
    corners, face_of = r.edges
    ends = np.round(m.positions[corners], 5)  # (edges, 2, 3): seams' split vertices share positions
    faces_of_edge: dict = {}
    for (a, b), f in zip(ends, face_of):
        faces_of_edge.setdefault(frozenset((tuple(a), tuple(b))), []).append(f)
    assert all(len(fs) == 2 for fs in faces_of_edge.values())
    cpu = sum(1 for fs in faces_of_edge.values() if facing[fs[0]] != facing[fs[1]])
    assert cpu > 0 and abs(kept - cpu) <= 2, (kept, cpu)  # a grazing face may tie differently from another corner
    out = EFFECT.render(request)
    assert out.timings_ms["fins"] > 0


def test_the_shell_count_sweep_is_drawn_on_the_default_scene_and_not_on_the_failure_scenes(tmp_path):
    from fxval.cache import RenderCache
    from fxval.run import plan, run

    cases = [c for scene in ("torus", "fur_cube") for c in plan(["fur"], scene=scene, variants=["seed"],
                                                                 resolution=(96, 54))]
    result = run(cases, tmp_path / "out", cache=RenderCache(tmp_path / "cache"), quiet=True)
    swept = {c.scene: "plot_shell_count_sweep" in c.images for c in result.cases}
    assert swept == {"torus": True, "fur_cube": False}
    assert (tmp_path / "out" / next(c for c in result.cases if c.scene == "torus").images["plot_shell_count_sweep"]).is_file()


def test_a_user_s_scene_named_like_a_failure_scene_gets_the_sweep(tmp_path):
    """The failure scenes are fxval's embedded ones: a user's own file of that name is a scene of theirs."""
    import tomli_w

    from fxval.cache import RenderCache
    from fxval.run import plan, run
    from fxval.scene.embedded import EMBEDDED

    mine = tmp_path / "fur_cube.toml"
    mine.write_text(tomli_w.dumps(EMBEDDED["fur_cube"]()))
    result = run(plan(["fur"], scene=str(mine), variants=["seed"], resolution=(96, 54)), tmp_path / "out",
                 cache=RenderCache(tmp_path / "cache"), quiet=True)
    [case] = result.cases
    assert case.scene == "fur_cube" and "plot_shell_count_sweep" in case.images, case.error


def test_the_supersampling_follows_the_strands_width_on_screen():
    """Enough samples per pixel that the thinnest strand on screen is crossed by SAMPLES_ACROSS_STRAND, within
    [MIN_SUPERSAMPLE, MAX_SUPERSAMPLE]: the torus's thin strands keep 4 at 640x360; the cube's and the
    tetrahedron's, wider on screen, take 3; twice the resolution, half the samples."""
    from fxval.fur_strands import fur_skin, preset_of
    from fxval.realtime.fur import MAX_SUPERSAMPLE, MIN_SUPERSAMPLE, supersample_for
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    chosen = {}
    for name in ("torus", "fur_cube", "fur_tetra"):
        geometry = build_geometry(load_scene(name))
        preset, _ = preset_of(geometry.scene, None)
        chosen[name] = [supersample_for(geometry, res, preset, fur_skin(geometry))
                        for res in ((320, 180), (640, 360), (1280, 720), (2560, 1440))]
    assert chosen == {"torus": [4, 4, 2, 2], "fur_cube": [4, 3, 2, 2], "fur_tetra": [4, 3, 2, 2]}
    assert all(MIN_SUPERSAMPLE <= s <= MAX_SUPERSAMPLE for row in chosen.values() for s in row)
