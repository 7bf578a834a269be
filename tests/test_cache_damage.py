"""A damaged render cache (:mod:`fxval.cache`, :mod:`fxval.store`), with a real cache folder.

A damaged entry (truncated, garbage, a record of the wrong shape, a folder, a FIFO or a link where its
file should be) is a miss: it is rendered again and replaced by a whole entry, and only fxval's own entry
names are replaced (a link is replaced, never written through; a folder that holds files is left alone).
A cache folder whose structure is not fxval's (``renders`` or one of its folders a file, the cache folder
a file) is one line naming the path, exit 2, before anything renders.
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
from fxval.errors import InputError

FXVAL = [sys.executable, "-m", "fxval.cli"]
RUN = ["run", "--effects", "shading", "--res", "64x36", "--quiet"]
KEY = "ab" + "0" * 62
ARRAYS = {"color": np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)}


def _fxval(*args, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "FXVAL_CACHE_DIR"}
    return subprocess.run([*FXVAL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600, env=env)


def _stored(cache: RenderCache, key: str = KEY) -> bool:
    hit = cache.load(key)
    return hit is not None and np.array_equal(hit[0]["color"], ARRAYS["color"])


def _damage(kind: str, path: Path, outside: Path) -> None:
    """Damage one of an entry's files."""
    if kind == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif kind == "garbage":
        path.write_bytes(os.urandom(64))
    elif kind == "wrong shape":  # JSON, but not a record: a list, a record whose info is a list
        path.write_text("[1, 2]" if path.suffix == ".json" else json.dumps({"info": []}))
    elif kind == "empty folder":
        path.unlink()
        path.mkdir()
    elif kind == "fifo":
        path.unlink()
        os.mkfifo(path)
    elif kind == "deep":
        path.write_text("[" * 100_000 + "]" * 100_000)
    elif kind == "link":  # to a file of the user's: the entry is replaced, the file is not written through
        path.unlink()
        path.symlink_to(outside)
    elif kind == "wrong info":  # the record's info (not covered by the arrays' digest) edited
        record_path = path.with_suffix(".json")
        record = json.loads(record_path.read_text())
        # Every value a string, and what a reader walks (timings, a bake's files and meshes) of another shape.
        record["info"] = {k: "abc" for k in record["info"]} | {"timings_ms": [1], "meshes": 1,
                                                               "files": {"/dev/zero": "x"}}
        record_path.write_text(json.dumps(record))


# Damage the store finds itself; "wrong info" (a record whose info is not what its reader reads) is found
# by the reader (RenderCache.load's ``valid``), and is part of the run below.
STORE_KINDS = ["truncated", "garbage", "wrong shape", "empty folder", "fifo", "deep", "link"]
KINDS = [*STORE_KINDS, "wrong info"]


@pytest.mark.parametrize("kind", STORE_KINDS)
@pytest.mark.parametrize("which", [0, 1])  # the arrays or the record
def test_a_damaged_entry_is_a_miss_and_is_replaced_whole(tmp_path, kind, which):
    outside = tmp_path / "mine.txt"
    outside.write_text("the user's")
    cache = RenderCache(tmp_path / "cache")
    cache.store(KEY, ARRAYS, {"seconds": 1.0})
    path = cache.backend.paths(KEY)[which]
    _damage(kind, path, outside)
    again = RenderCache(tmp_path / "cache")
    assert again.load(KEY) is None  # a miss: rendered again, never trusted
    again.store(KEY, ARRAYS, {"seconds": 1.0})
    assert _stored(RenderCache(tmp_path / "cache"))
    assert path.is_file() and not path.is_symlink()
    assert outside.read_text() == "the user's"


def test_a_derived_value_of_a_record_of_the_wrong_shape_is_computed_again(tmp_path):
    from fxval import derived

    cache = RenderCache(tmp_path / "cache")
    calls = []

    def compute():
        calls.append(1)
        return derived.Derived(value={"relmse": 0.5})

    derived.cached(cache, "metrics", inputs={"a": ARRAYS["color"]}, code="c", compute=compute)
    [record_path] = (tmp_path / "cache" / "renders").rglob("*.json")
    record = json.loads(record_path.read_text())
    record["info"]["derived"]["computed_at"] = "abc"
    record_path.write_text(json.dumps(record))
    again = derived.cached(cache, "metrics", inputs={"a": ARRAYS["color"]}, code="c", compute=compute)
    assert again.value == {"relmse": 0.5} and not again.cached and len(calls) == 2


def test_a_folder_of_files_where_an_entry_should_be_is_left_alone(tmp_path, capfd):
    cache = RenderCache(tmp_path / "cache")
    path = cache.backend.paths(KEY)[1]
    path.mkdir(parents=True)
    (path / "notes.txt").write_text("not fxval's")
    assert cache.load(KEY) is None
    cache.store(KEY, ARRAYS, {"seconds": 1.0})  # the render is not kept, and nothing of the folder is lost
    assert (path / "notes.txt").read_text() == "not fxval's" and cache.load(KEY) is None
    err = capfd.readouterr().err
    assert str(path) in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("where", ["renders", "renders/ab", "claims", "claims/ab"])
