"""Bad input reaches the user as one line on stderr and exit status 2, and writes nothing.

The contract (see ``fxval.cli``): exactly one stderr line starting ``fxval: error: `` that names the file,
key or value and what is wrong; exit status 2; no traceback; the ``--out`` folder is not created and no
staging folder (``.OUT.*``) is left beside it. Each case runs the real CLI in a subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.cache import RenderCache
from scene_texts import scene_toml

EXIT_BAD_INPUT = 2

# One camera, one spotlight, one material, one sphere: the smallest valid scene. Bad scenes are derived
# from it by replacing one line (see ``_scene``), so each test changes exactly one thing.
VALID_SCENE = scene_toml("tiny", description="one sphere under one spotlight")


def _scene(old: str | None = None, new: str | None = None) -> str:
    if old is None:
        return VALID_SCENE
    assert VALID_SCENE.count(old) == 1, old
    return VALID_SCENE.replace(old, new)


def _file_mesh(file: str) -> str:
    return _scene('shape = "sphere"\nradius = 1.0\nsubdivisions = 2\n', f'shape = "file"\nfile = "{file}"\n')


def _texture(file: str) -> str:
    return _scene("albedo = [0.7, 0.2, 0.2]", f'albedo_texture = "{file}"')


def _snapshot(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` (but the render cache, a folder fxval is given) with its kind, size and
    modification time."""
    out = {}
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if rel.parts[0] == "cache":
            continue
        st = path.lstat()
        out[str(rel)] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out


def _run(tmp_path: Path, *args: str, env: dict | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in a subprocess, run in ``cwd`` (default ``tmp_path``); ``.changed`` lists the paths under
    ``tmp_path`` (but the cache) that the run created, removed or modified."""
    full_env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), **(env or {})}
    before = _snapshot(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "fxval.cli", *args], capture_output=True, text=True, env=full_env, timeout=120,
        cwd=cwd or tmp_path,
    )
    after = _snapshot(tmp_path)
    proc.changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    return proc


def _run_case(tmp_path: Path, *, scene: str = "scene.toml", effects: str = "shading", res: str = "64x36",
              extra: tuple[str, ...] = (), env: dict | None = None, cwd: Path | None = None
              ) -> subprocess.CompletedProcess:
    out = tmp_path / "out"
    return _run(tmp_path, "run", "--scene", scene, "--effects", effects, f"--res={res}", "--out", str(out),
                "--quiet", *extra, env=env, cwd=cwd)


def _write_scene(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _assert_bad_input(tmp_path: Path, proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The one-line, exit-2, nothing-written contract; returns the message (without the prefix)."""
    detail = f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert proc.returncode == EXIT_BAD_INPUT, detail
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, detail
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, detail
    assert lines[0].startswith("fxval: error: "), detail
    message = lines[0][len("fxval: error: "):]
    for needle in needles:
        assert needle.lower() in message.lower(), f"{needle!r} not in {message!r}"
    out = tmp_path / "out"
    assert not out.exists(), f"{out} was written"
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith(".fxval-stage-")]
    assert not left, f"staging folder left: {left}"
    assert not getattr(proc, "changed", []), f"changed outside the cache: {proc.changed}"
    return message


# ---- the positive control -------------------------------------------------------------------------------


def test_valid_scene_runs(tmp_path):
    path = _write_scene(tmp_path, VALID_SCENE)
    proc = _run_case(tmp_path, scene=str(path))
    assert proc.returncode in (0, 1), f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert len(results["cases"]) == 1
    assert not list(tmp_path.glob(".out.*"))


# ---- scene files ----------------------------------------------------------------------------------------


