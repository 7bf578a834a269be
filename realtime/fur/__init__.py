"""Shell fur against explicit strands (``reference/fur``), on the embedded ``torus``.

The strand field is shared (:mod:`fxval.fur_strands`, used by the reference too): the shells' hash in GLSL
and the reference's curves pick the same cells, lengths, bends and colours. A variant's GLSL defines the
hooks of the shell pass (``strand_shell`` and ``fur_radiance``, see ``shells.frag``); its ``fins`` option
adds the fin pass, whose program the same GLSL completes. Variants:

* ``shells``: the seed's method, the mesh drawn once per shell, pushed along the normal (and bent like
  the strands); square strand cross-sections, alpha falling towards the tips, inner shells darker.
* ``shells_fins``: adds fins (Lengyel et al. 2001) on the silhouette edges, textured with the same strands;
  the silhouette test runs per frame in the fin pass's vertex shader, so the fins' cost is timed whole.
* ``shells_lit``: shells and fins, with each fragment shaded as the bit of strand it is (a Lambertian
  cylinder along the strand's direction) and lit through the fur above it (a layer of strands of the
  preset's density: the light's and the ambient's transmittance), instead of like the skin.

Fur presets are effect parameters (``preset``: ``long_uncombed`` or ``short_combed``, after the seed's
figures 7 and 8), shared by both sides. Figures: ``coverage_iou`` and ``coverage_error`` (the fraction of
pixels where fur is seen in one image and not the other; fur = more than half of the footprint), the
same at the torus's silhouette (``silhouette_coverage_error``), and SSIM/FLIP after downsampling past the
strand spacing. The report adds a sweep over the shell count.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fxval.effects import Effect, FigureInputs, Option, Param, RealtimeOutput, RealtimeRequest, SceneNeed, Variant
from fxval.fur_strands import PRESETS
from fxval.gl import FrameShader, Hook, Owned, set_uniforms
from fxval.realtime.deferred import camera_matrices, gl_matrix, renderer_for

HERE = Path(__file__).parent
DEFAULT_PRESET = "long_uncombed"
SUPERSAMPLE = 4


_SHELL_COUNT = Param("shell_count", 16, "shells between the skin and the longest strand", minimum=1, maximum=128)
_PARAMS = (_SHELL_COUNT,
           Param("tip_fade", 0.5, "alpha lost at the tips", minimum=0.0, maximum=1.0),
           Param("inner_dark", 0.4, "darkening of the innermost shell", minimum=0.0, maximum=1.0))

VARIANTS = {
    "shells": Variant("shells", HERE / "shells.glsl", _PARAMS, summary="the seed's shells"),
    "shells_fins": Variant("shells_fins", HERE / "shells.glsl", _PARAMS, options={"fins": True},
                           summary="shells + fins on silhouette edges (Lengyel et al. 2001)"),
    "shells_lit": Variant(
        "shells_lit", HERE / "shells_lit.glsl",
        (_SHELL_COUNT,
         Param("tip_fade", 0.0, "alpha lost at the tips (0: opaque, as the strands are)", minimum=0.0, maximum=1.0)),
        options={"fins": True},
        summary="shells + fins, each fragment lit as a strand (Lambertian cylinder) through the fur above it"),
}
FINS = Option("fins", False, "draw fins on silhouette edges")

COMMON_UNIFORMS = {"cells_u", "cells_v", "coverage", "thickness", "fur_length", "skin_tex", "camera_position",
                   "light", "ambient_radiance", "view_proj", "comb", "gravity", "is_skin", "coverage_only",
                   "torus_major", "torus_minor",
                   "shell_height", "light.position", "light.direction", "light.intensity", "light.cutoff",
                   "light.beam_width", "light.cos_cutoff", "light.cos_beam_width"}
_HOOKS = (Hook("vec4 strand_shell(vec2 uv, float z)"),
          Hook("vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin)"))
SHELL_PASS = FrameShader("fur", (HERE / "fur_common.glsl", HERE / "shells.frag"), hooks=_HOOKS,
                         host_uniforms=frozenset(COMMON_UNIFORMS), host_params=frozenset({"shell_count"}),
                         vertex=HERE / "shells.vert")
FIN_PASS = FrameShader("fur fins", (HERE / "fur_common.glsl", HERE / "shells.frag"), hooks=_HOOKS,
                       host_uniforms=frozenset(COMMON_UNIFORMS), host_params=frozenset({"shell_count"}),
                       vertex=HERE / "fins.vert")


def fur_mesh_index(scene) -> int:
    """The index of the scene's fur-bearing mesh: the first mesh entry declared with ``fur = PRESET``."""
    return next(i for i, m in enumerate(scene.meshes) if m.fur is not None)


