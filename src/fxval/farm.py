"""Where references are rendered: in this process (the default), or on a Dask cluster (a reference farm).

``fxval run --cluster tcp://host:8786`` sends reference renders to a running Dask scheduler;
``--workers N`` starts a :class:`~dask.distributed.LocalCluster` of N worker processes on this machine;
with neither, nothing of Dask is imported and :class:`fxval.references.InProcess` renders as fxval always
did (the same as
``cluster`` / ``workers`` in ``[tool.fxval]`` and ``--fxval-cluster`` / ``--fxval-workers`` under pytest).
With ``--farm-metrics`` (``farm_metrics = true``, ``--fxval-farm-metrics``) the workers compute the cases'
metrics too (:func:`fxval.pool.measured_by`: a worker whose metric code differs from the client's refuses),
while this process renders the next cases' realtime frames. With ``--farm-realtime`` they render those
too (:func:`render_realtime`, in each worker process's own GL context), keyed with the GL renderer most
workers report (:func:`gl_probe`) and sent only to workers that have it.

The task unit is one pass of a reference (:func:`fxval.references.pass_plan`): product, scene digest,
resolution, parameters, pass seed and sample count (:class:`ChunkTask`). The client adds the passes up in
pass order with the estimator of the in-process path (:class:`fxval.references.PassSum`), so a farm's
render is the in-process render of the same seeds. A scene's geometry goes to the cluster once per scene
and run, as a task of its own (each worker receives it once, however many of its passes it renders), and a worker
prepares a product's Mitsuba scene once per (product, scene, resolution, parameters), not once per pass.
A task's key is the digest of everything it holds, so two clients asking for the same pass share it.

Each worker probes its own Mitsuba variant (:func:`fxval.mitsuba_env.choose`, on its machine); the client
renders with the variant most workers have (a GPU's ``cuda_ad_rgb`` first among equals), keys the cache
with it, sends the passes only to workers that have it and checks the variant every pass comes back with.
A worker whose fxval code for a product differs from the client's refuses its pass (the cache key holds the
client's code). A worker that dies mid-pass is replaced by the scheduler and its pass runs elsewhere; the
pass's seed makes the result the same.

GPU workers: start them with ``--resources GPU=1``; passes of a ``cuda_*`` variant ask for
``resources={"GPU": 1}``. :func:`dask_setup` (``dask worker --preload fxval.farm``; else the first fxval
function a worker runs calls it) runs before the worker imports Mitsuba: it gives each worker process its own
Dr.Jit kernel cache folder (``DRJIT_CACHE_DIR``; a shared network folder corrupts) and, with
``FXVAL_WORKER_GPUS=0,1,...``, one of those devices (``CUDA_VISIBLE_DEVICES``), claimed by a lock so that
the worker processes of one machine take different ones.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import pickle
import socket
import sys
import threading
import time
from collections import Counter, OrderedDict
from dataclasses import asdict, dataclass, field
from pathlib import Path

from fxval.errors import InputError

# Preference among variants that equally many workers have: a GPU's first, then LLVM's, then scalar.
VARIANT_ORDER = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
CONNECT_TIMEOUT_S = 5
PREPARED_PER_WORKER = 4  # Mitsuba scenes a worker keeps prepared (memory: a scene and its kernels each)


@dataclass(frozen=True, kw_only=True)
class ChunkTask:
    """One pass of one reference, as a worker renders it."""

    product: str
    code: str  # the client's digest of the product's code (fxval.provenance)
    scene: str  # the scene geometry's digest
    resolution: tuple[int, int]
    params: str  # the product's parameters, as canonical JSON
    variant: str  # the Mitsuba variant the client keys the render with
    index: int  # the pass's place in the order
    seed: int  # the pass's own seed
    spp: int

    def key(self) -> str:
        from fxval.cache import content_key

        return f"fxval-pass-{content_key(asdict(self))}"


@dataclass(frozen=True)
class ChunkResult:
    """A rendered pass, with the worker that rendered it and that worker's Mitsuba variant."""

    index: int
    spp: int
    images: dict
    seconds: float  # on the worker, preparing the scene (when it had to) and rendering
    worker: str
    variant: str
    libllvm: str | None