def test_malformed_toml(tmp_path):
    path = _write_scene(tmp_path, _scene("fov = 40.0", "fov = = 40.0"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "malformed TOML")


def test_unknown_key(tmp_path):
    path = _write_scene(tmp_path, _scene("fov = 40.0", "fvo = 40.0"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'camera.fvo'", "unknown key")


def test_wrong_type(tmp_path):
    path = _write_scene(tmp_path, _scene("fov = 40.0", 'fov = "wide"'))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'camera.fov'", "'wide'")


def test_fov_out_of_range(tmp_path):
    path = _write_scene(tmp_path, _scene("fov = 40.0", "fov = 200.0"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'camera.fov'", "180", "200")


def test_negative_light_intensity(tmp_path):
    path = _write_scene(tmp_path, _scene("intensity = [20.0, 20.0, 20.0]", "intensity = [20.0, -1.0, 20.0]"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path),
                      "'lights[0].intensity[1]'", "greater than or equal to 0", "-1")


def test_spotlight_without_direction(tmp_path):
    # Caught late, this made NaN pixels (and a numpy warning) after both renders had run.
    path = _write_scene(tmp_path, _scene("target = [0.0, 0.0, 0.0]\nintensity", "target = [0.0, 1.0, 4.0]\nintensity"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'lights[0]'",
                      "target equals position")


def test_missing_scene_file(tmp_path):
    path = tmp_path / "absent.toml"
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "not found")


# ---- names on the command line --------------------------------------------------------------------------


def test_unknown_scene_name(tmp_path):
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene="nowhere"), "unknown scene", "'nowhere'", "calibration")


def test_unknown_effect(tmp_path):
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene="calibration", effects="bloomz"),
                      "unknown effect", "'bloomz'", "shading")


def test_unknown_variant(tmp_path):
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene="calibration", extra=("--variants", "nope")),
                      "effect 'shading'", "unknown variant", "'nope'")


# ---- meshes ---------------------------------------------------------------------------------------------


def test_missing_mesh_file(tmp_path):
    path = _write_scene(tmp_path, _file_mesh("missing.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'missing.obj'", "not found")


@pytest.mark.parametrize(
    "name, reason",
    [
        # trimesh's OBJ reader tries charset_normalizer (not installed) on non-UTF-8 bytes: an ImportError,
        # which must not reach the user as "No module named ..."
        ("x.obj", "not UTF-8"),
        ("x.ply", "Not a ply file"),
    ],
)
def test_unreadable_mesh_file(tmp_path, name, reason):
    rng = np.random.default_rng(7)
    (tmp_path / name).write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    path = _write_scene(tmp_path, _file_mesh(name))
    message = _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)),
                                "mesh 'ball'", f"'{name}'", "cannot be read as a mesh", reason)
    assert "No module named" not in message


def test_mesh_face_index_out_of_range(tmp_path):
    (tmp_path / "x.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    path = _write_scene(tmp_path, _file_mesh("x.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'x.obj'", "out of bounds")


def test_text_mesh_without_triangles(tmp_path):
    (tmp_path / "x.obj").write_text("this is not an OBJ file\njust some words\n")
    path = _write_scene(tmp_path, _file_mesh("x.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'x.obj'")


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_non_finite_vertices(tmp_path, value):
    (tmp_path / "bad.obj").write_text(f"v {value} 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 2 4 3\n")
    path = _write_scene(tmp_path, _file_mesh("bad.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "non-finite")


# ---- textures -------------------------------------------------------------------------------------------


def test_missing_texture(tmp_path):
    path = _write_scene(tmp_path, _texture("nope.png"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)),
                      "material 'red'", "'nope.png'", "not found")


def test_unreadable_texture(tmp_path):
    rng = np.random.default_rng(11)
    (tmp_path / "garbage.png").write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    path = _write_scene(tmp_path, _texture("garbage.png"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)),
                      "material 'red'", "'garbage.png'", "cannot be read as an image")


# ---- resolutions ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "res, needles",
    [
        ("0x360", ("resolution 0x360", "positive")),
        ("-5x10", ("resolution -5x10", "positive")),
        ("100000x100000", ("resolution 100000x100000", "large")),
        ("abc", ("resolution 'abc'", "WIDTHxHEIGHT")),
    ],
)
def test_bad_resolution(tmp_path, res, needles):
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene="calibration", res=res), *needles)


def test_negative_resolution_as_separate_argument(tmp_path):
    # '--res -5x10' (no '='): argparse takes '-5x10' for an option; still one line and exit 2.
    out = tmp_path / "out"
    proc = _run(tmp_path, "run", "--scene", "calibration", "--effects", "shading", "--res", "-5x10",
                "--out", str(out), "--quiet")
    _assert_bad_input(tmp_path, proc, "--res")


