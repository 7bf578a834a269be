"""One GPU session owns every GL object of the realtime side: rendering again makes none, and releasing the
session releases them all (counted in the GL itself, not in Python)."""

from __future__ import annotations

import ctypes
import time
from pathlib import Path

import moderngl
import numpy as np
import pytest

from fxval.effects import RealtimeRequest, effect
from fxval.gl import GpuSession, context
from fxval.realtime.deferred import renderer_for
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

COURTYARD = Path(__file__).resolve().parent.parent / "scenes" / "courtyard" / "courtyard.toml"
RES = (32, 18)
SCAN = 20_000  # GL names are small integers; every live one lies below this
KINDS = ("Texture", "Buffer", "Framebuffer", "VertexArray", "Program", "Renderbuffer")


def _gl_is():
    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    found = {}
    for kind in KINDS:
        address = egl.eglGetProcAddress(f"glIs{kind}".encode())
        assert address, f"glIs{kind} not found"
        found[kind] = ctypes.CFUNCTYPE(ctypes.c_ubyte, ctypes.c_uint)(address)
    return found


def live_gl_objects() -> dict[str, int]:
    """How many names of each kind of GL object exist in the current context (the session's)."""
    from fxval.gl import context

    ctx = context()
    ctx.finish()
    probe = ctx.texture((1, 1), 1)  # names below SCAN: the next free name is far below it
    assert probe.glo < SCAN // 2
    probe.release()
    gl_is = _gl_is()
    return {kind: sum(1 for name in range(1, SCAN) if gl_is[kind](name)) for kind in KINDS}


CASES = [  # (effect, variant, scene, mode): every pass, product and pipeline of the realtime side
    ("shading", "blinn_phong", "calibration", "end_to_end"),
    ("shadows", "pcf", "calibration", "end_to_end"),
    ("ssao", "gtao_blur", "calibration", "end_to_end"),
    ("dof", "physical", "calibration", "end_to_end"),
    ("bloom", "seed", "calibration", "end_to_end"),
    ("bloom", "mipchain", "calibration", "end_to_end"),
    ("fur", "shells_fins", "torus", "end_to_end"),
]


def _render(case, geometries):
    name, variant, scene, mode = case
    eff = effect(name)
    v = eff.variant(variant)
    request = RealtimeRequest(geometries[scene], RES, v, v.resolve_params(None, where=name), mode, (0, 1),
                              effect_params=dict(eff.reference_params))
    out = eff.render(request)
    assert np.isfinite(out.image).all()
    return out


def test_gl_object_count_stays_flat_over_200_renders():
    geometries = {s: build_geometry(load_scene(s)) for s in {c[2] for c in CASES}}
    for case in CASES:  # the first render of each case makes its programs, passes and targets
        _render(case, geometries)
    before = live_gl_objects()
    assert before["VertexArray"] and before["Texture"] and before["Program"]
    for i in range(200):
        _render(CASES[i % len(CASES)], geometries)
    assert live_gl_objects() == before


def test_releasing_the_session_releases_every_gl_object():
    from fxval.gl import session

    geometries = {s: build_geometry(load_scene(s)) for s in {c[2] for c in CASES}}
    session().release()
    empty = live_gl_objects()
    for case in CASES:
        _render(case, geometries)
    assert sum(live_gl_objects().values()) > sum(empty.values())
    session().release()
    assert live_gl_objects() == empty
    _render(CASES[0], geometries)  # and it renders again afterwards


@pytest.mark.parametrize("limit", [2])
def test_evicted_resources_are_released(limit):
    """A session keeps the passes of its most recent (scene, resolution)s and releases the others."""
    from fxval.gl import session

    geometries = {s: build_geometry(load_scene(s)) for s in {c[2] for c in CASES}}
    gpu = session()
    old = gpu.limit
    try:
        gpu.release()
        gpu.limit = limit
        _render(CASES[0], geometries)
        one = live_gl_objects()
        for res in ((32, 18), (48, 27), (64, 36), (32, 18)):
            name, variant, scene, mode = CASES[0]
            eff = effect(name)
            v = eff.variant(variant)
            eff.render(RealtimeRequest(geometries[scene], res, v, {}, mode, (0, 1)))
        assert len(gpu._resources) <= limit
        assert live_gl_objects()["Texture"] <= 2 * one["Texture"]
    finally:
        gpu.limit = old
        gpu.release()


