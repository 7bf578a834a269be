"""glTF's alphaMode BLEND in both renderers: a surface composited "over" what lies behind it with coverage
alpha = its base colour's alpha, casting no shadow (fxval.scene.model.MetallicRoughness).

Known answers: an opaque quad behind a BLEND quad of constant alpha 0.4 under one spotlight gives, at a
pixel, 0.4 x (the front quad alone, opaque) + 0.6 x (the back quad alone) in both renderers; the realtime
side against Mitsuba on a generated scene with blended materials (the accuracy bound on the interior mask);
the BLEND quad's shadow is absent on both sides; an additive blend fails.
"""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w

from test_realtime_metallic_roughness import LIGHT, RES, geometry, quad

from fxval.cache import RenderCache
from fxval.run import plan, run
from fxval.scenegen import metallic_roughness_scene

ALPHA = 0.4
MATERIALS = {
    "back": {"model": "metallic_roughness", "base_color": [0.8, 0.5, 0.3], "metallic": 0.0, "roughness": 0.6},
    "front": {"model": "metallic_roughness", "base_color": [0.2, 0.6, 0.9], "metallic": 0.3, "roughness": 0.4,
              "base_alpha": ALPHA, "alpha_mode": "BLEND"},
}
OPAQUE_FRONT = {**MATERIALS, "front": {**MATERIALS["front"], "alpha_mode": "OPAQUE", "base_alpha": 1.0}}
BACK = quad("back", "back", z=0.0)
# Between the light (LIGHT: at (0.8, 0.6, 1.5), aimed at the origin) and the back quad: an opaque one would
# shadow the back quad's middle.
FRONT = quad("front", "front", x=(-0.5, 0.5), y=(-0.5, 0.5), z=0.5)
# The forward pass's output, and the deliberately wrong blend: unweighted, added over the opaque frame.
RIGHT_BLEND = "frag_color = vec4(alpha * radiance, alpha);"
ADDITIVE_BLEND = "frag_color = vec4(radiance, 0.0);"
CENTRE = (slice(RES[1] // 2 - 4, RES[1] // 2 + 4), slice(RES[0] // 2 - 4, RES[0] // 2 + 4))  # inside both quads


def _realtime(geom, *, shadows: bool = False):
    """The shading effect's frame (no shadows), or the lit frame (PCF shadows)."""
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import session
    from fxval.realtime.deferred import LIT_LIGHTING, UNSHADOWED_LIGHTING, render_direct, renderer_for

    if shadows:
        r = renderer_for(session(), geom, RES)
        return r.render(session().program(LIT_LIGHTING), LIT_LIGHTING.bound_params, frames=(0, 1),
                        frame=LIT_LIGHTING)[0]
    request = RealtimeRequest(geometry=geom, resolution=RES, variant=effect("shading").variant("blinn_phong"),
                              params={}, mode="end_to_end", frames=(0, 1))
    return render_direct(request, UNSHADOWED_LIGHTING).image


def _reference(geom, *, shadows: bool = True, spp: int = 64):
    from fxval.mitsuba_env import mitsuba
    from fxval.mitsuba_scene import scene_dict
    from fxval.reference import direct

    mi = mitsuba()
    direct.register()
    scene = mi.load_dict(scene_dict(geom, RES, seed=0, integrator={"type": direct.INTEGRATOR, "shadows": shadows}))
    return np.array(mi.render(scene, spp=spp, seed=0), dtype=np.float32)[..., :3]


def _scenes():
    return (geometry(MATERIALS, [BACK, FRONT]), geometry(OPAQUE_FRONT, [FRONT]), geometry(MATERIALS, [BACK]))


def test_a_blend_quad_over_an_opaque_one_is_the_over_composite_in_both_renderers():
    both, front, back = _scenes()
    rt = [_realtime(g) for g in (both, front, back)]
    expected = ALPHA * rt[1] + (1 - ALPHA) * rt[2]
    np.testing.assert_allclose(rt[0][CENTRE], expected[CENTRE], rtol=1e-5)
    assert rt[0][CENTRE].mean() > 0.5 and abs(rt[1][CENTRE].mean() - rt[2][CENTRE].mean()) > 0.1  # lit, distinct
    ref = [_reference(g) for g in (both, front, back)]
    composite = ALPHA * ref[1] + (1 - ALPHA) * ref[2]
    # Stochastic transparency at 64 spp: the patch's mean, against the composite and the realtime frame.
    for want in (composite, expected):
        np.testing.assert_allclose(ref[0][CENTRE].mean(axis=(0, 1)), want[CENTRE].mean(axis=(0, 1)), rtol=5e-3)


def test_a_blend_quad_casts_no_shadow_on_either_side():
    both, _, _ = _scenes()
    opaque = geometry(OPAQUE_FRONT, [BACK, FRONT])
    # Realtime: the lit frame (PCF shadows) equals the unshadowed one; an opaque front quad does shadow.
    np.testing.assert_allclose(_realtime(both, shadows=True), _realtime(both), rtol=1e-5, atol=1e-6)
    assert not np.allclose(_realtime(opaque, shadows=True), _realtime(opaque), rtol=1e-3)
    # The shadows effect's frame (its variant's shadow_visibility, in the forward pass too) and its own
    # unshadowed frame: equal.
    from fxval.effects import RealtimeRequest, effect
    from fxval.realtime.deferred import BLINN_PHONG_LIGHTING, render_direct

    variant = effect("shadows").variant("pcf")
    request = RealtimeRequest(geometry=both, resolution=RES, variant=variant,
                              params=variant.resolve_params({}, where="test"), mode="end_to_end", frames=(0, 1))
    out = render_direct(request, BLINN_PHONG_LIGHTING, also_unshadowed=True)
    np.testing.assert_allclose(out.image, out.extras["unshadowed"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out.image, _realtime(both), rtol=1e-5, atol=1e-6)
    # Reference: shadow rays pass through it (the same samples with and without shadow rays).
    np.testing.assert_allclose(_reference(both, spp=16), _reference(both, shadows=False, spp=16), rtol=1e-5,
                               atol=1e-6)
    shadowed, unshadowed = _reference(opaque, spp=16), _reference(opaque, shadows=False, spp=16)
    assert shadowed.sum() < 0.97 * unshadowed.sum()  # the part of the back quad the light sees past it


def test_an_additive_blend_fails_the_known_answer(tmp_path, monkeypatch):
    import fxval.realtime.deferred as deferred

    source = deferred.BLEND_FORWARD.read_text()
    assert RIGHT_BLEND in source
    broken = tmp_path / "blend_forward_additive.frag"
    broken.write_text(source.replace(RIGHT_BLEND, ADDITIVE_BLEND))
    monkeypatch.setattr(deferred, "BLEND_FORWARD", broken)
    both, front, back = _scenes()
    image = _realtime(both)
    expected = ALPHA * _realtime(front) + (1 - ALPHA) * _realtime(back)
    assert not np.allclose(image[CENTRE], expected[CENTRE], rtol=1e-2)


def _blended_scene(folder) -> str:
    """A generated metallic-roughness scene (scenegen) whose first two objects' materials blend, at alpha
    0.35 and 0.6, over the floor and the others (a blended floor would leave mostly the sky behind it)."""
    scene = metallic_roughness_scene(21, scale=1.0, folder=folder)
    for name, alpha in zip(sorted(set(scene["materials"]) - {"floor"})[:2], (0.35, 0.6)):
        scene["materials"][name].update(alpha_mode="BLEND", base_alpha=alpha)
    path = folder / "scene.toml"
    path.write_text(tomli_w.dumps(scene))
    return str(path)


def _shading(scene_path: str, cache):
    (case,) = run(plan(["shading"], scene=scene_path, variants=["blinn_phong"], resolution=(160, 90)), None,
                  cache=cache, quiet=True).cases
    return case


def test_blended_metallic_roughness_shading_equals_mitsuba_on_a_generated_scene(tmp_path):
    from fxval.scene.load import load_scene

    path = _blended_scene(tmp_path)
    materials = load_scene(path).materials.values()
    assert sum(getattr(m, "blends", False) for m in materials) == 2
    case = _shading(path, RenderCache(tmp_path / "cache"))
    bounds = {b.name: b for b in case.bounds}
    assert bounds["max_relmse"].kind == "accuracy" and bounds["max_relmse"].value == 1e-4
    assert case.status == "pass", (case.failures, case.metrics)
    assert case.mask_fraction > 0.1


def test_the_claim_bites_on_an_additive_blend(tmp_path, monkeypatch):
    import fxval.realtime.deferred as deferred
    from fxval.testing import failed_metrics

    source = deferred.BLEND_FORWARD.read_text()
    broken = tmp_path / "blend_forward_additive.frag"
    broken.write_text(source.replace(RIGHT_BLEND, ADDITIVE_BLEND))
    monkeypatch.setattr(deferred, "BLEND_FORWARD", broken)
    folder = tmp_path / "scene"
    folder.mkdir()
    case = _shading(_blended_scene(folder), RenderCache(tmp_path / "cache"))
    assert case.status == "fail" and "relmse" in failed_metrics(case), case.metrics


def test_nothing_extra_runs_where_no_material_blends():
    """An opaque scene's renderer has no BLEND target nor pass, its Mitsuba scene no BLEND surface (first_hit
    and occluded take their plain paths), and its G-buffer read-back no BLEND layers."""
    from fxval.gl import session
    from fxval.mitsuba_env import mitsuba
    from fxval.mitsuba_scene import has_blend, scene_dict
    from fxval.reference import direct
    from fxval.realtime.deferred import renderer_for

    opaque = geometry(OPAQUE_FRONT, [BACK, FRONT])
    r = renderer_for(session(), opaque, RES)
    assert not r.blends and not hasattr(r, "blend_ss") and "blend" not in r.gbuffer()
    direct.register()
    mi = mitsuba()
    assert not has_blend(mi.load_dict(scene_dict(opaque, RES, seed=0, integrator={"type": direct.INTEGRATOR})))
    assert has_blend(mi.load_dict(scene_dict(_scenes()[0], RES, seed=0, integrator={"type": direct.INTEGRATOR})))


def test_a_blend_material_has_no_alpha_cutoff():
    from pydantic import ValidationError

    from fxval.scene.model import MATERIAL_ADAPTER

    assert MATERIAL_ADAPTER.validate_python(MATERIALS["front"]).blends
    with pytest.raises(ValidationError, match="alpha_cutoff is MASK's"):
        MATERIAL_ADAPTER.validate_python({**MATERIALS["front"], "alpha_cutoff": 0.5})


def test_the_g_buffer_and_the_reference_aovs_see_what_is_behind_a_blend_surface():
    """Not in the G-buffer: the realtime G-buffer and Mitsuba's pinhole AOVs (which the AO reference's rays
    start from) both hold the back quad (view depth 2.5 m) where the BLEND quad (2.0 m) covers it."""
    from fxval.gl import session
    from fxval.mitsuba_scene import render_aovs
    from fxval.realtime.deferred import renderer_for

    both = _scenes()[0]
    r = renderer_for(session(), both, RES)
    r.render_gbuffer(frames=(0, 1))
    g = r.gbuffer()
    s = r.supersample
    np.testing.assert_allclose(g["depth"][CENTRE[0].start * s:CENTRE[0].stop * s,
                                          CENTRE[1].start * s:CENTRE[1].stop * s], 2.5, rtol=1e-5)
    assert set(np.unique(g["ids"])) == {0, 1}  # the back quad's id (1) and the sky; the BLEND quad's is 2
    aovs = render_aovs(both, RES, spp=4)
    np.testing.assert_allclose(aovs["depth"][CENTRE], 2.5, rtol=1e-4)
