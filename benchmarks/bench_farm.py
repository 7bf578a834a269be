"""The reference farm (fxval.farm): the default run's references in this process, on 1 and on 2 local
Dask worker processes, each from an empty render cache, side by side in one run.

For each engine: the seconds to start it (a LocalCluster and its workers' Mitsuba probe), the wall time of
every reference of the default run (`fxval run`'s cases: both seeds of each distinct reference), the speed-up
(the in-process wall time over this one), the seconds the workers spent in their passes (preparing a scene when they
had to, and rendering), and the overhead per pass: (wall time x workers - worker seconds) / passes, the
time a worker slot was not rendering (scheduling, moving scenes and images, the client adding passes up).
The Dr.Jit kernel caches are warm (a first run on a machine compiles kernels once). Timings on a shared
machine vary with the other work on it: compare engines of one run only.

    .venv/bin/python benchmarks/bench_farm.py [--res 640x360] [--quality draft] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path


def references_of(resolution, quality: str) -> list[tuple]:
    """(product, scene, params, spp) of every distinct reference of the default run, each once."""
    from fxval.effects import effect
    from fxval.references import product
    from fxval.run import plan

    found = {}
    for spec in plan(resolution=resolution, quality=quality):
        eff = effect(spec.effect)
        prod = product(eff.reference)
        key = (prod.name, str(spec.scene), tuple(sorted(eff.reference_params.items())))
        found.setdefault(key, (prod, spec.scene, dict(eff.reference_params), prod.spp[quality]))
    return list(found.values())


def render_all(references, resolution, engine, cache_dir: Path) -> tuple[float, float | None, int]:
    """Every reference with both seeds on ``engine``, all started before any is waited for (as a run on a
    farm does): (wall seconds, worker seconds or None in process, passes)."""
    from fxval.cache import RenderCache
    from fxval.references import pass_plan, submit_reference
    from fxval.run import NOISE_SEEDS
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    cache = RenderCache(cache_dir)
    geometry = {scene: build_geometry(load_scene(scene)) for _, scene, _, _ in references}
    start = time.perf_counter()
    pending = [submit_reference(prod, geometry[scene], resolution, spp=spp, seed=seed, params=params, cache=cache,
                                engine=engine)
               for prod, scene, params, spp in references for seed in NOISE_SEEDS]
    results = [p.result() for p in pending]
    wall = time.perf_counter() - start
    passes = sum(len(pass_plan(prod, spp, 0)) for prod, _, _, spp in references) * len(NOISE_SEEDS)
    return wall, (sum(r.seconds for r in results) if getattr(engine, "remote", False) else None), passes


def main() -> int:
    from common import print_renderers

    from fxval.case import parse_resolution
    from fxval.farm import open_engine

    ap = argparse.ArgumentParser()
    ap.add_argument("--res", default="640x360", help="resolution WxH (default: the default run's, 640x360)")
    ap.add_argument("--quality", default="draft", choices=["draft", "final"])
    ap.add_argument("--workers", default="1,2", help="comma-separated local worker counts")
    args = ap.parse_args()
    resolution = parse_resolution(args.res)
    references = references_of(resolution, args.quality)
    print_renderers()
    print(f"the default run's references at {resolution[0]}x{resolution[1]}, {args.quality}: "
          + ", ".join(f"{p.name}/{s} {spp} spp" for p, s, _, spp in references) + ", two seeds each")
    rows = []
    for workers in [0, *[int(w) for w in args.workers.split(",")]]:
        start = time.perf_counter()
        engine = open_engine(workers=workers or None)
        started = time.perf_counter() - start
        try:
            with tempfile.TemporaryDirectory() as tmp:  # cold: nothing cached
                wall, worker_s, passes = render_all(references, resolution, engine, Path(tmp))
        finally:
            engine.close()
        rows.append((workers, started, wall, worker_s, passes))
    base = rows[0][2]
    print(f"\n{'engine':<16}{'start s':>9}{'wall s':>9}{'speed-up':>10}{'worker s':>10}{'passes':>8}{'overhead/pass s':>17}")
    for workers, started, wall, worker_s, passes in rows:
        name = f"{workers} worker{'s' if workers > 1 else ''}" if workers else "in process"
        overhead = f"{(wall * workers - worker_s) / passes:.2f}" if workers else "-"
        shown = f"{worker_s:.1f}" if worker_s is not None else "-"
        print(f"{name:<16}{started:>9.1f}{wall:>9.1f}{base / wall:>10.2f}{shown:>10}{passes:>8}{overhead:>17}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
