"""The per-pixel test of the exactness claims (fxval.pixeltest), measured: its false-alarm rate and power.

For each accuracy case that declares a pixel test (shading/blinn_phong and phong/phong on calibration), at
640x360 draft, against 20 independent reference pairs (seeds apart from a run's):

1. how often the realtime image fails (the declared alpha, 0.01, allows 0.2 of 20; 2 or more is
   P < 0.017 if the test holds its size);
2. the pure null: one more independent reference tested against each pair with no margin (its own
   variance added), whose failures measure the test's size without the realtime side's differences;
3. two deliberately wrong realtime images: a 1% intensity error and a half-texel shift (bilinear reads at
   the texels' corners), each of which must fail at every seed;
4. each reference's convergence: its error against twice the samples, log-log slope over 16..128 spp.

Prints the table, the time and the peak resident memory, and writes its section of docs/performance.md.
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path

from bench_materials import write_section
from common import print_renderers

CASES = (("shading", "blinn_phong"), ("phong", "phong"))
SCENE = "calibration"
SEEDS = 20
RESOLUTION = (640, 360)
CONVERGENCE_SPPS = [16, 32, 64, 128]
ONE_PERCENT, HALF_TEXEL = "1% intensity error", "half-texel shift"  # fxval.acceptance.WRONG


def main() -> int:
    from fxval.acceptance import SLOPE_TOLERANCE, case_images, convergence, false_alarms
    from fxval.cache import RenderCache

    print_renderers()
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else SEEDS
    lines = [f"{'case':<22}{'realtime fails':>16}{'max t':>8}{'null fails':>12}{'1% error fails':>16}"
             f"{'half-texel fails':>18}{'slope':>8}{'seconds':>9}"]
    ok = True
    start_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        cache = RenderCache(Path(tmp))  # empty: every reference is rendered and timed
        for effect_name, variant in CASES:
            start = time.perf_counter()
            case = case_images(effect_name, variant, SCENE, RESOLUTION, cache)
            measured = false_alarms(case, seeds, cache)
            converged = convergence(case.product, case.geometry, RESOLUTION, CONVERGENCE_SPPS, cache,
                                    params=case.params, output=case.compared)
            seconds = time.perf_counter() - start
            wrong = measured.wrong_failures
            lines.append(f"{effect_name + '/' + variant:<22}{f'{measured.realtime_failures}/{seeds}':>16}"
                         f"{max(measured.realtime_statistics):>8.2f}{f'{measured.null_failures}/{seeds}':>12}"
                         f"{f'{wrong[ONE_PERCENT]}/{seeds}':>16}"
                         f"{f'{wrong[HALF_TEXEL]}/{seeds}':>18}{converged.slope:>8.2f}"
                         f"{seconds:>9.1f}")
            ok &= measured.realtime_failures <= 1 and all(n == seeds for n in wrong.values()) and converged.converges
            lines.append(f"  null statistics (largest t per seed): "
                         f"{', '.join(f'{t:.1f}' for t in measured.null_statistics)}")
            lines.append(f"  convergence errors at {CONVERGENCE_SPPS} spp against twice the samples: "
                         f"{', '.join(f'{e:.3g}' for e in converged.errors)}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    lines.append(f"alpha 0.01 (Sidak over each case's mask); slope at most {-1 + SLOPE_TOLERANCE:.2f} converges")
    lines.append(f"total {time.perf_counter() - start_all:.1f} s, peak resident memory {peak / 1e9:.2f} GB: "
                 f"{'met' if ok else 'MISSED'}")
    print("\n".join(lines))
    write_section("pixeltest", f"calibration at {RESOLUTION[0]}x{RESOLUTION[1]} draft, {seeds} reference pairs, "
                  "from an empty cache", lines)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