# ---- the machine ----------------------------------------------------------------------------------------


def test_no_usable_egl(tmp_path):
    # With no EGL vendor library, libglvnd finds no EGL device and context creation fails.
    proc = _run_case(tmp_path, scene="calibration", env={"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent.json"})
    _assert_bad_input(tmp_path, proc, "EGL")


# ---- the render cache -----------------------------------------------------------------------------------


def test_corrupted_cache_entry_is_not_trusted(tmp_path):
    cache = RenderCache(tmp_path / "cache")
    key = "ab" + "0" * 62
    arrays = {"color": np.arange(4 * 4 * 3, dtype=np.float32).reshape(4, 4, 3)}
    cache.store(key, arrays, {"seconds": 1.5})
    loaded = cache.load(key)
    assert loaded is not None
    np.testing.assert_array_equal(loaded[0]["color"], arrays["color"])
    assert loaded[1] == {"seconds": 1.5}

    stored = list((tmp_path / "cache" / "renders").rglob("*.npz"))
    assert len(stored) == 1
    blob = bytearray(stored[0].read_bytes())
    blob[len(blob) // 2] ^= 0xFF  # flip one byte in the middle of the arrays
    stored[0].write_bytes(bytes(blob))
    assert RenderCache(tmp_path / "cache").load(key) is None

    # A missing record (the run died between the two writes) is not trusted either.
    cache.store(key, arrays, {"seconds": 1.5})
    next((tmp_path / "cache" / "renders").rglob("*.json")).unlink()
    assert RenderCache(tmp_path / "cache").load(key) is None


# ---- numbers in scenes ----------------------------------------------------------------------------------


def test_bool_is_not_a_number(tmp_path):
    # pydantic's lax mode took `radius = true` as 1.0
    path = _write_scene(tmp_path, _scene("radius = 1.0", "radius = true"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'meshes[0].radius'",
                      "expected a number, got true")


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("position = [0.0, 0.0, 4.0]", "position = [0.0, 1e39, 4.0]", "'camera.position[1]'"),
        ("intensity = [20.0, 20.0, 20.0]", "intensity = [1e39, 20.0, 20.0]", "'lights[0].intensity[0]'"),
        ("radius = 1.0", "radius = 1e39", "'meshes[0].radius'"),
    ],
)
def test_finite_in_float64_but_not_float32(tmp_path, old, new, key):
    path = _write_scene(tmp_path, _scene(old, new))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), key, "1e+39",
                      "infinite in float32")


def test_near_clip_zero_in_float32(tmp_path):
    path = _write_scene(tmp_path, _scene("fov = 40.0", "fov = 40.0\nnear = 1e-46"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), str(path), "'camera.near'", "1e-46",
                      "0 in float32")


def test_blender_names_work(tmp_path):
    # Mitsuba reserves '.' in scene-dict keys; names are the user's, keys are fxval's.
    text = _scene('name = "key"', 'name = "Spot.001"').replace('name = "ball"', 'name = "Sphere.001 / left"')
    path = _write_scene(tmp_path, text)
    proc = _run_case(tmp_path, scene=str(path))
    assert proc.returncode in (0, 1), f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    assert len(json.loads((tmp_path / "out" / "results.json").read_text())["cases"]) == 1


# ---- mesh and texture files -----------------------------------------------------------------------------


def test_obj_two_coordinate_vertex(tmp_path):
    (tmp_path / "flat.obj").write_text("v 1 2\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = _write_scene(tmp_path, _file_mesh("flat.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'flat.obj'",
                      "2 coordinates, expected 3")


def test_nan_texture_coordinates(tmp_path):
    (tmp_path / "uv.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt nan 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    path = _write_scene(tmp_path, _file_mesh("uv.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'uv.obj'",
                      "texture coordinates", "not finite")


