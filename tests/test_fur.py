"""Shell fur against explicit strands: the shared strand field, both variants' thresholds, fins at the
silhouette, and variants that fail."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fxval.effects import effect
from fxval.testing import assert_passes, failed_metrics

RES = (640, 360)
FUR = Path(__file__).parent.parent / "realtime" / "fur"


def test_glsl_strand_field_is_the_python_one():
    """The shells' hash (fur_common.glsl) and the strands' (strands.py) agree bit for bit."""
    from fxval.gl import build_program, context, fullscreen_vertex, read_glsl, set_uniforms
    from fxval.fur_strands import cell_random

    ctx = context()
    n = 64
    prog = build_program(
        vertex=fullscreen_vertex(),
        fragment_parts=[("fur_common.glsl", read_glsl(FUR / "fur_common.glsl")),
                        ("probe", "uniform int stream; out vec4 o;\n"
                                  "void main() { o = vec4(cell_random(ivec2(gl_FragCoord.xy), stream)); }\n")],
        host_uniforms={"stream"}, label="strand field probe")
    target = ctx.texture((n, n), 1, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[target])
    j, i = np.mgrid[0:n, 0:n]
    for stream in range(3):
        fbo.use()
        ctx.viewport = (0, 0, n, n)
        set_uniforms(prog, {"stream": stream})
        ctx.vertex_array(prog, []).render(vertices=3)
        glsl = np.frombuffer(target.read(), dtype="f4").reshape(n, n)
        assert np.array_equal(glsl, cell_random(i, j, stream).astype(np.float32))


def test_strands_grow_from_the_skin():
    from fxval.fur_strands import PRESETS
    from fxval.reference.fur import fur_geometry
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    spec, strands = fur_geometry(geometry, "long_uncombed")
    preset = PRESETS["long_uncombed"]
    cells = preset.cells_u * preset.cells_v
    assert abs(len(strands.radius) / cells - preset.coverage) < 0.01
    # Roots lie on the baked torus surface (within its tessellation error).
    mesh = geometry.meshes[0]
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(mesh.positions).query(strands.points[::97, 0])
    assert np.max(distance) < 0.03
    # Each strand rises 0.6 to 1 times the preset's length along the normal; the bend's speed along the
    # strand is at most 2 (comb + gravity) times that, which bounds the arc length both ways.
    length = np.linalg.norm(np.diff(strands.points, axis=1), axis=2).sum(axis=1)
    assert length.min() >= preset.length * 0.6 * max(0.0, 1 - 2 * (preset.comb + preset.gravity)) - 1e-9
    assert length.max() <= preset.length * (1 + 2 * (preset.comb + preset.gravity))


@pytest.mark.parametrize("variant", ["shells", "shells_fins", "shells_lit"])
def test_variant_meets_its_thresholds(fxval_case, variant):
    case = fxval_case("fur", variant, resolution=RES)
    assert_passes(case)
    assert case.images["plot_shell_count_sweep"].endswith("shell_count_sweep.png")


def test_fins_reduce_the_coverage_error_at_the_silhouette(fxval_case):
    shells = fxval_case("fur", "shells", resolution=RES).figures
    fins = fxval_case("fur", "shells_fins", resolution=RES).figures
    assert fins["silhouette_coverage_error"] < shells["silhouette_coverage_error"]
    assert fins["coverage_error"] < shells["coverage_error"]


def test_too_few_shells_fail(fxval_case):
    case = fxval_case("fur", "shells", resolution=RES, params={"shell_count": 2})
    failed = failed_metrics(case)
    assert {"figures.coverage_error", "figures.coverage_iou"} <= failed, failed


def test_strands_twice_as_thick_fail(fxval_case, broken_variant):
    name = broken_variant.edited("fur", "shells", "fat", {"0.5 * thickness": "1.0 * thickness"})
    case = fxval_case("fur", name, resolution=RES)
    assert "relmse" in broken_variant.failures(case, "fur", "shells")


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
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    res = (320, 180)
    ref = render_reference(product("fur"), geometry, res, spp=16, seed=0, params={"preset": "short_combed"},
                           cache=RenderCache(tmp_path))
    variant = effect("fur").variant("shells")
    out = effect("fur").render(RealtimeRequest(geometry, res, variant, variant.resolve_params(None, where="fur"), "end_to_end",
                                 (0, 1), effect_params={"preset": "short_combed"}))
    figures = coverage_figures(ref.images["coverage"], out.extras["coverage"])
    assert figures["coverage_iou"] > 0.7, figures


def test_hair_bsdf_option_changes_shading_not_coverage(tmp_path):
    from fxval.cache import RenderCache
    from fxval.references import product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    cache = RenderCache(tmp_path)
    renders = {bsdf: render_reference(product("fur"), geometry, (160, 90), spp=16, seed=0, cache=cache,
                                      params={"strand_bsdf": bsdf}).images for bsdf in ("diffuse", "hair")}
    assert np.array_equal(renders["diffuse"]["coverage"], renders["hair"]["coverage"])
    assert not np.allclose(renders["diffuse"]["color"], renders["hair"]["color"], atol=1e-3)
    assert np.all(np.isfinite(renders["hair"]["color"]))


def test_fins_are_chosen_per_frame_on_the_gpu():
    """The fin pass's vertex buffer holds a quad on every edge of the mesh, found once and the same from any
    camera; which quads are silhouettes is fins.vert's per-frame test, inside the timed frame. That test, run
    here in numpy on the buffer's own attributes, keeps the edges whose two faces (each judged from its first
    corner) face the camera differently, as the fins' former CPU selection did; and the timed frame has the
    fin pass."""
    from fxval.effects import RealtimeRequest
    from fxval.fur_strands import PRESETS
    from fxval.gl import session
    from fxval.realtime.fur import EFFECT, FurRenderer
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    gpu = session()
    r = gpu.resource(("fur", geometry.digest, RES), lambda: FurRenderer(gpu, geometry, RES))  # render's own
    m = r.mesh
    quads = r.fin_vertices(next(iter(PRESETS.values())))
    assert len(quads) == 6 * (3 * len(m.indices) // 2)  # a closed mesh: every edge once, two triangles each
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
    cpu = sum(1 for fs in faces_of_edge.values() if facing[fs[0]] != facing[fs[1]])
    assert abs(kept - cpu) <= 2, (kept, cpu)  # a grazing face may tie differently from another corner
    variant = EFFECT.variant("shells_fins")
    out = EFFECT.render(RealtimeRequest(geometry, RES, variant, variant.resolve_params(None, where="fur"),
                                        "end_to_end", (0, 1)))
    assert out.timings_ms["fins"] > 0
