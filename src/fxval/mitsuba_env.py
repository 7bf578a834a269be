"""Choosing a Mitsuba variant, and a libLLVM that Dr.Jit can run, without ever crashing this process.

Dr.Jit's LLVM backend aborts the *whole process* on some libLLVM builds (Debian's LLVM 15 and 16 die with
``LLVM ERROR: Cannot select: ... fminimum``), which no ``try``/``except`` can catch. So every candidate is
first tried in a throw-away subprocess that renders a tiny scene; only a candidate that survived is loaded
here. Results are remembered in the cache folder, keyed by the candidate files and the package versions,
so the probe runs once per machine.

Order of preference: ``cuda_ad_rgb`` (a GPU), then ``llvm_ad_rgb`` with the newest libLLVM that passes,
then ``scalar_rgb`` (always works, about 3x slower on this project's scenes).
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from fxval.errors import EnvironmentProblem
from fxval.files import atomic_write_bytes

_PROBE = r"""
import sys
from fxval.processes import die_with_parent
die_with_parent(int(sys.argv[2]))
variant = sys.argv[1]
import mitsuba as mi
mi.set_variant(variant)
import drjit as dr
scene = mi.cornell_box()
scene["sensor"]["film"]["width"] = 16
scene["sensor"]["film"]["height"] = 16
img = mi.render(mi.load_dict(scene), spp=4)
import numpy as np
x = dr.minimum(mi.Float([1.0, 2.0]), mi.Float([2.0, 1.0]))
print("fxval-probe-ok", float(np.mean(np.array(img))), np.array(x).tolist())
"""

LIBLLVM_PATTERNS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM-*.so",
    "/usr/lib/aarch64-linux-gnu/libLLVM-*.so",
    "/usr/lib/llvm-*/lib/libLLVM.so",
    "/usr/lib/llvm-*/lib/libLLVM-*.so",
    "/usr/local/lib/libLLVM*.so",
    "/usr/lib64/libLLVM*.so",
)


@dataclass
class Choice:
    variant: str
    libllvm: str | None
    reasons: list[str] = field(default_factory=list)


def _llvm_version(path: str) -> tuple[int, ...]:
    m = re.search(r"llvm-(\d+)|LLVM-(\d+)", path)
    return (int(m.group(1) or m.group(2)),) if m else (0,)


def libllvm_candidates() -> list[str]:
    """libLLVM files on this machine, newest first (DRJIT_LIBLLVM_PATH, if set, comes first)."""
    found: dict[str, str] = {}
    for pattern in LIBLLVM_PATTERNS:
        for p in glob.glob(pattern):
            real = os.path.realpath(p)
            if os.path.isfile(real):
                found.setdefault(real, p)
    paths = sorted(found.values(), key=_llvm_version, reverse=True)
    pinned = os.environ.get("DRJIT_LIBLLVM_PATH")
    if pinned:
        paths = [pinned] + [p for p in paths if os.path.realpath(p) != os.path.realpath(pinned)]
    return paths


def _versions() -> str:
    try:
        return f"mitsuba {metadata.version('mitsuba')}, drjit {metadata.version('drjit')}"
    except metadata.PackageNotFoundError:
        return "mitsuba missing"


def _probe(variant: str, libllvm: str | None, timeout: float = 120.0) -> tuple[bool, str]:
    env = dict(os.environ)
    if libllvm:
        env["DRJIT_LIBLLVM_PATH"] = libllvm
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE, variant, str(os.getpid())],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return False, "timed out"
    if proc.returncode == 0 and "fxval-probe-ok" in proc.stdout:
        return True, "rendered a test scene"
    lines = [l for l in (proc.stderr or proc.stdout).strip().splitlines() if l.strip()]
    tail = next((l for l in lines if "LLVM ERROR" in l), lines[-1] if lines else f"exit status {proc.returncode}")
    if proc.returncode < 0:
        tail = f"killed by signal {-proc.returncode}: {tail}"
    return False, tail.strip()[:200]


def _cache_file() -> Path:
    from fxval.cache import default_cache_dir

    return default_cache_dir() / "mitsuba-probe.json"


def _fingerprint(candidates: list[str]) -> str:
    parts = [_versions(), sys.executable]
    for p in candidates:
        try:
            st = os.stat(p)
            parts.append(f"{os.path.realpath(p)}:{st.st_size}:{int(st.st_mtime)}")
        except OSError:
            parts.append(p)
    return "|".join(parts)


def choose(*, use_cache: bool = True) -> Choice:
    """Pick the fastest variant that works here; see the module docstring."""
    forced = os.environ.get("FXVAL_MITSUBA_VARIANT")
    candidates = libllvm_candidates()
    key = _fingerprint(candidates) + f"|forced={forced}"
    cache = _cache_file()
    if use_cache and cache.is_file():
        try:
            saved = json.loads(cache.read_text())
            if saved.get("key") == key:
                return Choice(saved["variant"], saved["libllvm"], saved["reasons"])
        except (ValueError, KeyError):
            pass
    reasons: list[str] = []
    trials: list[tuple[str, str | None]] = []
    if forced:
        trials.append((forced, candidates[0] if candidates and forced.startswith("llvm") else None))
        reasons.append(f"FXVAL_MITSUBA_VARIANT={forced} asks for this variant")
    else:
        trials.append(("cuda_ad_rgb", None))
        trials += [("llvm_ad_rgb", lib) for lib in candidates]
        if not candidates:
            reasons.append("llvm_ad_rgb: no libLLVM found (install Debian's libllvm19)")
        trials.append(("scalar_rgb", None))
    chosen: Choice | None = None
    for variant, lib in trials:
        ok, why = _probe(variant, lib)
        label = f"{variant}" + (f" with {lib}" if lib else "")
        reasons.append(f"{label}: {'works' if ok else 'rejected'} ({why})")
        if ok:
            chosen = Choice(variant, lib, reasons)
            break
    if chosen is None:
        raise EnvironmentProblem("no Mitsuba variant works here: " + "; ".join(reasons))
    try:
        atomic_write_bytes(cache, json.dumps({"key": key, "variant": chosen.variant, "libllvm": chosen.libllvm,
                                              "reasons": chosen.reasons}, indent=1).encode())
    except OSError:
        pass
    return chosen


_ACTIVE: Choice | None = None  # the variant set in this process's Mitsuba
_CHOSEN: Choice | None = None  # the variant this process renders with, once chosen


def chosen() -> Choice:
    """The variant this process renders with: :func:`choose`'s answer, once per process, without importing
    Mitsuba (cache keys and results.json need only its name: a run whose renders are all cached never loads
    Mitsuba and Dr.Jit, about 1.4 s). :func:`mitsuba` sets the same one."""
    global _CHOSEN
    if _CHOSEN is None:
        _CHOSEN = _ACTIVE or choose()
    return _CHOSEN


def mitsuba():
    """Import Mitsuba with the chosen variant set (once per process) and return the module."""
    global _ACTIVE
    if _ACTIVE is None:
        choice = chosen()
        if choice.libllvm:
            os.environ["DRJIT_LIBLLVM_PATH"] = choice.libllvm
        with _signals_held():
            import mitsuba as mi

            mi.set_variant(choice.variant)
        _ACTIVE = choice
    import mitsuba as mi

    return mi


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM wait until the block ends, then arrive as they would have (main thread only).

    An import of Dr.Jit cut short by Ctrl-C leaves its extension's types registered and the module half
    made; the next import (a clean-up's, a retry's) then fails or aborts the process in nanobind
    ("refusing to add duplicate key"), so an interrupted run would not exit 130 with its staging removed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    # A handler installed outside Python (getsignal gives None) could not be put back: that signal is left be.
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not None}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(held):
            signal.raise_signal(s)  # to the handler that was there (SIG_IGN under nohup: nothing)


def active_choice() -> Choice:
    """The variant set in this process's Mitsuba (imported and set here if it was not)."""
    mitsuba()
    assert _ACTIVE is not None
    return _ACTIVE