@dataclass(frozen=True, kw_only=True)
class RealtimeTask:
    """One case's realtime output, as a worker renders it (``--farm-realtime``)."""

    effect: str
    variant: object  # the client's fxval.effects.Variant
    glsl: str  # the text of the variant's GLSL: a user's variant lives in a file the worker does not have
    code: str  # the client's digest of what renders it (fxval.run._realtime_sources_digest)
    gl: dict  # the GL renderer the run keys realtime outputs with (fxval.gl.renderer_info)
    scene: str  # the scene geometry's digest
    resolution: tuple[int, int]
    params: dict
    mode: str
    frames: tuple[int, int]
    reference: dict | None  # the reference's images (what 'isolated' mode reads)
    effect_params: dict


@dataclass(frozen=True)
class WorkerProbe:
    """What a worker runs: its Mitsuba variant and libLLVM (probed on its machine), versions, devices."""

    variant: str
    libllvm: str | None
    versions: tuple[str, str]  # mitsuba, drjit
    cuda_visible_devices: str | None
    drjit_cache_dir: str | None
    host: str


# ---- the worker side -----------------------------------------------------------------------------------

_PREPARED: OrderedDict = OrderedDict()
_GEOMETRY: OrderedDict = OrderedDict()  # scene digest -> SceneGeometry, on a worker
_PREPARED_LOCK = threading.Lock()
_GPU_CLAIM: list = []  # the open lock file of the device this worker process took (held for its life)
_SET_UP: list = []  # [True] once dask_setup ran in this process
_GL_LOCK = threading.Lock()  # the worker process's one GL context, used by one task at a time


def dask_setup(worker=None) -> None:
    """Before Mitsuba is imported in a worker process: its own Dr.Jit kernel cache folder, and one device
    of ``FXVAL_WORKER_GPUS`` (see the module docstring). ``dask worker --preload fxval.farm`` calls it."""
    from fxval.cache import default_cache_dir
    from fxval.names import safe_filename

    _SET_UP.append(True)
    own = worker.name if worker is not None else os.getpid()  # a LocalCluster's workers are named 0, 1, ...
    name = safe_filename(f"{socket.gethostname()}-{own}")
    os.environ.setdefault("DRJIT_CACHE_DIR", str(default_cache_dir() / "drjit" / name))
    devices = [d.strip() for d in os.environ.get("FXVAL_WORKER_GPUS", "").split(",") if d.strip()]
    if devices and "CUDA_VISIBLE_DEVICES" not in os.environ:
        os.environ["CUDA_VISIBLE_DEVICES"] = _claim_device(devices, default_cache_dir() / "gpu-claims")


