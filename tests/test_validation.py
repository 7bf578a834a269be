"""The pairing of the two renderers, and the regression thresholds of `shading` and `shadows`.

Real renders on both sides: Mitsuba (the variant fxval chooses) and the GL context (llvmpipe here). The
regression thresholds run through fxval's own pytest plugin (the ``fxval_case`` fixture), as a user's
suite would; every threshold is shown to bite with a deliberately broken variant, derived from the variant
it breaks (the ``broken_variant`` fixture of tests/conftest.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fxval import compare
from fxval.cache import RenderCache
from fxval.effects import Param, Variant, effect
from fxval.errors import InputError
from fxval.references import product, render_reference
from fxval.testing import assert_passes
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

REALTIME = Path(__file__).parent.parent / "realtime"
RES = (640, 360)  # the resolution the default thresholds were measured at


@pytest.fixture(scope="session")
def cache(tmp_path_factory) -> RenderCache:
    return RenderCache(tmp_path_factory.mktemp("render-cache"))


# ---- the default thresholds hold, and bite --------------------------------------------------------

def test_shading_thresholds_are_the_issue_bounds():
    # Pinned: the foundation issue's exactness bounds for direct shading on `calibration`.
    assert effect("shading").thresholds("blinn_phong") == {"max_relmse": 1e-4, "min_ssim": 0.995}


def test_shading_on_calibration_is_exact(fxval_case):
    case = fxval_case("shading", "blinn_phong", resolution=RES)
    assert_passes(case)  # the plugin's thresholds: here the effect's defaults
    assert case.metrics["relmse"] <= 1e-4
    assert case.metrics["ssim"] >= 0.995
    # The interior mask is from geometry (issue 14): it also leaves out the box's creases and the checker's
    # texel edges, which the id-based mask kept (0.28 of the picture then, 0.249 now at 640x360).
    assert case.mask == "interior" and 0.2 < case.mask_fraction < 0.6
    # The reference is converged well past the measured error.
    assert case.noise_floor["relmse"] < case.metrics["relmse"]


def _judged_as(case, effect_name: str, variant: str):
    """A broken variant has no thresholds of its own: judge it by those of the variant it breaks."""
    from fxval.testing import judged_as

    return judged_as(case, variant, effect_name)


def test_non_physical_distance_falloff_fails(fxval_case, broken_variant):
    name = broken_variant.linear_distance_falloff()
    case = fxval_case("shading", name, resolution=RES)
    with pytest.raises(AssertionError, match=r"relmse = \S+ > max_relmse = 0.0001, noise floor"):
        assert_passes(_judged_as(case, "shading", "blinn_phong"))


@pytest.mark.parametrize("variant", ["hard", "pcf"])
def test_shadow_maps_meet_thresholds(fxval_case, variant):
    case = fxval_case("shadows", variant, resolution=RES)
    assert_passes(case)
    assert case.timings["realtime_ms"]["shadow_maps"] > 0
    assert set(case.figures) == {"visibility_mae", "shadow_mismatch", "light_leak"}


def test_shadows_off_fails(fxval_case, broken_variant):
    from fxval.testing import failure_lines, failures

    name = broken_variant("shadows", Variant("off", REALTIME / "deferred" / "unshadowed.glsl"))
    case = _judged_as(fxval_case("shadows", name, resolution=RES), "shadows", "pcf")
    lines = failure_lines(case)
    assert [f.metric for f in failures(case)] == ["relmse", "ssim", "figures.shadow_mismatch"], lines
    assert case.figures["shadow_mismatch"] > 0.05
    with pytest.raises(AssertionError):
        assert_passes(case)


# ---- the pairing ----------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def calibration():
    return build_geometry(load_scene("calibration"))


@pytest.fixture(scope="session")
def calibration_reference(calibration, cache):
    return render_reference(product("direct"), calibration, RES, spp=64, seed=0, cache=cache).images["color"]


def _realtime(geometry, res=RES, supersample=4):
    from fxval.gl import session
    from fxval.realtime.deferred import UNSHADOWED_LIGHTING, DeferredRenderer

    shading = effect("shading").variant("blinn_phong")
    r = DeferredRenderer(session(), geometry, res, supersample=supersample)
    try:
        image, _ = r.render(session().program(UNSHADOWED_LIGHTING, shading), {}, frames=(0, 1))
        return image, r.object_ids(), r.gbuffer()
    finally:
        r.release()


def test_pixel_footprint_matches_box_filter(calibration, calibration_reference):
    """4x4 supersampling integrates Mitsuba's box-filter footprint: silhouette pixels agree too."""
    from fxval.realtime.deferred import interior_mask

    img4, ids4, g4 = _realtime(calibration, supersample=4)
    img1, _, _ = _realtime(calibration, supersample=1)
    covered = ids4.reshape(RES[1], 4, RES[0], 4).max(axis=(1, 3)) > 0
    edges = covered & ~interior_mask(g4, 4)
    assert edges.sum() > 2000
    err4 = compare.relmse(calibration_reference, img4, mask=edges)
    err1 = compare.relmse(calibration_reference, img1, mask=edges)
    assert err4 < 0.2 * err1, (err4, err1)
    assert err4 < 2e-3
    # Alignment: the same image shifted by one pixel is far worse (pins pixel centres and orientation).
    interior = interior_mask(g4, 4)
    shifted = np.roll(img4, 1, axis=1)
    assert compare.relmse(calibration_reference, shifted, mask=interior) > 50 * compare.relmse(
        calibration_reference, img4, mask=interior)


