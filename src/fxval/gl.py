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
    from fxval.inputfiles import read_text

    return read_text(Path(path), "GLSL file")


class GlslCompileError(InputError):
    """A shader that does not compile, located in the part (file) it came from and its own line there."""

    def __init__(self, label: str, file: str, line: int | None, detail: str):
        self.label, self.file, self.line, self.detail = label, file, line, detail
        super().__init__(self.format())

    def format(self, file: str | None = None) -> str:
        where = f"{file or self.file}:{self.line}" if self.line is not None else (file or self.file)
        return f"{where}: GLSL does not compile: {self.detail} ({self.label})"


# Each part of a combined shader starts at line PART_LINES * (its index + 1) + 1 (a ``#line`` directive),
# so a line number in the driver's message tells both the part and the line within that part's own file.
# (Mesa prints source-string number 0 whatever ``#line`` sets, so the part is carried in the line itself.)
PART_LINES = 100_000


def _strip_version(src: str) -> str:
    """The source without its ``#version`` line (the host sets it), keeping every other line's number."""
    return re.sub(r"^(\s*)#version[^\n]*", r"\1", src, count=1)


def _combine(parts: list[tuple[str, str]]) -> str:
    return GLSL_VERSION + "".join(f"#line {PART_LINES * (i + 1) + 1}\n{_strip_version(src)}\n"
                                  for i, (_, src) in enumerate(parts))


# "0:12(5): error: ..." (Mesa), "0(12) : error C0000: ..." (NVIDIA), "ERROR: 0:12: ..." (AMD and others)
_LOCATION = re.compile(r"^\s*(?:ERROR:\s*)?\d+[:(](\d+)\)?(?:\(\d+\))?\s*:?\s*")


def _compile_error(err: Exception, label: str, vertex_parts, fragment_parts) -> GlslCompileError:
    text = str(err)
    lines = text.splitlines()
    stage_parts = fragment_parts
    first = None
    stage = None
    for line in lines:
        low = line.strip().lower()
        if low in ("vertex_shader", "fragment_shader"):
            stage = low
        elif "error" in low and first is None and _LOCATION.match(line):
            first = line
            stage_parts = vertex_parts if stage == "vertex_shader" else fragment_parts
    if first is None:
        first = next((l for l in lines if "error" in l.lower()), lines[0] if lines else type(err).__name__)
        names = ", ".join(name for name, _ in fragment_parts)
        return GlslCompileError(label, names, None, " ".join(first.split()))
    m = _LOCATION.match(first)
    combined = int(m.group(1))
    detail = " ".join(first[m.end():].split())
    index, local = divmod(combined - 1, PART_LINES)
    if 1 <= index <= len(stage_parts):
        return GlslCompileError(label, stage_parts[index - 1][0], local + 1, detail)
    names = ", ".join(name for name, _ in stage_parts)
    return GlslCompileError(label, names, None, detail)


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
    vertex_parts = [("vertex shader", vertex)]
    try:
        prog = ctx.program(vertex_shader=_combine(vertex_parts), fragment_shader=_combine(fragment_parts))
    except Exception as err:
        raise _compile_error(err, label, vertex_parts, fragment_parts) from None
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
    source = read_glsl(variant.glsl)
    params = {p.name: variant.declared_in for p in variant.params if p.uniform}
    key = (vertex, tuple(frame_parts), source, tuple(sorted(params)), frozenset(host_uniforms))
    if key not in _VARIANT_PROGRAMS:
        _VARIANT_PROGRAMS[key] = build_program(
            vertex=vertex, fragment_parts=[*frame_parts, (str(variant.glsl), source)],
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
