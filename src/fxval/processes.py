"""What fxval starts dies with it, and a signal ends a run within seconds whatever it is computing.

Children: every process fxval starts itself (a ``--jobs`` pool worker, the Mitsuba probe) calls
:func:`die_with_parent` first, so that a SIGKILL of fxval (a CI timeout, the OOM killer) takes them with
it instead of leaving them blocked on a pipe. multiprocessing's resource tracker holds only pipes from
fxval and its workers: once they are gone it reads the end of its pipe and exits. Dask's processes
(``--workers N``) watch their parent themselves.

Signals: Python runs a signal handler only in the main thread, between two bytecodes, so a long call into
C (a Dr.Jit kernel, a large numpy step, a wait on a worker) would delay SIGTERM or Ctrl-C until it returns.
:class:`SignalWatch` hears the signal at once (the interpreter writes it to a wake-up pipe from the C
handler) and gives the main thread :data:`GRACE_S` seconds to unwind as usual (staging folders removed in
``finally`` blocks); if it has not, the watch removes what was registered with :func:`remove_on_forced_exit`,
says "fxval: interrupted" and ends the process with the signal's status (128 + its number).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

GRACE_S = 2.0  # what the main thread gets to unwind by itself before the watch ends the process
PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_POLL_S = 0.5  # where the kernel offers no parent-death signal


def die_with_parent(parent_pid: int) -> None:
    """End this process when the process ``parent_pid`` (the one that started it) dies.

    On Linux the kernel sends SIGKILL on the parent's death (``PR_SET_PDEATHSIG``); the parent may have died
    before that was set, in which case this process has been handed to another and ends now. Elsewhere a
    daemon thread polls the parent's pid. Call it first thing in a child, from its main thread. The kernel
    watches the *thread* that started the child: start children from a thread that lives as long as its
    process (fxval starts them from the main thread).
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)  # the C library this interpreter runs on
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent_pid:
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="fxval-parent-watch", daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


_REMOVE_ON_EXIT: dict[Path, int] = {}  # path -> how many registrations hold it
_REMOVE_LOCK = threading.Lock()


def remove_on_forced_exit(path: Path) -> None:
    """Have ``path`` (a folder or file of this run's own making, such as a staging folder) removed if a
    signal has to end the process before its own clean-up could run; :func:`keep_on_forced_exit` undoes it."""
    path = Path(os.path.abspath(path))
    with _REMOVE_LOCK:
        _REMOVE_ON_EXIT[path] = _REMOVE_ON_EXIT.get(path, 0) + 1


def keep_on_forced_exit(path: Path) -> None:
    """Undo one :func:`remove_on_forced_exit` of ``path`` (it was removed, or landed where it belongs)."""
    path = Path(os.path.abspath(path))
    with _REMOVE_LOCK:
        if _REMOVE_ON_EXIT.get(path, 0) > 1:
            _REMOVE_ON_EXIT[path] -= 1
        else:
            _REMOVE_ON_EXIT.pop(path, None)


def remove_registered() -> None:
    """Remove every path registered with :func:`remove_on_forced_exit` (what a forced exit leaves otherwise)."""
    with _REMOVE_LOCK:
        paths = list(_REMOVE_ON_EXIT)
    for path in paths:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                path.unlink()


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that staging folders are removed as on Ctrl-C."""


def _raise_terminated(signum, frame):
    raise Terminated()


class SignalWatch:
    """SIGTERM raises :class:`Terminated` and SIGINT KeyboardInterrupt in the main thread, as usual, and a
    watch thread ends the process :data:`GRACE_S` seconds after either if it is still there by then (see the
    module docstring). A command that returns ends the watch; one that unwinds from a signal leaves it
    running, so that the grace covers the process's exit too (a Dask cluster's shut-down, say). Use it
    around a whole command, in the main thread, and say the interruption through it (once, whoever ends
    the process)::

        watch = SignalWatch()
        try:
            with watch:
                return command(args)
        except (KeyboardInterrupt, Terminated):
            watch.say_interrupted()
    """

    def __init__(self, grace_s: float = GRACE_S):
        self.grace_s = grace_s
        self._finished = threading.Event()
        self._previous: dict = {}
        self._previous_wakeup = -1
        self._pipe: tuple[int, int] | None = None
        self._said = threading.Lock()  # held once "fxval: interrupted" is written

    def say_interrupted(self) -> None:
        """Write "fxval: interrupted" to stderr, unless it was written already."""
        if self._said.acquire(blocking=False):
            sys.stderr.flush()
            with contextlib.suppress(OSError):
                os.write(2, b"fxval: interrupted\n")

    def __enter__(self) -> "SignalWatch":
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers live in the main thread only: a caller's thread changes nothing
        read_end, write_end = os.pipe()
        os.set_blocking(write_end, False)  # the interpreter's C handler must never block on it
        self._pipe = (read_end, write_end)
        # SIGINT keeps Python's own handler (KeyboardInterrupt), or SIG_IGN where fxval was started with it
        # ignored (nohup, a shell's background job): an ignored signal writes nothing to the pipe.
        self._previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_terminated)}
        self._previous_wakeup = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
        threading.Thread(target=self._watch, args=(read_end,), name="fxval-signal-watch", daemon=True).start()
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None or not issubclass(exc_type, (KeyboardInterrupt, Terminated)):
            self._finished.set()
        if self._pipe is None:
            return
        signal.set_wakeup_fd(self._previous_wakeup)
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        os.close(self._pipe[1])  # the watch reads the end of the pipe and stops

    def _watch(self, read_end: int) -> None:
        try:
            while True:
                data = os.read(read_end, 64)
                if not data:
                    return
                caught = [s for s in data if s in (signal.SIGTERM, signal.SIGINT)
                          and signal.getsignal(s) is not signal.SIG_IGN]
                if caught and not self._finished.wait(self.grace_s):
                    self._force_exit(caught[0])
        finally:
            os.close(read_end)

    def _force_exit(self, signum: int) -> None:
        remove_registered()
        self.say_interrupted()
        os._exit(128 + signum)


def return_freed_memory() -> None:
    """Give the memory this process has freed back to the system, after a run let go of a scene.

    glibc keeps freed blocks below its mmap threshold (which each large block freed raises, up to 32 MB)
    in its heap for reuse, and Dr.Jit keeps freed buffers in a cache of its own, so without this the
    resident set stays at the largest it has been, and the next scene's frames and buffers come on top.
    Elsewhere than glibc there is no ``malloc_trim`` and only Dr.Jit's cache is flushed.
    """
    gc.collect()
    drjit = sys.modules.get("drjit")
    if drjit is not None:
        drjit.flush_malloc_cache()
    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)
    if trim is not None:
        trim(0)
