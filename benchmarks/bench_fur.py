"""Fur: the strand reference's render time (target: default preset at 640x360 in <= 60 s here), the shells'
strand lookup (how many strands a fragment's lookup visits in the spatial hash, per size of square: a cost
that does not depend on the machine's load), and the realtime variants' pass times over shell counts, on
the torus and on the seed paper's failure cases (a cube and a tetrahedron: the fins' pass, silhouette test
included, is timed on any mesh).

    .venv/bin/python benchmarks/bench_fur.py                       # all of it, 640x360
    .venv/bin/python benchmarks/bench_fur.py --realtime-only --res 320x180 --scenes torus --shells 16
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

SCENES = ("torus", "fur_cube", "fur_tetra")


def reference_times() -> bool:
    """Each preset's reference at 640x360, 64 spp, from an empty cache; whether the default met its target."""
    from fxval import compare
    from fxval.cache import RenderCache
    from fxval.reference.fur import fur_geometry
    from fxval.references import product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for preset in ("long_uncombed", "short_combed"):
            _, strands = fur_geometry(geometry, preset)
            cache = RenderCache(Path(tmp) / preset)
            start = time.perf_counter()
            a = render_reference(product("fur"), geometry, (640, 360), spp=64, seed=0, params={"preset": preset},
                                 cache=cache)
            seconds = time.perf_counter() - start
            b = render_reference(product("fur"), geometry, (640, 360), spp=64, seed=1, params={"preset": preset},
                                 cache=cache)
            ssim = compare.ssim(a.images["color"], b.images["color"], data_range=1.0)
            if preset == "long_uncombed":
                ok = seconds <= 60.0
            print(f"reference {preset}: {len(strands.length)} strands, 64 spp: {seconds:.1f} s, "
                  f"noise-floor SSIM {ssim:.4f}")
    print(f"target: default preset in <= 60 s: {'met' if ok else 'MISSED'}")
    return ok


def lookup_cost(scenes) -> None:
    """Strands a lookup visits at area-uniform points of each scene's skin, per grid the shells search."""
    import numpy as np

    from fxval.fur_strands import fur_skin, grow, preset_of, skin_texels
    from fxval.realtime.fur.grid import cell_bucket, strand_grids
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    print("\nstrand lookup: strands visited per lookup (mean, 90th percentile), at 20,000 skin points")
    for scene in scenes:
        geometry = build_geometry(load_scene(scene))
        skin = fur_skin(geometry)
        preset, seed = preset_of(geometry.scene, None)
        strands = grow(preset, skin, skin_texels(geometry, skin.material), seed=seed)
        points = grow(preset, skin, skin_texels(geometry, skin.material), seed=seed + 1).root.astype(np.float32)
        for grid in strand_grids(strands, preset):
            bucket = cell_bucket(np.floor((points - grid.origin) / np.float32(grid.cell)), grid.mask).astype(int)
            visited = grid.start[bucket + 1].astype(int) - grid.start[bucket]
            print(f"  {scene:<9} squares of half-side {grid.half_side / preset.spacing:.3f} spacing: "
                  f"{visited.mean():5.2f} mean, {np.percentile(visited, 90):4.0f} p90 "
                  f"({len(grid.items)} items, {grid.mask + 1} buckets)")


def realtime_times(resolution, scenes, variants, shell_counts) -> None:
    from common import pass_times

    from fxval.effects import effect
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    w, h = resolution
    print(f"\nrealtime, ms per frame (median of 3 after 1 warm-up), {w}x{h} with 4x4 supersampling")
    for scene in scenes:
        scene_geometry = build_geometry(load_scene(scene))
        for name in variants or effect("fur").variants:
            for shells in shell_counts or ((4, 8, 16, 32) if scene == "torus" else (16,)):
                t = pass_times("fur", name, scene_geometry, resolution, "end_to_end", (1, 3),
                               params={"shell_count": shells}, effect_params={"preset": "mesh"})
                print(f"  {scene:<9} {name:<12} {shells:>3} shells: skin {t['skin']:7.1f}  shells {t['shells']:8.1f}  "
                      f"fins {t.get('fins', 0.0):6.1f}  total {t['total']:8.1f}", flush=True)


def main(argv=None) -> int:
    from common import print_renderers

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realtime-only", action="store_true", help="skip the references' render times")
    parser.add_argument("--res", default="640x360", help="the realtime passes' resolution WxH")
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated fur scenes")
    parser.add_argument("--variants", default="", help="comma-separated variants (default: all)")
    parser.add_argument("--shells", default="", help="comma-separated shell counts (default: 4,8,16,32 on "
                        "the torus, 16 elsewhere)")
    args = parser.parse_args(argv)
    scenes = [s for s in args.scenes.split(",") if s]
    print_renderers()
    ok = True if args.realtime_only else reference_times()
    lookup_cost(scenes)
    realtime_times(tuple(int(x) for x in args.res.split("x")), scenes, [v for v in args.variants.split(",") if v],
                   [int(n) for n in args.shells.split(",") if n])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
