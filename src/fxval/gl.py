"""The realtime side's GL plumbing: the GPU session (context, programs, passes, one frame loop), frame
shaders and their hooks, checked programs, GPU timers.

Nothing here knows an effect. Effects declare their passes as :class:`FrameShader` s and render through the
:class:`GpuSession`; see ``realtime/``.
"""

from __future__ import annotations

import ctypes
import functools
import re
import statistics
import time
from contextlib import contextmanager
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fxval.errors import EnvironmentProblem, InputError

GLSL_VERSION = "#version 430 core\n"
GL_NEAREST = 0x2600  # moderngl takes GL enums for a texture's filter


def _create_context():
    try:
        import moderngl
    except ImportError as err:  # pragma: no cover - a broken install
        raise EnvironmentProblem(f"moderngl cannot be imported ({err}); reinstall fxval") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=430)
    except Exception as err:
        raise EnvironmentProblem(
            "no usable EGL/OpenGL 4.3 context: "
            f"{str(err).splitlines()[0] if str(err) else type(err).__name__} "
            "(install Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri, or a GPU driver with EGL)"
        ) from None


def context():
    """The process's one headless GL 4.3+ context (EGL), owned by the :func:`session`."""
    return session().ctx


def finish(ctx) -> None:
    """``ctx.finish()`` (wait until the GL work queued so far is done) with Python's global lock released.

    moderngl keeps the lock through the wait, which on a software rasterizer is where a whole frame's drawing
    happens: seconds on a large scene, during which no other thread of the process could run, the signal
    watch (:class:`fxval.processes.SignalWatch`) included. ``glFinish`` called through ctypes waits without
    it, in the same (current) context.
    """
    gl_finish = _gl_finish()
    if gl_finish is None:
        ctx.finish()
    else:
        gl_finish()