def test_numpy_warnings_stay_inside(tmp_path):
    # Coordinates finite in float64 but far beyond float32: trimesh's and numpy's arithmetic on them prints
    # RuntimeWarnings (overflow) unless fxval's loading silences them; the user gets one line.
    (tmp_path / "huge.obj").write_text("v 0 0 0\nv 1e300 0 0\nv 0 1e300 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n")
    path = _write_scene(tmp_path, _file_mesh("huge.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'huge.obj'", "float32")


@pytest.mark.parametrize("kind", ["folder", "device"])
@pytest.mark.parametrize("where", ["scene", "mesh", "texture"])
def test_path_is_not_a_regular_file(tmp_path, kind, where):
    if kind == "folder":
        target = tmp_path / "thing.obj"
        target.mkdir()
        target, reason = str(target), "is a folder"
    else:
        target, reason = "/dev/zero", "is not a regular file"  # reading it would never end
    if where == "scene":
        proc = _run_case(tmp_path, scene=target)
        _assert_bad_input(tmp_path, proc, target, reason)
        return
    path = _write_scene(tmp_path, _file_mesh(target) if where == "mesh" else _texture(target))
    message = _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), target, reason)
    assert "not found" not in message
    assert ("mesh 'ball'" if where == "mesh" else "material 'red'") in message


# ---- the project's configuration ([tool.fxval]) ----------------------------------------------------------

STUDIO_GLSL = (Path(__file__).parent / "example_project" / "glsl" / "studio_phong.glsl").read_text()
VARIANT_DECL = """\
[[variants]]
effect = "shading"
name = "mine"
glsl = "mine.glsl"
"""


def _project(tmp_path: Path, tool: str, files: dict[str, str | bytes] | None = None) -> Path:
    """A user's project in ``tmp_path``: a pyproject.toml whose tail is ``tool``, and other files."""
    (tmp_path / "pyproject.toml").write_text(f'[project]\nname = "p"\nversion = "0"\n\n{tool}\n')
    for name, content in (files or {}).items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return tmp_path


def _run_project(tmp_path: Path, *extra: str, scene: str = "calibration") -> subprocess.CompletedProcess:
    return _run_case(tmp_path, scene=scene, cwd=tmp_path, extra=extra)


LATIN1 = "# caf\xe9\n".encode("latin-1")


