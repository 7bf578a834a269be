"""Property-based fuzzing of the glTF reader: a valid glTF with one value made hostile, and damaged .glb files.

Hypothesis takes the small valid glTF of ``test_gltf_input`` (as .gltf with a .bin, or as .glb) and changes
one thing at any JSON path: a value of the wrong type, out of range, negative, huge, NaN or infinite, null,
a nested list, a deleted key or an appended item; or it damages the bytes of the .glb (flips, truncation,
edits of the header's and chunks' length fields, bytes appended). Whatever it draws, reading the file with
the loader every command uses returns primitives or raises :class:`fxval.errors.InputError` with a message
of one line; a crash (a signal), any other exception (MemoryError included) or a traceback is a failure.

The examples run in one subprocess whose address space is limited (``RLIMIT_AS``), so an allocation that
the file's contents do not bound fails as a MemoryError instead of swapping. The suite runs a bounded number
of examples (``--fuzz-examples``, default 300 of each kind, well under a minute); more:
``pytest tests/test_fuzz_gltf.py --fuzz-examples 3000``.
"""

from __future__ import annotations

import copy
import json
import math
import os
import resource
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_gltf_input import BASE, BLOB, SCENE, glb, glb_doc, load, write

from fxval.errors import InputError

MEMORY_LIMIT = 4 * 2**30  # the worker's address space: fxval's documented limits fit in it, 22 GB does not

HOSTILE = [-1, 0, 1, 3, 4, 7, 12, 252, 256, 2**31, 2**32 + 1, 2**63, -(2**63), 10**9, -1000000000000, 10**30,
           0.5, -0.0, 1e308, math.nan, math.inf, -math.inf, True, False, None, "", "0", "x", "../../etc/passwd",
           "/etc/passwd", "file:///etc/passwd", "http://example.com/a.bin", "data:,", "%2e%2e/x", [], [0], [[0]],
           [1.0, 2.0], [0.0] * 15, {}, {"a": 1}, 5120, 5126, 5125, "VEC3", "SCALAR", "MAT4", "BLEND", 33648]
values = st.sampled_from(HOSTILE) | st.integers() | st.floats() | st.text(max_size=8)


def paths(node, prefix=()) -> list[tuple]:
    """Every JSON path in ``node`` (of containers and leaves alike)."""
    out = [prefix] if prefix else []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        out += paths(child, (*prefix, key))
    return out


@st.composite
def hostile_documents(draw, base: dict) -> dict:
    """``base`` with one value at one path replaced, deleted or added to."""
    doc = copy.deepcopy(base)
    path = draw(st.sampled_from(paths(doc)))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    action = draw(st.sampled_from(["replace"] * 6 + ["delete", "add"]))
    target = parent[path[-1]]
    if action == "delete":
        del parent[path[-1]]
    elif action == "add" and isinstance(target, list):
        target.append(draw(values))
    elif action == "add" and isinstance(target, dict):
        target[draw(st.sampled_from(["byteStride", "uri", "bufferView", "children", "matrix", "sparse", "x"]))] = \
            draw(values)
    else:
        parent[path[-1]] = draw(values)
    return doc


@st.composite
def damaged_glbs(draw, good: bytes) -> bytes:
    """``good`` (a .glb) with its bytes flipped, cut, its length fields edited or bytes appended."""
    data = bytearray(good)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "cut", "length", "append"]))
        if kind == "flip" and data:
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        elif kind == "cut":
            del data[draw(st.integers(0, len(data))):]
        elif kind == "length" and len(data) >= 12:
            json_length = struct.unpack("<I", good[12:16])[0]
            at = draw(st.sampled_from([8, 12, 16, 20 + json_length, 24 + json_length]))
            if at + 4 <= len(data):
                data[at:at + 4] = struct.pack("<I", draw(st.sampled_from([0, 1, 3, 4, 2**31, 2**32 - 1])
                                                         | st.integers(0, 2**32 - 1)))
        else:
            data += draw(st.binary(max_size=16))
    return bytes(data)


def outcome(scene: Path) -> str:
    """'loaded' or 'refused'; anything but an InputError of one line propagates (the example fails)."""
    try:
        load(scene)
    except InputError as err:
        assert "\n" not in str(err) and str(err).strip(), repr(str(err))
        return "refused"
    return "loaded"


def run_batch(kind: str, examples: int, folder: Path) -> None:
    """The worker: ``examples`` of ``kind`` ('gltf' or 'glb'), each read in this (memory-limited) process."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    counts = {"loaded": 0, "refused": 0}
    good_glb = glb(glb_doc(), BLOB)

    if kind == "gltf":
        @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        @given(st.sampled_from([BASE, glb_doc()]).flatmap(hostile_documents), st.booleans())
        def check(doc, as_glb):
            scene = write(folder, BASE)
            if as_glb:
                (folder / "m.glb").write_bytes(glb(doc, BLOB))
                (folder / "scene.toml").write_text(SCENE.format(file="m.glb"))
            else:
                (folder / "m.gltf").write_text(json.dumps(doc))
            counts[outcome(scene)] += 1
    else:
        @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        @given(damaged_glbs(good_glb))
        def check(data):
            write(folder, BASE)
            (folder / "m.glb").write_bytes(data)
            (folder / "scene.toml").write_text(SCENE.format(file="m.glb"))
            counts[outcome(folder / "scene.toml")] += 1

    check()
    print(json.dumps(counts))


def fuzz(kind: str, examples: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "FXVAL_CACHE_DIR": str(Path(tmp) / "cache")}
        proc = subprocess.run([sys.executable, __file__, kind, str(examples), tmp], capture_output=True, text=True,
                              env=env, timeout=300, cwd=Path(__file__).parent)
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout[-4000:]}\n{proc.stderr[-8000:]}"
    return json.loads(proc.stdout.splitlines()[-1])


def examples(request, default: int) -> int:
    return max(1, int(request.config.getoption("--fuzz-examples") or default))


def test_a_gltf_with_one_hostile_value_loads_or_is_one_line(request):
    counts = fuzz("gltf", examples(request, 300))
    assert counts["refused"] > 0 and counts["loaded"] > 0, counts  # both kinds of outcome were reached


def test_a_damaged_glb_loads_or_is_one_line(request):
    counts = fuzz("glb", examples(request, 300))
    assert counts["refused"] > 0, counts


if __name__ == "__main__":
    run_batch(sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]))
