"""SSAO: the ground truth's cost and convergence, and the realtime variants' pass times.

1. The ray-traced AO of `atrium` at 640x360 at several spp: render time and noise-floor SSIM (between two
   independent seeds, on the AO buffer over fully covered pixels). Target: SSIM >= 0.98 in <= 5 s.
2. Each variant's pass times (G-buffer, AO, blur) at 640x360 and 1920x1080, end-to-end mode, on this
   machine's GL renderer (named in the output).

    .venv/bin/python benchmarks/bench_ssao.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main() -> int:

    from fxval import compare
    from fxval.cache import RenderCache
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import renderer_info, timing_source
    from fxval.mitsuba_env import active_choice
    from fxval.references import product, render_reference
    from fxval.run import as_rgb
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("atrium"))
    ao = product("ao")
    print(f"GL renderer: {renderer_info()['gl_renderer']} ({timing_source()}); Mitsuba {active_choice().variant}")
    print("\nground truth: atrium 640x360, radius 1 m")
    print(f"{'spp':>6}{'seconds':>10}{'noise-floor SSIM':>18}")
    ok = False
    with tempfile.TemporaryDirectory() as tmp:
        cache = RenderCache(Path(tmp))  # empty: every render is timed
        for spp in (64, 128, 256):
            start = time.perf_counter()
            a = render_reference(ao, geometry, (640, 360), spp=spp, seed=0, params={"radius": 1.0}, cache=cache)
            seconds = time.perf_counter() - start
            b = render_reference(ao, geometry, (640, 360), spp=spp, seed=1, params={"radius": 1.0}, cache=cache)
            mask = a.images["coverage"] >= 0.999
            ssim = compare.ssim(as_rgb(a.images["ao"]), as_rgb(b.images["ao"]), data_range=1.0, mask=mask)
            ok |= ssim >= 0.98 and seconds <= 5.0
            print(f"{spp:>6}{seconds:>10.2f}{ssim:>18.4f}")
        reference = a.images
    print(f"target SSIM >= 0.98 in <= 5 s: {'met' if ok else 'MISSED'}")

    eff = effect("ssao")
    print("\nrealtime, end_to_end, ms per frame (median of 5 after 2 warm-up frames)")
    print(f"{'variant':<18}{'resolution':>12}{'gbuffer':>10}{'ssao':>10}{'blur':>10}{'total':>10}")
    for res in ((640, 360), (1920, 1080)):
        for name, variant in eff.variants.items():
            params = variant.resolve_params(None, where=name)
            out = eff.render(RealtimeRequest(geometry, res, variant, params, "end_to_end", (2, 5),
                                             reference=reference if res == (640, 360) else None))
            t = out.timings_ms
            print(f"{name:<18}{f'{res[0]}x{res[1]}':>12}{t.get('gbuffer', 0):>10.2f}{t.get('ssao', 0):>10.2f}"
                  f"{t.get('blur', 0):>10.2f}{t['total']:>10.2f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
