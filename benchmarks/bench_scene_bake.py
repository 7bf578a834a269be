"""Bake time and peak memory of a large glTF scene: the courtyard of scripts/make_courtyard.py tessellated
to about 300k triangles in 108 primitives (a Sponza's size), baked by fxval.scene.geometry.

    .venv/bin/python benchmarks/bench_scene_bake.py [--sections N]

Peak memory is tracemalloc's peak of Python allocations (numpy's arrays included) during the bake, and the
process's maximum resident set size (resource.getrusage) after it. The target: under 1.5 GB.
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


def main() -> None:
    import make_courtyard

    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sections", type=int, default=1800, help="sections per column (1800: about 300k triangles)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = make_courtyard.build(Path(folder), sections=args.sections)
        scene = load_scene(str(path.with_suffix(".toml")))
        tracemalloc.start()
        start = time.perf_counter()
        geometry = build_geometry(scene)
        seconds = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    tris = sum(len(m.indices) for m in geometry.meshes)
    print(f"baked {tris} triangles in {len(geometry.meshes)} primitives: {seconds:.2f} s, "
          f"peak {peak / 2**20:.0f} MiB (tracemalloc), max RSS {rss:.0f} MiB")
    print("target: peak under 1.5 GB: " + ("met" if peak < 1.5e9 and rss * 2**20 < 1.5e9 else "MISSED"))


if __name__ == "__main__":
    main()
