"""Regression bounds from approved baselines of metrics (issue 14): fxval approve --metrics, pytest
--fxval-approve, and the stock constants as the approved bounds of the embedded scenes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parent / "example_project"
RUN = ["run", "--effects", "shading", "--variants", "studio_phong", "--scene", "studio.toml", "--res", "64x36",
       "--quiet"]


@pytest.fixture
def project(tmp_path, monkeypatch):
    """The example project without its thresholds: its variant on its scene has no bound until approved."""
    root = tmp_path / "project"
    shutil.copytree(EXAMPLE, root, ignore=shutil.ignore_patterns("__pycache__", ".pytest_cache"))
    pyproject = root / "pyproject.toml"
    pyproject.write_text(pyproject.read_text().replace('thresholds = "fxval-thresholds.toml"\n',
                                                       'baselines = "approved"\n'))
    monkeypatch.chdir(root)
    yield root
    from fxval.effects import unregister_variant

    unregister_variant("shading", "studio_phong")  # registered in this process by fxval.cli.main


def _cases(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["cases"]


def test_approve_metrics_then_judge_worse_and_improved(project, tmp_path, capsys):
    from fxval.cli import main

    assert main([*RUN, "--out", str(tmp_path / "r0")]) == 1  # nothing approved: unjudged
    assert _cases(tmp_path / "r0")[0]["status"] == "unjudged"
    assert main(["approve", "--metrics", "shading", "studio_phong", "--scene", "studio.toml", "--res", "64x36",
                 "--quiet"]) == 0
    path = project / "approved" / "approved-metrics.json"
    text = path.read_text()
    doc = json.loads(text)
    [(key, entry)] = doc["cases"].items()
    assert text == json.dumps(doc, indent=2, sort_keys=True) + "\n"  # sorted, diff-friendly
    assert key.startswith("shading/studio_phong/defaults/studio@") and key.endswith("/end_to_end/64x36/draft/llvmpipe") \
        or "/end_to_end/64x36/draft/" in key
    assert entry["fxval_version"] and entry["approved_at"] and entry["scene_digest"]
    assert set(entry["metrics"]) == {"relmse", "rmse", "flip", "ssim"} and entry["metrics"]["relmse"]["noise_floor"] > 0
    # Judged by it now: passes, with kind, source and the approved value.
    assert main([*RUN, "--out", str(tmp_path / "r1")]) == 0
    [case] = _cases(tmp_path / "r1")
    assert case["status"] == "pass"
    assert {(c["kind"], c["source"]) for c in case["checks"]} == {("regression", "approved file")}
    relmse = next(c for c in case["checks"] if c["metric"] == "relmse")
    assert relmse["approved"] == entry["metrics"]["relmse"]["value"]
    html = (tmp_path / "r1" / "index.html").read_text()
    assert "<th>kind</th><th>source</th>" in html and "approved file" in html
    # Worse: the GLSL's Lambert term twice too bright fails, naming the approved value.
    glsl = project / "glsl" / "studio_phong.glsl"
    good = glsl.read_text()
    glsl.write_text(good.replace("s.albedo / PI", "s.albedo * 2.0 / PI"))
    capsys.readouterr()
    assert main([*RUN, "--out", str(tmp_path / "r2")]) == 1
    [case] = _cases(tmp_path / "r2")
    assert case["status"] == "fail" and any("approved" in f and "relmse" in f for f in case["failures"])
    # Clearly better than approved (the approved relmse made ten times worse): improved, with the command.
    glsl.write_text(good)
    entry["metrics"]["relmse"]["value"] *= 10
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    capsys.readouterr()
    assert main([*RUN, "--out", str(tmp_path / "r3")]) == 0
    out = capsys.readouterr().out
    assert "improved" in out and "fxval approve --metrics shading studio_phong --scene studio.toml" in out
    assert next(c for c in _cases(tmp_path / "r3")[0]["checks"] if c["metric"] == "relmse")["outcome"] == "improved"


def test_a_baseline_is_per_scene_and_resolution(project, tmp_path):
    from fxval.cli import main

    assert main(["approve", "--metrics", "shading", "studio_phong", "--scene", "studio.toml", "--res", "64x36",
                 "--quiet"]) == 0
    assert main([*RUN, "--out", str(tmp_path / "a")]) == 0
    other_res = [a if a != "64x36" else "80x45" for a in RUN]
    assert main([*other_res, "--out", str(tmp_path / "b")]) == 1
    assert _cases(tmp_path / "b")[0]["status"] == "unjudged"
    other_scene = ["run", "--effects", "shading", "--variants", "studio_phong", "--scene", "calibration",
                   "--res", "64x36", "--quiet", "--out", str(tmp_path / "c")]
    assert main(other_scene) == 1 and _cases(tmp_path / "c")[0]["status"] == "unjudged"


APPROVE_TEST = """
from fxval.testing import assert_passes

def test_studio(fxval_case):
    assert_passes(fxval_case("shading", "studio_phong", "studio.toml", resolution=(64, 36)))