def fur_need(scene) -> str | None:
    """None where the fur effect applies to ``scene``, else why not."""
    from fxval.scene.model import TorusMesh

    furred = [m for m in scene.meshes if m.fur is not None]
    if not furred:
        return "no mesh declares fur"
    if not isinstance(furred[0], TorusMesh):
        return (f"mesh '{furred[0].name}' is a {furred[0].shape}: the strand field is parametrised on a torus "
                "(other shapes are not supported yet)")
    if not scene.lights:
        return "the scene has no lights"
    return None


class FurRenderer(Owned):
    def __init__(self, session, geometry, resolution):
        ctx = self.ctx = session.ctx
        self.session = session
        self.geometry, self.resolution = geometry, resolution
        self.size = (resolution[0] * SUPERSAMPLE, resolution[1] * SUPERSAMPLE)
        index = fur_mesh_index(geometry.scene)
        self.spec, mesh = geometry.scene.meshes[index], geometry.meshes[index]
        self.mesh = mesh
        self.tangents = self._tangents(mesh.positions)
        from fxval.scene.geometry import transform_matrix

        self.scale = abs(np.linalg.det(transform_matrix(self.spec.transform)[:3, :3])) ** (1 / 3)  # as strands.py
        self.color = self.own(ctx.texture(self.size, 4, dtype="f4"))
        self.depth = self.own(ctx.depth_texture(self.size))
        self.fbo = self.own(ctx.framebuffer(color_attachments=[self.color], depth_attachment=self.depth))
        tex = geometry.textures[mesh.material].texels
        self.skin = self.own(ctx.texture((tex.shape[1], tex.shape[0]), 3, tex.astype("f4").tobytes(), dtype="f4"))
        self.skin.filter = (0x2601, 0x2601)
        data = np.hstack([mesh.positions, mesh.normals, mesh.uvs, self.tangents]).astype("f4")
        self.vbo = self.own(ctx.buffer(data.tobytes()))
        self.ibo = self.own(ctx.buffer(mesh.indices.astype("u4").tobytes()))
        self.edges = self._edges(mesh.indices)
        self._draws: dict = {}  # (program, fin vertices) -> vertex arrays, made once

    def _tangents(self, positions):
        from fxval.scene.geometry import transform_matrix

        m = transform_matrix(self.spec.transform)
        obj = (positions - m[:3, 3]) @ np.linalg.inv(m[:3, :3]).T
        phi = np.arctan2(obj[:, 1], obj[:, 0])
        t = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1) @ m[:3, :3].T
        return (t / np.linalg.norm(t, axis=1, keepdims=True)).astype("f4")

    @staticmethod
    def _edges(faces):
        """Every directed edge of every face, (vertex a, vertex b), and the face it belongs to; fin_vertices
        matches each edge with its twin by position, so seams (split vertices) close the torus."""
        corners = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
        face_of = np.repeat(np.arange(len(faces)), 3)
        return corners, face_of

    def _uniforms(self, prog, preset, params, variant):
        scene = self.geometry.scene
        view, proj = camera_matrices(self.geometry, self.resolution)
        prog["view_proj"].write(gl_matrix(proj @ view))
        light = scene.lights[0]
        axis = np.subtract(light.target, light.position)
        axis = axis / np.linalg.norm(axis)
        cutoff, beam = math.radians(light.cutoff_angle), math.radians(light.beam_width)
        set_uniforms(prog, {
            "cells_u": preset.cells_u, "cells_v": preset.cells_v, "coverage": preset.coverage,
            "thickness": preset.thickness, "fur_length": preset.length, "comb": preset.comb,
            "gravity": preset.gravity, "skin_tex": 0, "camera_position": tuple(scene.camera.position),
            "ambient_radiance": tuple(scene.ambient.radiance),
            "torus_major": self.spec.major_radius * self.scale, "torus_minor": self.spec.minor_radius * self.scale,
            "light.position": tuple(light.position), "light.direction": tuple(axis),
            "light.intensity": tuple(light.intensity), "light.cutoff": cutoff, "light.beam_width": beam,
            "light.cos_cutoff": math.cos(cutoff), "light.cos_beam_width": math.cos(beam),
            **SHELL_PASS.uniforms(params)})

    def edge_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every edge of the mesh once: its vertices (n, 2) and the normals of its two faces (n, 3) each.
        View-independent, found once; which of them are silhouettes is decided per frame on the GPU."""
        if getattr(self, "_edge_pairs", None) is None:
            m = self.mesh
            corners, face_of = self.edges
            p = m.positions[m.indices]
            fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).astype("f4")
            # Match each directed edge with its twin by (rounded) endpoint positions.
            pa, pb = np.round(m.positions[corners[:, 0]], 5), np.round(m.positions[corners[:, 1]], 5)
            key_fwd = {(*a, *b): i for i, (a, b) in enumerate(zip(map(tuple, pa), map(tuple, pb)))}
            mine, twin = [], []
            for i, (a, b) in enumerate(zip(map(tuple, pa), map(tuple, pb))):
                j = key_fwd.get((*b, *a))
                if j is not None and j > i:
                    mine.append(i)
                    twin.append(j)
            mine, twin = np.array(mine, dtype=int), np.array(twin, dtype=int)
            self._edge_pairs = (corners[mine], fn[face_of[mine]], fn[face_of[twin]])
        return self._edge_pairs

    def fin_vertices(self, preset) -> np.ndarray:
        """A quad (two triangles) on every edge, interleaved, with the normals of the edge's two faces: the fin
        pass's vertex shader (fins.vert) keeps the quads of the edges that are silhouettes from the camera in
        this frame and collapses the others, so the timed frame holds all of the fins' work."""
        q, na, nb = self.edge_pairs()
        if not len(q):
            return np.zeros((0, 18), "f4")
        m = self.mesh

        def vert(idx, height):
            return np.hstack([m.positions[idx], m.normals[idx], m.uvs[idx], self.tangents[idx],
                              np.full((len(idx), 1), height, "f4"), na, nb])
        a0, b0 = vert(q[:, 0], 0.0), vert(q[:, 1], 0.0)
        a1, b1 = vert(q[:, 0], preset.length), vert(q[:, 1], preset.length)
        tris = np.stack([a0, b0, b1, a0, b1, a1], axis=1).reshape(-1, 18)
        return np.ascontiguousarray(tris, dtype="f4")

    def _vertex_arrays(self, prog, fin_prog, preset):
        """The shells' vertex array of ``prog`` and the fins' of ``fin_prog`` (None: no fins), made once."""
        ctx = self.ctx
        key = (id(prog), id(fin_prog), preset)
        if key not in self._draws:
            vao = self.own(ctx.vertex_array(prog, [(self.vbo, "3f 3f 2f 3f", "in_position", "in_normal", "in_uv",
                                                    "in_tangent")], index_buffer=self.ibo, index_element_size=4))
            fin_data = self.fin_vertices(preset) if fin_prog is not None else None
            fin_vao = None
            if fin_data is not None and len(fin_data):
                fin_vbo = self.own(ctx.buffer(fin_data.tobytes()))
                fin_vao = self.own(ctx.vertex_array(fin_prog, [(fin_vbo, "3f 3f 2f 3f 1f 3f 3f", "in_position",
                                                                "in_normal", "in_uv", "in_tangent", "in_height",
                                                                "in_face_a", "in_face_b")]))
            self._draws[key] = (vao, fin_vao)
        return self._draws[key]

    def render(self, variant, params, preset, frames, *, fins: bool, coverage_only=False):
        ctx = self.ctx
        prog = self.session.program(SHELL_PASS, variant)
        fin_prog = self.session.program(FIN_PASS, variant) if fins else None
        vao, fin_vao = self._vertex_arrays(prog, fin_prog, preset)
        n = int(params["shell_count"])
        ambient = tuple(self.geometry.scene.ambient.radiance)

        def target():
            self.fbo.use()
            ctx.viewport = (0, 0, *self.size)

        def skin():
            if coverage_only:
                self.fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            else:
                self.fbo.clear(*ambient, 1.0, depth=1.0)  # the reference sees the ambient sky behind
            ctx.enable(ctx.DEPTH_TEST)
            ctx.disable(ctx.CULL_FACE)
            ctx.disable(ctx.BLEND)
            self.skin.use(location=0)
            for p in (prog, fin_prog) if fin_prog else (prog,):
                self._uniforms(p, preset, params, variant)
                set_uniforms(p, {"coverage_only": coverage_only})
            set_uniforms(prog, {"is_skin": True, "shell_height": 0.0})
            if coverage_only:
                ctx.blend_func = (ctx.ZERO, ctx.ONE)
                ctx.enable(ctx.BLEND)
            vao.render()

        def shells():
            ctx.enable(ctx.BLEND)
            ctx.depth_mask = False
            ctx.blend_func = ((ctx.ZERO, ctx.ONE_MINUS_SRC_ALPHA) if coverage_only
                              else (ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA))
            set_uniforms(prog, {"is_skin": False})
            for k in range(1, n + 1):
                set_uniforms(prog, {"shell_height": preset.length * k / n})
                vao.render()

        def fin_pass():
            set_uniforms(fin_prog, {"is_skin": False})
            fin_vao.render()

        def done():
            ctx.depth_mask = True
            ctx.disable(ctx.BLEND)

        passes = [(None, target), ("skin", skin), ("shells", shells)]
        if fin_vao is not None:
            passes.append(("fins", fin_pass))
        timings = self.session.run_frames(frames, [*passes, (None, done)])
        w, h = self.resolution
        ss = np.frombuffer(self.color.read(), dtype="f4").reshape(self.size[1], self.size[0], 4)[::-1]
        pixels = ss.reshape(h, SUPERSAMPLE, w, SUPERSAMPLE, 4).mean(axis=(1, 3))
        return pixels, timings