def _claim_device(devices: list[str], folder) -> str:
    """The first of ``devices`` no other worker process of this machine holds (an flock per device)."""
    folder.mkdir(parents=True, exist_ok=True)
    for device in devices:
        handle = open(folder / f"device-{device}.lock", "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _GPU_CLAIM.append(handle)
        return device
    raise RuntimeError(f"every device of FXVAL_WORKER_GPUS ({','.join(devices)}) is taken by another worker")


def _set_up_once(worker=None) -> None:
    """:func:`dask_setup` in a worker that was started without ``--preload fxval.farm``: every worker-side
    function calls it first, before anything imports Mitsuba there."""
    if not _SET_UP:
        dask_setup(worker or _current_worker())


def worker_probe(dask_worker=None) -> WorkerProbe:
    """Run by ``Client.run`` on every worker (which passes it as ``dask_worker``)."""
    from importlib import metadata

    _set_up_once(dask_worker)
    from fxval.mitsuba_env import active_choice

    choice = active_choice()
    return WorkerProbe(choice.variant, choice.libllvm, (metadata.version("mitsuba"), metadata.version("drjit")),
                       os.environ.get("CUDA_VISIBLE_DEVICES"), os.environ.get("DRJIT_CACHE_DIR"),
                       socket.gethostname())


def render_chunk(task: ChunkTask, scene: bytes) -> ChunkResult:
    """Render one pass on a worker (the scene prepared once per worker, see :data:`PREPARED_PER_WORKER`)."""
    _set_up_once()
    from fxval.mitsuba_env import active_choice
    from fxval.references import ReferenceJob, _source_digest, check_outputs, product

    prod = product(task.product)
    if _source_digest(prod) != task.code:
        raise RuntimeError(f"worker {socket.gethostname()}: its fxval code of reference '{prod.name}' differs "
                           "from the client's; install the same fxval on every worker")
    choice = active_choice()
    if choice.variant != task.variant:
        raise RuntimeError(f"worker {socket.gethostname()} renders with {choice.variant}, the run with {task.variant}")
    start = time.perf_counter()
    geometry = _geometry(task.scene, scene)
    slot = (task.product, task.scene, tuple(task.resolution), task.params)
    with _PREPARED_LOCK:
        render = _PREPARED.pop(slot, None)
        if render is None:
            render = prod.prepare(ReferenceJob(geometry, tuple(task.resolution), json.loads(task.params)))
        _PREPARED[slot] = render
        while len(_PREPARED) > PREPARED_PER_WORKER:
            _PREPARED.popitem(last=False)
        images = render(task.seed, task.spp)
    check_outputs(prod, images)
    return ChunkResult(task.index, task.spp, images, time.perf_counter() - start, _worker_address(),
                       choice.variant, choice.libllvm)


def gl_probe(dask_worker=None) -> dict:
    """Run by ``Client.run`` on every worker when the farm renders realtime frames: its GL renderer."""
    _set_up_once(dask_worker)
    from fxval.gl import renderer_info, session

    with _GL_LOCK:
        ctx = session().ctx  # made, and current, on the worker's event loop thread (Client.run runs there)
        with ctx:  # ... and current nowhere after it: EGL lets one thread at a time have it, the tasks' own
            return renderer_info()


def render_realtime(task: RealtimeTask, scene: bytes):
    """One case's realtime output on a worker (:class:`fxval.effects.RealtimeOutput`), in the worker's own
    GL context, when the worker's code for it and its GL renderer are the client's."""
    _set_up_once()
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import renderer_info, session
    from fxval.run import _realtime_sources_digest

    eff = effect(task.effect)
    variant = _worker_variant(eff, task)
    if _realtime_sources_digest(eff, variant) != task.code:
        raise RuntimeError(f"worker {_worker_address()}: its fxval code of {task.effect}/{variant.name} differs "
                           "from the client's; install the same fxval on every worker")
    geometry = _geometry(task.scene, scene)
    with _GL_LOCK:  # one GL context per process: tasks of a worker with several threads take turns
        gpu = session()
        with _current_here(gpu.ctx):
            if renderer_info() != task.gl:
                raise RuntimeError(f"worker {_worker_address()} renders with {renderer_info()['gl_renderer']}, "
                                   f"the run keys {task.gl['gl_renderer']}")
            return eff.render(RealtimeRequest(geometry, tuple(task.resolution), variant, dict(task.params),
                                              task.mode, tuple(task.frames), reference=task.reference,
                                              effect_params=dict(task.effect_params), session=gpu))


def _current_here(ctx):
    """``ctx`` made current on this thread for the block: a Dask worker runs its tasks on threads of its
    own, and the context is current only where it was made. Outside a Dask worker (a test calling
    :func:`render_realtime`), nothing: there the process's context stays current, as it is."""
    return ctx if _current_worker() is not None else contextlib.nullcontext()


def _worker_variant(eff, task: RealtimeTask):
    """The client's variant with a GLSL file on this worker: the worker's own file of that variant when its
    text is the client's (fxval's own variants), else the client's text written under the worker's cache
    folder (a user's variant), named as the client's file is (the code digest labels it by name)."""
    import dataclasses

    from fxval.gl import read_glsl

    own = eff.variants.get(task.variant.name)
    if own is not None and read_glsl(own.glsl) == task.glsl:
        return dataclasses.replace(task.variant, glsl=own.glsl)
    from fxval.cache import content_key, default_cache_dir
    from fxval.files import atomic_write_bytes

    path = (default_cache_dir() / "worker-variants" / content_key({"glsl": task.glsl})[:16] /
            Path(task.variant.glsl).name)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, task.glsl.encode())
    return dataclasses.replace(task.variant, glsl=path)


