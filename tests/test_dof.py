"""Depth of field against Mitsuba's thin lens: the circle of confusion, both variants' thresholds, and a
broken variant that fails them."""

from __future__ import annotations


import math
from pathlib import Path

import pytest

from fxval.effects import FigureInputs, RealtimeRequest, effect
from fxval.testing import assert_passes, judged_as

RES = (640, 360)
DOF = Path(__file__).parent.parent / "realtime" / "dof"


def test_circle_of_confusion_formula():
    from fxval.optics import circle_of_confusion

    # In focus: no blur. Pinned by hand: R=0.05, W=640, z=7, d=3.5, tan(30 deg): 0.05*640*3.5/(7*3.5*tan 30).
    assert circle_of_confusion(3.5, focus_distance=3.5, aperture_radius=0.05, width=640, fov_x_degrees=60) == 0
    expected = 0.05 * 640 * 3.5 / (7 * 3.5 * math.tan(math.radians(30)))
    got = circle_of_confusion(7.0, focus_distance=3.5, aperture_radius=0.05, width=640, fov_x_degrees=60)
    assert got == pytest.approx(expected, rel=1e-12)
    # Far away, the blur tends to R W / (d tan(phi/2)).
    far = circle_of_confusion(1e9, focus_distance=3.5, aperture_radius=0.05, width=640, fov_x_degrees=60)
    assert far == pytest.approx(0.05 * 640 / (3.5 * math.tan(math.radians(30))), rel=1e-6)


@pytest.fixture(scope="module")
def disc_rows(tmp_path_factory):
    """The physical check: a small bright sphere out of focus on black at three depths."""
    import fxval.realtime.dof as dof
    from fxval.cache import RenderCache
    from fxval.references import product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    cache = RenderCache(tmp_path_factory.mktemp("dof-discs"))
    geometry = build_geometry(load_scene("atrium"))
    variant = effect("dof").variant("physical")

    def rows(mode):
        request = RealtimeRequest(geometry, RES, variant, variant.resolve_params(None, where="dof"), mode, (0, 1))
        inputs = FigureInputs(geometry, RES, {}, None, None, None, request,
                              lambda g, res, spp: render_reference(product("thinlens"), g, res, spp=spp, seed=0,
                                                                   cache=cache).images)
        return dof.coc_check(inputs)

    return {mode: rows(mode) for mode in ("isolated", "end_to_end")}


@pytest.mark.parametrize("mode", ["isolated", "end_to_end"])
def test_blur_discs_have_the_thin_lens_diameter(disc_rows, mode):
    for row in disc_rows[mode]:
        assert row["predicted"] > 2.0  # each depth is clearly out of focus
        assert abs(row["reference"] - row["predicted"]) <= 1.0, row  # Mitsuba's thin lens obeys the formula
        assert abs(row["realtime"] - row["predicted"]) <= 1.0, row  # ... and so does `physical`


def test_the_coc_check_lets_go_of_each_disc_scene_once_its_frame_is_made(disc_rows):
    """A disc scene is the figure's alone: its renderer (in end_to_end mode a 4x4-supersampled G-buffer,
    some 330 MB at 640x360) is released as soon as its disc is measured, so a run's memory does not grow
    by three renderers for each scene whose DoF it checks."""
    import fxval.realtime.dof as dof
    from fxval.gl import session
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry
    from fxval.scene.load import scene_from_dict

    camera = load_scene("atrium").camera
    discs = {build_geometry(scene_from_dict(dof.disc_scene(camera, depth, RES), source="dof disc scene")).digest
             for depth in dof.disc_depths(camera)}
    assert len(discs) == 3 and disc_rows["end_to_end"]
    held = [key for key in session().resource_keys() if isinstance(key, tuple)]
    assert not [key for key in held if any(digest in key for digest in discs)], held


def test_physical_beats_seed_clearly(fxval_case):
    physical = fxval_case("dof", "physical", mode="isolated", resolution=RES)
    # The running mix (the former `seed`, the same computation): the claim as it was.
    running = fxval_case("dof", "seed_running_mix", mode="isolated", resolution=RES)
    assert physical.metrics["ssim"] > running.metrics["ssim"] + 0.05
    assert physical.metrics["flip"] < 0.5 * running.metrics["flip"]
    assert running.figures["coc_error_px"] > 10 * physical.figures["coc_error_px"]
    # The formula as printed (issue 19's `seed`) blurs less wrongly, and is still clearly behind: measured
    # at 640x360 SSIM 0.888 vs 0.977, FLIP 0.042 vs 0.023, CoC error 11.2 px vs 0.42 px.
    seed = fxval_case("dof", "seed", mode="isolated", resolution=RES)
    assert physical.metrics["ssim"] > seed.metrics["ssim"] + 0.05
    assert physical.metrics["flip"] < 0.6 * seed.metrics["flip"]
    assert seed.figures["coc_error_px"] > 10 * physical.figures["coc_error_px"]


def test_coc_radius_taken_for_its_diameter_fails(fxval_case, broken_variant):
    """A classic bug, made on purpose: the CoC diameter used as the radius of the disc."""
    name = broken_variant.edited("dof", "physical", "coc_as_radius",
                                 {"float radius_q = 0.5 * max(": "float radius_q = 1.0 * max("})
    case = fxval_case("dof", name, mode="isolated", resolution=RES)
    failed = broken_variant.failures(case, "dof", "physical")
    assert "figures.coc_error_px" in failed and "relmse" in failed, failed
    with pytest.raises(AssertionError):  # and the user-facing assertion says so
        assert_passes(judged_as(case, "physical"))


def test_gather_without_the_pixels_own_tap_fails(fxval_case, broken_variant):
    """The physical gather as it was first written: no tap at the pixel itself, so the in-focus region
    (CoC of 1-2 px) takes each pixel's colour from its nearest spiral tap, one pixel away."""
    name = broken_variant.edited("dof", "physical", "no_centre_tap", {
        "float far_weight = 1.0 / (PI * radius_p * radius_p * tap_area);": "float far_weight = 0.0;",
        "vec3 far_sum = far_weight * color_at(px),": "vec3 far_sum = vec3(0.0),",
        "vec3 far = far_sum / far_weight;": "vec3 far = far_weight > 0.0 ? far_sum / far_weight : color_at(px);",
    })
    for mode in ("isolated", "end_to_end"):
        case = fxval_case("dof", name, mode=mode, resolution=RES)
        assert "figures.focus_relmse" in broken_variant.failures(case, "dof", "physical"), mode


SEED_READINGS = ("seed", "seed_running_mix", "seed_linear")


def test_seed_readings_differ_as_measured(fxval_case):
    """The formula as printed (mean of mix(cp, np, w)) against the running mix on the default scene; and the
    paper's fix (linear depth) alone changes the blur of the far court, not the in-focus region."""
    seed, running, linear = (fxval_case("dof", v, mode="isolated", resolution=RES) for v in SEED_READINGS)
    assert seed.metrics["ssim"] > running.metrics["ssim"] + 0.02
    assert seed.figures["coc_error_px"] < running.figures["coc_error_px"]
    assert linear.figures["focus_relmse"] == pytest.approx(seed.figures["focus_relmse"], rel=0.05)