def render(request: RealtimeRequest) -> RealtimeOutput:
    preset = PRESETS[(request.effect_params or {}).get("preset", DEFAULT_PRESET)]
    gpu, geometry, res = request.gpu, request.geometry, tuple(request.resolution)
    r = gpu.resource(("fur", geometry.digest, res), lambda: FurRenderer(gpu, geometry, res))
    fins = request.options["fins"]
    image, timings = r.render(request.variant, request.params, preset, request.frames, fins=fins)
    cov, _ = r.render(request.variant, request.params, preset, (0, 1), fins=fins, coverage_only=True)
    return RealtimeOutput(image=np.ascontiguousarray(image[..., :3]), timings_ms=timings,
                          extras={"coverage": np.ascontiguousarray(1.0 - cov[..., 3])})


def _silhouette_band(reference_coverage: np.ndarray, skin: np.ndarray, width: int = 10) -> np.ndarray:
    from scipy import ndimage

    return ndimage.binary_dilation(skin, iterations=width) & ~ndimage.binary_erosion(skin, iterations=width)


def coverage_figures(ref_cov: np.ndarray, rt_cov: np.ndarray, band: np.ndarray | None = None) -> dict:
    a, b = ref_cov > 0.5, rt_cov > 0.5
    union = np.count_nonzero(a | b)
    out = {"coverage_iou": np.count_nonzero(a & b) / union if union else 1.0,
           "coverage_error": float(np.mean(a != b))}
    if band is not None and band.any():
        out["silhouette_coverage_error"] = float(np.mean((a != b)[band]))
    return out


