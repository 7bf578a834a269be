"""Ground-truth products: what ``reference/`` declares, and how the core renders and caches them.

Each folder of ``reference/`` declares one :class:`ReferenceProduct` as ``REFERENCE``: a name, the outputs
it renders (``color``, ``depth``, ``coverage``...; effects declare which of them they read, checked before
anything renders) and a ``prepare`` function that builds its Mitsuba scene once and returns a function
rendering ``spp`` samples with a given seed, which must return exactly those outputs. The core never names
a product; effects ask for one by the name they declare.

Renders are split into passes, each with its own seed, so long renders show progress and stay within
memory; with a box pixel filter the mean of equal passes is the same estimator as one render of all the
samples. The passes are also the task unit of a reference farm (:mod:`fxval.farm`): its workers render
them and the client adds them up in the same order with the same arithmetic (:class:`PassSum`). A result
is cached by content (see :mod:`fxval.cache`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np

from fxval.cache import RenderCache, content_key
from fxval.errors import InputError
from fxval.processes import return_freed_memory
from fxval.scene.geometry import SceneGeometry
from fxval.scene.parts import PARTS, part_digests, read_digest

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
    # The parts of the scene (fxval.scene.parts.PARTS) its images depend on; tests/test_scene_parts.py
    # changes each part it leaves out and checks that no pixel changes.
    scene_reads: tuple[str, ...] = PARTS
    # What of this ground truth is a definition fxval chose rather than the physics of the scene's light
    # model (shown with it in the report and by `fxval effects`); empty where there is none.
    convention: str = ""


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
    from fxval.provenance import declaring_module, render_digest

    return render_digest(declaring_module(prod, "REFERENCE"))


def _cache_key(prod: ReferenceProduct, geometry: SceneGeometry, resolution, spp: int, seed: int, params: dict,
               variant: str) -> str:
    """Everything that determines the render (:mod:`fxval.provenance` for its code): of the scene, the parts
    the product reads (an AO reference is not rendered again for a light that changed)."""
    from importlib import metadata

    scene = geometry.digest if set(PARTS) <= set(prod.scene_reads) else \
        read_digest(part_digests(geometry), prod.scene_reads)
    return content_key({
        "product": prod.name, "scene": scene, "params": params, "resolution": list(resolution),
        "spp": spp, "seed": seed, "mitsuba": metadata.version("mitsuba"), "drjit": metadata.version("drjit"),
        "variant": variant, "code": _source_digest(prod),
    })


@dataclass(frozen=True)
class Pass:
    """One pass of a render: its place in the order, its own seed and its sample count."""

    index: int
    seed: int
    spp: int


PASS_SEED_STRIDE = 1_000_003  # pass seeds of one reference: seed * stride + pass index


def pass_plan(prod: ReferenceProduct, spp: int, seed: int) -> list[Pass]:
    """The passes of ``spp`` samples with ``seed``, ``prod.pass_spp`` at a time (the farm's task unit)."""
    # Independent pass seeds derived from the run's seed; passes never share a seed across runs.
    return [Pass(index, seed * PASS_SEED_STRIDE + index, min(prod.pass_spp, spp - done))
            for index, done in enumerate(range(0, spp, prod.pass_spp))]


class OncePerReference:
    """A value that a product's render passes compute once per reference (pinhole AOVs that converge in one
    pass, say), from the seed of the reference's first pass: the same value whichever pass renders first,
    here or on any worker of a farm, so that every pass depends only on its own seed."""

    def __init__(self, compute: Callable[[int], dict]):
        self._compute = compute
        self._seed: int | None = None
        self._value = None

    def __call__(self, pass_seed: int):
        first = pass_seed - pass_seed % PASS_SEED_STRIDE
        if first != self._seed:
            self._value, self._seed = self._compute(first), first
        return self._value


def check_outputs(prod: ReferenceProduct, images: dict) -> None:
    if set(images) != set(prod.outputs):
        raise RuntimeError(f"reference '{prod.name}' rendered {', '.join(sorted(images))}, but declares the "
                           f"outputs {', '.join(prod.outputs)}")


class PassSum:
    """The estimator: the sample-weighted mean of passes, added in pass order (the same arithmetic, so the
    same bits, whether the passes were rendered here or by a farm's workers)."""

    def __init__(self, spp: int):
        self.spp = spp
        self.sums: dict[str, np.ndarray] = {}

    def add(self, spp: int, images: dict[str, np.ndarray]) -> None:
        for k, v in images.items():
            self.sums[k] = self.sums.get(k, 0.0) + v.astype(np.float64) * spp

    def mean(self) -> dict[str, np.ndarray]:
        return {k: (v / self.spp).astype(np.float32) for k, v in self.sums.items()}


def _accumulate(prod: ReferenceProduct, render_pass, spp: int, seed: int, progress) -> dict[str, np.ndarray]:
    """The mean of ``spp`` samples per pixel, rendered ``prod.pass_spp`` at a time, each output as declared."""
    total = PassSum(spp)
    done = 0
    for one in pass_plan(prod, spp, seed):
        images = render_pass(one.seed, one.spp)
        check_outputs(prod, images)
        total.add(one.spp, images)
        done += one.spp
        if progress:
            progress(done, spp)
    return total.mean()


@dataclass(frozen=True, kw_only=True)
class ReferenceRequest:
    """One reference to render: the product, the scene, the resolution, samples, seed and parameters."""

    product: ReferenceProduct
    geometry: SceneGeometry
    resolution: tuple[int, int]
    spp: int
    seed: int
    params: dict  # the product's defaults updated with the caller's

    def job(self) -> ReferenceJob:
        return ReferenceJob(self.geometry, self.resolution, self.params)

    def preparation_key(self) -> str:
        """What the product's :attr:`~ReferenceProduct.prepare` reads: references that differ only in seed
        and samples (a reference and its noise-floor twin) can render with one preparation."""
        return content_key({"product": self.product.name, "scene": self.geometry.digest,
                            "resolution": list(self.resolution), "params": self.params})

    def code_digest(self) -> str:
        return _source_digest(self.product)


class InProcess:
    """The engine of a run without a farm (:mod:`fxval.farm` has the others): references render in this
    process, pass after pass, when their result is asked for.

    References started together that differ only in seed (a case's reference and its noise-floor twin:
    :meth:`fxval.run.Runner.references`) render with one preparation of the product's scene (on a large
    scene, building its Mitsuba scene costs seconds), which is let go when the last of them is rendered.
    One preparation is held at a time: its Mitsuba scene is never kept beside another's."""

    remote = False

    def __init__(self):
        self._waiting: dict[str, int] = {}  # preparation key -> references started and not yet rendered
        self._prepared: tuple[str, Callable] | None = None

    def variant(self) -> str:
        from fxval.mitsuba_env import chosen

        return chosen().variant

    def start(self, request: ReferenceRequest, progress) -> "_RenderHere":
        key = request.preparation_key()
        self._waiting[key] = self._waiting.get(key, 0) + 1
        return _RenderHere(request, progress, self, key)

    def render_pass_of(self, request: ReferenceRequest, key: str) -> Callable:
        """The product's prepared render for ``request``: the one held, when it was made for ``key``."""
        if self._prepared is None or self._prepared[0] != key:
            self._let_go()  # the scene held goes before the next one is built
            self._prepared = (key, request.product.prepare(request.job()))
        return self._prepared[1]

    def _let_go(self) -> None:
        """The preparation held, let go, and its memory given back: Dr.Jit keeps a render's freed buffers
        for reuse, so without it each reference's would stay on top of the last one's."""
        if self._prepared is not None:
            self._prepared = None
            return_freed_memory()

    def rendered(self, key: str) -> None:
        """One reference of ``key`` is rendered: its preparation goes with the last of them."""
        left = self._waiting.get(key, 1) - 1
        if left > 0:
            self._waiting[key] = left
            return
        self._waiting.pop(key, None)
        if self._prepared is not None and self._prepared[0] == key:
            self._let_go()

    def close(self) -> None:
        self._waiting.clear()
        self._let_go()


@dataclass
class _RenderHere:
    request: ReferenceRequest
    progress: Callable[[int, int], None] | None
    engine: InProcess
    key: str

    def wait(self) -> tuple[dict[str, np.ndarray], float]:
        req = self.request
        start = time.perf_counter()
        if self.progress:
            self.progress(0, req.spp)  # its clock starts: started with its twin, it renders only now
        try:
            render_pass = self.engine.render_pass_of(req, self.key)
            images = _accumulate(req.product, render_pass, req.spp, req.seed, self.progress)
        finally:
            self.engine.rendered(self.key)
        return images, time.perf_counter() - start


class PendingReference:
    """A reference that is being (or will be) rendered: :meth:`result` waits for it, renders it here when
    nothing else does, stores it in the cache and returns it."""

    def __init__(self, finish: Callable[[], ReferenceResult]):
        self._finish = finish
        self._result: ReferenceResult | None = None

    def result(self) -> ReferenceResult:
        if self._result is None:
            self._result = self._finish()
        return self._result


def reference_entry_valid(arrays: dict, info: dict) -> bool:
    """Whether a cache entry has a reference's shape: its images and the info :func:`submit_reference`
    reads."""
    from fxval.cache import is_number

    return bool(arrays) and is_number(info.get("seconds")) and isinstance(info.get("variant"), str)


def submit_reference(
    prod: ReferenceProduct,
    geometry: SceneGeometry,
    resolution: tuple[int, int],
    *,
    spp: int,
    seed: int,
    params: dict | None = None,
    cache: RenderCache,
    engine=None,
    progress: Callable[[int, int], None] | None = None,
) -> PendingReference:
    """Look ``spp`` samples of ``prod`` with ``seed`` up in the cache, or start rendering them on ``engine``
    (:mod:`fxval.farm`; None: :class:`InProcess`, when the result is asked for)."""
    merged = {**prod.defaults, **(params or {})}
    unknown = sorted(set(merged) - set(prod.defaults))
    if unknown:
        raise InputError(f"reference '{prod.name}': unknown parameter(s) {', '.join(unknown)}")
    engine = engine or InProcess()
    request = ReferenceRequest(product=prod, geometry=geometry, resolution=tuple(resolution), spp=spp, seed=seed,
                               params=merged)
    variant = engine.variant()
    key = _cache_key(prod, geometry, resolution, spp, seed, merged, variant)
    def cached(hit) -> ReferenceResult:
        images, info = hit
        if progress:
            progress(spp, spp)
        return ReferenceResult(images, info["seconds"], spp, seed, True, info["variant"])

    hit = cache.load(key, valid=reference_entry_valid)
    if hit is not None:
        done = cached(hit)
        return PendingReference(lambda: done)
    rendering = engine.start(request, progress)

    def finish() -> ReferenceResult:
        # One process renders a key at a time (two xdist workers, two runs); one that waited here reads it.
        with cache.claim(key):
            hit = cache.load(key, valid=reference_entry_valid)
            if hit is not None:
                return cached(hit)
            result, seconds = rendering.wait()
            cache.store(key, result, {"seconds": seconds, "variant": variant, "spp": spp, "seed": seed})
        return ReferenceResult(result, seconds, spp, seed, False, variant)

    return PendingReference(finish)


def render_reference(prod: ReferenceProduct, geometry: SceneGeometry, resolution: tuple[int, int], *, spp: int,
                     seed: int, params: dict | None = None, cache: RenderCache, engine=None,
                     progress: Callable[[int, int], None] | None = None) -> ReferenceResult:
    """Render (or fetch from the cache) ``spp`` samples per pixel of ``prod`` with ``seed``
    (:func:`submit_reference`, waited for)."""
    return submit_reference(prod, geometry, resolution, spp=spp, seed=seed, params=params, cache=cache,
                            engine=engine, progress=progress).result()
