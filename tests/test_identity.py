"""Doing nothing as a variant: each effect's identity variant (origin "identity") gives, to the bit, what
leaving the effect out gives, through the same passes as any variant; an effect without one says why."""

from __future__ import annotations

import numpy as np
import pytest

from fxval.effects import IDENTITY, RealtimeRequest, Variant, effect, effects
from fxval.errors import InputError
from fxval.gl import session
from fxval.realtime.deferred import LIT_COLOR
from fxval.realtime.fur import EFFECT as FUR, renderer_of
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

RES = (96, 54)
IDENTITIES = {"bloom": "none", "dof": "none", "fur": "none", "shadows": "none", "ssao": "flat"}


def _request(effect_name: str, variant_name: str, scene: str, *, mode: str = "end_to_end"):
    eff = effect(effect_name)
    variant = eff.variant(variant_name)
    geometry = build_geometry(load_scene(scene))
    return RealtimeRequest(geometry, RES, variant, variant.resolve_params(None, where=effect_name), mode, (0, 1),
                           effect_params=dict(eff.reference_params), session=session())


def test_every_effect_declares_its_identity_or_why_it_has_none():
    for name, eff in effects().items():
        if name in IDENTITIES:
            assert eff.identity is not None and eff.identity.name == IDENTITIES[name], name
            assert eff.identity.origin == IDENTITY and not eff.no_identity
        else:  # shading and phong: doing nothing is a black frame (see their effect.toml)
            assert eff.identity is None and "black" in eff.no_identity, name
    assert {v.origin for eff in effects().values() for v in eff.variants.values()} <= {
        "identity", "paper", "paper_fix", "fxval"}  # every built-in variant says where it comes from


def test_an_effect_has_one_identity_and_origins_are_known():
    with pytest.raises(InputError, match="origin 'mine'"):
        Variant("x", effect("bloom").identity.glsl, origin="mine")
    bloom = effect("bloom")
    twice = {**bloom.variants, "also_none": Variant("also_none", bloom.identity.glsl, origin="identity")}
    with pytest.raises(InputError, match="2 identity variants"):
        type(bloom)(**{**{f: getattr(bloom, f) for f in bloom.__dataclass_fields__}, "variants": twice})


def test_bloom_none_is_the_unbloomed_lit_frame_bit_for_bit():
    request = _request("bloom", "none", "atrium")
    out = effect("bloom").render(request)
    lit, _ = LIT_COLOR.product.outputs_of(request.gpu, request.geometry, RES, (0, 1))
    np.testing.assert_array_equal(out.image, lit["color"])
    assert set(out.timings_ms) == {"bloom", "total"}  # the bloom pass ran, as for any variant


def test_dof_none_is_the_pinhole_lit_frame_bit_for_bit():
    request = _request("dof", "none", "atrium")
    out = effect("dof").render(request)
    lit, _ = LIT_COLOR.product.outputs_of(request.gpu, request.geometry, RES, (0, 1))
    np.testing.assert_array_equal(out.image, lit["color"])
    np.testing.assert_array_equal(out.extras["input"], lit["color"])
    seed = effect("dof").render(_request("dof", "seed", "atrium"))
    assert "input" not in seed.extras  # only the identity carries what it must equal


def test_shadows_none_is_the_unshadowed_frame_bit_for_bit_and_draws_no_shadow_map():
    out = effect("shadows").render(_request("shadows", "none", "atrium"))
    np.testing.assert_array_equal(out.image, out.extras["unshadowed"])
    assert "shadow_maps" not in out.timings_ms
    hard = effect("shadows").render(_request("shadows", "hard", "atrium"))
    assert "shadow_maps" in hard.timings_ms and not np.array_equal(hard.image, out.image)


def test_fur_none_is_the_bare_skin_bit_for_bit():
    request = _request("fur", "none", "torus")
    out = FUR.render(request)
    assert not np.any(out.extras["coverage"])  # no strand covers any pixel
    assert "shells" not in out.timings_ms and "fins" not in out.timings_ms
    seed = FUR.variant("seed")
    skin, _ = renderer_of(request).render(seed, seed.resolve_params(None, where="fur"), (0, 1),
                                          options=FUR.options_of(seed), skin_only=True)
    np.testing.assert_array_equal(out.image, skin[..., :3])  # the seed's own skin pass, lit alike


def test_ssao_flat_is_ao_of_one():
    out = effect("ssao").render(_request("ssao", "flat", "atrium"))
    assert np.all(out.image == 1.0)