def figures(inputs: FigureInputs) -> dict[str, float]:
    from fxval import compare

    ref, rt = inputs.reference, inputs.realtime
    skin = _skin_mask(inputs.request.gpu, inputs.geometry, inputs.resolution)
    out = coverage_figures(ref["coverage"], rt.extras["coverage"], _silhouette_band(ref["coverage"], skin))
    # Downsampled past the strand spacing (about 4 pixels at 640 wide): the fur's look, not its strands.
    f = 4
    h, w = (inputs.resolution[1] // f) * f, (inputs.resolution[0] // f) * f
    down = lambda img: img[:h, :w].reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3))  # noqa: E731
    out["downsampled_ssim"] = compare.ssim(down(ref["color"]), down(rt.image), data_range=1.0)
    out["downsampled_flip"] = compare.flip(down(ref["color"]), down(rt.image))[0]
    return out


def _skin_mask(gpu, geometry, resolution) -> np.ndarray:
    """Pixels where the bare torus (no fur) is seen, from the G-buffer of the deferred pipeline (in ``gpu``,
    the case's GPU session)."""
    r = renderer_for(gpu, geometry, resolution)
    r.render_gbuffer(frames=(0, 1))
    ids = r.object_ids()
    s = r.supersample
    return ids.reshape(resolution[1], s, resolution[0], s).max(axis=(1, 3)) > 0


