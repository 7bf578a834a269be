"""A run on every core: ``fxval run --jobs N`` (``jobs`` in ``[tool.fxval]``, ``--fxval-jobs`` under pytest).

N worker processes, spawned (none inherits this process's GL context or Dr.Jit state), render references
and compute metrics, while this process renders the realtime frames (GL stays here, Dr.Jit there: the two
do not share a process well) and writes the report. A reference is one task: its passes
(:func:`fxval.references.pass_plan`), rendered one after another on one worker by
:func:`fxval.farm.render_chunk` as a farm's workers render them (the worker prepares the product's Mitsuba
scene once, as this process would; splitting one reference's passes across workers prepares it on each),
and added up here in pass order (:func:`fxval.farm.summed_passes`), so a pooled render is the in-process
render of the same seeds; a metric is :func:`fxval.compare.compute_metrics`, the same function on the same
arrays. Every reference of a run is started at once (:meth:`fxval.run.Runner.prefetch`), and cases are
begun ahead of the one being finished (:meth:`fxval.run.Runner.run_cases`).

The workers write nothing: renders and metrics come back to this process, which caches them as it always
does. They ignore Ctrl-C (the terminal sends it to the whole process group): this process is interrupted,
stops them and leaves no half-written output, as a run without workers does. They die with this process,
SIGKILL included (:func:`fxval.processes.die_with_parent`).

``--jobs 1`` (the default, and pytest's unless set) starts no worker: everything renders in this process,
one thing after another, as before. With more, realtime frames are timed while the workers keep the other
cores busy: ``environment.jobs`` in results.json says so; time costs with ``--jobs 1``.
"""

from __future__ import annotations

import os
import pickle
import socket
from dataclasses import dataclass

from fxval.errors import InputError


PROCESSES_PER_CORE = 4  # more worker processes than this per core only wait on one another
MAX_PROCESSES = 256  # the most worker processes on any machine: each holds a scene and a renderer's memory


def max_processes() -> int:
    """The most worker processes ``--jobs`` or ``--workers`` may start on this machine:
    :data:`PROCESSES_PER_CORE` per core, at most :data:`MAX_PROCESSES`."""
    return min(MAX_PROCESSES, PROCESSES_PER_CORE * (os.cpu_count() or 1))


