"""Fur: the strand reference's render time (target: default preset at 640x360 in <= 60 s here), and the
realtime variants' pass times over shell counts, on the torus and on the seed paper's failure cases (a cube
and a tetrahedron: the fins' pass, silhouette test included, is timed on any mesh).

    .venv/bin/python benchmarks/bench_fur.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    from common import pass_times, print_renderers

    from fxval import compare
    from fxval.cache import RenderCache
    from fxval.effects import effect
    from fxval.reference.fur import fur_geometry
    from fxval.references import product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("torus"))
    print_renderers()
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
    print("\nrealtime, ms per frame (median of 3 after 1 warm-up), 640x360 with 4x4 supersampling")
    for scene in ("torus", "fur_cube", "fur_tetra"):
        scene_geometry = build_geometry(load_scene(scene))
        for name in effect("fur").variants:
            for shells in (4, 8, 16, 32) if scene == "torus" else (16,):
                t = pass_times("fur", name, scene_geometry, (640, 360), "end_to_end", (1, 3),
                               params={"shell_count": shells}, effect_params={"preset": "mesh"})
                print(f"  {scene:<9} {name:<12} {shells:>3} shells: skin {t['skin']:7.1f}  shells {t['shells']:8.1f}  "
                      f"fins {t.get('fins', 0.0):6.1f}  total {t['total']:8.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
