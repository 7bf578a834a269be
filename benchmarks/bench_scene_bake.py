"""Bake time and peak memory of a large glTF scene: the courtyard of scripts/make_courtyard.py tessellated
to about 300k triangles in 106 primitives (a Sponza's size), baked by fxval.scene.geometry, then loaded
back from the render cache as a second run does (fxval.scene.baked).

    .venv/bin/python benchmarks/bench_scene_bake.py [--sections N]

Times are of untraced steps; peak memory is tracemalloc's peak of Python allocations (numpy's arrays
included) in a second, traced pass of each step, and the process's maximum resident set size
(resource.getrusage) after all of them. Targets: the bake in a few seconds
(5 s here), the cached load in under one, and peak memory under 1.5 GB.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
BAKE_TARGET_S, LOAD_TARGET_S, PEAK_TARGET_BYTES = 5.0, 1.0, 1.5e9


def timed(step):
    """(what ``step()`` returns, its seconds)."""
    start = time.perf_counter()
    value = step()
    return value, time.perf_counter() - start


def peak_bytes(step) -> int:
    """tracemalloc's peak during ``step()`` (a separate pass: tracing slows the allocations it counts)."""
    tracemalloc.start()
    step()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main() -> None:
    import make_courtyard

    from fxval.cache import RenderCache
    from fxval.scene import load_scene
    from fxval.scene.baked import load_baked

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sections", type=int, default=1800, help="sections per column (1800: about 300k triangles)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = make_courtyard.build(Path(folder) / "scene", sections=args.sections)
        scene = load_scene(str(path.with_suffix(".toml")))
        cache = RenderCache(Path(folder) / "timed")  # empty: the first build bakes and stores
        geometry, bake_s = timed(lambda: _bake(scene, cache))
        loaded, load_s = timed(lambda: load_baked(cache, scene))  # what a second run does
        traced = RenderCache(Path(folder) / "traced")
        bake_peak = peak_bytes(lambda: _bake(scene, traced))
        load_peak = peak_bytes(lambda: load_baked(traced, scene))
    assert loaded is not None and loaded.digest == geometry.digest, "the cached scene differs from the bake"
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    tris = sum(len(m.indices) for m in geometry.meshes)
    print(f"{tris} triangles in {len(geometry.meshes)} primitives")
    print(f"bake (first run, stored in the cache): {bake_s:.2f} s, peak {bake_peak / 2**20:.0f} MiB (tracemalloc)")
    print(f"load (a later run, from the cache):    {load_s:.2f} s, peak {load_peak / 2**20:.0f} MiB (tracemalloc)")
    print(f"max RSS {rss / 2**20:.0f} MiB")
    met = (bake_s <= BAKE_TARGET_S and load_s <= LOAD_TARGET_S and max(bake_peak, load_peak, rss) < PEAK_TARGET_BYTES)
    print(f"targets: bake <= {BAKE_TARGET_S:g} s, load <= {LOAD_TARGET_S:g} s, peak under 1.5 GB: "
          + ("met" if met else "MISSED"))


def _bake(scene, cache):
    from fxval.scene.baked import keep_baked
    from fxval.scene.geometry import _GEOMETRY_CACHE, build_geometry

    _GEOMETRY_CACHE.clear()  # the process's own copy: this pass must bake again
    geometry = build_geometry(scene, cache=cache)
    keep_baked(cache, [geometry])  # as a run does once its input is checked
    return geometry


if __name__ == "__main__":
    main()