def process_count_problem(count) -> str | None:
    """Why ``count`` is not a usable number of worker processes (None when it is)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        return "expected a positive number of processes"
    if count > max_processes():
        return (f"more than {max_processes()} processes ({PROCESSES_PER_CORE} per core of this machine's "
                f"{os.cpu_count() or 1}, at most {MAX_PROCESSES})")
    return None


def check_jobs(jobs, *, option: str = "--jobs") -> int:
    """``jobs`` as a number of processes (text from an ini file or TOML too) from 1 to
    :func:`max_processes`, else an InputError."""
    if isinstance(jobs, str):
        text = jobs.strip()
        if not (text.isascii() and text.isdigit()):
            raise InputError(f"{option} {shown_value(jobs)}: expected a positive number of processes")
        jobs = int(text)
    problem = process_count_problem(jobs)
    if problem:
        raise InputError(f"{option} {shown_value(jobs)}: {problem}")
    return jobs


def shown_value(value) -> str:
    """``value`` as a message shows it: a number of any length cut to its first digits."""
    text = repr(value)
    return text if len(text) <= 40 else text[:30] + f"... ({len(text)} characters)"


class JobPool:
    """The engine of a run with ``jobs`` worker processes (see the module docstring): references and
    metrics go to the workers; :meth:`fxval.run.Runner.prefetch` starts every reference at once."""

    remote = True  # the references of a run are all started before its cases are judged

    def __init__(self, jobs: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.jobs = jobs
        self._executor = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_worker_start, initargs=(os.getpid(),))
        self._scenes: dict[str, bytes] = {}  # geometry digest -> the pickled geometry, made once per run
        self._unfinished: set = set()  # the futures of work the workers have not finished
        self._variant: str | None = None

    def variant(self) -> str:
        if self._variant is None:
            from fxval.mitsuba_env import chosen

            self._variant = chosen().variant  # the workers run on this machine: they choose the same
        return self._variant

    def environment(self) -> dict:
        return {"jobs": self.jobs}

    def start(self, request, progress) -> "PooledRendering":
        """Every pass of ``request`` on one worker, one after another (the worker prepares the product's
        Mitsuba scene once, as it would in this process), reported to ``progress`` when done."""
        from fxval.farm import chunk_tasks

        geometry = request.geometry
        if geometry.digest not in self._scenes:
            self._scenes[geometry.digest] = pickle.dumps(geometry, protocol=pickle.HIGHEST_PROTOCOL)
        future = self._submit(_render_passes, chunk_tasks(request, self.variant()), self._scenes[geometry.digest])
        if progress is not None:
            progress(0, request.spp)  # its clock starts: the worker takes it now
            future.add_done_callback(lambda f: f.cancelled() or f.exception() or progress(request.spp, request.spp))
        return PooledRendering(future, request.spp, self.variant())

    def forget_scene(self, digest: str) -> None:
        """Drop the pickled geometry of a scene no later reference of the run renders."""
        self._scenes.pop(digest, None)

    measures = True  # metrics are computed on the workers (fxval.run.Runner._metrics_later)

    def submit_metrics(self, ref, test, mask, *, code: str):
        """:func:`fxval.compare.compute_metrics` of ``test`` against ``ref`` on a worker whose metric code
        digest is ``code`` (:func:`measured_by`): a future of (metrics as a dict, FLIP map)."""
        return self._submit(measured_by, code, ref, test, mask)

    def _submit(self, function, *args):
        future = self._executor.submit(function, *args)
        self._unfinished.add(future)
        future.add_done_callback(self._unfinished.discard)
        return future

    def close(self) -> None:
        """Stop the workers: at once where some of their work is unfinished (an interrupted or failed run,
        which nothing waits for: a signal must end the run within seconds), else once they are idle."""
        if self._unfinished:
            terminate = getattr(self._executor, "terminate_workers", None)  # Python 3.14 and later
            if terminate is not None:
                terminate()
            else:  # the executor's own table of its processes: no public way to reach them before 3.14
                for process in list((self._executor._processes or {}).values()):
                    process.terminate()
        self._executor.shutdown(wait=True, cancel_futures=True)
        self._scenes.clear()


@dataclass
class PooledRendering:
    future: object  # of the reference's rendered passes (fxval.farm.ChunkResult)
    spp: int
    variant: str

    def wait(self) -> tuple[dict, float]:
        """The mean of the passes, added up in pass order as in this process, and the worker's seconds."""
        from fxval.farm import summed_passes

        return summed_passes(self.future.result(), self.spp, self.variant)


# ---- in a worker ----------------------------------------------------------------------------------------

def _worker_start(parent_pid: int) -> None:
    """A worker process: it dies with the run that started it (``parent_pid``: a SIGKILL of the run would
    leave it blocked on its pipe forever otherwise), Ctrl-C is its parent's to handle, and the farm's
    per-worker set-up (its own Dr.Jit kernel folder, for machines that share one over the network) is not
    wanted here: the workers of one machine share the user's, as runs without workers do."""
    import signal

    from fxval import farm
    from fxval.processes import die_with_parent

    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    farm._SET_UP.append(True)


def _render_passes(tasks: list, scene: bytes) -> list:
    from fxval.farm import render_chunk

    return [render_chunk(task, scene) for task in tasks]


def measured_by(code: str, ref, test, mask) -> tuple[dict, object]:
    """:func:`measured` in a worker process, when the digest of its metric code (``fxval.compare`` and the
    libraries it computes with, :func:`fxval.derived.code_digest`) is ``code``, the one the run caches the
    value under; a worker that would compute otherwise (another fxval or scikit-image) refuses."""
    from fxval.derived import code_digest

    if code_digest("fxval.compare") != code:
        raise RuntimeError(f"worker {socket.gethostname()}:{os.getpid()}: its metric code (fxval.compare, or the "
                           "libraries it computes with) differs from the client's; install the same fxval there")
    return measured(ref, test, mask)


def measured(ref, test, mask) -> tuple[dict, object]:
    """:func:`fxval.compare.compute_metrics` as (the metrics as a dict, the FLIP map): what a worker sends
    back, and what a run without workers computes in its own process."""
    from fxval.compare import compute_metrics

    metrics, flip_map = compute_metrics(ref, test, mask=mask)
    return metrics.as_dict(), flip_map
