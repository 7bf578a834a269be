"""Depth of field: the thin-lens ground truth's cost and convergence, and the realtime variants' times.

1. The thin-lens reference of `atrium`'s default view at 640x360 (8 spotlights, every light evaluated per
   sample, plus the pinhole view and depth it carries): render time and noise-floor SSIM between two
   independent seeds. Target: SSIM >= 0.98 in <= 30 s.
2. Each variant's DoF pass at 640x360 and 1920x1080 (isolated input), on this machine's GL renderer.

    .venv/bin/python benchmarks/bench_dof.py
"""

from __future__ import annotations

import sys


def main() -> int:
    import numpy as np
    from common import convergence, pass_times

    from fxval.effects import effect

    geometry, ok, reference = convergence("atrium", "thinlens", "thin lens (aperture 5 cm, focus 3.5 m)",
                                          (64, 128, 256), target_ssim=0.98, budget_s=30.0)

    eff = effect("dof")
    print("\nrealtime DoF pass, isolated input, ms per frame (median of 5 after 2 warm-up frames)")
    print(f"{'variant':<12}{'resolution':>12}{'dof ms':>10}")
    for res in ((640, 360), (1920, 1080)):
        ref = reference if res == (640, 360) else {
            k: np.kron(v, np.ones((3, 3) + ((1,) if v.ndim == 3 else ()), dtype=v.dtype))
            for k, v in reference.items()}  # the same view, upsampled: the pass cost depends on size only
        for name in eff.variants:
            ms = pass_times("dof", name, geometry, res, "isolated", (2, 5), reference=ref)["dof"]
            print(f"{name:<12}{f'{res[0]}x{res[1]}':>12}{ms:>10.2f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