def _measured_on_worker(code: str, ref, test, mask):
    _set_up_once()
    from fxval.pool import measured_by

    return measured_by(code, ref, test, mask)


def _current_worker():
    if "distributed" not in sys.modules:  # not in a Dask worker: a --jobs worker, or a test calling render_chunk
        return None
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):  # not in a worker (a test calling render_chunk itself)
        return None


def _scene(blob: bytes) -> bytes:
    return blob


def _geometry(digest: str, blob: bytes):
    """The scene of ``blob``, unpickled once per worker process. Pickled by the client, not left to Dask:
    arrays that Dask deserialises may be views of its message buffers, not 4-byte aligned, and Embree then
    drops the geometry (a wrong render, not an error)."""
    with _PREPARED_LOCK:
        if digest not in _GEOMETRY:
            _GEOMETRY[digest] = pickle.loads(blob)
            while len(_GEOMETRY) > PREPARED_PER_WORKER:
                _GEOMETRY.popitem(last=False)
        _GEOMETRY.move_to_end(digest)
        return _GEOMETRY[digest]


def _worker_address() -> str:
    worker = _current_worker()
    return worker.address if worker is not None else f"{socket.gethostname()}:{os.getpid()}"


# ---- the client side -----------------------------------------------------------------------------------


@dataclass
class DaskFarm:
    """References rendered by a Dask cluster's workers (see the module docstring)."""

    client: object
    cluster: object = None  # the LocalCluster this farm started (closed with it), or None
    measures: bool = False  # metrics computed on the workers too (--farm-metrics)
    remote = True
    probes: dict = field(default_factory=dict)  # worker address -> WorkerProbe
    chosen: str = ""
    gl: dict = field(default_factory=dict)  # the workers' GL renderer, once they render realtime frames
    gl_probes: dict = field(default_factory=dict)  # worker address -> its GL renderer (--farm-realtime)
    _scenes: dict = field(default_factory=dict)  # geometry digest -> the future of its task

    def __post_init__(self):
        self.probes = self.client.run(worker_probe)
        if not self.probes:
            raise InputError(f"the Dask cluster at {self.client.scheduler.address} has no workers")
        self.chosen = _majority_variant(self.probes)
        _check_versions(self.probes)

    def variant(self) -> str:
        return self.chosen

    def environment(self) -> dict:
        """What the references of a run on this farm were rendered with, for its results.json (the
        client's own Mitsuba is not what rendered them)."""
        probe = next(p for p in self.probes.values() if p.variant == self.chosen)
        env = {"mitsuba_variant": self.chosen, "libllvm": probe.libllvm or "", "farm_metrics": self.measures,
               "farm_realtime": self.renders_realtime}
        if self.renders_realtime:  # the workers' GL rendered and timed the realtime frames
            from fxval.gl import timing_source

            env.update(self.gl, realtime_timing=timing_source(self.gl["gl_renderer"]))
        return env

    def _only(self, able: list[str]) -> dict:
        """``Client.submit`` options that keep a task to the workers ``able`` (none when that is all)."""
        return {} if len(able) == len(self.probes) else {"workers": able, "allow_other_workers": False}

    def _scene_of(self, geometry):
        """The future of ``geometry``'s task. A task rather than scattered data: a worker that dies holding
        the scene loses nothing, the scheduler makes it again; the other workers fetch it from one another,
        once each."""
        if geometry.digest not in self._scenes:
            blob = pickle.dumps(geometry, protocol=pickle.HIGHEST_PROTOCOL)
            self._scenes[geometry.digest] = self.client.submit(_scene, blob, key=f"fxval-scene-{geometry.digest}")
        return self._scenes[geometry.digest]

    def start(self, request, progress) -> "FarmRendering":
        scene = self._scene_of(request.geometry)
        tasks = chunk_tasks(request, self.chosen)
        options = {"resources": {"GPU": 1}} if self.chosen.startswith("cuda") else {}
        options.update(self._only([a for a, p in self.probes.items() if p.variant == self.chosen]))
        futures = [self.client.submit(render_chunk, t, scene, key=t.key(), **options) for t in tasks]
        if progress is not None:
            progress(0, request.spp)  # its clock starts: the farm's workers take it now
        return FarmRendering(request, futures, self.chosen, _progress_of(futures, request.spp, progress))

    @property
    def renders_realtime(self) -> bool:
        """Whether the workers render the cases' realtime frames (``--farm-realtime``)."""
        return bool(self.gl)

    def render_realtime_on_workers(self) -> None:
        """Realtime frames from now on rendered by the workers with the GL renderer most of them have
        (each probes its own GL context once); the run keys its realtime outputs with that renderer."""
        self.gl_probes = self.client.run(gl_probe)
        counts = Counter(json.dumps(gl, sort_keys=True) for gl in self.gl_probes.values())
        self.gl = json.loads(min(counts, key=lambda g: (-counts[g], g)))

    def submit_realtime(self, effect_name: str, request, *, code: str):
        """``request`` (a :class:`fxval.effects.RealtimeRequest` of effect ``effect_name``) rendered by a
        worker with the run's GL renderer whose code for it is ``code``: a future of its
        :class:`fxval.effects.RealtimeOutput`. The task carries only the reference outputs its mode reads."""
        import uuid

        from fxval.effects import effect
        from fxval.gl import read_glsl

        read = effect(effect_name).reference_read(request.mode)
        task = RealtimeTask(effect=effect_name, variant=request.variant, glsl=read_glsl(request.variant.glsl),
                            code=code, gl=self.gl, scene=request.geometry.digest,
                            resolution=tuple(request.resolution), params=dict(request.params), mode=request.mode,
                            frames=tuple(request.frames),
                            reference={k: request.reference[k] for k in read} if read else None,
                            effect_params=dict(request.effect_params))
        return self.client.submit(render_realtime, task, self._scene_of(request.geometry),
                                  key=f"fxval-realtime-{uuid.uuid4().hex}",
                                  **self._only([a for a, gl in self.gl_probes.items() if gl == self.gl]))

    @property
    def jobs(self) -> int:
        """The workers (of the chosen variant's probe): cases begun ahead of the one being finished are
        two per worker when the farm measures (:meth:`fxval.run.Runner.run_cases`)."""
        return len(self.probes)

    def submit_metrics(self, ref, test, mask, *, code: str):
        """A case's metrics on any worker (:func:`fxval.pool.measured_by`: one whose metric code is the
        client's ``code``), as a future of (metrics as a dict, FLIP map). The images travel with the task."""
        import uuid

        return self.client.submit(_measured_on_worker, code, ref, test, mask, key=f"fxval-metrics-{uuid.uuid4().hex}")

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.cancel(list(self._scenes.values()))  # released before the workers go: no warnings
            self._scenes.clear()
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def chunk_tasks(request, variant: str) -> list[ChunkTask]:
    """The passes of ``request`` (a :class:`fxval.references.ReferenceRequest`) as tasks rendered with
    ``variant``, in pass order (:func:`fxval.references.pass_plan`)."""
    from fxval.references import pass_plan

    base = dict(product=request.product.name, code=request.code_digest(), scene=request.geometry.digest,
                resolution=tuple(request.resolution), variant=variant,
                params=json.dumps(request.params, sort_keys=True, default=str))
    return [ChunkTask(**base, index=p.index, seed=p.seed, spp=p.spp)
            for p in pass_plan(request.product, request.spp, request.seed)]


