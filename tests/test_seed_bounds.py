"""The bounds of bloom's and DoF's variants (the seed paper's readings and fxval's improved ones) hold on the
default scene at 640x360 in both modes, and bite: each seed variant with one slip made on purpose in its GLSL
fails its own bounds (isolated), on the metrics each slip must move."""

from __future__ import annotations

import pytest

from fxval.testing import assert_passes

RES = (640, 360)
VARIANTS = {"bloom": ["seed", "seed_high_threshold", "seed_inner_weighted", "mipchain"],
            "dof": ["seed", "seed_running_mix", "seed_linear", "physical"]}
STOCK = [(e, v, m) for e, names in VARIANTS.items() for v in names for m in ("isolated", "end_to_end")]


@pytest.mark.parametrize("effect_name, variant, mode", STOCK, ids=["-".join(c) for c in STOCK])
def test_variant_meets_its_thresholds(fxval_case, effect_name, variant, mode):
    assert_passes(fxval_case(effect_name, variant, mode=mode, resolution=RES))


SLIPS = {
    # Bloom: the sum not divided by the number of taps (the normalisation the paper leaves open, dropped:
    # light), and the pixel's own colour left out (only the added light returned: the picture).
    "bloom": {"unnormalised": {"strength * added / n": "strength * added"},
              "pixel_left_out": {"return color_at(px) + strength * added / n;": "return strength * added / n;"}},
    # DoF: the mix with its arguments swapped (the neighbour kept, the pixel mixed in: a blur of nearly
    # everything nearer), and the pixel's own colour read one pixel off (a shift: structure, not energy;
    # blur discs are shift-invariant). The running mix keeps about 0.2% of the pixel's own colour, so the
    # shift does not show there; its bounds (the former seed's: no coc_error_px) all fall to the swapped mix.
    "dof": {"mix_turned_round": {"running = mix(running, color_np, w);": "running = mix(color_np, running, w);",
                                 "mix(color_cp, color_np, w)": "mix(color_np, color_cp, w)"},
            "pixel_one_off": {"vec3 color_cp = color_at(px),": "vec3 color_cp = color_at(px + ivec2(1, 0)),"}},
}
# (effect, seed variant, slip, the metrics it must fail)
SEED_BREAKS = [
    ("bloom", "seed", "unnormalised", {"relmse", "ssim", "flip", "figures.energy_ratio"}),
    ("bloom", "seed_high_threshold", "unnormalised", {"relmse"}),
    ("bloom", "seed_high_threshold", "pixel_left_out", {"ssim", "flip", "relmse"}),
    ("bloom", "seed_inner_weighted", "unnormalised", {"relmse", "figures.energy_ratio"}),
    ("bloom", "seed_inner_weighted", "pixel_left_out", {"ssim", "flip", "relmse"}),
    ("dof", "seed", "mix_turned_round", {"relmse", "flip", "figures.coc_error_px"}),
    ("dof", "seed", "pixel_one_off", {"ssim", "relmse"}),
    ("dof", "seed_linear", "mix_turned_round", {"relmse", "flip", "figures.coc_error_px"}),
    ("dof", "seed_linear", "pixel_one_off", {"ssim", "relmse"}),
    ("dof", "seed_running_mix", "mix_turned_round", {"relmse", "ssim", "flip"}),
]


@pytest.mark.parametrize("effect_name, base, slip, expected", SEED_BREAKS, ids=["-".join(b[:3]) for b in SEED_BREAKS])
def test_a_seed_variant_with_a_slip_fails_its_own_bounds(fxval_case, broken_variant, effect_name, base, slip,
                                                         expected):
    failed = broken_variant.slip_failures(fxval_case, effect_name, base, slip, SLIPS[effect_name][slip],
                                          mode="isolated", resolution=RES)
    assert expected <= failed, failed
