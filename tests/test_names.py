"""Whatever a scene, material, mesh, light or variant is called, fxval writes only inside the folders it was
given, and the report's viewer loads the images (issue 12: "my studio" left the viewer at "Loading").

The runs are the real command line in a subprocess, on small images.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from fxval.names import MAX_LENGTH, safe_filename

SAFE = re.compile(r"^[A-Za-z0-9._-]+$")
# Each of these broke something: a path out of the folder, a folder in the folder, a name no file system
# takes, a path quoted in one place and not the other, non-ASCII, NUL (TOML only has it as an escape).
NAMES = ["../../evil", "a/b", "my studio", "L" * 300, "na\u00efve \u2603", "nul\u0000here"]
FXVAL = [sys.executable, "-m", "fxval.cli"]


def _no_constant(name):
    raise AssertionError(f"results are not strict JSON: {name}")


# --------------------------------------------------------------------------
# safe_filename
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["calibration", "shading-blinn_phong-calibration-end_to_end", "Spot.001",
                                  "a_b-c.d", "x" * MAX_LENGTH])
def test_a_safe_name_is_kept(name):
    assert safe_filename(name) == name


@pytest.mark.parametrize("name", [*NAMES, "", ".", "..", ".hidden", "a/../b", "/abs", "C:\\x", "NUL", "con.txt",
                                  "trailing.", "a\\b", "x" * (MAX_LENGTH + 1), "caf\u00e9", "\u0000",
                                  "a-0123abcd"])
def test_any_other_name_becomes_a_slug_and_a_hash(name):
    safe = safe_filename(name)
    assert SAFE.match(safe), safe
    assert 0 < len(safe) <= MAX_LENGTH
    assert not safe.startswith(".") and not safe.endswith(".") and safe not in (".", "..")
    assert safe != name and re.search(r"-[0-9a-f]{8}$", safe)
    assert safe_filename(name) == safe  # the same name, the same file name


def test_distinct_names_never_share_a_file_name():
    names = set(NAMES) | {"my studio", "my_studio", "my  studio", "my/studio", "My studio", "my studio ",
                          "L" * 300 + "x", "L" * 301, "a-0123abcd", safe_filename("a-0123abcd")}
    names |= {f"scene {i}" for i in range(500)} | {f"scene_{i}" for i in range(500)}
    names |= {safe_filename(n) for n in list(names)}  # a name that is another's file name
    files = [safe_filename(n) for n in names]
    assert len(set(files)) == len(names)


def test_baseline_names_are_safe_and_unchanged_for_safe_names():
    from fxval.baselines import baseline_name

    assert baseline_name("shading", "blinn_phong", "calibration", (320, 180)) == "shading-blinn_phong-calibration-320x180"
    for name in NAMES:
        stem = baseline_name("shading", "blinn_phong", name, (320, 180))
        assert SAFE.match(stem) and len(stem) <= 120, stem


# --------------------------------------------------------------------------
# A real run of a scene with such names
# --------------------------------------------------------------------------


STUDIO = Path(__file__).parent / "example_project" / "studio.toml"


def weird_scene(scene_name: str) -> str:
    """The example project's studio with every name (scene, lights, materials, meshes) from NAMES."""
    rot = NAMES[NAMES.index(scene_name):] + NAMES[:NAMES.index(scene_name)] if scene_name in NAMES else NAMES
    light_a, light_b, mat_a, mat_b, mesh_a, mesh_b = (rot * 2)[1:7]
    scene = tomllib.loads(STUDIO.read_text())
    scene.update(name=scene_name, description="names that are not file names")
    for light, name in zip(scene["lights"], (light_a, light_b), strict=True):
        light["name"] = name
    materials = dict(zip((mat_a, mat_b), scene["materials"].values(), strict=True))
    for mesh, name, material in zip(scene["meshes"], (mesh_a, mesh_b), materials, strict=True):
        mesh.update(name=name, material=material)
    scene["materials"] = materials
    return tomli_w.dumps(scene)