def _progress_of(futures, spp: int, progress):
    """Report samples done to ``progress`` as each pass completes (callbacks run on the client's thread)."""
    if progress is None:
        return None
    done = [0]
    lock = threading.Lock()

    def one_done(future) -> None:
        if future.status == "finished":
            with lock:
                done[0] += future.result().spp
                progress(done[0], spp)

    for future in futures:
        future.add_done_callback(one_done)
    return done


@dataclass
class FarmRendering:
    request: object
    futures: list
    variant: str
    progress: object = None
    chunks: list = field(default_factory=list)  # the rendered passes, in order, once waited for

    def wait(self) -> tuple[dict, float]:
        """The mean of the passes, added up in pass order (:class:`fxval.references.PassSum`), and the
        seconds the workers spent on them."""
        if self.futures:
            self.chunks = sorted((f.result() for f in self.futures), key=lambda c: c.index)
            self.futures = []  # in hand: the scheduler may forget the passes (a later run renders them again)
        return summed_passes(self.chunks, self.request.spp, self.variant)


def summed_passes(chunks: list[ChunkResult], spp: int, variant: str) -> tuple[dict, float]:
    """The mean of rendered passes (in pass order), and the seconds spent on them; each must have been
    rendered with ``variant``, the one the run keys its cache with."""
    from fxval.references import PassSum

    wrong = {c.variant for c in chunks} - {variant}
    if wrong:
        raise RuntimeError(f"passes rendered with {', '.join(sorted(wrong))}, the run keys {variant}")
    total = PassSum(spp)
    for chunk in sorted(chunks, key=lambda c: c.index):
        total.add(chunk.spp, chunk.images)
    return total.mean(), sum(c.seconds for c in chunks)