@functools.lru_cache(maxsize=1)
def _gl_finish():
    """``glFinish`` of the current EGL context as a ctypes function (which releases the lock), or None."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")  # the library moderngl's EGL context was made with (glvnd's soname)
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        address = egl.eglGetProcAddress(b"glFinish")
    except (OSError, AttributeError):
        return None
    return ctypes.CFUNCTYPE(None)(address) if address else None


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


def _is_uniform(member) -> bool:
    import moderngl

    return isinstance(member, moderngl.Uniform)


# ---- hooks and frame shaders ---------------------------------------------------------------------------

_COMMENTS = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)
_FUNCTION = re.compile(r"(?:^|(?<=[;}\s]))(\w+)\s+(\w+)\s*\(([^()]*)\)\s*([{;])")
_QUALIFIERS = {"in", "const", "highp", "mediump", "lowp"}


def _param_types(params: str) -> tuple[str, ...]:
    """``"in vec3 P, out vec2 px"`` -> ``("vec3", "out vec2")``: the types (and out/inout) of a parameter list."""
    types = []
    for param in params.split(","):
        words = [w for w in param.split() if w not in _QUALIFIERS]
        if not words or words == ["void"]:
            continue
        types.append(" ".join(words[:-1]) if len(words) > 1 else words[0])
    return tuple(types)


def glsl_functions(source: str, *, bodies: bool) -> dict[str, list[tuple[str, tuple[str, ...]]]]:
    """The functions ``source`` defines (``bodies=True``) or only declares (``False``): name -> [(returns,
    parameter types)]. Comments are ignored."""
    found: dict[str, list] = {}
    for m in _FUNCTION.finditer(_COMMENTS.sub(" ", source)):
        returns, name, params, end = m.groups()
        if returns in ("return", "else") or (end == "{") != bodies:
            continue
        found.setdefault(name, []).append((returns, _param_types(params)))
    return found


@dataclass(frozen=True)
class Hook:
    """A GLSL function a frame shader calls and leaves to a variant (or a bound part) to define, e.g.
    ``Hook("float ambient_occlusion(vec3 P, vec3 N, ivec2 px)")``."""

    signature: str

    @property
    def name(self) -> str:
        return self._parsed()[1]

    def _parsed(self):
        m = _FUNCTION.match(self.signature.strip() + ";")
        if m is None:
            raise ValueError(f"hook {self.signature!r} is not a GLSL function prototype")
        returns, name, params, _ = m.groups()
        return returns, name, _param_types(params)

    def problem(self, source: str) -> str | None:
        """Why ``source`` does not define this hook, or None when it does."""
        returns, name, types = self._parsed()
        defined = glsl_functions(source, bodies=True).get(name, [])
        if (returns, types) in defined:
            return None
        if defined:
            got = ", ".join(f"{r} {name}({', '.join(t)})" for r, t in defined)
            return f"defines {got} where the hook is `{self.signature}`"
        return f"does not define the hook `{self.signature}`"


@dataclass(frozen=True)
class Bound:
    """A hook's implementation that the pass fixes itself (not the variant's): its GLSL and uniform values."""

    hook: str
    glsl: Path
    params: tuple = ()  # sorted (uniform name, value) pairs the host sets for this part


@dataclass(frozen=True)
class FrameShader:
    """One pass's program, less the variant: its fixed GLSL, the hooks a variant completes it with, the
    uniforms the host sets (``host_uniforms``), and the variant parameters the host consumes itself instead
    of the GLSL (``host_params``: a pass count, a blur radius that configures another pass).

    The program's fragment shader is ``fragment`` (in order), then one part per hook in the order of
    ``hooks``: a bound part (:meth:`bind`), or the variant's GLSL, at the first hook it fills.
    """

    label: str
    fragment: tuple[Path, ...]
    hooks: tuple[Hook, ...] = ()
    host_uniforms: frozenset[str] = frozenset()
    host_params: frozenset[str] = frozenset()
    vertex: Path | None = None  # None: the fullscreen triangle of :func:`fullscreen_vertex`
    bound: tuple[Bound, ...] = ()

    def bind(self, hook: str, glsl: Path, params: dict | None = None) -> "FrameShader":
        """This frame with ``hook`` defined by the pass's own ``glsl`` (its uniforms set to ``params``)."""
        if hook not in {h.name for h in self.hooks}:
            raise ValueError(f"{self.label}: no hook '{hook}' to bind")
        import dataclasses

        return dataclasses.replace(self, bound=(*self.bound, Bound(hook, Path(glsl), tuple(sorted((params or {}).items())))))

    @property
    def open_hooks(self) -> tuple[Hook, ...]:
        """The hooks the variant must define."""
        bound = {b.hook for b in self.bound}
        return tuple(h for h in self.hooks if h.name not in bound)

    @property
    def bound_params(self) -> dict:
        return {k: v for b in self.bound for k, v in b.params}

    def uniforms(self, params: dict) -> dict:
        """The variant parameters (resolved ``params``) that the program receives as uniforms."""
        return {k: v for k, v in params.items() if k not in self.host_params}

    def check_variant(self, variant) -> None:
        """Every open hook is defined by the variant's GLSL (one line naming the variant and its file)."""
        from fxval.effects import load_declaration_glsl

        source = load_declaration_glsl(variant)
        for hook in self.open_hooks:
            problem = hook.problem(source)
            if problem:
                raise InputError(f"variant '{variant.name}' ({variant.glsl}): {problem}, which {self.label} "
                                 "declares for its variant")

    def parts(self, variant=None) -> list[tuple[str, str]]:
        """``[(name, source), ...]`` of the fragment shader completed by ``variant`` (see the class)."""
        from fxval.effects import load_declaration_glsl

        parts = [(path.name, read_glsl(path)) for path in self.fragment]
        bound = {b.hook: b for b in self.bound}
        own = [(str(variant.glsl), load_declaration_glsl(variant))] if variant is not None else []
        for hook in self.hooks:
            if hook.name in bound:
                parts.append((bound[hook.name].glsl.name, read_glsl(bound[hook.name].glsl)))
            elif own:
                parts.append(own.pop())
            elif variant is None:
                raise InputError(f"{self.label}: hook `{hook.signature}` is neither bound nor a variant's")
        return parts + own


# ---- the GPU session ---------------------------------------------------------------------------------------

SLOW_FRAME_S = 1.0  # a first frame this long or longer is the only one timed (GpuSession.run_frames)

