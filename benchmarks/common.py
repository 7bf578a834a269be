"""What the benchmarks share: the machine's renderers, and a ground truth's cost and convergence."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def print_renderers() -> None:
    """The GL renderer (and how passes are timed on it) and the Mitsuba variant, on one line."""
    from fxval.gl import renderer_info, timing_source
    from fxval.mitsuba_env import active_choice

    print(f"GL renderer: {renderer_info()['gl_renderer']} ({timing_source()}); Mitsuba {active_choice().variant}")


def convergence(scene: str, product: str, about: str, spps, *, target_ssim: float, budget_s: float,
                resolution=(640, 360), params=None, compared=lambda images: images["color"], mask=None):
    """The renderers, then the ground truth ``product`` of embedded ``scene`` at each spp of ``spps`` with
    two seeds, from an empty cache: the seconds of one and the noise-floor SSIM between the two (of
    ``compared(images)``, over ``mask(images)``), printed under the title ``about``.

    Returns (the scene's geometry, whether some spp met ``target_ssim`` within ``budget_s``, the last
    render's images).
    """
    from fxval import compare
    from fxval.cache import RenderCache
    from fxval.references import product as reference_product, render_reference
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    geometry, prod = build_geometry(load_scene(scene)), reference_product(product)
    print_renderers()
    print(f"\nground truth: {scene} {resolution[0]}x{resolution[1]}, {about}")
    print(f"{'spp':>6}{'seconds':>10}{'noise-floor SSIM':>18}")
    ok = False
    with tempfile.TemporaryDirectory() as tmp:
        cache = RenderCache(Path(tmp))  # empty: every render is timed
        for spp in spps:
            start = time.perf_counter()
            a = render_reference(prod, geometry, resolution, spp=spp, seed=0, params=params, cache=cache)
            seconds = time.perf_counter() - start
            b = render_reference(prod, geometry, resolution, spp=spp, seed=1, params=params, cache=cache)
            ssim = compare.ssim(compared(a.images), compared(b.images), data_range=1.0,
                                mask=mask(a.images) if mask else None)
            ok |= ssim >= target_ssim and seconds <= budget_s
            print(f"{spp:>6}{seconds:>10.2f}{ssim:>18.4f}")
    print(f"target SSIM >= {target_ssim:g} in <= {budget_s:g} s: {'met' if ok else 'MISSED'}")
    return geometry, ok, a.images


def pass_times(effect_name: str, variant_name: str, geometry, resolution, mode: str, frames, *, params=None,
               **request) -> dict[str, float]:
    """The ms of each pass of one realtime render of a variant (its default parameters, updated with
    ``params``); ``request``: further fields of the RealtimeRequest (reference=..., effect_params=...)."""
    from fxval.effects import RealtimeRequest, effect

    eff = effect(effect_name)
    variant = eff.variant(variant_name)
    resolved = {**variant.resolve_params(None, where=f"{effect_name}/{variant_name}"), **(params or {})}
    return eff.render(RealtimeRequest(geometry, tuple(resolution), variant, resolved, mode, tuple(frames),
                                      **request)).timings_ms