def _majority_variant(probes: dict) -> str:
    counts = Counter(p.variant for p in probes.values())
    rank = {v: i for i, v in enumerate(VARIANT_ORDER)}
    return min(counts, key=lambda v: (-counts[v], rank.get(v, len(rank)), v))


def _check_versions(probes: dict) -> None:
    from importlib import metadata

    here = (metadata.version("mitsuba"), metadata.version("drjit"))
    for address, probe in probes.items():
        if tuple(probe.versions) != here:
            raise InputError(f"Dask worker {address}: mitsuba {probe.versions[0]}, drjit {probe.versions[1]}; "
                             f"this client has mitsuba {here[0]}, drjit {here[1]} (install the same on every worker)")


def open_engine(*, cluster: str | None = None, workers: int | None = None, jobs: int | None = None,
                metrics: bool = False, realtime: bool = False, quiet: bool = True):
    """:class:`InProcess` (none given, or one job), a farm on the scheduler at ``cluster``, or on a new
    :class:`~dask.distributed.LocalCluster` of ``workers`` processes, or ``jobs`` worker processes without
    Dask (:class:`fxval.pool.JobPool`). ``metrics``, ``realtime``: the farm computes the cases' metrics,
    renders their realtime frames too. Bad input (two given, a count that is not a positive integer,
    metrics or realtime frames without a farm, a scheduler that does not answer) is an
    :class:`InputError`, before anything renders."""
    given = [f"{option} {value}" for option, value in (("--cluster", cluster), ("--workers", workers),
                                                       ("--jobs", jobs)) if value is not None]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)}: give one of them")
    for asked, flag, what in ((metrics, "--farm-metrics", "compute them"), (realtime, "--farm-realtime", "render them")):
        if asked and cluster is None and workers is None:
            raise InputError(f"{flag}: there is no farm to {what} on; give --cluster ADDRESS or --workers N"
                             + (" (--jobs N computes metrics on its workers without it)" if metrics else ""))
    if workers is not None:
        from fxval.pool import check_jobs

        workers = check_jobs(workers, option="--workers")
    if cluster is None and workers is None:
        from fxval.pool import JobPool, check_jobs
        from fxval.references import InProcess

        jobs = 1 if jobs is None else check_jobs(jobs)
        return JobPool(jobs) if jobs > 1 else InProcess()
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InputError(f"{'--workers' if workers else '--cluster'}: a reference farm needs Dask: "
                         "pip install 'fxval[farm]'") from None
    _quiet_dask_logs(quiet)
    farm = _local_farm(workers) if workers is not None else _connect(cluster)
    farm.measures = bool(metrics)
    if realtime:
        try:
            farm.render_realtime_on_workers()
        except BaseException:
            farm.close()
            raise
    return farm


