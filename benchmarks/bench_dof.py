"""Depth of field: the thin-lens ground truth's cost and convergence, and the realtime variants' times.

1. The thin-lens reference of `atrium`'s default view at 640x360 (8 spotlights, every light evaluated per
   sample, plus the pinhole view and depth it carries): render time and noise-floor SSIM between two
   independent seeds. Target: SSIM >= 0.98 in <= 30 s.
2. Each variant's DoF pass at 640x360 and 1920x1080 (isolated input), on this machine's GL renderer.

    .venv/bin/python benchmarks/bench_dof.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    import numpy as np

    from fxval import compare
    from fxval.cache import RenderCache
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import renderer_info, timing_source
    from fxval.mitsuba_env import active_choice
    from fxval.references import product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("atrium"))
    lens = product("thinlens")
    print(f"GL renderer: {renderer_info()['gl_renderer']} ({timing_source()}); Mitsuba {active_choice().variant}")
    print("\nground truth: atrium 640x360, thin lens (aperture 5 cm, focus 3.5 m)")
    print(f"{'spp':>6}{'seconds':>10}{'noise-floor SSIM':>18}")
    ok = False
    with tempfile.TemporaryDirectory() as tmp:
        cache = RenderCache(Path(tmp))
        for spp in (64, 128, 256):
            start = time.perf_counter()
            a = render_reference(lens, geometry, (640, 360), spp=spp, seed=0, cache=cache)
            seconds = time.perf_counter() - start
            b = render_reference(lens, geometry, (640, 360), spp=spp, seed=1, cache=cache)
            ssim = compare.ssim(a.images["color"], b.images["color"], data_range=1.0)
            ok |= ssim >= 0.98 and seconds <= 30.0
            print(f"{spp:>6}{seconds:>10.2f}{ssim:>18.4f}")
        reference = a.images
    print(f"target SSIM >= 0.98 in <= 30 s: {'met' if ok else 'MISSED'}")

    eff = effect("dof")
    print("\nrealtime DoF pass, isolated input, ms per frame (median of 5 after 2 warm-up frames)")
    print(f"{'variant':<12}{'resolution':>12}{'dof ms':>10}")
    for res in ((640, 360), (1920, 1080)):
        ref = reference if res == (640, 360) else {
            k: np.kron(v, np.ones((3, 3) + ((1,) if v.ndim == 3 else ()), dtype=v.dtype))
            for k, v in reference.items()}  # the same view, upsampled: the pass cost depends on size only
        for name, variant in eff.variants.items():
            params = variant.resolve_params(None, where=name)
            out = eff.render(RealtimeRequest(geometry, res, variant, params, "isolated", (2, 5), reference=ref))
            print(f"{name:<12}{f'{res[0]}x{res[1]}':>12}{out.timings_ms['dof']:>10.2f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
