"""Ground-truth products: what ``reference/`` declares, and how the core renders and caches them.

Each folder of ``reference/`` declares one :class:`ReferenceProduct` as ``REFERENCE``: a name, the outputs
it renders (``color``, ``depth``, ``coverage``...; effects declare which of them they read, checked before
anything renders) and a ``prepare`` function that builds its Mitsuba scene once and returns a function
rendering ``spp`` samples with a given seed, which must return exactly those outputs. The core never names
a product; effects ask for one by the name they declare.

Renders are split into passes, each with its own seed, so long renders show progress and stay within
memory; with a box pixel filter the mean of equal passes is the same estimator as one render of all the
samples. A result is cached by content (see :mod:`fxval.cache`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np

from fxval.cache import RenderCache, content_key
from fxval.errors import InputError
from fxval.scene.geometry import SceneGeometry

RenderPass = Callable[[int, int], dict[str, np.ndarray]]  # (seed, spp) -> images


@dataclass(frozen=True)
class ReferenceJob:
    geometry: SceneGeometry
    resolution: tuple[int, int]
    params: dict


@dataclass(frozen=True)
class ReferenceProduct:
    name: str
    summary: str
    prepare: Callable[[ReferenceJob], RenderPass]
    outputs: tuple[str, ...]  # the images every render pass returns, by name
    defaults: dict = field(default_factory=dict)
    spp: dict = field(default_factory=lambda: {"draft": 32, "final": 256})
    pass_spp: int = 16  # samples per pass (progress granularity)


@dataclass
class ReferenceResult:
    images: dict[str, np.ndarray]
    seconds: float  # render time when it was rendered (also when read back from the cache)
    spp: int
    seed: int
    cached: bool
    variant: str


@lru_cache(maxsize=1)
def products() -> dict[str, ReferenceProduct]:
    import fxval.reference as pkg

    from fxval.registry import declarations

    return {p.name: p for p in declarations(pkg, "REFERENCE", ReferenceProduct)}


def product(name: str) -> ReferenceProduct:
    from fxval.registry import by_name

    return by_name(products(), "reference", name)


def _source_digest(prod: ReferenceProduct) -> str:
    """Digest of the code that renders the product (:mod:`fxval.provenance`: the modules its declaring
    module imports, transitively, and their data files), so editing any of it invalidates cached renders."""
    from fxval.provenance import declaring_module, source_digest

    return source_digest(declaring_module(prod, "REFERENCE"))


def _cache_key(prod: ReferenceProduct, geometry: SceneGeometry, resolution, spp: int, seed: int, params: dict,
               variant: str) -> str:
    """Everything that determines the render (:mod:`fxval.provenance` for its code)."""
    from importlib import metadata

    return content_key({
        "product": prod.name, "scene": geometry.digest, "params": params, "resolution": list(resolution),
        "spp": spp, "seed": seed, "mitsuba": metadata.version("mitsuba"), "drjit": metadata.version("drjit"),
        "variant": variant, "code": _source_digest(prod),
    })


def _accumulate(prod: ReferenceProduct, render_pass, spp: int, seed: int, progress) -> dict[str, np.ndarray]:
    """The mean of ``spp`` samples per pixel, rendered ``prod.pass_spp`` at a time, each output as declared."""
    sums: dict[str, np.ndarray] = {}
    done = 0
    index = 0
    while done < spp:
        n = min(prod.pass_spp, spp - done)
        # Independent pass seeds derived from the run's seed; passes never share a seed across runs.
        images = render_pass(seed * 1_000_003 + index, n)
        if set(images) != set(prod.outputs):
            raise RuntimeError(f"reference '{prod.name}' rendered {', '.join(sorted(images))}, but declares the "
                               f"outputs {', '.join(prod.outputs)}")
        for k, v in images.items():
            sums[k] = sums.get(k, 0.0) + v.astype(np.float64) * n
        done += n
        index += 1
        if progress:
            progress(done, spp)
    return {k: (v / spp).astype(np.float32) for k, v in sums.items()}


def render_reference(
    prod: ReferenceProduct,
    geometry: SceneGeometry,
    resolution: tuple[int, int],
    *,
    spp: int,
    seed: int,
    params: dict | None = None,
    cache: RenderCache,
    progress: Callable[[int, int], None] | None = None,
) -> ReferenceResult:
    """Render (or fetch from the cache) ``spp`` samples per pixel of ``prod`` with ``seed``."""
    from fxval.mitsuba_env import active_choice

    merged = {**prod.defaults, **(params or {})}
    unknown = sorted(set(merged) - set(prod.defaults))
    if unknown:
        raise InputError(f"reference '{prod.name}': unknown parameter(s) {', '.join(unknown)}")
    variant = active_choice().variant
    key = _cache_key(prod, geometry, resolution, spp, seed, merged, variant)
    hit = cache.load(key)
    if hit is None:
        # One process renders a key at a time (two xdist workers, two runs); one that waited here reads it.
        with cache.claim(key):
            hit = cache.load(key)
            if hit is None:
                start = time.perf_counter()
                result = _accumulate(prod, prod.prepare(ReferenceJob(geometry, resolution, merged)), spp, seed,
                                     progress)
                seconds = time.perf_counter() - start
                cache.store(key, result, {"seconds": seconds, "variant": variant, "spp": spp, "seed": seed})
                return ReferenceResult(result, seconds, spp, seed, False, variant)
    images, info = hit
    if progress:
        progress(spp, spp)
    return ReferenceResult(images, info["seconds"], spp, seed, True, info["variant"])