class GpuSession:
    """Owns the GL context and everything made in it: programs (one per frame shader and variant), a
    fullscreen vertex array per program, the passes and framebuffers of each (scene, resolution), and
    products computed from them (a lit frame, fitted weights). :meth:`release` releases all of it.

    Resources (anything with a ``release()``) and memos are kept for the ``limit`` most recently used keys;
    an evicted resource is released at once. :meth:`run_frames` is the one frame loop of every effect.
    """

    def __init__(self, limit: int = 8, ctx=None):
        self.limit = limit
        self._ctx = ctx  # None: its own, made on first use; a run's session shares the process's (context())
        self._programs: dict[tuple, object] = {}
        self._vaos: dict[int, object] = {}
        self._resources: OrderedDict = OrderedDict()
        self._memo: OrderedDict = OrderedDict()
        self._shared: dict = {}  # key -> [resource, holders] (acquire / give_back)

    @property
    def ctx(self):
        if self._ctx is None:
            self._ctx = _create_context()
        return self._ctx

    def program(self, frame: FrameShader, variant=None):
        """The program of ``frame`` completed by ``variant`` (built and checked once per session).

        The variant's parameters that the frame's host does not consume, and the bound parts' own, are
        checked against the compiled program by :func:`build_program`.
        """
        parts = frame.parts(variant)
        vertex = read_glsl(frame.vertex) if frame.vertex is not None else fullscreen_vertex()
        params = {}
        if variant is not None:
            params = {p.name: variant.declared_in for p in variant.params if p.name not in frame.host_params}
        params.update({name: f"{frame.label} ({b.glsl.name})" for b in frame.bound for name, _ in b.params})
        key = (vertex, tuple(parts), tuple(sorted(params)), frame.host_uniforms)
        if key not in self._programs:
            label = f"{frame.label} variant '{variant.name}'" if variant is not None else frame.label
            self._programs[key] = build_program(vertex=vertex, fragment_parts=parts,
                                                host_uniforms=set(frame.host_uniforms), variant_params=params,
                                                label=label)
        return self._programs[key]

    def fullscreen(self, prog):
        """The (empty) vertex array that draws ``prog``'s fullscreen triangle, one per program."""
        key = id(prog)
        if key not in self._vaos:
            self._vaos[key] = (prog, self.ctx.vertex_array(prog, []))
        return self._vaos[key][1]

    def draw_fullscreen(self, prog) -> None:
        self.fullscreen(prog).render(vertices=3)

    def resource(self, key, factory):
        """The resource of ``key`` (passes, framebuffers of one scene and resolution), made once."""
        if key in self._resources:
            self._resources.move_to_end(key)
        else:
            while len(self._resources) >= self.limit:
                _, old = self._resources.popitem(last=False)
                old.release()
            self._resources[key] = factory()
        return self._resources[key]

    def acquire(self, key, factory):
        """The resource of ``key`` that several resources share (a scene's textures and vertex buffers,
        which its renderers at every resolution and supersampling read), made by the first that acquires
        it and released when the last gives it back (:meth:`give_back`): never evicted while held."""
        entry = self._shared.get(key)
        if entry is None:
            entry = self._shared[key] = [factory(), 0]
        entry[1] += 1
        return entry[0]

    def give_back(self, key) -> None:
        """One holder of :meth:`acquire`'s ``key`` is done with it; the last one releases it."""
        entry = self._shared[key]
        entry[1] -= 1
        if entry[1] == 0:
            del self._shared[key]
            entry[0].release()

    def resource_keys(self) -> list:
        """The keys of the resources held now, least recently used first."""
        return list(self._resources)

    def memo(self, key, compute):
        """``compute()``, once per ``key`` while it is among the most recent ``limit`` keys."""
        if key in self._memo:
            self._memo.move_to_end(key)
        else:
            while len(self._memo) >= self.limit:
                self._memo.popitem(last=False)
            self._memo[key] = compute()
        return self._memo[key]

    def release_where(self, unneeded: Callable[[object], bool], *, memos: bool = True) -> None:
        """Release the resources, and forget the memos, whose key ``unneeded(key)`` says no later work
        reads (a run's scene after its last case), rather than holding them until evicted: each is a
        scene's or resolution's framebuffers, which dominate a run's memory. ``memos=False`` keeps the
        memos (arrays read back, small beside the framebuffers they came from)."""
        for key in [k for k in self._resources if unneeded(k)]:
            self._resources.pop(key).release()
        if memos:
            for key in [k for k in self._memo if unneeded(k)]:
                del self._memo[key]

    def run_frames(self, frames: tuple[int, int], passes) -> dict[str, float]:
        """Warm-up then timed frames of ``passes`` ``[(name, draw), ...]``; ``name`` None: untimed.

        Returns the median ms of each named pass over the timed frames (see :class:`GpuTimer`); passes of
        one name in a frame (one per light) are timed as their sum.

        A first frame of :data:`SLOW_FRAME_S` or more (a large scene, or supersampled fur, on a software
        rasteriser) is the only frame drawn, and timed itself where time is the wall clock's: what a warm-up
        leaves out (the driver compiling a shader at its first draw, uploads) is a small part of a frame that
        long, less than it varies from one frame to the next, so more frames would multiply the run's cost
        without changing what its time says. A timer query of a fresh context can be garbage, so there, one
        more frame is drawn and timed.
        """
        timer = GpuTimer()
        warmup, timed = frames
        frame, end = 0, warmup + timed
        while frame < end:
            timer.recording = frame >= warmup or (frame == 0 and timing_source() == "wall_clock")
            start = time.perf_counter()
            for name, draw in passes:
                if name is None:
                    draw()
                    continue
                with timer.measure(name):
                    draw()
            slow = frame == 0 and end > 1 and time.perf_counter() - start >= SLOW_FRAME_S
            if timer.recording and frame < warmup and not slow:
                timer.frame.clear()  # a warm-up frame, measured only in case it turned out slow
            timer.end_frame()
            if slow:
                end = 1 if timer.recording else 1 + min(timed, 1)
            frame += 1
        finish(self.ctx)
        return {k: v for k, v in timer.medians().items() if k != "total"}

    def release(self) -> None:
        """Release every GL object of the session (the context stays, for the next use)."""
        while self._resources:
            _, res = self._resources.popitem()
            res.release()
        for held, _ in self._shared.values():  # none once every resource that acquired one is released
            held.release()
        self._shared.clear()
        self._memo.clear()
        for _, vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        for prog in self._programs.values():
            prog.release()
        self._programs.clear()
        if self._ctx is not None:
            _use_no_program()  # GL deletes the program last used only once it is no longer current