def test_a_run_renders_in_its_own_session_and_releases_it(tmp_path):
    """fxval.run.run: the Runner's own GpuSession (in the process's context) holds every program, pass and
    framebuffer of the run, figures and plots included, and releases them at the end; the process's
    session is left as it was."""
    from fxval.cache import RenderCache
    from fxval.gl import session
    from fxval.run import Runner, plan, run

    process = session()
    process.release()
    empty = live_gl_objects()
    specs = plan(["shading", "fur"], resolution=(64, 36))
    result = run(specs, tmp_path / "out", cache=RenderCache(tmp_path / "cache"), quiet=True)
    assert [c.status for c in result.cases] and all(c.status != "error" for c in result.cases), \
        [c.error for c in result.cases]
    assert not process._programs and not process._resources and not process._vaos
    assert live_gl_objects() == empty
    runner = Runner(cache=RenderCache(tmp_path / "cache"))
    assert runner.gpu is not process and runner.gpu.ctx is process.ctx
    runner.release()
    assert runner._gpu is None


def _frames_drawn(frames, first_frame_s: float) -> tuple[int, dict]:
    """How many frames ``run_frames(frames, ...)`` draws of a pass whose first frame takes ``first_frame_s``
    (later ones are fast), and its timings."""
    from fxval.gl import session

    drawn = []

    def draw():
        drawn.append(1)
        if len(drawn) == 1:
            time.sleep(first_frame_s)

    timings = session().run_frames(frames, [("pass", draw)])
    return len(drawn), timings


@pytest.mark.parametrize("frames", [(1, 2), (3, 10)])
def test_a_slow_first_frame_is_the_only_one_timed(frames):
    """On the wall clock a slow first frame is timed itself and no other is drawn; a timer query (whose
    first result in a fresh context can be garbage) times one more frame instead."""
    from fxval.gl import SLOW_FRAME_S, timing_source

    assert _frames_drawn(frames, 0.0)[0] == sum(frames)
    drawn, timings = _frames_drawn(frames, SLOW_FRAME_S)
    if timing_source() == "wall_clock":
        assert drawn == 1
        assert timings["pass"] >= SLOW_FRAME_S * 1e3  # the slow frame's own time
    else:
        assert drawn == 2
        assert timings["pass"] < SLOW_FRAME_S * 1e3  # the timed frame is the second, not the slow first


def test_a_fast_first_frame_is_a_warm_up_whose_time_is_not_kept():
    from fxval.gl import SLOW_FRAME_S, timing_source

    if timing_source() != "wall_clock":
        pytest.skip("the host's sleep is not seen by a GPU's timer query")
    drawn, timings = _frames_drawn((1, 2), 0.5 * SLOW_FRAME_S)
    assert drawn == 3
    assert timings["pass"] < 0.25 * SLOW_FRAME_S * 1e3  # the median of the two fast timed frames


def test_a_slow_frame_without_warm_up_is_timed_once():
    from fxval.gl import SLOW_FRAME_S, timing_source

    drawn, timings = _frames_drawn((0, 3), SLOW_FRAME_S)
    assert drawn == 1
    if timing_source() == "wall_clock":  # a GPU's timer query does not see the host's sleep
        assert timings["pass"] >= SLOW_FRAME_S * 1e3


def test_a_scene_s_renderers_share_its_textures_and_buffers_until_the_last_is_released():
    """The 4x4-supersampled renderer (lit frame, shading) and the one-sample G-buffer's (SSAO) of one
    scene upload its images once: on a Sponza-class scene each copy is some 500 MB of half floats."""
    released = lambda gl_object: type(gl_object.mglo).__name__ == "InvalidObject"  # noqa: E731 - moderngl's mark
    gpu = GpuSession(ctx=context())
    geometry = build_geometry(load_scene(COURTYARD))
    try:
        supersampled = renderer_for(gpu, geometry, (64, 36))
        single = renderer_for(gpu, geometry, (64, 36), supersample=1)
        textures = list(supersampled.textures.values())
        assert supersampled is not single and textures  # the courtyard's glTF images
        assert all(single.textures[name] is texture for name, texture in supersampled.textures.items())
        assert all(isinstance(t, moderngl.Texture) for t in textures)
        gpu.release_where(lambda key: key == ("deferred", geometry.digest, (64, 36), 4, 2048))
        assert released(supersampled.g_textures[0]) and not any(released(t) for t in textures)
        _, timings = single.shared_gbuffer((0, 1))  # the other renderer still draws with them
        assert timings
        gpu.release_where(lambda key: isinstance(key, tuple) and geometry.digest in key)
        assert all(released(t) for t in textures)  # with the last renderer of the scene
    finally:
        gpu.release()