"""


def test_pytest_approve_records_fxval_case_metrics(project, pytester):
    for item in project.iterdir():
        target = pytester.path / item.name
        if item.name != "test_studio_phong.py":
            shutil.copytree(item, target) if item.is_dir() else shutil.copy(item, target)
    pytester.makepyfile(test_approve=APPROVE_TEST)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*no bounds apply to shading-studio_phong-studio-end_to_end*approve a baseline*"])
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-rs", "--fxval-approve")
    r.assert_outcomes(skipped=1)  # it approved, it checked nothing
    r.stdout.fnmatch_lines(["SKIPPED*approved"])
    assert (pytester.path / "approved" / "approved-metrics.json").is_file()
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    r.assert_outcomes(passed=1)


def test_stock_cases_are_judged_at_640x360_and_320x180_only(tmp_path):
    """The stock constants are the regression bounds of the embedded scenes, by mode and resolution."""
    from fxval.config import stock_bounds
    from fxval.run import plan

    for res in ((640, 360), (320, 180)):
        for case in plan(resolution=res):
            bounds = stock_bounds(case, case.scene)
            assert bounds, (case, res)
            assert all(b.source == "effect default" for b in bounds)
    for case in plan(resolution=(160, 90)):
        kinds = {b.kind for b in stock_bounds(case, case.scene)}
        assert kinds <= {"accuracy"}, case  # only a claim that holds everywhere (shading's)
    [shading] = plan(["shading"], resolution=(160, 90))
    assert {(b.name, b.value, b.kind) for b in stock_bounds(shading, "calibration")} == {
        ("max_relmse", 1e-4, "accuracy"), ("min_ssim", 0.995, "accuracy")}
    # A user's scene file is not the embedded scene, whatever it is called (here: the atrium itself).
    import tomli_w

    from fxval.scene.embedded import EMBEDDED

    path = tmp_path / "atrium.toml"
    path.write_text(tomli_w.dumps(EMBEDDED["atrium"]()))
    [bloom] = plan(["bloom"], variants=["seed"], mode="isolated", scene=str(path))
    assert stock_bounds(bloom, "atrium") == []


def test_the_ssim_tolerance_is_on_its_dissimilarity():
    """SSIM is a similarity: both terms of its tolerance are on 1 - SSIM, as the other metrics' are on an
    error. 5% of an SSIM of 0.99 would be 0.05 of slack, five times its whole dissimilarity."""
    from fxval.approved import tolerance

    assert tolerance("ssim", 0.99, 0.999) == pytest.approx(2 * 0.001 + 0.05 * 0.01)
    assert tolerance("ssim", 0.99, None) == pytest.approx(0.05 * 0.01)
    assert tolerance("relmse", 1e-3, 1e-5) == pytest.approx(2 * 1e-5 + 0.05 * 1e-3)
    assert tolerance("figures.energy_ratio", 1.0, None) == pytest.approx(0.05 + 0.001)


def test_the_stock_320x180_ssim_bounds_are_the_formula_of_their_measurement():
    """Each stock min_ssim at 320x180 that says what it was approved from ("measured A, noise floor S") is
    fxval.approved's bound A - tolerance, rounded down to 3 digits: below it, and by less than a unit of
    the third digit."""
    import math
    import re

    from fxval.approved import tolerance

    realtime = Path(__file__).parent.parent / "realtime"
    found = 0
    for path in sorted(realtime.glob("*/thresholds.toml")):
        table = None
        for line in path.read_text().splitlines():
            if line.startswith("["):
                table = line
            m = re.match(r"min_ssim = ([0-9.e-]+)  # measured ([0-9.]+), noise floor ([0-9.]+)$", line)
            if m and '"320x180"' in table:
                bound, a, s = (float(v) for v in m.groups())
                exact = a - tolerance("ssim", a, s)
                digit = 10 ** (math.floor(math.log10(exact)) - 2)
                # the comment's values are rounded: half a unit of their last digits, through the formula
                # (a value with no decimal point, e.g. a noise floor of 1, is scripts/seed_at_best.py's %.4g)
                half = [0.5 * 10 ** (-len(v.partition(".")[2]) if "." in v else len(v) - 4) for v in m.groups()[1:]]
                slop = half[0] * (1 + 0.05) + 2 * half[1] + 1e-12
                assert exact - digit - slop < bound <= exact + slop, (path.parent.name, table, bound, exact)
                found += 1
    assert found >= 20


def test_the_tighter_ssim_bound_bites(fxval_case, broken_variant):
    """Hard shadows with a little noise on their lit samples (zero-mean, +-25%): at 320x180 the stock
    min_ssim of `hard` (0.995, the margin on 1 - SSIM) fails it, where the margin of 5% of the SSIM itself
    (0.94, as before) let it pass; its relMSE stays within its own bound."""
    import re

    from fxval.approved import K_NOISE, MARGIN
    from fxval.testing import failed_metrics, judged_as

    name = broken_variant.edited("shadows", "hard", "noisy_lit", {
        "    return texture(shadow_map, vec3(uv, uvz.z));":
            "    float j = fract(sin(dot(gl_FragCoord.xy, vec2(12.9898, 78.233))) * 43758.5453);\n"
            "    return texture(shadow_map, vec3(uv, uvz.z)) * (1.0 + 0.5 * (j - 0.5));"})
    case = judged_as(fxval_case("shadows", name, resolution=(320, 180)), "hard")
    failed = failed_metrics(case)
    assert "ssim" in failed and "relmse" not in failed, case.failures
    table = (Path(__file__).parent.parent / "realtime" / "shadows" / "thresholds.toml").read_text()
    a, s = (float(v) for v in re.search(r'\[hard\.atrium\.end_to_end\."320x180"\][^\[]*?min_ssim = [0-9.]+  '
                                        r"# measured ([0-9.]+), noise floor ([0-9.]+)", table).groups())
    old_bound = a - (K_NOISE * (1 - s) + MARGIN * a)  # the former tolerance, 5% of the SSIM itself
    assert case.metrics["ssim"] > old_bound + 0.01, (case.metrics["ssim"], old_bound)