@pytest.mark.parametrize(
    "tool, files, needles",
    [
        # non-UTF-8 files: pyproject.toml itself, a variant declaration, a variant's GLSL
        ("[tool.fxval]\n", {"pyproject.toml": LATIN1 + b"[tool.fxval]\n"}, ("pyproject.toml", "not UTF-8")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": LATIN1 + VARIANT_DECL.encode()},
         ("v.toml", "not UTF-8")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": VARIANT_DECL, "mine.glsl": LATIN1},
         ("mine.glsl", "not UTF-8")),
        # wrong types anywhere in [tool.fxval]
        ("[tool]\nfxval = 5", {}, ("pyproject.toml", "'tool.fxval' must be a table", "5")),
        ("", {"pyproject.toml": 'tool = 5\n[project]\nname = "p"\n'}, ("pyproject.toml", "'tool' must be a table")),
        ("[tool.fxval]\nvariants = 5", {}, ("[tool.fxval]", "'variants'", "got 5")),
        ("[tool.fxval]\nvariants = [5]", {}, ("[tool.fxval]", "'variants'", "an array")),
        ("[tool.fxval]\ncache = 5", {}, ("[tool.fxval]", "'cache'", "got 5")),
        ("[tool.fxval]\nbaselines = 5", {}, ("[tool.fxval]", "'baselines'", "got 5")),
        ("[tool.fxval]\nthresholds = 5", {}, ("[tool.fxval]", "'thresholds'", "got 5")),
        ("[tool.fxval]\nthresholds = {shading = 5}", {}, ("thresholds 'shading'", "table of variants", "got 5")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": "variants = 5\n"}, ("v.toml", "'variants'", "got 5")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": "variants = [5]\n"},
         ("v.toml", "variants[0]", "must be a table", "got 5")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": VARIANT_DECL + "params = 5\n", "mine.glsl": STUDIO_GLSL},
         ("v.toml", "variants[0]", "'params'", "got 5")),
        ('[tool.fxval]\nvariants = ["v.toml"]',
         {"v.toml": VARIANT_DECL + "[variants.params.light_gain]\ndefault = true\n", "mine.glsl": STUDIO_GLSL},
         ("v.toml", "parameter 'light_gain'", "'default' must be a number", "True")),
        ('[tool.fxval]\nvariants = ["v.toml"]',
         {"v.toml": VARIANT_DECL + "[variants.params.light_gain]\ndefault = 1.0\nminimum = \"0\"\n",
          "mine.glsl": STUDIO_GLSL},
         ("v.toml", "parameter 'light_gain'", "'minimum' must be a number", "'0'")),
        ('[tool.fxval]\nvariants = ["v.toml"]',
         {"v.toml": VARIANT_DECL + "[variants.params.light_gain]\ndefault = nan\n", "mine.glsl": STUDIO_GLSL},
         ("v.toml", "parameter 'light_gain'", "finite", "nan")),
        ('[tool.fxval]\nvariants = ["v.toml"]',
         {"v.toml": VARIANT_DECL.replace('"shading"', '"shadng"'), "mine.glsl": STUDIO_GLSL},
         ("v.toml", "variants[0]", "unknown effect 'shadng'", "shading")),
        # a folder where a file is expected, a file where a folder is expected
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml/x": ""}, ("v.toml", "is a folder")),
        ('[tool.fxval]\nthresholds = "t.toml"', {"t.toml/x": ""}, ("t.toml", "is a folder")),
        ('[tool.fxval]\nvariants = ["v.toml"]', {"v.toml": VARIANT_DECL, "mine.glsl/x": ""},
         ("mine.glsl", "is a folder")),
        ('[tool.fxval]\ncache = "c"', {"c": "a file"}, ("[tool.fxval]", "'cache'", "is a file, not a folder")),
        ('[tool.fxval]\nbaselines = "b"', {"b": "a file"}, ("'baselines'", "is a file, not a folder")),
    ],
)
def test_bad_project_config(tmp_path, tool, files, needles):
    _project(tmp_path, tool, files)
    _assert_bad_input(tmp_path, _run_project(tmp_path), *needles)


# ---- thresholds -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_bound(tmp_path, value):
    _project(tmp_path, f"[tool.fxval.thresholds.shading.blinn_phong]\nmax_relmse = {value}")
    _assert_bad_input(tmp_path, _run_project(tmp_path), "[tool.fxval]", "'shading.blinn_phong.max_relmse'",
                      "finite", value)


def test_non_finite_bound_in_a_thresholds_file(tmp_path):
    _project(tmp_path, '[tool.fxval]\nthresholds = "t.toml"',
             {"t.toml": "[shading.blinn_phong.calibration]\nmin_ssim = nan\n"})
    _assert_bad_input(tmp_path, _run_project(tmp_path), "t.toml", "'shading.blinn_phong.calibration.min_ssim'",
                      "finite")


def test_non_finite_bound_on_the_command_line(tmp_path):
    # pytest's --fxval-threshold goes through the same parser
    from fxval.config import parse_threshold_option
    from fxval.errors import InputError

    with pytest.raises(InputError, match="finite"):
        parse_threshold_option("shading/blinn_phong:max_relmse=nan")


@pytest.mark.parametrize(
    "table, needles",
    [
        ("[shading.negatve]", ("[shading.negatve]", "no variant 'negatve'", "blinn_phong")),
        ("[shadng.blinn_phong]", ("[shadng]", "no effect", "shading")),
        ("[shading.blinn_phong.calibraton]", ("[shading.blinn_phong.calibraton]", "no scene", "calibration")),
    ],
)
def test_thresholds_name_unknown_things(tmp_path, table, needles):
    _project(tmp_path, '[tool.fxval]\nthresholds = "t.toml"', {"t.toml": f"{table}\nmax_relmse = 1.0\n"})
    _assert_bad_input(tmp_path, _run_project(tmp_path), "t.toml", *needles)


