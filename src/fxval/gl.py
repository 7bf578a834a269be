"""The realtime side's GL plumbing: one headless context per process, checked programs, GPU timers.

Nothing here knows an effect. Effects build their passes from these pieces; see ``realtime/``.
"""

from __future__ import annotations

import re
import statistics
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fxval.errors import EnvironmentProblem, InputError

_CONTEXT = None

GLSL_VERSION = "#version 430 core\n"


def context():
    """The process's one headless GL 4.3+ context (EGL), created on first use and then reused."""
    global _CONTEXT
    if _CONTEXT is None:
        try:
            import moderngl
        except ImportError as err:  # pragma: no cover - a broken install
            raise EnvironmentProblem(f"moderngl cannot be imported ({err}); reinstall fxval") from None
        try:
            _CONTEXT = moderngl.create_standalone_context(backend="egl", require=430)
        except Exception as err:
            raise EnvironmentProblem(
                "no usable EGL/OpenGL 4.3 context: "
                f"{str(err).splitlines()[0] if str(err) else type(err).__name__} "
                "(install Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri, or a GPU driver with EGL)"
            ) from None
    return _CONTEXT


def renderer_info() -> dict[str, str]:
    info = context().info
    return {
        "gl_renderer": info.get("GL_RENDERER", "?"),
        "gl_vendor": info.get("GL_VENDOR", "?"),
        "gl_version": info.get("GL_VERSION", "?"),
    }


def read_glsl(path: Path) -> str:
    try:
        return Path(path).read_text()
    except OSError as err:
        raise InputError(f"{path}: cannot read GLSL ({err.strerror})") from None


def _strip_version(src: str) -> str:
    return re.sub(r"^\s*#version[^\n]*\n", "", src)


def build_program(
    *,
    vertex: str,
    fragment_parts: list[tuple[str, str]],
    host_uniforms: set[str],
    variant_params: dict[str, str] | None = None,
    label: str,
):
    """Compile a program from a vertex shader and fragment parts ``[(name, source), ...]``.

    The host declares which uniforms it sets (``host_uniforms``) and which variant parameters it will set
    (``variant_params``: name -> where it was declared). After linking, every active uniform must be one of
    those, and every variant parameter must be an active uniform of the program: a parameter the GLSL does
    not use (or misspells) is as much an error as a uniform nobody sets.
    """
    ctx = context()
    variant_params = variant_params or {}
    fragment = GLSL_VERSION + "".join(f"// ---- {name}\n{_strip_version(src)}\n" for name, src in fragment_parts)
    try:
        prog = ctx.program(vertex_shader=GLSL_VERSION + _strip_version(vertex), fragment_shader=fragment)
    except Exception as err:
        first = next((l for l in str(err).splitlines() if "error" in l.lower()), str(err).splitlines()[0])
        parts = ", ".join(name for name, _ in fragment_parts)
        raise InputError(f"{label}: GLSL does not compile ({parts}): {first.strip()}") from None
    active = {name for name in prog if _is_uniform(prog[name])}
    active_base = {re.sub(r"\[\d+\]$", "", n) for n in active}
    missing = sorted(p for p in variant_params if p not in active_base)
    if missing:
        where = variant_params[missing[0]]
        raise InputError(
            f"{label}: parameter '{missing[0]}' declared in {where} is not a uniform the GLSL uses"
        )
    unknown = sorted(u for u in active_base if u not in host_uniforms and u not in variant_params)
    if unknown:
        raise InputError(
            f"{label}: the GLSL declares uniform '{unknown[0]}' that neither the pass nor the variant's "
            "declaration sets (declare it as a parameter)"
        )
    return prog


_VARIANT_PROGRAMS: dict[tuple, object] = {}


def variant_program(variant, *, vertex: str, frame_parts: list[tuple[str, str]], host_uniforms: set[str],
                    label: str):
    """The program of an effect's pass with a variant's GLSL appended, built once per process.

    The variant's uniform parameters (those not consumed by the host) are checked against the compiled
    program by :func:`build_program`.
    """
    source = variant.glsl.read_text()
    params = {p.name: variant.declared_in for p in variant.params if p.uniform}
    key = (vertex, tuple(frame_parts), source, tuple(sorted(params)), frozenset(host_uniforms))
    if key not in _VARIANT_PROGRAMS:
        _VARIANT_PROGRAMS[key] = build_program(
            vertex=vertex, fragment_parts=[*frame_parts, (variant.glsl.name, source)],
            host_uniforms=host_uniforms, variant_params=params, label=f"{label} variant '{variant.name}'")
    return _VARIANT_PROGRAMS[key]


def _is_uniform(member) -> bool:
    import moderngl

    return isinstance(member, moderngl.Uniform)


def set_uniforms(prog, values: dict) -> None:
    for name, value in values.items():
        if name not in prog:
            continue  # optimised away in this program (checked at build time where it matters)
        uniform = prog[name]
        if isinstance(value, np.ndarray):
            uniform.write(np.ascontiguousarray(value, dtype="f4").tobytes())
        else:
            uniform.value = value


def fullscreen_vertex() -> str:
    """A vertex shader drawing one triangle that covers the viewport; no vertex buffer needed."""
    return (
        "out vec2 v_uv;\n"
        "void main() {\n"
        "    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);\n"
        "    v_uv = p;\n"
        "    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);\n"
        "}\n"
    )


SOFTWARE_RASTERIZERS = ("llvmpipe", "softpipe", "swrast", "lavapipe")


def timing_source() -> str:
    """``timer_query`` on a GPU; ``wall_clock`` on a software rasterizer, whose timer queries miss the
    rasterization it runs on worker threads (measured on llvmpipe: 30x too small)."""
    renderer = renderer_info()["gl_renderer"].lower()
    return "wall_clock" if any(name in renderer for name in SOFTWARE_RASTERIZERS) else "timer_query"


@dataclass
class GpuTimer:
    """Time of named passes, the median over frames after a warm-up.

    Each pass is bracketed by a timer query and ended with ``finish()``, so that a driver that runs work
    lazily cannot charge it to a later pass. On a GPU the result is the timer query's GPU time; on a
    software rasterizer (see :func:`timing_source`) it is the wall time of the finished pass. The first
    query of a fresh context can return garbage (4294.967295 ms seen on llvmpipe), one more reason the
    warm-up frames are discarded.
    """

    samples: dict[str, list[float]] = field(default_factory=dict)
    recording: bool = False

    @contextmanager
    def measure(self, name: str):
        import time

        ctx = context()
        query = ctx.query(time=True)
        start = time.perf_counter()
        with query:
            yield
            ctx.finish()
        wall_ms = (time.perf_counter() - start) * 1e3
        if self.recording:
            ms = wall_ms if timing_source() == "wall_clock" else query.elapsed / 1e6
            self.samples.setdefault(name, []).append(ms)

    def medians(self) -> dict[str, float]:
        out = {name: statistics.median(v) for name, v in self.samples.items() if v}
        out["total"] = sum(out.values())
        return out


def flip_rows(image: np.ndarray) -> np.ndarray:
    """GL's row 0 is the bottom of the image; Mitsuba's (and every file's) is the top."""
    return np.ascontiguousarray(image[::-1])
