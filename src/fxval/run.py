"""Running validation cases: plan, check every input, render both sides, compare, write results.

All input is checked before anything is written (scenes, meshes, textures, effects, variants, parameters,
the GL context and the Mitsuba variant). The output folder is assembled in a temporary sibling folder and
moved into place at the end, so a failed or interrupted run leaves no half-written report.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from fxval import __version__, compare, derived
from fxval.cache import RenderCache, content_key
from fxval.case import MODES, Case, check_quality, check_resolution, make_case, parse_resolution  # noqa: F401
from fxval.effects import (Effect, FigureInputs, NotMeasurable, RealtimeOutput, RealtimeRequest, check_cases, effect,
                           effects)
from fxval.errors import CaseError, InputError
from fxval.judge import Bound, Verdict, judge
from fxval.names import safe_filename
from fxval.pixeltest import pixel_test
from fxval.processes import keep_on_forced_exit, remove_on_forced_exit, return_freed_memory
from fxval.references import ReferenceResult, product, render_reference, submit_reference
from fxval.results import CaseResult, RunResult, verdict_fields, write_results
from fxval.scene import load_scene
from fxval.scene.geometry import SceneGeometry, build_geometry
from fxval.skill import Skill, measure_skill, skill_not_measurable
from fxval.viewdata import IMAGE_VIEW, MAP_VIEW, write_case_obtained, write_obtained, write_view

FRAMES = {"draft": (1, 2), "final": (3, 10)}  # (warm-up, timed) realtime frames
NOISE_SEEDS = (0, 1)  # the reference and its independent twin, for the noise floor

CaseSpec = Case  # the one validated case (fxval.case); the name the CLI, sweeps and baselines knew


def plan(
    effect_names: list[str] | None = None,
    *,
    scene: str | None = None,
    variants: list[str] | None = None,
    resolution: tuple[int, int] = (640, 360),
    quality: str = "draft",
    mode: str | None = None,
) -> list[Case]:
    """The cases of a run: each effect's variants on its default scene and its failure-case scenes
    (``Effect.failure_scenes``), or on ``scene``, each checked by :func:`fxval.case.make_case`; a ``mode``
    an effect lacks is an error naming both."""
    check_quality(quality)
    if mode is not None and mode not in MODES:
        raise InputError(f"mode '{mode}': expected one of {', '.join(MODES)}")
    check_resolution(resolution)
    from fxval.applies import applicable_effects

    specs = []
    for name in applicable_effects(scene, effect_names):  # on a given scene, the effects that apply to it
        eff = effect(name)
        chosen = variants or list(eff.variants)
        for v in chosen:
            eff.variant(v)
        for where in [scene] if scene is not None else [eff.default_scene, *eff.failure_scenes]:
            for m in [mode] if mode else list(eff.modes):
                specs += [make_case(name, v, where, mode=m, resolution=resolution, quality=quality) for v in chosen]
    return specs


def realtime_entry_valid(arrays: dict, info: dict) -> bool:
    """Whether a cache entry has a realtime frame's shape: its image, the ms of its own passes by pass and
    the realtime products it read with theirs (``shared_ms``: an entry without it cannot tell its own
    passes from the products', so it is a miss and renders again)."""
    from fxval.cache import is_number

    timings, when, shared = info.get("timings_ms"), info.get("measured_at"), info.get("shared_ms")
    return ("image" in arrays and isinstance(timings, dict) and all(is_number(v) for v in timings.values())
            and (when is None or is_number(when)) and isinstance(shared, dict)
            and all(isinstance(e, dict) and isinstance(e.get("ms"), dict)
                    and all(is_number(v) for v in e["ms"].values()) for e in shared.values()))


def environment() -> dict:
    from fxval.gl import renderer_info, timing_source
    from fxval.mitsuba_env import chosen

    choice = chosen()
    return {
        **renderer_info(),
        "realtime_timing": timing_source(),
        "mitsuba_variant": choice.variant,
        "mitsuba_version": metadata.version("mitsuba"),
        "drjit_version": metadata.version("drjit"),
        "libllvm": choice.libllvm or "",
        "fxval_version": __version__,
        "python": platform.python_version(),
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores",
    }


class Progress:
    """Progress on stderr, silent when quiet: rich's bars on a terminal; elsewhere (a CI log, ``make report >
    log``), where bars would only be drawn once at the end, one plain line as each task completes."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self._progress = None
        self._console = None

    def __enter__(self):
        if not self.quiet:
            from rich.console import Console

            self._console = Console(stderr=True)
            if self._console.is_terminal:
                from rich.progress import BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn
                from rich.progress import TimeElapsedColumn

                self._progress = RichProgress(
                    TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=self._console, transient=False,
                )
                self._progress.__enter__()
        return self

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)

    def task(self, description: str, total: int):
        """What a task reports ``(done, total)`` to. Its clock starts at its first report, not when it is
        made: a reference made beside its twin renders after it (an engine reports 0 done as it begins)."""
        if self._progress is not None:
            task_id = self._progress.add_task(description, total=total, start=False)

            def report(done, total_) -> None:
                self._progress.start_task(task_id)  # once: a started task keeps its start
                self._progress.update(task_id, completed=done, total=total_)
            return report
        if self._console is None:
            return lambda done, total_: None
        return _LoggedTask(self._console, description)


@dataclass
class _LoggedTask:
    """A task's one line in a log, written when it completes (or the first time it reports all done)."""

    console: object
    description: str
    started: float | None = None
    finished: bool = False

    def __call__(self, done, total) -> None:
        if self.started is None:
            self.started = time.perf_counter()
        if not self.finished and total and done >= total:
            self.finished = True
            self.console.print(f"done: {self.description} ({done}/{total}, "
                               f"{time.perf_counter() - self.started:.1f} s)", markup=False, highlight=False,
                               soft_wrap=True)


@dataclass
class Runner:
    cache: RenderCache
    exr: bool = False  # the obtained images as files too: float32 EXRs (FLIP map's too), display PNGs
    # The FLIP map as a full-size picture with its scale (error.png), for messages that point at it; a
    # report draws the map from its viewer data, and its matrix from a small thumbnail.
    error_picture: bool = True
    stages: dict[str, float] = field(default_factory=lambda: {"setup": 0.0, "reference": 0.0, "realtime": 0.0,
                                                              "metrics": 0.0, "plots": 0.0, "report": 0.0})
    _refs: dict = field(default_factory=dict)  # reference key -> fxval.references.PendingReference
    engine: object = None  # where references render (fxval.farm.open_engine); None: in this process
    plots: bool = True  # the effects' plots, pictures only a report shows (a pytest session without one skips them)
    _geometry: dict = field(default_factory=dict)
    _names: dict = field(default_factory=dict)  # (kind, file name) -> what it holds, see _file_name
    _gpu: object = None  # this runner's fxval.gl.GpuSession, see gpu
    _pending: dict = field(default_factory=dict)  # derived key -> a value being computed (derived.cached_later)
    _pictures: dict = field(default_factory=dict)  # (output folder, digest) -> the plot file first written
    _zeros: dict = field(default_factory=dict)  # doing nothing's metrics and figures, by what they compare (_zero)

    @property
    def gpu(self):
        """This runner's own :class:`fxval.gl.GpuSession` (in the process's GL context), made on first use;
        every realtime render of the runner happens in it, and :meth:`release` releases what it holds."""
        if self._gpu is None:
            from fxval.gl import GpuSession, context

            self._gpu = GpuSession(ctx=context())
        return self._gpu

    def release(self) -> None:
        """Release every GL object of this runner's session (programs, passes, framebuffers), and close
        its engine (a farm's client and the local cluster it started)."""
        if self.engine is not None:
            self.engine.close()
        if self._gpu is not None:
            self._gpu.release()
            self._gpu = None

    def geometry(self, scene: str) -> SceneGeometry:
        if scene not in self._geometry:
            self._geometry[scene] = build_geometry(load_scene(scene), cache=self.cache)
        return self._geometry[scene]

    def check(self, specs: list[CaseSpec]) -> None:
        """Everything that can be wrong with the input, before anything is rendered or written.

        Besides names, parameters and scenes: each resolution against the GL context's maximum texture
        size (the realtime side renders ``Effect.supersample`` times larger along each axis), and the GLSL
        of every variant that does not ship with fxval (a user's), compiled by one realtime frame of the
        case, so that a compile error names the variant's own file and line before any reference renders.
        """
        from fxval.gl import context
        from fxval.mitsuba_env import chosen

        for spec in specs:
            eff = effect(spec.effect)
            eff.variant(spec.variant).resolve_params(dict(spec.params), where=f"{spec.effect}/{spec.variant}")
            self.geometry(spec.scene)
            product(eff.reference)
        ctx = context()
        max_size = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
        for spec in specs:
            ss = effect(spec.effect).supersample
            w, h = spec.resolution
            if max(w, h) * ss > max_size:
                raise InputError(
                    f"resolution {w}x{h}: the realtime side renders it {ss}x{ss} supersampled "
                    f"({w * ss}x{h * ss}), beyond this GL context's maximum texture size {max_size} "
                    f"({ctx.info.get('GL_RENDERER', '?')}); at most {max_size // ss} pixels along each side")
        check_cases(specs, self.gpu)  # declared options, hooks, inputs and outputs; every program compiled and reflected
        compiled = set()
        for spec in specs:
            if (spec.effect, spec.variant) not in compiled:
                compiled.add((spec.effect, spec.variant))
                self._compile_user_variant(spec)
        chosen()  # a Mitsuba that no variant works with is an error now (choose() probes), before rendering
        from fxval.scene.baked import keep_baked

        keep_baked(self.cache, self._geometry.values())  # the input is good: new bakes are kept for later runs

    def _compile_user_variant(self, spec: CaseSpec) -> None:
        """One realtime frame of a user variant's case (end to end): its programs compile now."""
        from fxval.gl import GlslCompileError

        eff = effect(spec.effect)
        variant = eff.variant(spec.variant)
        if _ships_with_fxval(variant):
            return
        params = variant.resolve_params(dict(spec.params), where=f"{spec.effect}/{spec.variant}")
        request = RealtimeRequest(self.geometry(spec.scene), spec.resolution, variant, params, "end_to_end",
                                  (0, 1), effect_params=dict(eff.reference_params), session=self.gpu)
        try:
            eff.render(request)
        except GlslCompileError as err:
            glsl = Path(variant.glsl)
            if err.file in (glsl.name, str(glsl)):  # the pass may name the part by its file name only
                raise InputError(err.format(str(glsl))) from None
            raise
        except InputError:
            raise
        except Exception:
            pass  # not bad input: the case itself reports it (see run_case)

    def references(self, eff: Effect, spec: CaseSpec, progress: Progress) -> list[ReferenceResult]:
        """The case's reference of each of :data:`NOISE_SEEDS`: all started before any is waited for, so
        that an engine rendering them here prepares the product's scene once for all of them."""
        t = time.perf_counter()
        pending = [self._submit(eff, spec, seed, progress) for seed in NOISE_SEEDS]
        results = [p.result() for p in pending]
        self.stages["reference"] += time.perf_counter() - t
        return results

    @staticmethod
    def reference_key(eff: Effect, spec: CaseSpec, seed: int) -> tuple:
        """What tells one reference of a run from another: cases with one key compare with one render."""
        prod = product(eff.reference)
        return prod.name, spec.scene, spec.resolution, spec.quality, seed, tuple(sorted(eff.reference_params.items()))

    def _submit(self, eff: Effect, spec: CaseSpec, seed: int, progress: Progress):
        """The case's reference with ``seed``, looked up or started once per run (its progress bar too)."""
        prod = product(eff.reference)
        key = self.reference_key(eff, spec, seed)
        if key not in self._refs:
            spp = prod.spp[spec.quality]
            report = progress.task(f"reference {prod.name} / {spec.scene} (seed {seed})", spp)
            self._refs[key] = submit_reference(
                prod, self.geometry(spec.scene), spec.resolution, spp=spp, seed=seed,
                params=eff.reference_params, cache=self.cache, engine=self.engine, progress=report,
            )
        return self._refs[key]

    def prefetch(self, specs: list[CaseSpec], progress: Progress) -> None:
        """On a farm, start every reference of ``specs`` now, so that its workers render them side by side
        while the cases are judged one after the other (in this process, nothing: they render when used)."""
        if getattr(self.engine, "remote", False):
            for spec in specs:
                for seed in NOISE_SEEDS:
                    self._submit(effect(spec.effect), spec, seed, progress)

    def realtime(self, eff: Effect, variant, params: dict, spec: CaseSpec, geometry, ref):
        """The effect's realtime output, cached by content like references; whether it came from the cache;
        and when its ms were measured (seconds since the epoch; None for a cache entry older than that record).

        The key holds every realtime source file (GLSL and Python of ``realtime/`` and the variant's own
        GLSL, which may live outside it), the parameters, scene, resolution, frames and the GL renderer,
        so any edit of a shader renders again, and an unchanged one is not rendered twice.
        """
        return self.realtime_later(eff, variant, params, spec, geometry, ref)()

    def realtime_later(self, eff: Effect, variant, params: dict, spec: CaseSpec, geometry, ref):
        """:meth:`realtime`, started: what gives its result. A cache hit, or a frame this process renders, is
        ready at once; a farm's worker (``--farm-realtime``) renders it while this process goes on, keyed
        with the workers' GL renderer, and it is cached when waited for."""
        from fxval.gl import renderer_info

        on_farm = getattr(self.engine, "renders_realtime", False)
        code = _realtime_sources_digest(eff, variant)
        key = content_key({
            "kind": "realtime", "effect": eff.name, "variant": variant.name, "params": params,
            "mode": spec.mode, "scene": geometry.digest, "resolution": list(spec.resolution),
            "frames": list(FRAMES[spec.quality]), "gl": self.engine.gl if on_farm else renderer_info(),
            "code": code, "reference": derived.input_digest(ref.images) if spec.mode == "isolated" else None,
        })
        hit = self.cache.load(key, valid=realtime_entry_valid)
        if hit is not None:
            arrays, info = hit
            image = arrays.pop("image")
            found = (RealtimeOutput(image=image, timings_ms=info["timings_ms"], extras=arrays, shared=info["shared_ms"]),
                     True, info.get("measured_at"))
            return lambda: found
        request = RealtimeRequest(geometry, spec.resolution, variant, params, spec.mode, FRAMES[spec.quality],
                                  reference=ref.images, effect_params=dict(eff.reference_params), session=self.gpu)
        if on_farm:
            futures = [self.engine.submit_realtime(eff.name, request, code=code)]
            kept = []

            def waited() -> tuple:
                if not kept:
                    kept.append(self._keep_realtime(key, futures.pop().result()))
                return kept[0]

            return waited
        rendered = self._keep_realtime(key, eff.render(request))
        return lambda: rendered

    def _keep_realtime(self, key: str, out: RealtimeOutput) -> tuple:
        measured_at = time.time()
        # The products' passes are stored with the frame that read them: a warm run, which renders no
        # product, still reports each once (RunResult.shared_passes), as the cold run did.
        self.cache.store(key, {"image": out.image, **out.extras}, {"timings_ms": out.timings_ms,
                                                                    "shared_ms": out.shared,
                                                                    "measured_at": measured_at})
        return out, False, measured_at

    def run_case(self, spec: Case, out_dir: Path, progress: Progress, *,
                 bounds: list[Bound] | None = None) -> CaseResult:
        """Render and judge one case, in stages: references, realtime, measure, judge, write.

        ``bounds`` (:class:`fxval.judge.Bound`) are what the case is judged by; by default the effect's
        own for this case (:func:`fxval.config.resolve_bounds`, no project). A case that cannot be
        computed (a render with NaN or Inf pixels, a mask that selects no pixels, a figure that cannot be
        measured, or any other exception inside this one case) does not end the run: it comes back as a
        result with status "error" and the reason, holding whatever was computed and written before. Bad
        input found while rendering (:class:`~fxval.errors.InputError`, e.g. a shader that does not
        compile) and interrupts still propagate.
        """
        return self.finish_case(self.begin_case(spec, out_dir, progress, bounds=bounds))

    def begin_case(self, spec: Case, out_dir: Path, progress: Progress, *,
                   bounds: list[Bound] | None = None) -> "CaseWork":
        """The first stages of :meth:`run_case`: the references, the realtime frame, and its metrics
        started (on a :class:`fxval.pool.JobPool`'s worker, which computes them while this process goes on
        to the next case; in this process they are computed when :meth:`finish_case` asks)."""
        work = CaseWork(spec, out_dir, gpu=self.gpu)

        def stages() -> None:
            work.bounds = bounds if bounds is not None else self.default_bounds(spec)
            self._references(work, progress)
            self._realtime(work, progress)
            if work.pending_realtime is None:  # else a farm's worker renders it (finish_case waits)
                self._start_metrics(work)

        _guarded(work, stages)
        return work

    def finish_case(self, work: "CaseWork") -> CaseResult:
        """The last stages of :meth:`run_case`: the metrics waited for, figures, the verdict, the files."""
        def stages() -> None:
            if work.pending_realtime is not None:
                self._realtime_done(work)
                self._start_metrics(work)
            self._measure(work)
            self._skill(work)
            work.verdict = judge(work.metrics, work.figures, work.floor, work.bounds,
                                 not_measurable=work.not_measurable, skill=work.skill.skill,
                                 skill_reason=work.skill.reason)
            self._write(work)

        if work.error is None:
            _guarded(work, stages)
        if work.error is None:
            return self._result(work)
        try:
            self._write_sides(work)  # an error case still shows what was rendered
        except Exception:  # noqa: BLE001 - best effort: the reason is what the case reports
            pass
        return self._error_case(work, work.error)

    def run_cases(self, specs: list[Case], bounds: list[list[Bound]], out_dir: Path,
                  progress: Progress) -> list[CaseResult]:
        """:meth:`run_case` of each of ``specs``, their results in the order of ``specs``. They run scene by
        scene (in the order ``specs`` first names each, in order within a scene but for the identity cases,
        first), so that a scene's
        references and GL resources, let go after its last case (:meth:`release_unneeded`), are never held
        beside another scene's. When the engine computes metrics on workers (a :class:`fxval.pool.JobPool`,
        a Dask farm with ``--farm-metrics``) or renders the realtime frames there (``--farm-realtime``), up
        to two cases per worker are begun before the oldest is finished: the workers work on those while
        this process goes on with the next."""
        on_workers = getattr(self.engine, "measures", False) or getattr(self.engine, "renders_realtime", False)
        ahead = 2 * getattr(self.engine, "jobs", 0) if on_workers else 0
        first_named: dict = {}
        for spec in specs:
            first_named.setdefault(spec.scene, len(first_named))
        # Stable: in order within a scene, but for each effect's identity first, whose frame and metrics the
        # scene's other cases measure their skill from: it is rendered as its own case, not for another's.
        identity = [effect(s.effect).variant(s.variant).is_identity and not s.params for s in specs]
        order = sorted(range(len(specs)), key=lambda i: (first_named[specs[i].scene], not identity[i]))
        begun: list[tuple[int, CaseWork]] = []
        results: dict[int, CaseResult] = {}

        def finish_oldest() -> None:
            index, work = begun.pop(0)
            results[index] = self.finish_case(work)
            self.release_unneeded([specs[i] for i in order[len(results):]])

        for index in order:
            begun.append((index, self.begin_case(specs[index], out_dir, progress, bounds=bounds[index])))
            while len(begun) > ahead:
                finish_oldest()
        while begun:
            finish_oldest()
        return [results[i] for i in range(len(specs))]

    def release_unneeded(self, later: list[Case]) -> None:
        """Let go of what this run made for the cases finished so far and no case of ``later`` reads: the
        references (by :meth:`reference_key`), the scenes and, in the GL session, every resource and memo
        of those scenes (framebuffers, a lit frame, a G-buffer, fitted weights). What several cases share is
        so made once and held only while a case still needs it, and a run's memory follows what its cases
        share, not how many there are."""
        needed_refs = {self.reference_key(effect(s.effect), s, seed) for s in later for seed in NOISE_SEEDS}
        for key in [k for k in self._refs if k not in needed_refs]:
            del self._refs[key]
        needed_scenes = {s.scene for s in later}
        kept = {self._geometry[s].digest for s in needed_scenes if s in self._geometry}
        gone = {self._geometry.pop(s).digest for s in [s for s in self._geometry if s not in needed_scenes]} - kept
        if not gone:
            return
        if self._gpu is not None:
            self._gpu.release_where(lambda key: isinstance(key, tuple) and any(d in key for d in gone))
        forget = getattr(self.engine, "forget_scene", None)
        if forget is not None:
            for digest in gone:
                forget(digest)
        return_freed_memory()

    def default_bounds(self, spec: Case) -> list[Bound]:
        from fxval.config import resolve_bounds

        geometry = self.geometry(spec.scene)
        return resolve_bounds(spec, geometry.scene.name, geometry=geometry)

    def _file_name(self, kind: str, readable: str, identity) -> str:
        """A safe file name (:func:`fxval.names.safe_filename`) for ``readable``, unique in this runner's output.

        Two different things (``identity``) that read the same (two scene files both named "studio", one
        case at two resolutions in a pytest session) get two names; the same thing always gets one.
        """
        import hashlib

        name = safe_filename(readable)
        owner = self._names.setdefault((kind, name), identity)
        if owner != identity:
            tag = hashlib.sha256(repr(identity).encode("utf-8", "surrogatepass")).hexdigest()[:8]
            name = f"{safe_filename(readable, max_length=70)}-{tag}"
            self._names.setdefault((kind, name), identity)
        return name

    # ---- stage 1: references ---------------------------------------------------------------------

    def _references(self, work: "CaseWork", progress: Progress) -> None:
        spec = work.spec
        work.eff = eff = effect(spec.effect)
        work.variant = eff.variant(spec.variant)
        work.params = work.variant.resolve_params(dict(spec.params), where=work.where)
        work.geometry = self.geometry(spec.scene)
        work.ref, work.twin = self.references(eff, spec, progress)
        ref = work.ref
        work.timings.update(reference_s=ref.seconds, reference_spp=ref.spp, reference_cached=ref.cached)
        work.ref_img = as_rgb(ref.images[eff.compared])

    # ---- stage 2: realtime -----------------------------------------------------------------------

    def _realtime(self, work: "CaseWork", progress: Progress) -> None:
        spec = work.spec
        work.report_realtime = progress.task(f"realtime {work.where} / {spec.scene}", 1)
        work.report_realtime(0, 1)
        t = time.perf_counter()
        later = self.realtime_later(work.eff, work.variant, work.params, spec, work.geometry, work.ref)
        self.stages["realtime"] += time.perf_counter() - t
        work.pending_realtime = later
        if not getattr(self.engine, "renders_realtime", False):
            self._realtime_done(work)

    def _realtime_done(self, work: "CaseWork") -> None:
        """The realtime frame of ``work`` waited for (rendered on a farm's worker) or taken as it is."""
        t = time.perf_counter()
        work.out, cached, measured_at = work.pending_realtime()
        work.pending_realtime = None
        self.stages["realtime"] += time.perf_counter() - t
        work.report_realtime(1, 1)
        # A cached frame's ms were measured when it was rendered: say so, and when (None: not recorded).
        work.timings.update(realtime_ms=work.out.timings_ms, realtime_cached=cached,
                            realtime_measured_at=_utc(measured_at))
        if work.out.shared:
            work.timings["shared"] = list(work.out.shared)

    # ---- stage 3: measure ------------------------------------------------------------------------

    def _start_metrics(self, work: "CaseWork") -> None:
        t = time.perf_counter()
        eff, ref_img = work.eff, work.ref_img
        _require_finite(work.out.image, f"realtime image of {work.where}")
        _require_finite(ref_img, f"reference image ({eff.reference}, seed {NOISE_SEEDS[0]})")
        twin_img = as_rgb(work.twin.images[eff.compared])
        _require_finite(twin_img, f"reference image ({eff.reference}, seed {NOISE_SEEDS[1]})")
        mask = work.mask = eff.mask.compute(work.out, work.ref.images) if eff.mask else None
        if mask is not None:
            work.mask_fraction = float(np.mean(mask))
            if not np.any(mask):
                raise CaseError(f"mask '{eff.mask.name}' selects no pixels: nothing of the scene is measured")
        work.pending_metrics = (self._metrics_later(ref_img, work.out.image, mask),
                                self._metrics_later(ref_img, twin_img, mask))
        self.stages["metrics"] += time.perf_counter() - t

    def _measure(self, work: "CaseWork") -> None:
        t = time.perf_counter()
        case_metrics, floor_metrics = work.pending_metrics
        try:  # the images are checked: what compare still refuses makes this case, not the input, wrong
            work.metrics, work.flip_map = case_metrics()
            work.floor, _ = floor_metrics()
        except InputError as err:
            raise CaseError(str(err)) from err
        if work.eff.figures is not None:
            self._figures(work)
        if work.eff.pixel_test is not None:
            self._pixel_test(work)
        self.stages["metrics"] += time.perf_counter() - t

    def _skill(self, work: "CaseWork") -> None:
        """The case's skill (:mod:`fxval.skill`) against its effect's identity variant on the same scene,
        mode, resolution, quality and mask, of its metrics and of the effect's error figures. The identity's
        are computed once for all the cases that share them (:meth:`_zero`); where they cannot be had, the
        skill is not measurable, and the case is judged as before (skill is no bound)."""
        t = time.perf_counter()
        eff, identity = work.eff, work.eff.identity
        if identity is None:
            work.skill = skill_not_measurable(f"effect '{eff.name}' has no identity variant: "
                                              f"{eff.no_identity or 'none is declared'}")
        elif work.variant.name == identity.name and not work.spec.params:
            work.skill = measure_skill(work.metrics, work.metrics, work.floor, identity=identity.name,
                                       is_identity=True, figures=self._error_figures(work, work.figures))
        else:
            try:
                zero_metrics, zero_figures = self._zero(work, identity)
            except Exception as err:  # noqa: BLE001 - doing nothing could not be measured: no skill, said why
                message = " ".join(str(err).split()) or type(err).__name__
                work.skill = skill_not_measurable(f"the identity variant '{identity.name}' could not be computed: "
                                                  f"{message}", identity.name)
            else:
                work.skill = measure_skill(work.metrics, zero_metrics, work.floor, identity=identity.name,
                                           figures=self._error_figures(work, zero_figures))
        self.stages["metrics"] += time.perf_counter() - t

    @staticmethod
    def _error_figures(work: "CaseWork", zero_figures: dict) -> dict:
        """The effect's error figures of ``work``: name -> (the case's, doing nothing's, its noise floor's);
        NaN where one is not measured here (a figure the effect reports as not measurable)."""
        value = lambda figures, name: figures.get(name, math.nan) if name else math.nan  # noqa: E731
        return {name: (value(work.figures, name), value(zero_figures, name), value(work.figures, floor))
                for name, floor in work.eff.error_figures.items()}

    def _zero(self, work: "CaseWork", identity) -> tuple[dict, dict]:
        """The metrics of ``identity``'s frame of ``work``'s scene, mode, resolution and quality against the
        case's reference, over the case's mask, and its figures where the effect has error figures: its
        realtime frame from the render cache (rendered once), its metrics and figures from the derived cache
        (the identity's own case, run before the others, computed the same), both kept for the run's other
        cases that compare the same."""
        spec = dataclasses.replace(work.spec, variant=identity.name, params=())
        mask = work.mask
        key = (self.reference_key(work.eff, spec, NOISE_SEEDS[0]), spec.mode,
               None if mask is None else hashlib.sha256(np.packbits(mask)).hexdigest())
        if key not in self._zeros:
            params = identity.resolve_params({}, where=f"{spec.effect}/{identity.name}")
            out, _, _ = self.realtime_later(work.eff, identity, params, spec, work.geometry, work.ref)()
            _require_finite(out.image, f"realtime image of {spec.effect}/{identity.name}")
            metrics, flip_map = self._metrics_later(work.ref_img, out.image, mask)()
            figures = {}
            if work.eff.error_figures:
                nothing = dataclasses.replace(work, spec=spec, variant=identity, params=params, out=out,
                                              flip_map=flip_map, figures={}, not_measurable={})
                self._figures(nothing)
                figures = nothing.figures
            self._zeros[key] = (metrics, figures)
        return self._zeros[key]

    def _pixel_test(self, work: "CaseWork") -> None:
        """The per-pixel test of the effect's exactness claim (:mod:`fxval.pixeltest`) over the case's mask,
        from the reference and its twin: its figures join the case's, its evidence map is the case's
        picture of where it fails; cached by the content of the three images, the mask and the claim."""
        claim = work.eff.pixel_test
        twin_img = as_rgb(work.twin.images[work.eff.compared])

        def compute() -> derived.Derived:
            try:
                tested = pixel_test(work.out.image, work.ref_img, twin_img, work.mask, tolerance=claim.tolerance,
                                    alpha=claim.alpha)
            except ValueError as err:
                raise CaseError(f"pixel test cannot be computed: {err}") from err
            return derived.Derived(tested.figures(), {"evidence": tested.evidence})

        made = derived.cached(self.cache, "pixel test", inputs={
            "realtime": work.out.image, "reference": work.ref_img, "twin": twin_img, "mask": work.mask,
            "claim": {"tolerance": claim.tolerance, "alpha": claim.alpha}}, code=self._code("fxval.pixeltest"),
            compute=compute)
        work.figures.update({k: float(v) for k, v in made.value.items()})
        work.pixel_evidence = made.arrays["evidence"]

    def _figures(self, work: "CaseWork") -> None:
        eff, spec, geometry = work.eff, work.spec, work.geometry

        def reference_with(params: dict) -> dict:
            merged = {**eff.reference_params, **params}
            prod = product(eff.reference)
            return render_reference(prod, geometry, spec.resolution, spp=prod.spp[spec.quality],
                                    seed=NOISE_SEEDS[0], params=merged, cache=self.cache, engine=self.engine).images

        def reference_of(other: SceneGeometry, resolution: tuple[int, int], spp: int) -> dict:
            return render_reference(product(eff.reference), other, resolution, spp=spp,
                                    seed=NOISE_SEEDS[0], params=eff.reference_params, cache=self.cache,
                                    engine=self.engine).images

        inputs = FigureInputs(geometry, spec.resolution, work.ref.images, work.out, work.mask, reference_with,
                              work.request(), reference_of, flip_map=work.flip_map)
        try:
            measured = self._case_derived(
                work, "figures", lambda: derived.Derived(_figures_value(eff.figures(inputs)))).value
        except CaseError:
            raise
        except InputError as err:  # compare's refusals inside a figure (e.g. an empty sub-mask)
            raise CaseError(f"figures of {spec.effect} cannot be measured: {err}") from err
        # A figure the effect reports as NotMeasurable on this case (too few pixels in focus, say) is kept
        # with its reason: its bounds are not applied, and it does not make the case an error.
        work.not_measurable = {k: v[NOT_MEASURABLE] for k, v in measured.items() if isinstance(v, dict)}
        work.figures = {k: float(v) for k, v in measured.items() if not isinstance(v, dict)}
        bad = {k: v for k, v in work.figures.items() if not np.isfinite(v)}
        if bad:
            listed = ", ".join(f"{k} = {v}" for k, v in bad.items())
            raise CaseError(f"figure{'s' if len(bad) > 1 else ''} cannot be measured: {listed}")

    # ---- derived values, cached by the content of their inputs and code (fxval.derived) -------------

    def _code(self, *modules: str, **parts) -> str:
        """:func:`fxval.derived.code_digest` of ``modules`` and ``parts``, read now (a runner may outlive an
        edit: the pytest plugin's lasts the session)."""
        return derived.code_digest(*modules, parts=parts)

    def _metrics_later(self, ref: np.ndarray, test: np.ndarray, mask):
        """:func:`fxval.compare.compute_metrics` of ``test`` against ``ref``, looked up now and, when not
        cached, started on the engine's workers (a :class:`fxval.pool.JobPool`, or a Dask farm asked to
        measure: ``--farm-metrics``) or else computed here when waited for: returns what gives the metrics
        and the FLIP map. Two cases asking for one value (a noise floor that cases share) wait for one
        computation."""
        from fxval.pool import measured

        code = self._code("fxval.compare")

        def start():
            if not getattr(self.engine, "measures", False):
                return lambda: derived.Derived(*_value_and_flip_map(measured(ref, test, mask)))
            future = self.engine.submit_metrics(ref, test, mask, code=code)
            return lambda: derived.Derived(*_value_and_flip_map(future.result()))

        made = derived.cached_later(self.cache, "metrics", inputs={"reference": ref, "test": test, "mask": mask},
                                    code=code, start=start, pending=self._pending)

        def result() -> tuple[dict, np.ndarray]:
            value = made()
            return value.value, value.arrays["flip_map"]
        return result

    def _case_derived(self, work: "CaseWork", kind: str, compute=None, *, write=None) -> derived.Derived:
        """An effect's figures or plots of this case, cached by what they read: both sides' images, the
        case (variant, parameters, mode, scene, size, quality) and the code of both sides (they may render
        more of either, as DoF's discs or fur's shell counts do) and of the metrics they take
        (``fxval.compare``, which the sides' render digests leave out), with the GL renderer and Mitsuba variant.
        With ``write`` (plots), the files it writes land in the case's folder."""
        from fxval.gl import renderer_info
        from fxval.mitsuba_env import chosen
        from fxval.references import _source_digest

        spec, eff = work.spec, work.eff
        inputs = {"reference": work.ref.images, "realtime": work.out.image, "extras": work.out.extras,
                  "mask": work.mask, "case": {
                      "effect": spec.effect, "variant": spec.variant, "params": work.params, "mode": spec.mode,
                      "scene": work.geometry.digest, "resolution": list(spec.resolution), "quality": spec.quality,
                      "effect_params": eff.reference_params}}
        code = self._code("fxval.compare", realtime=_realtime_sources_digest(eff, work.variant),
                          reference=_source_digest(product(eff.reference)), gl=str(renderer_info()),
                          mitsuba=chosen().variant)
        if write is None:
            return derived.cached(self.cache, kind, inputs=inputs, code=code, compute=compute)
        folder = work.out_dir / self._paths(work)[0]
        return derived.cached_files(self.cache, kind, inputs=inputs, code=code, folder=folder, write=write)

    def _derived_file(self, kind: str, path: Path, *, inputs: dict, module: str, write) -> None:
        """The file ``write(path)`` makes, cached by ``inputs`` and the code of ``module`` (a file that costs
        more to make than to copy: a WebP encoding, a matplotlib figure)."""
        derived.cached_files(self.cache, kind, inputs=inputs, code=self._code(module), folder=path.parent,
                             write=lambda scratch: write(scratch / path.name))

    def _view(self, path: Path, name: str, image: np.ndarray, **options) -> None:
        """:func:`fxval.viewdata.write_view`, cached."""
        self._derived_file("view", path, inputs={"image": image, "name": name, "options": options},
                           module="fxval.viewdata", write=lambda to: write_view(to, name, image, **options))

    # ---- stage 5: write --------------------------------------------------------------------------

    def _paths(self, work: "CaseWork") -> tuple[str, str]:
        """(case folder, reference file stem), relative to the output folder; safe names whatever the scene
        or variant is called (nothing lands outside it, and the report's paths need no quoting)."""
        spec, eff, digest, name = work.spec, work.eff, work.geometry.digest, work.geometry.scene.name
        rel = "cases/" + self._file_name("case", work.case_id(), (
            spec.effect, spec.variant, digest, spec.mode, tuple(spec.params), tuple(spec.resolution),
            spec.quality))
        # A reference is written once per run, however many cases compare with it.
        ref_rel = "references/" + self._file_name(
            "reference", f"{eff.reference}-{name}-{eff.compared}-{spec.resolution[0]}x{spec.resolution[1]}",
            (eff.reference, digest, eff.compared, tuple(spec.resolution), spec.quality,
             tuple(sorted((k, repr(v)) for k, v in eff.reference_params.items()))))
        return rel, ref_rel

    def _write_sides(self, work: "CaseWork") -> None:
        """Both sides' viewer data, and the reference's EXR once per run."""
        if work.ref_img is None or work.out is None:
            return
        t = time.perf_counter()
        out_dir, images = work.out_dir, work.images
        rel, ref_rel = self._paths(work)
        (out_dir / rel).mkdir(parents=True, exist_ok=True)
        if not (out_dir / f"{ref_rel}.view.js").exists():
            (out_dir / "references").mkdir(parents=True, exist_ok=True)
            self._view(out_dir / f"{ref_rel}.view.js", f"{ref_rel}.view.js", work.ref_img, encoding=IMAGE_VIEW)
            if self.exr:
                side = {"side": "reference", "stem": Path(ref_rel).name, "image": work.ref_img, "exact": True}
                derived.cached_files(self.cache, "obtained", inputs=side, code=self._code("fxval.viewdata"),
                                     folder=out_dir / "references",
                                     write=lambda scratch: write_obtained(scratch, **side))
        images["reference_view"] = f"{ref_rel}.view.js"
        if self.exr:
            images.update(reference=f"{ref_rel}.exr", reference_png=f"{ref_rel}.png")  # write_obtained's names
        self._view(out_dir / rel / "realtime.view.js", f"{rel}/realtime.view.js", work.out.image,
                   encoding=IMAGE_VIEW)
        images["realtime_view"] = f"{rel}/realtime.view.js"
        self.stages["report"] += time.perf_counter() - t

    def _write(self, work: "CaseWork") -> None:
        self._write_sides(work)
        t = time.perf_counter()
        rel, _ = self._paths(work)
        case_dir, images = work.out_dir / rel, work.images
        images["error_view"] = f"{rel}/flip.view.js"
        self._view(case_dir / "flip.view.js", images["error_view"], work.flip_map, encoding=MAP_VIEW)
        self._derived_file("error thumbnail", case_dir / "thumbnail.png", inputs={"flip_map": work.flip_map},
                           module="fxval.compare",
                           write=lambda to: compare.error_thumbnail_png(to, work.flip_map, vmax=1.0))
        images["thumbnail"] = f"{rel}/thumbnail.png"
        if self.error_picture:
            self._derived_file("error picture", case_dir / "error.png", inputs={"flip_map": work.flip_map},
                               module="fxval.compare",
                               write=lambda to: compare.error_map_png(to, work.flip_map, vmax=1.0, label="FLIP"))
            images["error"] = f"{rel}/error.png"
        if self.exr and work.ref_img is not None and work.out is not None:  # the obtained images, on request
            sides = {"realtime": work.out.image, "flip_map": work.flip_map, "exact": True}
            obtained = derived.cached_files(self.cache, "obtained", inputs=sides, code=self._code("fxval.viewdata"),
                                            folder=case_dir,
                                            write=lambda scratch: write_case_obtained(scratch, **sides))
            images.update({key: f"{rel}/{name}" for key, name in obtained.value.items()})
        if work.pixel_evidence is not None:
            evidence = work.pixel_evidence
            self._derived_file("pixel test picture", case_dir / "pixel_test.png", inputs={"evidence": evidence},
                               module="fxval.compare", write=lambda to: compare.error_map_png(
                                   to, evidence, vmax=2.0, label="pixel test: -log10 p / Sidak level's (1 and above fail)"))
            images["pixel_test"] = f"{rel}/pixel_test.png"
        if work.mask is not None:
            images["mask_view"] = f"{rel}/mask.view.js"
            self._view(case_dir / "mask.view.js", images["mask_view"], work.mask.astype(np.float32),
                       encoding="unorm8")
        self.stages["report"] += time.perf_counter() - t
        eff = work.eff
        if eff.plots is not None and self.plots:
            t = time.perf_counter()
            fig_inputs = FigureInputs(work.geometry, work.spec.resolution, work.ref.images, work.out, work.mask,
                                      None, work.request())
            made = self._case_derived(work, "plots", write=lambda scratch: eff.plots(fig_inputs, scratch))
            self.stages["plots"] += time.perf_counter() - t
            # A plot may show ms (fur's shell-count sweep): a cached one's were measured when it was made.
            work.timings.update(plots_cached=made.cached, plots_measured_at=_utc(made.computed_at))
            for key, name in made.value.items():
                images[key] = self._once(work.out_dir, f"{rel}/{name}")

    def _once(self, out_dir: Path, rel: str) -> str:
        """``rel`` (a plot fxval just wrote into its output folder), or the same bytes written for an earlier
        case of this run, which this one then refers to (``rel`` removed): a plot that cases share, such as
        bloom's radial profile of both its modes, is stored once."""
        digest = hashlib.sha256((out_dir / rel).read_bytes()).hexdigest()
        first = self._pictures.setdefault((str(out_dir), digest), rel)
        if first != rel:
            (out_dir / rel).unlink()
        return first

    def _result(self, work: "CaseWork") -> CaseResult:
        return CaseResult(
            **work.identity(), params=work.params, options=work.eff.options_of(work.variant),
            mask=work.eff.mask.name if work.eff.mask else None,
            mask_fraction=work.mask_fraction, metrics=work.metrics, noise_floor=work.floor,
            thresholds={b.name: b.value for b in work.bounds}, bounds=list(work.bounds),
            **verdict_fields(work.verdict), figures=work.figures, not_measurable=dict(work.not_measurable),
            timings=dict(work.timings), images=work.images, command=case_command(work.spec),
            shared_passes=work.shared_passes(), **work.skill.fields(), origin=work.variant.origin,
        )

    def _error_case(self, work: "CaseWork", reason: str) -> CaseResult:
        """The result of a case that could not be computed: the reason and what was computed before."""
        try:
            eff = effect(work.spec.effect)
            mask_name = eff.mask.name if eff.mask else None
        except Exception:  # noqa: BLE001 - the effect itself is what failed
            mask_name = None
        nan = float("nan")
        unmeasured = {name: nan for name in compare.Metrics.__dataclass_fields__}
        timings = {"realtime_ms": {"total": nan}, "realtime_cached": False, "reference_s": nan,
                   "reference_spp": None, "reference_cached": False, **work.timings}
        bounds = list(work.bounds or [])
        return CaseResult(
            **work.identity(), params=work.params if work.params is not None else dict(work.spec.params),
            mask=mask_name, mask_fraction=work.mask_fraction,
            # Every key is there (NaN, null in results.json, where not computed), as in any other case.
            metrics={**unmeasured, **work.metrics}, noise_floor={**unmeasured, **work.floor},
            thresholds={b.name: b.value for b in bounds}, bounds=bounds, failures=[], passed=False,
            status="error", error=reason, figures=work.figures, timings=timings, images=work.images,
            command=case_command(work.spec), shared_passes=work.shared_passes(),
            **skill_not_measurable(f"the case could not be computed: {reason}").fields(),
            origin=work.variant.origin if work.variant is not None else "",
        )


@dataclass
class CaseWork:
    """What one case has computed so far, stage by stage (an error case keeps what it got)."""

    spec: Case
    out_dir: Path
    gpu: object = None  # the runner's fxval.gl.GpuSession
    eff: Effect | None = None
    variant: object = None
    params: dict | None = None
    geometry: SceneGeometry | None = None
    ref: ReferenceResult | None = None
    twin: ReferenceResult | None = None
    ref_img: np.ndarray | None = None
    out: RealtimeOutput | None = None
    mask: np.ndarray | None = None
    mask_fraction: float = float("nan")
    metrics: dict = field(default_factory=dict)
    floor: dict = field(default_factory=dict)
    flip_map: np.ndarray | None = None
    figures: dict = field(default_factory=dict)
    pixel_evidence: np.ndarray | None = None  # where the per-pixel test fails (Runner._pixel_test)
    not_measurable: dict = field(default_factory=dict)  # figure name -> why it cannot be measured here
    bounds: list | None = None
    verdict: Verdict | None = None
    timings: dict = field(default_factory=dict)
    images: dict = field(default_factory=dict)
    pending_realtime: object = None  # what gives the realtime frame a farm's worker renders (Runner._realtime)
    report_realtime: object = None  # the progress task of the realtime frame
    pending_metrics: tuple = ()  # what gives the case's metrics and its noise floor (Runner._start_metrics)
    error: str | None = None  # why the case cannot be computed (it is then an error case)
    skill: Skill = field(default_factory=Skill)  # against the effect's identity (Runner._skill)

    @property
    def where(self) -> str:
        return f"{self.spec.effect}/{self.spec.variant}"

    def overrides(self) -> str:
        return ",".join(f"{k}={v:g}" for k, v in self.spec.params)

    def case_id(self) -> str:
        spec = self.spec
        base = f"{spec.effect}-{spec.variant}-{self.geometry.scene.name}-{spec.mode}"
        return f"{base}-{self.overrides()}" if spec.params else base

    def identity(self) -> dict:
        spec = self.spec
        scene = self.geometry.scene.name if self.geometry is not None else str(spec.scene)
        return dict(effect=spec.effect, variant=spec.variant, scene=scene, mode=spec.mode,
                    overrides=self.overrides(), resolution=tuple(spec.resolution), quality=spec.quality)

    def shared_passes(self) -> dict:
        """The realtime products the case's frame read, with their passes' ms (none before it rendered)."""
        return dict(self.out.shared) if self.out is not None else {}

    def request(self) -> RealtimeRequest:
        spec = self.spec
        return RealtimeRequest(self.geometry, spec.resolution, self.variant, self.params, spec.mode,
                               FRAMES[spec.quality], reference=self.ref.images,
                               effect_params=dict(self.eff.reference_params), session=self.gpu)


def run(specs: list[Case], out_dir: Path | None, *, cache: RenderCache, quiet: bool = False,
        command: str = "", project=None, sweep: dict | None = None, exr: bool = False,
        out_option: str = "--out", threshold_options: list[str] | tuple = (), approved=None,
        compare_to: Path | None = None, engine=None, keep_engine: bool = False) -> RunResult:
    """Render and judge ``specs``; write results.json and index.html into ``out_dir`` (if given).

    The bounds of each case are :func:`fxval.config.resolve_bounds`: the effect's defaults, ``approved``
    (an :class:`fxval.approved.ApprovedFile`), ``project`` (a :class:`fxval.config.ProjectConfig`) and
    ``threshold_options`` (``EFFECT/VARIANT[/SCENE]:NAME=BOUND``). ``exr``: the obtained images as files
    too, exact float32 EXRs of both sides and the FLIP map (``error.exr``), display PNGs and the FLIP map's
    picture with its scale (``error.png``); without it the report holds the viewer's data
    (:mod:`fxval.viewdata`) and a small picture of each FLIP map (``thumbnail.png``) only.
    ``compare_to`` (an earlier report folder or its results.json, only read) adds what changed since it
    to the report (:func:`fxval.report.write_report`); one that cannot be read is one warning, on stderr
    and in the report, and the run goes on without it.
    ``out_dir`` is replaced only when fxval made it (see :mod:`fxval.outdir`); ``out_option`` names it in
    the error otherwise. ``engine`` (:func:`fxval.farm.open_engine`) is closed when the run ends, unless
    ``keep_engine`` (a caller that runs again on it, as ``fxval sweep --best``, closes it itself).
    """
    from fxval.outdir import OutputFolder

    output = OutputFolder(out_dir, option=out_option, inputs=_input_files(specs, cache)) \
        if out_dir is not None else None  # refused before rendering
    compare_to, notes = _readable_compare_to(compare_to)
    # Releasing the runner closes the engine. Plots are pictures only a report shows: without a report
    # folder they would be drawn (fur's sweep renders frames of its own) into a scratch folder, unseen.
    runner = Runner(cache=cache, exr=exr, error_picture=exr, engine=engine, plots=out_dir is not None)
    scratch = None
    try:
        bounds = _set_up(runner, specs, project=project, command_line=threshold_options, approved=approved)
        approval_notes = [approved.note(s, runner.geometry(s.scene)) if approved is not None else None
                          for s in specs]
        env = environment()
        if getattr(engine, "remote", False):  # the farm's workers rendered the references, with their Mitsuba
            env.update(engine.environment())
        env.setdefault("jobs", 1)  # a --jobs run times its realtime frames beside its workers (fxval.pool)
        if output is not None:
            target = output.stage()
        else:
            target = scratch = Path(tempfile.mkdtemp(prefix="fxval-"))
            remove_on_forced_exit(scratch)
        with Progress(quiet) as progress:
            runner.prefetch(specs, progress)  # a farm's workers start on every reference at once
            cases = runner.run_cases(specs, bounds, target, progress)
        for case, note in zip(cases, approval_notes):
            case.approval_note = note
        result = RunResult(environment=env, cases=cases, command=command, stages_s=runner.stages)
        if output is not None:
            _write_run(target, result, runner, sweep, compare_to, notes)
            output.land()
        return result
    finally:
        if keep_engine:
            runner.engine = None  # the caller's to close
        runner.release()
        if output is not None:
            output.discard()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
            keep_on_forced_exit(scratch)


def _set_up(runner: Runner, specs: list[Case], **sources) -> list[list[Bound]]:
    """Every case checked (its scene loaded, its programs compiled) and its bounds resolved from
    ``sources`` (:func:`fxval.config.resolve_bounds`' project, command line, approvals), before anything
    renders; timed as the run's set-up stage."""
    from fxval.config import resolve_bounds

    t = time.perf_counter()
    runner.check(specs)
    bounds = [resolve_bounds(s, runner.geometry(s.scene).scene.name, geometry=runner.geometry(s.scene), **sources)
              for s in specs]
    runner.stages["setup"] += time.perf_counter() - t
    return bounds


def _readable_compare_to(compare_to: Path | None) -> tuple[Path | None, list[str]]:
    """``compare_to`` and no notes when it can be read; None and its one warning (on stderr, and for the
    report) when not: a broken earlier run never costs this run its report."""
    if compare_to is None:
        return None, []
    from fxval.diff import load_run
    from fxval.report import compare_to_warning

    try:
        load_run(compare_to)  # fxval.resultsfile: every way OLD can be broken is one InputError
    except (InputError, OSError) as err:
        return None, [compare_to_warning(compare_to, err)]
    return compare_to, []


def _input_files(specs: list[Case], cache: RenderCache) -> list[Path]:
    """What a run reads that must never lie inside the folder it replaces: its scene files and its cache."""
    found = [Path(s.scene) for s in specs if isinstance(s.scene, (str, Path)) and Path(s.scene).is_file()]
    root = getattr(cache, "root", None)
    return found + ([Path(root)] if root is not None else [])


def _write_run(target: Path, result: RunResult, runner: Runner, sweep: dict | None,
               compare_to: Path | None = None, notes: list[str] | tuple = ()) -> None:
    """results.json, the sweep's charts (``fxval sweep``) and index.html, into the staging folder."""
    from fxval.report import write_report

    if sweep is not None:
        from fxval.sweep import write_sweep

        result.sweep = write_sweep(target, result.cases, sweep)
    t = time.perf_counter()
    write_results(target / "results.json", result)
    write_report(target, result, compare_to=compare_to, cache=runner.cache, notes=notes)
    runner.stages["report"] += time.perf_counter() - t
    write_results(target / "results.json", result)  # again: with the report stage's time


def _ships_with_fxval(variant) -> bool:
    import fxval.realtime

    glsl = Path(variant.glsl).resolve()
    return any(glsl.is_relative_to(Path(root).resolve()) for root in fxval.realtime.__path__)


def case_command(spec: CaseSpec) -> str:
    """The command line that renders and compares this one case again (shell-quoted)."""
    import shlex

    w, h = spec.resolution
    common = ["--scene", str(spec.scene), "--mode", spec.mode, "--res", f"{w}x{h}", "--quality", spec.quality]
    if spec.params:
        grid = [a for k, v in spec.params for a in ("--param", f"{k}={v:g}")]
        return shlex.join(["fxval", "sweep", spec.effect, "--variant", spec.variant, *grid, *common])
    return shlex.join(["fxval", "run", "--effects", spec.effect, "--variants", spec.variant, *common])


def as_rgb(image: np.ndarray) -> np.ndarray:
    """A single-channel buffer (AO, coverage) as a grey RGB image, for the metrics and pictures (made once
    for a cached buffer, which many cases compare with)."""
    if image.ndim != 2:
        return image
    return derived.remembered(image, "rgb", lambda one: derived.frozen(np.repeat(one[..., None], 3, axis=-1)))


def _require_finite(image: np.ndarray, what: str) -> None:
    """A :class:`CaseError` naming ``what``, the count and the first pixel when ``image`` has NaN or Inf."""
    problem = derived.remembered(image, ("non_finite", what), lambda one: compare.non_finite(one, what, locate=True))
    if problem:
        raise CaseError(problem)


def _realtime_sources_digest(eff: Effect, variant) -> str:
    """Digest of what renders the effect's realtime output (:mod:`fxval.provenance`): the modules its
    declaring module imports, their shaders, and the variant's own GLSL (which may lie outside fxval)."""
    from fxval.provenance import declaring_module, render_digest

    others = tuple(Path(v.glsl) for v in eff.variants.values() if Path(v.glsl) != Path(variant.glsl))
    return render_digest(declaring_module(eff, "EFFECT"), extra=(Path(variant.glsl),), exclude=others)


def _guarded(work: CaseWork, stages) -> None:
    """``stages()``; a case that cannot be computed (a :class:`CaseError`, or any other exception inside
    this one case) keeps its reason in ``work.error`` and does not end the run. Bad input found while
    rendering (:class:`~fxval.errors.InputError`) and interrupts propagate."""
    try:
        stages()
    except CaseError as err:
        work.error = " ".join(str(err).split())
    except InputError:
        raise
    except Exception as err:  # noqa: BLE001 - one case never sinks the run; KeyboardInterrupt passes
        message = " ".join(str(err).split())
        work.error = f"{type(err).__name__}: {message}" if message else type(err).__name__


def _value_and_flip_map(computed: tuple[dict, np.ndarray]) -> tuple[dict, dict]:
    """:func:`fxval.pool.measured`'s (metrics, FLIP map) as :class:`fxval.derived.Derived`'s value and arrays."""
    metrics, flip_map = computed
    return metrics, {"flip_map": flip_map}


NOT_MEASURABLE = "not_measurable"  # a figure's cached form when the effect could not measure it: its reason


def _figures_value(measured: dict) -> dict:
    """An effect's figures as a cacheable value: numbers as floats, a NotMeasurable as its reason."""
    return {name: {NOT_MEASURABLE: v.reason} if isinstance(v, NotMeasurable) else float(v)
            for name, v in measured.items()}


def _utc(seconds: float | None) -> str | None:
    """``seconds`` since the epoch as an ISO 8601 UTC time, to the second (None stays None)."""
    from datetime import datetime, timezone

    return None if seconds is None else datetime.fromtimestamp(seconds, tz=timezone.utc).isoformat(timespec="seconds")


def command_line() -> str:
    """The command line of this process, shell-quoted, when it is the ``fxval`` command ('' otherwise)."""
    import shlex

    return shlex.join(["fxval", *sys.argv[1:]]) if sys.argv and sys.argv[0].endswith("fxval") else ""