def _use_no_program() -> None:
    """``glUseProgram(0)`` in the current (EGL) context: moderngl has no call for it."""
    import ctypes

    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address = egl.eglGetProcAddress(b"glUseProgram")
    if address:
        ctypes.CFUNCTYPE(None, ctypes.c_uint)(address)(0)


_SESSION: GpuSession | None = None


def session() -> GpuSession:
    """The process's GPU session (one GL context per process: EGL's headless context is per process)."""
    global _SESSION
    if _SESSION is None:
        _SESSION = GpuSession()
    return _SESSION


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


def timing_source(gl_renderer: str | None = None) -> str:
    """``timer_query`` on a GPU; ``wall_clock`` on a software rasterizer, whose timer queries miss the
    rasterization it runs on worker threads (measured on llvmpipe: 30x too small). Of this process's
    renderer, or of ``gl_renderer`` (a farm worker's)."""
    renderer = (gl_renderer if gl_renderer is not None else renderer_info()["gl_renderer"]).lower()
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
    frame: dict[str, float] = field(default_factory=dict)  # this frame's ms of each name, summed

    @contextmanager
    def measure(self, name: str):
        ctx = context()
        query = ctx.query(time=True)
        start = time.perf_counter()
        with query:
            yield
            finish(ctx)
        wall_ms = (time.perf_counter() - start) * 1e3
        if self.recording:
            ms = wall_ms if timing_source() == "wall_clock" else query.elapsed / 1e6
            self.frame[name] = self.frame.get(name, 0.0) + ms

    def end_frame(self) -> None:
        """Close the frame: each name's summed time becomes one sample of it."""
        for name, ms in self.frame.items():
            self.samples.setdefault(name, []).append(ms)
        self.frame.clear()

    def medians(self) -> dict[str, float]:
        out = {name: statistics.median(v) for name, v in self.samples.items() if v}
        out["total"] = sum(out.values())
        return out


def flip_rows(image: np.ndarray) -> np.ndarray:
    """GL's row 0 is the bottom of the image; Mitsuba's (and every file's) is the top."""
    return np.ascontiguousarray(image[::-1])


class Owned:
    """Base of a session resource at one resolution: every GL object made through :meth:`own` is released
    by :meth:`release`."""

    def __init__(self, session, resolution: tuple[int, int]):
        self.session, self.ctx, self.resolution = session, session.ctx, resolution

    def own(self, obj):
        self.__dict__.setdefault("_owned", []).append(obj)
        return obj

    def float_textures(self, size: tuple[int, int], *components: int) -> list:
        """One owned float32 texture of ``size`` per entry of ``components`` (its channel count), sampled
        nearest: a pass reads its inputs texel by texel, so nothing may blend neighbours."""
        textures = [self.own(self.ctx.texture(tuple(size), n, dtype="f4")) for n in components]
        for t in textures:
            t.filter = (GL_NEAREST, GL_NEAREST)
        return textures

    def release(self) -> None:
        for obj in reversed(self.__dict__.pop("_owned", [])):
            obj.release()