def test_view_depth_and_normals_agree(calibration):
    """Mitsuba's pinhole AOVs and the G-buffer see the same camera, in metres."""
    from fxval.mitsuba_scene import render_aovs
    from fxval.realtime.deferred import interior_mask

    res = (320, 180)
    aovs = render_aovs(calibration, res, spp=16)
    _, ids, g = _realtime(calibration, res=res)
    mask = interior_mask(g, 4)
    depth = g["depth"].reshape(res[1], 4, res[0], 4).mean(axis=(1, 3))
    normal = g["normal"].reshape(res[1], 4, res[0], 4, 3).mean(axis=(1, 3))
    assert np.max(np.abs(depth - aovs["depth"])[mask]) < 2e-3
    cos = np.sum(normal * aovs["normal"], axis=-1) / (
        np.linalg.norm(normal, axis=-1) * np.linalg.norm(aovs["normal"], axis=-1) + 1e-12)
    # Creases inside one object (box edges) are averaged over different sample patterns: a few pixels.
    assert np.quantile(cos[mask], 0.01) > 0.9999
    assert np.mean(cos[mask] < 0.999) < 0.01


def test_calibration_has_no_visible_shadows(calibration, cache):
    """The scene's promise: ray-traced visibility changes nothing the exactness check counts."""
    from fxval.realtime.deferred import interior_mask

    res = (320, 180)
    lit = render_reference(product("direct"), calibration, res, spp=16, seed=0, cache=cache).images["color"]
    unshadowed = render_reference(product("direct"), calibration, res, spp=16, seed=0, cache=cache,
                                  params={"shadows": False}).images["color"]
    _, _, g = _realtime(calibration, res=res)
    assert compare.relmse(unshadowed, lit, mask=interior_mask(g, 4)) < 1e-6


def test_all_lights_estimator_matches_stock_direct(calibration):
    """fxval's direct estimator has the expectation of Mitsuba's own `direct` integrator."""
    from fxval.mitsuba_env import mitsuba
    from fxval.mitsuba_scene import scene_dict
    from fxval.reference.direct import INTEGRATOR, register

    mi = mitsuba()
    register()
    res = (160, 90)
    images = {}
    for name in (INTEGRATOR, "direct"):
        scene = mi.load_dict(scene_dict(calibration, res, seed=3, integrator={"type": name}))
        images[name] = np.array(mi.render(scene, spp=512), dtype=np.float32)[..., :3]
    ours, stock = images[INTEGRATOR], images["direct"]
    lit = stock.sum(axis=-1) > 0.01
    ratio = ours[lit].sum(axis=0) / stock[lit].sum(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.01), ratio
    # ... and removes the light-selection noise.
    assert compare.relmse(ours, stock) > 0  # they are different estimators