def snapshot(root: Path) -> dict[str, tuple]:
    """Every path under ``root``: a folder as such (its time changes with its entries), anything else with
    its kind, size and modification time."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[str((Path(dirpath) / name).relative_to(root))] = ("folder",)
        for name in filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_mode >> 12, st.st_size, st.st_mtime_ns)
    return out


def changed(before: dict, after: dict) -> set[str]:
    return {p for p in set(before) | set(after) if before.get(p) != after.get(p)}


def _inside(path: str, *folders: str) -> bool:
    parts = Path(path).parts
    return any(parts[:len(Path(f).parts)] == Path(f).parts for f in folders)


@pytest.mark.parametrize("scene_name", NAMES, ids=["dotdot", "slash", "space", "long", "unicode", "nul"])
def test_a_run_writes_only_into_out_and_the_cache(tmp_path, scene_name):
    work = tmp_path / "a" / "b" / "c"  # deep enough that '../../' of any folder fxval makes stays in tmp_path
    work.mkdir(parents=True)
    (work / "that.toml").write_text(weird_scene(scene_name), encoding="utf-8")
    before = snapshot(tmp_path)
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([*FXVAL, "run", "--scene", "that.toml", "--effects", "shading", "--res", "64x36",
                        "--out", "OUT", "--quiet"], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr
    assert "Traceback" not in r.stderr + r.stdout
    outside = {p for p in changed(before, snapshot(tmp_path)) if not _inside(p, "a/b/c/OUT", "cache")}
    assert outside == set(), f"written outside --out and the cache: {sorted(outside)}"

    out = work / "OUT"
    results = json.loads((out / "results.json").read_text(), parse_constant=_no_constant)
    [case] = results["cases"]
    assert case["scene"] == scene_name  # the name itself is kept, only file names are made safe
    assert case["status"] in ("pass", "fail"), case["error"]
    for rel in case["images"].values():
        path = (out / rel).resolve()
        assert path.is_file() and path.is_relative_to(out.resolve()), rel
        assert all(SAFE.match(part) for part in Path(rel).parts), rel
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "\u0000" not in html


def test_a_baseline_of_such_a_scene_stays_in_its_folder(tmp_path):
    from fxval.baselines import approve, check

    scene = tmp_path / "scenes" / "that.toml"
    scene.parent.mkdir()
    scene.write_text(weird_scene("../../evil"), encoding="utf-8")
    folder = tmp_path / "x" / "y" / "baselines"
    folder.parent.mkdir(parents=True)
    before = snapshot(tmp_path)
    exr = approve(folder, "shading", "blinn_phong", str(scene), (64, 36))
    outside = {p for p in changed(before, snapshot(tmp_path)) if not _inside(p, "x/y/baselines")}
    assert outside == set(), sorted(outside)
    assert exr.parent == folder and SAFE.match(exr.name)
    json.loads(exr.with_suffix(".json").read_text(), parse_constant=_no_constant)
    assert check(folder, "shading", "blinn_phong", str(scene), (64, 36)).passed


# --------------------------------------------------------------------------
# The viewer in a browser
# --------------------------------------------------------------------------


def _open(browser, index: Path):
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    page.errors = []
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
    page.goto(index.as_uri())
    return page


def _wait_ready(page, section_id: str):
    from fxval.browser import open_viewer

    viewer = open_viewer(page, section_id)
    assert not viewer.locator(".status").is_visible()  # no "Loading the images..." left
    return viewer


def test_viewer_of_a_scene_called_my_studio_loads(tmp_path, browser):
    work = tmp_path / "work"
    work.mkdir()
    (work / "studio.toml").write_text(weird_scene("my studio"), encoding="utf-8")
    env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")}
    r = subprocess.run([*FXVAL, "run", "--scene", "studio.toml", "--effects", "shading", "--res", "96x54",
                        "--out", "OUT", "--quiet"], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr
    page = _open(browser, work / "OUT" / "index.html")
    viewer = _wait_ready(page, "shading-blinn_phong-my studio-end_to_end")
    shot = viewer.locator('canvas[data-role="main"]').screenshot()
    from PIL import Image
    import io

    pixels = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).astype(float)
    assert pixels.std() > 5  # the scene is on screen, not a blank canvas
    assert page.errors == []
    page.close()


def test_viewer_loads_paths_that_need_url_encoding(tmp_path, browser):
    """A report of paths with spaces, '#', '%' and non-ASCII (an older run's, or one made by hand): the
    viewer asks for each script by its encoded URL and finds its data under the path as written."""
    from fxval.report import write_report
    from fxval.results import CaseResult, RunResult
    from fxval.viewdata import write_view

    rel = "cases/my studio #1 100% na\u00efve \u2603"
    (tmp_path / rel).mkdir(parents=True)
    img = np.linspace(0.0, 1.0, 24 * 32 * 3, dtype=np.float32).reshape(24, 32, 3)
    images = {"reference_view": f"{rel}/reference.view.js", "realtime_view": f"{rel}/realtime.view.js",
              "error_view": f"{rel}/flip.view.js"}
    write_view(tmp_path / images["reference_view"], images["reference_view"], img)
    write_view(tmp_path / images["realtime_view"], images["realtime_view"], img * 0.5)
    write_view(tmp_path / images["error_view"], images["error_view"], img[..., 0], encoding="unorm8")
    case = CaseResult(effect="shading", variant="v", scene="my studio #1", mode="end_to_end", resolution=(32, 24),
                      quality="draft", params={}, mask=None, mask_fraction=1.0,
                      metrics={"ssim": 0.9, "psnr": 30.0, "rmse": 0.1, "relmse": 0.01, "flip": 0.1},
                      noise_floor={}, thresholds={}, failures=[], passed=True, images=images,
                      timings={"realtime_ms": {"total": 1.0}, "reference_s": 1.0})
    write_report(tmp_path, RunResult(environment={}, cases=[case]))
    page = _open(browser, tmp_path / "index.html")
    _wait_ready(page, case.case_id)
    assert page.errors == []
    page.close()