SHELL_COUNTS = (4, 8, 16, 32)


def plots(inputs: FigureInputs, folder: Path) -> dict[str, str]:
    """The shell-count sweep: coverage error and ms per frame for 4, 8, 16 and 32 shells."""
    from fxval.plots import pyplot, save_png

    plt = pyplot()
    req = inputs.request
    errors, ms = [], []
    for n in SHELL_COUNTS:
        params = {**req.params, "shell_count": n}
        # The case's own shell count is the case's own render: not rendered again.
        out = inputs.realtime if n == req.params["shell_count"] else EFFECT.render(RealtimeRequest(
            inputs.geometry, inputs.resolution, req.variant, params, req.mode, (0, 1),
            effect_params=req.effect_params, session=req.session))
        errors.append(coverage_figures(inputs.reference["coverage"], out.extras["coverage"])["coverage_error"])
        ms.append(out.timings_ms["total"])
    fig, ax = plt.subplots(figsize=(6.0, 3.4), dpi=100)
    ax.plot(SHELL_COUNTS, errors, marker="o", color="tab:red", label="coverage error")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("shell count")
    ax.set_ylabel("coverage error", color="tab:red")
    ax2 = ax.twinx()
    ax2.plot(SHELL_COUNTS, ms, marker="s", color="tab:blue", label="ms per frame")
    ax2.set_ylabel("ms per frame", color="tab:blue")
    ax.grid(True, alpha=0.3)
    save_png(fig, folder / "shell_count_sweep.png")
    return {"plot_shell_count_sweep": "shell_count_sweep.png"}


EFFECT = Effect.declared(
    HERE, VARIANTS, render, reference_params={"preset": DEFAULT_PRESET}, options=(FINS,), figures=figures,
    frames=lambda options: (SHELL_PASS, FIN_PASS) if options["fins"] else (SHELL_PASS,), plots=plots,
    needs=(SceneNeed("a fur-bearing surface (a torus mesh with fur = PRESET) and a spotlight", fur_need),))
