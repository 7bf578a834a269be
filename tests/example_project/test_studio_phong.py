"""The user's test: their own shading variant against Mitsuba's ground truth, on their own scene."""

from pathlib import Path

from fxval.testing import assert_passes

SCENE = str(Path(__file__).parent / "studio.toml")


def test_studio_phong_matches_ground_truth(fxval_case):
    result = fxval_case("shading", "studio_phong", SCENE, resolution=(320, 180))
    assert_passes(result)