def test_a_file_where_a_folder_of_the_cache_should_be_is_one_input_error(tmp_path, where):
    root = tmp_path / "cache"
    root.mkdir()
    (root / where).parent.mkdir(parents=True, exist_ok=True)
    (root / where).write_text("not fxval's")
    with pytest.raises(InputError) as err:
        cache = RenderCache(root)
        cache.load(KEY)
        cache.store(KEY, ARRAYS, {})
        with cache.claim(KEY):
            pass
    assert str(root / where) in str(err.value) and "not a cache of fxval" in str(err.value)
    assert (root / where).read_text() == "not fxval's"


def test_a_link_where_a_claims_lock_file_should_be_is_replaced_not_followed(tmp_path):
    cache = RenderCache(tmp_path / "cache")
    lock = Path(cache.root) / "claims" / KEY[:2] / f"{KEY}.lock"
    lock.parent.mkdir(parents=True)
    lock.symlink_to(tmp_path / "elsewhere.lock")
    with cache.claim(KEY):
        pass
    assert not (tmp_path / "elsewhere.lock").exists() and lock.is_file() and not lock.is_symlink()


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads and writes any folder")
def test_an_unreadable_cache_folder_is_one_input_error(tmp_path):
    root = tmp_path / "cache"
    root.mkdir()
    root.chmod(0o000)
    try:
        with pytest.raises(InputError, match=str(root)):
            RenderCache(root)
    finally:
        root.chmod(0o755)


def _one_line_exit_2(proc: subprocess.CompletedProcess, *needles: str) -> None:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("fxval: error: "), proc.stderr
    assert all(n in lines[0] for n in needles), lines[0]


def test_a_cache_not_of_fxvals_structure_is_one_line_before_rendering(tmp_path):
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / "renders").write_text("not fxval's")
    proc = _fxval(*RUN, "--out", "out", "--cache", "cache", cwd=tmp_path)
    _one_line_exit_2(proc, str(Path("cache") / "renders"), "not a cache of fxval")
    assert not (tmp_path / "out").exists() and (tmp_path / "cache" / "renders").read_text() == "not fxval's"
    (tmp_path / "file").write_text("")
    _one_line_exit_2(_fxval(*RUN, "--out", "out", "--cache", "file", cwd=tmp_path), "file", "not a folder")


def test_a_run_on_a_damaged_cache_renders_again_and_gives_the_same_metrics(tmp_path):
    """A real run, every entry of its cache then damaged (one kind after another), and a second run."""
    first = _fxval(*RUN, "--out", "a", "--cache", "cache", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    outside = tmp_path / "mine.txt"
    outside.write_text("the user's")
    entries = sorted((tmp_path / "cache" / "renders").rglob("*.npz"))
    assert entries
    for i, npz in enumerate(entries):
        _damage(KINDS[i % len(KINDS)], npz if i % 2 else npz.with_suffix(".json"), outside)
    for npz in entries[1::2]:  # the entries whose arrays were damaged: their records' info too
        _damage("wrong info", npz, outside)
    second = _fxval(*RUN, "--out", "b", "--cache", "cache", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    a, b = (json.loads((tmp_path / d / "results.json").read_text())["cases"] for d in "ab")
    assert [c["metrics"] for c in a] == [c["metrics"] for c in b]
    assert not any(c["timings"]["reference_cached"] for c in b)  # rendered again, not read from damage
    assert outside.read_text() == "the user's"
    # Each entry rendered again was stored whole: a third run renders nothing.
    third = _fxval(*RUN, "--out", "c", "--cache", "cache", cwd=tmp_path)
    assert third.returncode == 0, third.stderr
    c = json.loads((tmp_path / "c" / "results.json").read_text())["cases"]
    assert all(k["timings"]["reference_cached"] and k["timings"]["realtime_cached"] for k in c)
    assert [k["metrics"] for k in c] == [k["metrics"] for k in a]


def test_an_entry_is_read_with_the_memory_its_file_needs(tmp_path):
    """A cache hit under a memory limit (``ulimit -v`` on a CI runner): reading an entry asks for its own
    size, not for the entry size limit (8 GiB) up front, which failed every warm run under such a limit."""
    entry = tmp_path / "entry.npz"
    entry.write_bytes(b"x" * 1000)
    code = ("import resource, sys; from pathlib import Path; from fxval.store import entry_file; "
            "resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30)); "
            "sys.exit(0 if entry_file(Path(sys.argv[1])) == b'x' * 1000 else 3)")
    proc = subprocess.run([sys.executable, "-c", code, str(entry)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
