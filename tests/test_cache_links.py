"""The render cache never reads or writes through a symbolic link below its root.

A link at ``renders/``, ``claims/`` or one of their shard folders would make fxval write entries (and
create lock files) wherever it points; it is refused with one line naming it, and its target is left as
it was.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fxval.cache import RenderCache
from fxval.errors import InputError

FXVAL = [sys.executable, "-m", "fxval.cli"]
KEY = "ab" + "0" * 62
ARRAYS = {"color": np.zeros((2, 2, 3), dtype=np.float32)}


@pytest.mark.parametrize("where, use", [("renders", "load"), ("claims", "claim"), ("renders/ab", "load"),
                                        ("renders/ab", "store"), ("claims/ab", "claim")])
def test_a_link_below_the_cache_root_is_never_followed(tmp_path, where, use):
    root = tmp_path / "cache"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (root / where).parent.mkdir(parents=True, exist_ok=True)
    (root / where).symlink_to(elsewhere)
    with pytest.raises(InputError, match="symbolic link") as err:
        cache = RenderCache(root)
        if use == "load":
            cache.load(KEY)
        elif use == "store":
            cache.store(KEY, ARRAYS, {})
        else:
            with cache.claim(KEY):
                pass
    assert str(root / where) in str(err.value)
    assert list(elsewhere.iterdir()) == []
    assert (root / where).is_symlink()


def test_a_run_on_a_cache_with_linked_shards_is_one_line_and_writes_nothing_through_them(tmp_path):
    env = {**os.environ, "HOME": str(tmp_path / "home"), "FXVAL_CACHE_DIR": str(tmp_path / "unused")}
    run = [*FXVAL, "run", "--effects", "shading", "--res", "64x36", "--quiet", "--cache", "cache"]
    first = subprocess.run([*run, "--out", "out1"], capture_output=True, text=True, cwd=tmp_path, env=env,
                           timeout=600)
    assert first.returncode in (0, 1), first.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shards = sorted((tmp_path / "cache" / "renders").iterdir())
    assert shards
    for shard in shards:
        for entry in shard.iterdir():
            entry.unlink()
        shard.rmdir()
        shard.symlink_to(elsewhere)
    proc = subprocess.run([*run, "--out", "out2"], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=600)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("fxval: error: render cache folder") and "symbolic link" in lines[0]
    assert list(elsewhere.iterdir()) == []
