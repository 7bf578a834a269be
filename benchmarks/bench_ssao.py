"""SSAO: the ground truth's cost and convergence, and the realtime variants' pass times.

1. The ray-traced AO of `atrium` at 640x360 at several spp: render time and noise-floor SSIM (between two
   independent seeds, on the AO buffer over fully covered pixels). Target: SSIM >= 0.98 in <= 5 s.
2. Each variant's pass times (G-buffer, AO, blur) at 640x360 and 1920x1080, end-to-end mode, on this
   machine's GL renderer (named in the output).

    .venv/bin/python benchmarks/bench_ssao.py
"""

from __future__ import annotations

import sys


def main() -> int:
    from common import convergence, pass_times

    from fxval.effects import effect
    from fxval.run import as_rgb

    geometry, ok, reference = convergence(
        "atrium", "ao", "radius 1 m", (64, 128, 256), target_ssim=0.98, budget_s=5.0, params={"radius": 1.0},
        compared=lambda images: as_rgb(images["ao"]), mask=lambda images: images["coverage"] >= 0.999)

    eff = effect("ssao")
    print("\nrealtime, end_to_end, ms per frame (median of 5 after 2 warm-up frames)")
    print(f"{'variant':<18}{'resolution':>12}{'gbuffer':>10}{'ssao':>10}{'blur':>10}{'total':>10}")
    for res in ((640, 360), (1920, 1080)):
        for name in eff.variants:
            t = pass_times("ssao", name, geometry, res, "end_to_end", (2, 5),
                           reference=reference if res == (640, 360) else None)
            print(f"{name:<18}{f'{res[0]}x{res[1]}':>12}{t.get('gbuffer', 0):>10.2f}{t.get('ssao', 0):>10.2f}"
                  f"{t.get('blur', 0):>10.2f}{t['total']:>10.2f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
