"""A figure that cannot be measured on a scene is reported as such, with the reason, and fails nothing.

Before, ``dof`` on a scene with fewer than 64 pixels in focus failed every bound on its focus figures
("no value"): a figure it could not measure counted against the effect.
"""

from __future__ import annotations

import json

import pytest
import tomli_w

from fxval.cache import RenderCache
from fxval.judge import Bound, judge
from fxval.run import plan, run
from fxval.scene.embedded import EMBEDDED


@pytest.fixture(scope="module")
def nothing_in_focus(tmp_path_factory):
    """The atrium with its focal plane 12 cm in front of the lens: no pixel is in focus."""
    folder = tmp_path_factory.mktemp("nothing-in-focus")
    scene = EMBEDDED["atrium"]()
    scene["name"] = "atrium_focused_at_the_lens"
    scene["camera"]["focus_distance"] = 0.12
    (folder / "scene.toml").write_text(tomli_w.dumps(scene))
    cache = RenderCache(folder / "cache")
    out = folder / "out"
    result = run(plan(["dof"], scene=str(folder / "scene.toml"), variants=["physical"], mode="isolated",
                      resolution=(160, 90)), out, cache=cache, quiet=True)
    return result.cases[0], out


def test_the_focus_figures_are_not_measurable_with_a_reason(nothing_in_focus):
    case, out = nothing_in_focus
    assert case.status != "error"
    assert set(case.not_measurable) == {"focus_ssim", "focus_relmse", "focus_flip"}
    assert case.not_measurable["focus_relmse"] == "0 pixels in focus (CoC < 2 px), at least 64 needed"
    assert "blur_relmse" in case.figures and "focus_relmse" not in case.figures
    doc = json.loads((out / "results.json").read_text())
    assert doc["cases"][0]["not_measurable"] == case.not_measurable


def test_bounds_on_them_are_not_applied_and_the_rest_judge(nothing_in_focus):
    case, _ = nothing_in_focus
    bounds = [Bound("max_figures.focus_relmse", 0.01), Bound("max_figures.blur_relmse", 1.0)]
    verdict = judge(case.metrics, case.figures, case.noise_floor, bounds, not_measurable=case.not_measurable)
    assert verdict.status == "pass"
    [skipped] = verdict.not_measurable
    assert skipped.line() == ("figures.focus_relmse: not measurable (0 pixels in focus (CoC < 2 px), at least 64 "
                              "needed), bound max_figures.focus_relmse = 0.01 not applied")
    # The same bound on a figure that is simply missing still fails: only a stated reason excuses it.
    assert judge(case.metrics, {}, case.noise_floor, bounds[:1]).status == "fail"
    # Nothing measurable at all is unjudged, never a pass.
    only = judge(case.metrics, case.figures, case.noise_floor, bounds[:1], not_measurable=case.not_measurable)
    assert only.status == "unjudged"