def test_reference_cache_is_by_content(calibration, tmp_path):
    cache = RenderCache(tmp_path)
    res = (64, 36)
    first = render_reference(product("direct"), calibration, res, spp=8, seed=5, cache=cache)
    again = render_reference(product("direct"), calibration, res, spp=8, seed=5, cache=cache)
    other_seed = render_reference(product("direct"), calibration, res, spp=8, seed=6, cache=cache)
    assert not first.cached and again.cached and not other_seed.cached
    assert np.array_equal(first.images["color"], again.images["color"])
    assert not np.array_equal(first.images["color"], other_seed.images["color"])
    # An interrupted write (record missing) is not trusted.
    for record in (tmp_path / "renders").rglob("*.json"):
        record.unlink()
    assert not render_reference(product("direct"), calibration, res, spp=8, seed=5, cache=cache).cached


# ---- declarations are checked against the compiled GLSL ------------------------------------------

def _build(variant: Variant):
    from fxval.gl import session
    from fxval.realtime.deferred import UNSHADOWED_LIGHTING

    return session().program(UNSHADOWED_LIGHTING, variant)


def test_uniform_not_declared_is_an_error(broken_variant):
    name = broken_variant.edited("shading", "blinn_phong", "undeclared", {  # uses a uniform it does not declare
        "vec3 spot_radiance(": "uniform float secret_gain;\nvec3 spot_radiance(",
        "return brdf * irradiance;": "return brdf * irradiance * secret_gain;"})
    with pytest.raises(InputError, match="uniform 'secret_gain'"):
        _build(effect("shading").variant(name))


def test_declared_parameter_not_in_glsl_is_an_error():
    shading = effect("shading").variant("blinn_phong")
    with pytest.raises(InputError, match="parameter 'gain' declared in"):
        _build(Variant("extra", shading.glsl, (Param("gain", 1.0),)))


def test_unknown_parameter_value_is_an_error():
    with pytest.raises(InputError, match="unknown parameter 'radious'"):
        effect("shadows").variant("pcf").resolve_params({"radious": 2}, where="shadows/pcf")


def test_cli_exits_1_when_a_case_fails(broken_variant, tmp_path, monkeypatch, capsys):
    """`fxval run` exits 1 on a failed threshold, and still writes the report of the failure."""
    import json

    from fxval.cli import main

    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    # 'pcf' with its shadow lookups removed: judged by pcf's own thresholds.
    broken_variant("shadows", Variant("pcf", REALTIME / "deferred" / "unshadowed.glsl"))
    out = tmp_path / "out"
    # Stock regression bounds are per embedded scene, mode and resolution (none at 160x90): pcf's bound
    # of 640x360 from the command line.
    status = main(["run", "--effects", "shadows", "--variants", "pcf", "--res", "160x90", "--quiet",
                   "--out", str(out), "--exr", "--threshold", "shadows/pcf:max_relmse=1e-3"])
    assert status == 1
    results = json.loads((out / "results.json").read_text())
    assert results["schema_version"] == 5
    [case] = results["cases"]
    assert not case["passed"] and case["failures"] and case["status"] == "fail" and case["error"] is None
    assert (out / "index.html").is_file() and (out / case["images"]["error"]).is_file()
    assert "report:" in capsys.readouterr().out
    # float32 images of both sides (--exr), and the viewer's data is those images in RGBE: each channel
    # to within 1/256 of the pixel's brightest.
    from fxval.imageio import read_image
    from fxval.viewdata import decode, read_view

    for side in ("reference", "realtime"):
        exact = read_image(out / case["images"][side])
        assert exact.dtype == np.float32 and exact.shape == (90, 160, 3)
        shown = decode(read_view(out / case["images"][f"{side}_view"])[1])
        peak = np.maximum(exact, 0).max(axis=-1, keepdims=True)
        assert np.all(np.abs(shown - np.maximum(exact, 0)) <= peak / 256 + 2.0 ** -126)


def test_progress_in_a_log_is_one_line_per_finished_render(tmp_path):
    """Not a terminal (CI, ``make report > log``): rich would draw its bars once, at the end; a line is
    written as each reference and realtime render completes instead, and no bar is drawn."""
    import os
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--effects", "shading", "--res", "64x36",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert any(line.startswith("done: reference direct / calibration") for line in lines), proc.stderr
    assert any(line.startswith("done: realtime shading/blinn_phong / calibration") for line in lines), proc.stderr
    assert "\u2501" not in proc.stderr  # no bar
