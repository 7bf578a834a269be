"""A run's memory follows what its cases share, not how many cases it has.

Each run is a fresh process (its peak resident memory is its own) that runs N cases of one scene, each
with its own parameters (so each renders its own realtime frame and writes its own arrays) against one
shared reference, and reports its peak RSS and the peak of the memory Python and numpy allocate
(tracemalloc) while it runs. A case whose arrays outlived its written results would add each
case's images, masks and error maps to both peaks: at 320x180 that is about 1.7 MB a case, so the 35 cases
more of the long run would add some 60 MB, beyond the 10% allowed (the short run's RSS is some 270 MB, its
tracemalloc peak some 65 MB).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from fxval.cache import RenderCache
from fxval.gl import GpuSession, context
from fxval.realtime.deferred import GBUFFER
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

PROBE = r"""
import json, resource, sys, tracemalloc
from pathlib import Path

from fxval.cache import RenderCache
from fxval.case import make_case
from fxval.run import run

count, first, cache = int(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
# Isolated SSAO: its inputs are the reference's own AOVs, so each case is one cheap GL pass and its arrays.
specs = [make_case("ssao", "seed", "atrium", mode="isolated", resolution=(320, 180), quality="draft",
                   params={"bias": 0.02 + 0.0005 * (first + i)}) for i in range(count)]
tracemalloc.start()
# No report folder: every case's files are still written (into a scratch folder), the page is not.
result = run(specs, None, cache=RenderCache(cache), quiet=True)
print(json.dumps({"rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "traced": tracemalloc.get_traced_memory()[1],
                  "statuses": sorted({c.status for c in result.cases}), "cases": len(result.cases)}))
"""


def _probe(tmp_path: Path, count: int, first: int) -> dict:
    """Peaks of one run of ``count`` cases, their parameters starting at the ``first``-th."""
    cache = tmp_path / "cache"
    proc = subprocess.run([sys.executable, "-c", PROBE, str(count), str(first), str(cache)], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "FXVAL_CACHE_DIR": str(cache)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    assert found["cases"] == count and "error" not in found["statuses"], found
    return found


def test_peak_memory_of_a_run_does_not_grow_with_its_cases(tmp_path):
    _probe(tmp_path, 1, 1000)  # the shared references rendered and cached: both runs below read them
    # Parameters of their own: every case of either run renders its realtime frame and computes its metrics.
    short, long = _probe(tmp_path, 5, 0), _probe(tmp_path, 40, 100)
    assert long["rss"] <= 1.10 * short["rss"], (short, long)
    assert long["traced"] <= 1.10 * short["traced"], (short, long)


def test_the_ssao_variants_read_one_gbuffer_render_until_its_scene_is_let_go(tmp_path):
    gpu = GpuSession(ctx=context())
    geometry = build_geometry(load_scene("atrium"), cache=RenderCache(tmp_path))
    try:
        first, first_ms = GBUFFER.outputs_of(gpu, geometry, (64, 36), (0, 1))
        again, again_ms = GBUFFER.outputs_of(gpu, geometry, (64, 36), (0, 1))
        assert again["albedo"] is first["albedo"] and again["normal_depth"] is first["normal_depth"]
        assert again_ms == first_ms  # the one render's ms, not a second render's
        assert not first["albedo"].flags.writeable  # one variant cannot change another's input
        # A run lets go of a scene after its last case (fxval.run.Runner.release_unneeded): its targets go too.
        gpu.release_where(lambda key: geometry.digest in key)
        later, _ = GBUFFER.outputs_of(gpu, geometry, (64, 36), (0, 1))
        assert later["albedo"] is not first["albedo"]
        np.testing.assert_array_equal(later["albedo"], first["albedo"])
    finally:
        gpu.release()
