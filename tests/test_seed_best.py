"""`fxval sweep --best`: the setting closest to ground truth, the declared one beside it and the ground truth."""

from __future__ import annotations

import json
import math

import pytest

from fxval.best import Point, choose_best, refined_grid
from fxval.cli import main
from fxval.effects import Param
from fxval.errors import CaseError

RES = "160x90"


def gained(broken_variant) -> str:
    """shading's blinn_phong with its direct light times ``gain``, declared at 2: the ground truth is the
    pairing's own (relMSE <= 1e-4 at gain 1), so the optimum is known to be gain = 1 and the declared
    setting is off it."""
    return broken_variant.edited("shading", "blinn_phong", "gained", {
        "vec3 spot_radiance(": "uniform float gain;\n\nvec3 spot_radiance(",
        "return brdf * irradiance;": "return gain * brdf * irradiance;",
    }, (Param("gain", 2.0, "a light gain that only gain = 1 makes right", minimum=0.0),))


def test_best_search_finds_the_known_optimum(tmp_path, monkeypatch, capsys, broken_variant):
    cache = tmp_path / "cache"
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(cache))
    name, out = gained(broken_variant), tmp_path / "best"
    status = main(["sweep", "shading", "--variant", name, "--param", "gain=0.5,0.9,1.6,3", "--best", "--refine", "2",
                   "--res", RES, "--quiet", "--out", str(out), "--threshold", f"shading/{name}:max_relmse=10"])
    assert status == 0, capsys.readouterr()
    results = json.loads((out / "results.json").read_text())
    best = results["sweep"]["best"]
    gains = [p["params"]["gain"] for p in best["points"]]
    # The grid, the declared setting (2, off the grid) and two rounds of two new midpoints each: 0.9 is the
    # grid's best; the first round (0.67, 1.2) keeps it, the second (0.78, 1.04) gets within 4% of 1.
    assert sorted(gains) == pytest.approx(sorted([0.5, 0.9, 1.6, 3, 2, math.sqrt(0.45), math.sqrt(1.44),
                                                  math.sqrt(0.9 * math.sqrt(0.45)), math.sqrt(0.9 * 1.2)]))
    assert [p["source"] for p in best["points"]].count("declared") == 1
    chosen = best["best_params"]["gain"]
    assert chosen == min(gains, key=lambda g: abs(g - 1.0)) and abs(chosen - 1.0) < 0.05
    assert best["declared_params"]["gain"] == 2.0
    # The report's cases: the declared setting and the best one, each once; relMSE far apart.
    by_gain = {c["params"]["gain"]: c for c in results["cases"]}
    assert sorted(by_gain) == sorted([2.0, chosen])
    assert by_gain[chosen]["metrics"]["relmse"] < 0.05 * by_gain[2.0]["metrics"]["relmse"]
    # Nothing rendered twice: each round after the first reads the shared reference from the cache, and
    # the report's best case is the last round's point, read back (in a tree whose shaders change while the
    # test runs, an earlier round's point may be rendered again: its cache key holds the code).
    assert all(p["timings"]["reference_cached"] for p in best["points"] if p["source"] != "grid")
    assert by_gain[chosen]["timings"]["realtime_cached"] and by_gain[chosen]["timings"]["reference_cached"]
    # The three columns, with their pictures and metrics; the ground truth's metrics are its noise floor.
    cols = best["columns"]
    assert cols["paper"]["params"]["gain"] == 2.0 and cols["best"]["params"]["gain"] == chosen
    assert cols["reference"]["metrics"] == by_gain[2.0]["noise_floor"]
    for col in cols.values():
        assert (out / col["picture"]).is_file()
    html = (out / "index.html").read_text()
    assert "<th>declared setting</th><th>best setting</th><th>ground truth</th>" in html
    assert all(f'src="{col["picture"]}"' in html for col in cols.values())
    assert f"<td>{by_gain[chosen]['metrics']['relmse']:.4g}</td>" in html
    assert "best setting of shading/gained" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--refine", "1"], "only with --best"),
    (["--best", "--refine", "9"], "from 0 to 4"),
    (["--best", "--param", "slicez=1,2"], "unknown parameter 'slicez'"),
    (["--best", "--param", "slices=0,2"], "below its minimum"),
])
def test_best_bad_input_is_one_line(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    if "--param" not in args:
        args = [*args, "--param", "slices=1,2"]
    status = main(["sweep", "ssao", "--variant", "gtao", *args, "--res", RES, "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists() and not (tmp_path / "cache").exists()


def test_best_refuses_a_users_folder_before_searching(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    status = main(["sweep", "ssao", "--variant", "gtao", "--param", "slices=1,2", "--best", "--res", RES, "--quiet",
                   "--out", str(mine)])
    err = capsys.readouterr().err
    assert status == 2 and str(mine) in err and err.count("\n") == 1, err
    assert (mine / "notes.txt").read_text() == "keep" and not (tmp_path / "cache").exists()


def point(relmse, ssim, *, floor=1e-3, status="pass", **params) -> Point:
    return Point(params, "isolated", status, {"relmse": relmse, "ssim": ssim}, {"relmse": floor}, {}, {}, "grid")


def test_choose_best_fails_closed():
    """A NaN, an infinity or an error is never the best, however good its other number looks."""
    good = point(0.5, 0.5, x=3)
    assert choose_best([point(math.nan, 1.0, x=1), point(0.01, math.inf, x=2), good,
                        point(0.0, 1.0, status="error", x=4)]) is good
    with pytest.raises(CaseError, match="no setting"):
        choose_best([point(math.nan, 0.9, x=1), point(0.1, 0.9, status="error", x=2)])


def test_choose_best_breaks_ties_within_the_noise_floor_by_ssim():
    lowest, tied_sharper, beyond = point(0.100, 0.80, x=1), point(0.1009, 0.85, x=2), point(0.1011, 0.99, x=3)
    assert choose_best([lowest, tied_sharper, beyond]) is tied_sharper  # 0.1011 is past the floor (0.001)
    assert choose_best([point(0.100, 0.80, floor=math.nan, x=1), point(0.1001, 0.99, floor=math.nan, x=2)]).params == {
        "x": 1}  # no floor: no tie but equality


def test_refined_grid_halves_around_the_best():
    declared = {"radius": Param("radius", 1.0), "samples": Param("samples", 16)}
    grid = {"radius": [0.25, 1.0, 4.0], "samples": [8, 16, 32]}
    assert refined_grid(grid, {"radius": 1.0, "samples": 8}, declared) == {
        "radius": [0.5, 1.0, 2.0], "samples": [8.0, 11.0]}  # geometric midpoints; an edge keeps its side
    assert refined_grid({"bias": [0.0, 0.02]}, {"bias": 0.0}, {"bias": Param("bias", 0.02)}) == {"bias": [0.0, 0.01]}


# ---- the regression bounds of the seed paper's failure-case scenes (issue 19) ---------------------------

FAILURE_SCENES = {"dof": "atrium_far_focus", "bloom": "sunlit_window"}
DEFAULT_RUN_FAILURE_SCENES = {**{e: (s,) for e, s in FAILURE_SCENES.items()}, "fur": ("fur_cube", "fur_tetra")}
FAILURE_RES = (320, 180)
FAILURE_VARIANTS = [(e, v, m) for e, names in (("dof", ["seed", "seed_running_mix", "seed_linear", "physical"]),
                                               ("bloom", ["seed", "seed_high_threshold", "seed_inner_weighted",
                                                          "mipchain"]))
                    for v in names for m in ("isolated", "end_to_end")]


@pytest.mark.parametrize("effect_name, variant, mode", FAILURE_VARIANTS, ids=["-".join(c) for c in FAILURE_VARIANTS])
def test_variant_meets_its_failure_scene_bounds(fxval_case, effect_name, variant, mode):
    from fxval.testing import assert_passes

    case = fxval_case(effect_name, variant, FAILURE_SCENES[effect_name], mode=mode, resolution=FAILURE_RES)
    assert {"max_relmse", "min_ssim", "max_flip"} <= set(case.thresholds), case.thresholds  # its own, not none
    assert_passes(case)


# (effect, variant, the slip of tests/test_seed_bounds.py or one of these, what it must fail on the failure scene
# under the variant's own bounds there). At a far focus plane the seed's depth-buffer distances are tiny, so
# it hardly blurs (max_radius 2 changes nothing): its mix turned round then moves FLIP alone (its relMSE even
# improves, 0.0090 -> 0.0073), and a blur too small shows as the CoC error only.
MORE_SLIPS = {
    # The blur extent a quarter of what it should be (as if counted in a quarter-resolution buffer's pixels).
    "extent_quartered": {"* blur_scale), max_radius);": "* blur_scale * 0.25), max_radius);"},
    # physical's circle of confusion taken as the radius where it is the diameter (tests/test_dof.py's).
    "coc_as_radius": {"float radius_q = 0.5 * max(": "float radius_q = 1.0 * max("},
}
FAILURE_BREAKS = [
    ("dof", "seed", "mix_turned_round", {"flip"}),
    ("dof", "seed", "pixel_one_off", {"ssim", "relmse"}),
    ("dof", "seed", "extent_quartered", {"figures.coc_error_px"}),
    ("dof", "seed_linear", "mix_turned_round", {"figures.coc_error_px"}),
    ("dof", "seed_linear", "pixel_one_off", {"ssim", "relmse", "flip"}),
    ("dof", "seed_running_mix", "mix_turned_round", {"relmse", "ssim", "flip"}),
    ("dof", "seed_running_mix", "extent_quartered", {"figures.coc_error_px"}),
    ("dof", "physical", "coc_as_radius", {"relmse", "ssim", "flip", "figures.coc_error_px", "figures.focus_relmse"}),
    ("bloom", "seed", "unnormalised", {"relmse", "ssim", "flip", "figures.energy_ratio"}),
    ("bloom", "seed_high_threshold", "unnormalised", {"relmse", "figures.energy_ratio"}),
    ("bloom", "seed_high_threshold", "pixel_left_out", {"ssim", "flip"}),
    ("bloom", "seed_inner_weighted", "unnormalised", {"relmse", "figures.energy_ratio"}),
    ("bloom", "seed_inner_weighted", "pixel_left_out", {"ssim", "flip", "relmse"}),
]


@pytest.mark.parametrize("effect_name, base, slip, expected", FAILURE_BREAKS, ids=["-".join(b[:3]) for b in FAILURE_BREAKS])
def test_failure_scene_bounds_bite(fxval_case, broken_variant, effect_name, base, slip, expected):
    from test_seed_bounds import SLIPS

    edits = MORE_SLIPS.get(slip) or SLIPS[effect_name][slip]
    failed = broken_variant.slip_failures(fxval_case, effect_name, base, slip, edits, scene=FAILURE_SCENES[effect_name],
                                          mode="isolated", resolution=FAILURE_RES)
    assert expected <= failed, failed


def test_mipchain_too_short_fails_its_failure_scene_bounds(fxval_case):
    """Two levels of the pyramid: no wide halo around the window's sun."""
    from fxval.testing import failed_metrics

    case = fxval_case("bloom", "mipchain", "sunlit_window", mode="isolated", resolution=FAILURE_RES,
                      params={"levels": 2})
    failed = failed_metrics(case)
    assert {"relmse", "ssim", "flip", "figures.hdr_flip"} <= failed, failed


def test_the_default_run_has_the_failure_scenes_next_to_the_default_one():
    """Before: plan() put each effect on its default scene only, so no run met the paper's failure cases."""
    from fxval.effects import effect
    from fxval.run import plan

    for effect_name, scenes in DEFAULT_RUN_FAILURE_SCENES.items():
        eff = effect(effect_name)
        planned = {(c.variant, c.scene, c.mode) for c in plan([effect_name])}
        assert planned == {(v, s, m) for v in eff.variants for s in (eff.default_scene, *scenes) for m in eff.modes}
        given = eff.default_scene  # a given scene is the only one
        assert {c.scene for c in plan([effect_name], scene=given)} == {given}