def test_thresholds_of_the_projects_own_variant_and_scene_are_known(tmp_path):
    # A variant declared by the project exists (its table is checked after it is registered), and a
    # scene-level table may name the scene being run.
    _project(tmp_path, '[tool.fxval]\nvariants = ["v.toml"]\nthresholds = "t.toml"',
             {"v.toml": VARIANT_DECL + "[variants.params.light_gain]\ndefault = 1.0\n", "mine.glsl": STUDIO_GLSL,
              "t.toml": "[shading.mine]\nmax_relmse = 1.0\n[shading.mine.tiny]\nmin_ssim = 0.0\n"
                        "[shading.mine.calibration]\nmin_ssim = 0.0\n",
              "scene.toml": VALID_SCENE})
    proc = _run_case(tmp_path, scene="scene.toml", cwd=tmp_path, extra=("--variants", "mine"))
    assert proc.returncode in (0, 1), f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    case = json.loads((tmp_path / "out" / "results.json").read_text())["cases"][0]
    assert case["variant"] == "mine" and case["thresholds"]["min_ssim"] == 0.0


# ---- parameters -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("param", ["radius=nan", "radius=1,inf", "samples=nan", "samples=-inf"])
def test_non_finite_parameter(tmp_path, param):
    out = tmp_path / "out"
    proc = _run(tmp_path, "sweep", "ssao", "--variant", "hemisphere", "--param", param, "--scene", "calibration",
                "--res", "64x36", "--out", str(out), "--quiet")
    _assert_bad_input(tmp_path, proc, f"--param '{param}'", "not a finite number")


def test_non_finite_parameter_value_is_refused_by_the_declaration():
    # The same check where parameters come from Python (the pytest plugin, a sweep grid)
    from fxval.effects import effect
    from fxval.errors import InputError

    variant = effect("ssao").variant("hemisphere")
    for value in (float("nan"), float("inf")):
        with pytest.raises(InputError, match="parameter 'radius' must be a finite number"):
            variant.resolve_params({"radius": value}, where="ssao/hemisphere")
    with pytest.raises(InputError, match="parameter 'samples' must be a finite number"):
        variant.resolve_params({"samples": float("nan")}, where="ssao/hemisphere")


def _without_root_privileges() -> list[str]:
    """A command prefix under which file permissions hold: as root, drop the capabilities that bypass them."""
    if os.geteuid() != 0:
        return []
    import shutil

    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: a read-only folder cannot be made")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search", "--"]


def test_read_only_cache_folder(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o555)
    try:
        full_env = {**os.environ, "FXVAL_CACHE_DIR": str(cache)}
        before = _snapshot(tmp_path)
        proc = subprocess.run(
            [*_without_root_privileges(), sys.executable, "-m", "fxval.cli", "run", "--scene", "calibration",
             "--effects", "shading", "--res=64x36", "--out", str(tmp_path / "out"), "--quiet"],
            capture_output=True, text=True, env=full_env, timeout=120, cwd=tmp_path)
        proc.changed = sorted(k for k, v in _snapshot(tmp_path).items() if before.get(k) != v)
        _assert_bad_input(tmp_path, proc, f"render cache folder {cache}", "read-only")
        assert list(cache.iterdir()) == []
    finally:
        cache.chmod(0o755)


@pytest.mark.parametrize("where", ["cache", "cache/inner"])
def test_file_where_the_cache_folder_should_be(tmp_path, where):
    (tmp_path / "cache").write_text("not a folder")
    target = tmp_path / where
    proc = _run_case(tmp_path, scene="calibration", env={"FXVAL_CACHE_DIR": str(target)})
    _assert_bad_input(tmp_path, proc, f"render cache folder {target}", "a file, not a folder")
    assert (tmp_path / "cache").read_text() == "not a folder"


def _one_entry(tmp_path: Path) -> tuple[RenderCache, str, dict, Path]:
    cache = RenderCache(tmp_path / "cache")
    key = "cd" + "1" * 62
    arrays = {"color": np.ones((4, 4, 3), dtype=np.float32)}
    cache.store(key, arrays, {"seconds": 2.0})
    record = next((tmp_path / "cache" / "renders").rglob(f"{key}.json"))
    return cache, key, arrays, record


