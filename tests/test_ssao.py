"""SSAO against ray-traced ambient occlusion: the ground truth on an analytic case, every variant's
thresholds in both modes, and broken variants that fail them."""

from __future__ import annotations

import numpy as np
import pytest

from fxval.effects import effect
from fxval.testing import assert_passes, failed_metrics, failure_lines, judged_as

RES = (640, 360)  # the resolution the thresholds were measured at


def test_ground_truth_matches_the_analytic_sphere_over_a_plane():
    """A point on a plane beside a sphere of radius R, centre at distance d, wholly above the horizon:
    AO = 1 - (R/d)^2 cos(theta), theta between the normal and the direction to the centre (r infinite)."""
    from fxval.mitsuba_env import mitsuba
    from fxval.reference.ao import INTEGRATOR, register

    mi = mitsuba()
    import drjit as dr

    register()
    radius, centre = 0.5, np.array([1.0, 1.2, 0.3])
    scene = mi.load_dict({
        "type": "scene",
        "plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], -90).scale(20)},
        "ball": {"type": "sphere", "center": centre.tolist(), "radius": radius},
    })
    integrator = mi.load_dict({"type": INTEGRATOR, "radius": 1e6})
    n = 1 << 20
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(7, n)
    # Every ray hits the plane at the origin, from the side away from the sphere.
    origin = np.array([-1.0, 1.0, 0.0])
    direction = -origin / np.linalg.norm(origin)
    ray = mi.Ray3f(mi.Point3f(*[dr.full(mi.Float, float(v), n) for v in origin]),
                   mi.Vector3f(*[dr.full(mi.Float, float(v), n) for v in direction]))
    _, valid, aovs = integrator.sample(scene, sampler, ray)
    ao = float(np.mean(np.array(aovs[0])))
    assert bool(dr.all(valid))
    d = float(np.linalg.norm(centre))
    expected = 1 - (radius / d) ** 2 * (centre[1] / d)
    assert abs(ao - expected) < 3e-3, (ao, expected)  # standard error ~2.6e-4 at 2^20 samples
    # The radius limits the rays: with r shorter than the gap to the sphere, nothing occludes.
    short = mi.load_dict({"type": INTEGRATOR, "radius": d - radius - 0.05})
    sampler.seed(8, n)
    _, _, aovs = short.sample(scene, sampler, ray)
    assert float(np.min(np.array(aovs[0]))) == 1.0


@pytest.mark.parametrize("mode", ["isolated", "end_to_end"])
@pytest.mark.parametrize("variant", sorted(effect("ssao").variants))
def test_variant_meets_its_thresholds(fxval_case, variant, mode):
    case = fxval_case("ssao", variant, mode=mode, resolution=RES)
    assert_passes(case)
    assert case.noise_floor["ssim"] >= 0.98  # the ground truth is converged enough to judge by SSIM


def test_isolated_ranking_on_atrium(fxval_case):
    """The issue's expectation: hemisphere beats the seed (sphere), gtao beats both (isolated, by relMSE and FLIP)."""
    rows = {v: fxval_case("ssao", v, mode="isolated", resolution=RES).metrics for v in ("seed", "hemisphere", "gtao")}
    for metric in ("relmse", "flip"):
        assert rows["gtao"][metric] < rows["hemisphere"][metric] < rows["seed"][metric], (metric, rows)
    assert rows["hemisphere"]["ssim"] > rows["seed"]["ssim"]


def _judged_as(case, variant):
    return judged_as(case, variant)


def test_hemisphere_without_range_check_fails(fxval_case, broken_variant):
    # Without its range check, occluders far in front of the surface (a column before a wall) darken it.
    name = broken_variant.edited("ssao", "hemisphere", "no_range_check", {
        "float range = smoothstep(0.0, 1.0, radius / abs(-P.z - scene_depth));": "float range = 1.0;"})
    case = _judged_as(fxval_case("ssao", name, mode="isolated", resolution=RES), "hemisphere")
    lines = failure_lines(case)
    assert failed_metrics(case) == {"relmse", "ssim", "figures.mean_bias"}, lines
    with pytest.raises(AssertionError):
        assert_passes(case)


def test_gtao_with_the_wrong_radius_fails(fxval_case):
    case = fxval_case("ssao", "gtao", mode="isolated", resolution=RES, params={"radius": 3.0})
    assert failed_metrics(case) == {"relmse", "ssim", "figures.mean_bias"}
    with pytest.raises(AssertionError, match="figures.mean_bias"):
        assert_passes(case)


# The seed's SSAO and the paper's fixes one at a time (issue 19), each broken on purpose: every regression
# bound of each variant is shown to bite.
SPHERE_COUNTED_TWICE = {"return 1.0 - occluded / float(samples);":  # each hidden point counted twice
                        "return 1.0 - 2.0 * occluded / float(samples);"}
HALF_SPHERE_ABOUT_THE_VIEW_AXIS = {"+ z * N;": "+ z * vec3(0.0, 0.0, 1.0);"}  # not about the normal


@pytest.mark.parametrize("base, edits", [
    ("seed", SPHERE_COUNTED_TWICE), ("seed_blur", SPHERE_COUNTED_TWICE),
    ("half_sphere", HALF_SPHERE_ABOUT_THE_VIEW_AXIS), ("half_sphere_blur", HALF_SPHERE_ABOUT_THE_VIEW_AXIS),
    ("half_sphere_cosine", HALF_SPHERE_ABOUT_THE_VIEW_AXIS), ("half_sphere_range", HALF_SPHERE_ABOUT_THE_VIEW_AXIS),
])
def test_seed_and_its_fixes_broken_fail(fxval_case, broken_variant, base, edits):
    name = broken_variant.edited("ssao", base, f"{base}_broken", edits)
    case = judged_as(fxval_case("ssao", name, mode="isolated", resolution=RES), base)
    assert failed_metrics(case) == {"relmse", "ssim", "figures.mean_bias"}, failure_lines(case)


def test_each_fix_alone_on_atrium(fxval_case):
    """The paper's half sphere alone removes most of the seed's darkening of flat surfaces (its mean bias);
    its blur alone leaves the bias as it was (it only smooths the noise)."""
    rows = {v: fxval_case("ssao", v, mode="isolated", resolution=RES)
            for v in ("seed", "seed_blur", "half_sphere", "half_sphere_blur")}
    bias = {v: c.figures["mean_bias"] for v, c in rows.items()}
    assert abs(bias["half_sphere"]) < 0.5 * abs(bias["seed"]), bias
    assert bias["seed_blur"] == pytest.approx(bias["seed"], abs=0.01), bias
    assert rows["seed_blur"].metrics["ssim"] > rows["seed"].metrics["ssim"]
    assert rows["half_sphere_blur"].metrics["ssim"] > rows["half_sphere"].metrics["ssim"]