def engine_for(*, cluster: str | None, workers, jobs=None, metrics: bool = False, realtime: bool = False,
               project=None, quiet: bool = True):
    """:func:`open_engine` of the command line's ``cluster`` / ``workers`` / ``jobs`` (a count, or its text
    from an ini file) when one is given, else of the project's (``[tool.fxval]``, :mod:`fxval.config`);
    ``metrics`` (``--farm-metrics``), ``realtime`` (``--farm-realtime``) or the project's ``farm_metrics``,
    ``farm_realtime``."""
    from fxval.pool import check_jobs

    if workers is not None:
        workers = check_jobs(workers, option="--workers")
    if jobs is not None:
        jobs = check_jobs(jobs)
    if cluster is None and workers is None and jobs is None and project is not None:
        cluster, workers, jobs = project.cluster, project.workers, project.jobs
    if project is not None and (cluster is not None or workers is not None):  # its preference on any farm
        metrics, realtime = metrics or project.farm_metrics, realtime or project.farm_realtime
    return open_engine(cluster=cluster, workers=workers, jobs=jobs, metrics=metrics, realtime=realtime, quiet=quiet)


def check_cluster_address(address: str) -> None:
    """``address`` has a scheme Dask has a transport for (its registry: tcp, tls, ws, wss, inproc, ucx, and
    any a plugin adds; none given means tcp), else one :class:`InputError`, at once."""
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import backends

    if not isinstance(address, str) or not address.strip():
        raise InputError(f"--cluster {address!r}: expected a Dask scheduler address such as tcp://host:8786")
    scheme, _ = parse_address(address)
    if scheme not in backends:
        raise InputError(f"--cluster {address}: unknown address scheme '{scheme}' (Dask's: "
                         f"{', '.join(sorted(backends))}; e.g. tcp://host:8786)")


def probe_scheduler(address: str) -> None:
    """Connect to ``address`` once, with Dask's own comm and security settings, and close again; a
    scheduler that does not answer, or an address Dask cannot use, is one :class:`InputError`. Probed
    before a Client is made, because a Client that fails while it starts is left half made, and its
    finaliser waits 10 s at exit and prints a traceback ('Exception ignored ... TimeoutError')."""
    import asyncio

    from distributed.comm import connect
    from distributed.security import Security

    async def knock() -> None:
        comm = await connect(address, timeout=CONNECT_TIMEOUT_S, **Security().get_connection_args("client"))
        await comm.close()

    try:
        asyncio.run(knock())
    except (OSError, ValueError, TypeError) as err:  # refused, timed out, or not an address Dask can use
        reason = " ".join(str(err).split()) or type(err).__name__
        raise InputError(f"--cluster {address}: no Dask scheduler answers there ({reason})") from None


def _connect(address: str) -> DaskFarm:
    from distributed import Client

    check_cluster_address(address)
    probe_scheduler(address)
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, ValueError, TypeError) as err:  # it went away since the probe
        reason = " ".join(str(err).split()) or type(err).__name__
        raise InputError(f"--cluster {address}: no Dask scheduler answers there ({reason})") from None
    try:
        return DaskFarm(client)
    except BaseException:
        client.close()
        raise


def _local_farm(workers: int) -> DaskFarm:
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=":0", silence_logs=logging.ERROR)
    try:
        return DaskFarm(Client(cluster, set_as_default=False), cluster)
    except BaseException:
        cluster.close()
        raise


def _quiet_dask_logs(quiet: bool) -> None:
    """Dask's INFO lines would drown the progress bars; its warnings and errors still show."""
    for name in ("distributed", "distributed.scheduler", "distributed.worker", "distributed.nanny"):
        logging.getLogger(name).setLevel(logging.ERROR if quiet else logging.WARNING)