@pytest.mark.parametrize("content", ["null", "[1, 2, 3]", '"text"', "5", '{"sha256": 5, "info": []}'])
def test_cache_record_of_the_wrong_shape_is_a_miss(tmp_path, content):
    cache, key, _, record = _one_entry(tmp_path)
    assert cache.load(key) is not None
    record.write_text(content)
    assert RenderCache(tmp_path / "cache").load(key) is None


def test_cache_record_filed_under_another_key_is_a_miss(tmp_path):
    cache, key, arrays, record = _one_entry(tmp_path)
    other = "cd" + "2" * 62
    data = record.with_suffix(".npz")
    # The whole entry (arrays and their record, digest intact) copied under another key.
    (record.parent / f"{other}.json").write_bytes(record.read_bytes())
    (record.parent / f"{other}.npz").write_bytes(data.read_bytes())
    assert cache.load(other) is None
    assert cache.load(key) is not None
    # Stored under its own key, it is a hit.
    cache.store(other, arrays, {"seconds": 3.0})
    assert cache.load(other)[1] == {"seconds": 3.0}


# ---- images (fxval compare) -----------------------------------------------------------------------------


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def _png_declaring(path: Path, width: int, height: int, rows: int = 64) -> Path:
    """A small 16-bit RGB PNG whose header declares ``width`` x ``height`` (only ``rows`` rows of data)."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 16, 2, 0, 0, 0)
    data = zlib.compress(b"".join(b"\x00" + bytes(width * 6) for _ in range(rows)), 9)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", data)
                     + _png_chunk(b"IEND", b""))
    return path


def test_png_declaring_a_huge_image_is_refused_before_decoding(tmp_path):
    big = _png_declaring(tmp_path / "big.png", 30000, 30000)
    assert big.stat().st_size < 5_000_000
    proc = _run(tmp_path, "compare", str(big), str(big), "--out", str(tmp_path / "out"))
    message = _assert_bad_input(tmp_path, proc, str(big), "30000x30000", "8192x8192")
    assert "MemoryError" not in message


def test_exposure_that_overflows(tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "a.png", np.full((16, 16, 3), 128, dtype=np.uint8))
    for value in ("5000", "-5000", "1e308"):
        proc = _run(tmp_path, "compare", str(tmp_path / "a.png"), str(tmp_path / "a.png"),
                    f"--exposure={value}", "--out", str(tmp_path / "out"))
        _assert_bad_input(tmp_path, proc, "--exposure", f"'{value}'", "overflows")


# ---- resolutions the GL context cannot take -------------------------------------------------------------


def test_resolution_beyond_the_contexts_maximum_texture_size(tmp_path):
    query = ("import moderngl; ctx = moderngl.create_standalone_context(backend='egl', require=430); "
             "print(ctx.info['GL_MAX_TEXTURE_SIZE'])")
    max_size = int(subprocess.run([sys.executable, "-c", query], capture_output=True, text=True, timeout=60,
                                  check=True).stdout.strip())
    width = max_size // 4 + 1  # the realtime side supersamples 4x4
    proc = _run_case(tmp_path, scene="calibration", res=f"{width}x16")
    _assert_bad_input(tmp_path, proc, f"resolution {width}x16", f"maximum texture size {max_size}")
    assert not (tmp_path / "cache" / "renders").exists()


# ---- a user variant's GLSL ------------------------------------------------------------------------------


@pytest.mark.parametrize("effect_name, glsl", [
    ("shading", STUDIO_GLSL),  # a slot of the deferred lighting pass
    ("ssao", "float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {\n    return 1.0;\n}\n"),  # a variant program
])
def test_variant_compile_error_names_its_own_file_and_line(tmp_path, effect_name, glsl):
    lines = glsl.splitlines()
    lines.insert(3, "float broken_here() { return undeclared_thing; }")  # line 4 of the variant's file
    params = "[variants.params.light_gain]\ndefault = 1.0\n" if effect_name == "shading" else ""
    _project(tmp_path, '[tool.fxval]\nvariants = ["decl/v.toml"]',
             {"decl/v.toml": VARIANT_DECL.replace('"shading"', f'"{effect_name}"').replace(
                 '"mine.glsl"', '"../glsl/mine.glsl"') + params,
              "glsl/mine.glsl": "\n".join(lines) + "\n"})
    proc = _run_case(tmp_path, scene="calibration", effects=effect_name, cwd=tmp_path, extra=("--variants", "mine"))
    glsl_path = (tmp_path / "glsl" / "mine.glsl").resolve()
    _assert_bad_input(tmp_path, proc, f"{glsl_path}:4:", "does not compile", "undeclared_thing")
    assert not (tmp_path / "cache" / "renders").exists(), "a reference was rendered before the GLSL compiled"


# ---- glTF and file materials (issue 15) ---------------------------------------------------------------


def _quad_gltf(tmp_path: Path, **changes) -> None:
    """A one-triangle glTF with one material; ``changes`` are merged into its top-level JSON."""
    blob = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4").tobytes() + np.array([0, 1, 2], "<u4").tobytes()
    (tmp_path / "m.bin").write_bytes(blob)
    doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
           "materials": [{"name": "paint", "doubleSided": True}],  # single-sided: a warning line, not tested here
           "buffers": [{"uri": "m.bin", "byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36,
                                                                              "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"}]}
    doc.update(changes)
    (tmp_path / "m.gltf").write_text(json.dumps(doc))


@pytest.mark.parametrize("changes, needles", [
    ({"extensionsUsed": ["KHR_materials_transmission"], "extensionsRequired": ["KHR_materials_transmission"]},
     ["extension KHR_materials_transmission", "extensionsRequired"]),
    ({"materials": [{"name": "paint", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
      "textures": [{"source": 0, "sampler": 0}], "images": [{"uri": "t.png"}],
      "samplers": [{"wrapS": 33648, "wrapT": 33648}]}, ["wrap modes", "33648"]),
])  # what fxval ignores (other extensions, emission's light, texture coordinate sets): tests/test_gltf_materials.py
def test_gltf_features_fxval_does_not_support_are_one_clear_line(tmp_path, changes, needles):
    _quad_gltf(tmp_path, **changes)
    path = _write_scene(tmp_path, _file_mesh("m.gltf").replace('material = "red"\n', ""))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'m.gltf'", *needles)


def test_replacing_a_material_the_file_does_not_have(tmp_path):
    _quad_gltf(tmp_path)
    path = _write_scene(tmp_path, _file_mesh("m.gltf").replace('material = "red"\n',
                                                                'materials = { varnish = "red" }\n'))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "'materials'", "'varnish'")


def test_a_mesh_of_zero_area_triangles_only(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n")
    path = _write_scene(tmp_path, _file_mesh("flat.obj"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "mesh 'ball'", "no triangles of non-zero area")


def test_alpha_cutoff_without_a_texture(tmp_path):
    path = _write_scene(tmp_path, _scene("albedo = [0.7, 0.2, 0.2]", "albedo = [0.7, 0.2, 0.2]\nalpha_cutoff = 0.5"))
    _assert_bad_input(tmp_path, _run_case(tmp_path, scene=str(path)), "materials.red", "alpha_cutoff needs")


@pytest.mark.parametrize("command", [["effects"], ["scenes"], ["diff", "--help"]])
def test_a_closed_stdout_pipe_is_no_traceback(command, tmp_path):
    """``fxval effects | head`` closes the pipe before fxval has written everything: that ends fxval quietly
    with 141 (128 + SIGPIPE, as a shell reports it), never a BrokenPipeError traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "fxval.cli", *command], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=tmp_path, env={**os.environ, "HOME": str(tmp_path)})
    proc.stdout.close()  # the reader goes away before the first byte
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode in (0, 141), (proc.returncode, err)


def test_running_out_of_memory_is_one_line(monkeypatch, capsys):
    """Inputs within every documented limit can still exceed a small machine's memory (a texture's upload to
    GL, say): that ends fxval with one line naming the limits to lower, not a MemoryError traceback."""
    from fxval import cli

    def exhausts_memory(args):
        raise MemoryError()

    monkeypatch.setitem(cli.COMMANDS, "scenes", exhausts_memory)
    assert cli.main(["scenes"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("fxval: error: out of memory") and "FXVAL_MAX_PIXELS" in err, err
