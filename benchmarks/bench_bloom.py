"""Bloom: the exact convolution of a 1920x1080 HDR image with the Spencer PSF, and the realtime variants.

Target: the convolution (FFT, the whole image) takes <= 2 s here. The PSF kernel is built once per
resolution and field of view (cached), timed separately.

    .venv/bin/python benchmarks/bench_bloom.py
"""

from __future__ import annotations

import statistics
import sys
import time


def main() -> int:
    import numpy as np

    from fxval.optics import pixels_per_degree, psf_kernel
    from fxval.reference.bloom import convolve

    w, h = 1920, 1080
    start = time.perf_counter()
    kernel = psf_kernel("spencer", (h, w), pixels_per_degree(w, 75.0))
    print(f"PSF kernel {kernel.shape[1]}x{kernel.shape[0]}: {time.perf_counter() - start:.2f} s (once, cached)")
    rng = np.random.default_rng(0)
    image = (rng.random((h, w, 3)) ** 8 * 50).astype(np.float32)  # HDR: a few very bright pixels
    times = []
    for _ in range(3):
        start = time.perf_counter()
        convolve(image, kernel)
        times.append(time.perf_counter() - start)
    best, median = min(times), statistics.median(times)
    print(f"exact convolution 1920x1080x3: median {median:.2f} s, min {best:.2f} s (3 runs); target <= 2 s: "
          f"{'met' if median <= 2.0 else 'MISSED'}")

    from fxval.effects import effect
    from fxval.gl import renderer_info, timing_source
    from fxval.realtime.bloom import apply
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry = build_geometry(load_scene("atrium"))
    print(f"\nrealtime bloom pass on {renderer_info()['gl_renderer']} ({timing_source()}), ms per frame")
    for res in ((640, 360), (1920, 1080)):
        img = image[: res[1], : res[0]].copy()
        for name, variant in effect("bloom").variants.items():
            params = variant.resolve_params(None, where=name)
            _, ms = apply(variant, params, img, geometry, res, psf_name="spencer", frames=(2, 5))
            print(f"  {name:<20}{res[0]}x{res[1]}{ms['bloom']:>10.2f}")
    return 0 if median <= 2.0 else 1


if __name__ == "__main__":
    sys.exit(main())
