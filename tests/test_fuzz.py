"""Property-based fuzzing of everything a user can hand fxval: scene TOML and ``fxval run`` arguments.

Hypothesis mutates a valid scene (random keys, types and values, extremes and non-finite numbers,
hostile names, deleted keys, unknown keys, broken TOML and bytes that are not UTF-8) and draws command
lines around it. Whatever it draws:

* the scene loader returns a scene or raises :class:`fxval.errors.InputError`, nothing else;
* ``fxval run --res 32x18 --effects shading`` exits 0, 1 or 2, never with a traceback; exit 2 comes with
  exactly one stderr line ``fxval: error: ...``;
* no file appears outside the output folder and the cache.

The suite runs a bounded number of examples (``--fuzz-examples``, default 40 runs of the CLI and 400
scene loads, well under a minute); ``pytest tests/test_fuzz.py --fuzz-examples 500`` runs more.
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
from pathlib import Path

import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fxval.errors import InputError, one_line

BASE_SCENE = {
    "name": "fuzz",
    "camera": {"position": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0], "fov": 40.0},
    "ambient": {"radiance": [0.02, 0.02, 0.02]},
    "lights": [{"name": "key", "position": [0.0, 1.0, 4.0], "target": [0.0, 0.0, 0.0],
                "intensity": [20.0, 20.0, 20.0], "cutoff_angle": 30.0, "beam_width": 20.0}],
    "materials": {"red": {"albedo": [0.7, 0.2, 0.2], "specular": [0.1, 0.1, 0.1], "exponent": 20.0}},
    "meshes": [{"name": "ball", "shape": "sphere", "radius": 1.0, "subdivisions": 2, "material": "red"},
               {"name": "floor", "shape": "plane", "size": [4.0, 4.0], "material": "red",
                "transform": {"translate": [0.0, -1.0, 0.0]}}],
}

HOSTILE_NAMES = ["../../evil", "/etc/passwd", "a/b", "my studio", "x" * 300, "naïve ☃", "Spot.001", "nul\x00byte",
                 "", " ", ".", "..", "-rf", "$(touch pwned)", "a\nb", "CON", "builtin:checker"]
EXTREMES = [0, -1, 1, 3, 2**31, 2**63 - 1, -(2**63), 1e39, -1e39, 1e-46, 5e-324, 1e308, -0.0, 0.5,
            math.nan, math.inf, -math.inf]

scalars = (st.booleans() | st.integers(-(2**63), 2**63 - 1) | st.floats(allow_nan=True, allow_infinity=True)
           | st.sampled_from(EXTREMES) | st.sampled_from(HOSTILE_NAMES) | st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=8) | st.sampled_from(HOSTILE_NAMES), inner, max_size=3),
                      max_leaves=8)


@st.composite
def scene_documents(draw) -> bytes:
    """A mutated scene as the bytes of a .toml file."""
    scene = copy.deepcopy(BASE_SCENE)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 1, 2, 3, 4]))):  # a third renders: mutations often fail
        node = scene
        while True:
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            if not keys or draw(st.integers(0, 5)) == 0:  # a key of its own (unknown, or appended)
                key = draw(st.sampled_from(HOSTILE_NAMES) | st.text(max_size=8)) if isinstance(node, dict) else None
            else:
                key = draw(st.sampled_from(keys))
            child = node[key] if key is not None and (isinstance(node, list) or key in node) else None
            if isinstance(child, (dict, list)) and child and draw(st.booleans()):
                node = child
                continue
            if key is not None and child is not None and draw(st.integers(0, 3)) == 0:
                del node[key]
            elif key is None:
                node.append(draw(values))
            else:
                node[key] = draw(values)
            break
    kind = draw(st.sampled_from(["toml"] * 8 + ["truncated", "bytes"]))
    try:
        text = tomli_w.dumps(scene).encode("utf-8", "surrogatepass")
    except (TypeError, ValueError, UnicodeEncodeError):
        kind = "bytes"
        text = b""
    if kind == "truncated":
        return text[: draw(st.integers(0, len(text)))]
    if kind == "bytes":
        return text[:40] + draw(st.binary(max_size=40))
    return text


# Mostly valid arguments, so that most examples get as far as the scene (and a third render).
resolutions = st.sampled_from(["32x18"] * 24 + ["16x16", "15x15", "0x0", "-32x18", "32x", "nanxnan", "1e3x2",
                                                "99999x99999", "32X18", "١٢x١٨"]) | st.text(max_size=8)
run_arguments = st.fixed_dictionaries({
    "res": resolutions,
    "variants": st.sampled_from([None] * 8 + ["blinn_phong", "nope", "", ",", "../x"]),
    "mode": st.sampled_from([None] * 8 + ["end_to_end", "isolated", "bogus"]),
    "quality": st.sampled_from([None] * 8 + ["draft", "best", ""]),
})


def _snapshot(root: Path, skip: tuple[Path, ...]) -> set[str]:
    out = set()
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = [d for d in dirnames if here / d not in skip]
        out.update(str((here / name).relative_to(root)) for name in filenames)
    return out


def _examples(request, default: int) -> int:
    return max(1, int(request.config.getoption("--fuzz-examples") or default))


def test_scene_loader_raises_input_error_or_loads(request):
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    @settings(max_examples=_examples(request, 40) * 10, deadline=None, database=None)
    @given(document=scene_documents())
    def check(document):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "scene.toml"
            path.write_bytes(document)
            try:
                build_geometry(load_scene(path))
            except InputError as err:
                assert one_line(str(err)) and "\n" not in one_line(str(err))

    check()


def test_run_exits_0_1_or_2_with_one_line_and_writes_only_its_folders(request, capfd, monkeypatch):
    from fxval.cli import main

    @settings(max_examples=_examples(request, 40), deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(document=scene_documents(), args=run_arguments)
    def check(document, args):
        capfd.readouterr()
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            work = root / "a" / "b" / "c"
            work.mkdir(parents=True)
            (work / "scene.toml").write_bytes(document)
            cache, out = root / "cache", work / "out"
            monkeypatch.setenv("FXVAL_CACHE_DIR", str(cache))
            monkeypatch.chdir(work)
            before = _snapshot(root, (cache, out))
            argv = ["run", "--scene", "scene.toml", "--effects", "shading", f"--res={args['res']}", "--out", "out",
                    "--quiet"]
            for flag in ("variants", "mode", "quality"):
                if args[flag] is not None:
                    argv.append(f"--{flag}={args[flag]}")
            try:
                status = main(argv)
            except SystemExit as exit_:  # argparse's own errors
                status = exit_.code
            err = capfd.readouterr().err
            event(f"exit {status}")
            assert status in (0, 1, 2), (status, err)
            assert "Traceback" not in err, err
            if status == 2:
                lines = err.strip().splitlines()
                assert len(lines) == 1 and lines[0].startswith("fxval: error: "), err
            assert _snapshot(root, (cache, out)) == before, "files written outside the output folder and cache"

    check()
