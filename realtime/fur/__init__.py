"""Shell fur against explicit strands (``reference/fur``), on any mesh a scene declares ``fur`` on (the
embedded ``torus``, and the seed paper's failure cases ``fur_cube`` and ``fur_tetra``).

The strand field is shared (:mod:`fxval.fur_strands`, used by the reference too): roots drawn area-uniformly
over the mesh's triangles with the fur's seed, each strand's length, direction and colour; the shells read
those very arrays from storage buffers and find a fragment's strand through their spatial hash, the
reference makes its curves of them. A variant's GLSL defines the hooks of the shell pass (``strand_shell``
and ``fur_radiance``, see ``shells.frag``); its ``fins`` option adds the fin pass, whose program the same
GLSL completes, and its ``bend`` option bends the shells as the strands. Both sides draw the fur-bearing
mesh alone under the scene's first spotlight and its ambient light. Variants:

* ``seed``: the seed paper's shells as it writes them: the mesh drawn once per shell, pushed along the
  normal; each strand's square as wide as the strands' spacing, darkened and faded by layer; no bend.
* ``seed_fins``: the seed with fins (the paper's proposed fix), nothing else changed.
* ``shells``: fxval's shells: strands a fraction ``thickness`` of the spacing wide, darkened and faded
  over their own length, bent as the strands (comb and gravity).
* ``shells_fins``: ``shells`` + fins (Lengyel et al. 2001) on the silhouette edges, textured with the same
  strands; the silhouette test runs per frame in the fin pass's vertex shader, so the fins' cost is timed.
* ``shells_lit``: shells and fins, with each fragment shaded as the bit of strand it is (a Lambertian
  cylinder along the strand's direction) and lit through the fur above it (a layer of strands of the
  preset's density: the light's and the ambient's transmittance), instead of like the skin.

Fur presets (``long_uncombed``, ``short_combed``, after the seed's figures 7 and 8) are the mesh's (its
``fur``), shared by both sides; the effect parameter ``preset`` overrides it ("mesh": the mesh's own).
Figures: ``coverage_iou`` and ``coverage_error`` (the fraction of pixels where fur is seen in one image
and not the other; fur = more than half of the footprint), the same at the skin's silhouette
(``silhouette_coverage_error``), and SSIM/FLIP after downsampling past the strand spacing. The report adds
a sweep over the shell count, on every scene but the failure scenes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fxval.effects import (IDENTITY_FIGURE, Effect, FigureInputs, Option, Param, RealtimeOutput, RealtimeRequest,
                           SceneNeed, Variant, identity_deviation)
from fxval.fur_strands import fur_skin, grow, preset_of, skin_texels, strand_table
from fxval.gl import FrameShader, Hook, Owned, set_uniforms
from fxval.realtime.deferred import camera_matrices, gl_matrix
from fxval.realtime.fur.grid import grid_buffers, strand_grids

HERE = Path(__file__).parent
DEFAULT_PRESET = "mesh"  # the fur-bearing mesh's own preset
MAX_SUPERSAMPLE = 4  # samples per pixel along each axis at most (Effect.supersample: the framebuffer must fit)
MIN_SUPERSAMPLE = 2  # at least: a pixel's coverage is never one sample's yes or no
SAMPLES_ACROSS_STRAND = 4  # samples along each axis across the thinnest strand on screen, at least


_SHELL_COUNT = Param("shell_count", 16, "shells between the skin and the longest strand", minimum=1, maximum=128)
_PARAMS = (_SHELL_COUNT,
           Param("tip_fade", 0.5, "alpha lost at the tips", minimum=0.0, maximum=1.0),
           Param("inner_dark", 0.4, "darkening of the innermost shell", minimum=0.0, maximum=1.0))

# The seed paper's sentences (section 2.4, discussion 4.4) and how its variants read them.
_SEED_READINGS = (
    ("The fragment shader first uses the texture coordinates to produce pseudo-random numbers that are constant "
     "on small areas of the object",
     "the small areas are the strands' squares about roots drawn area-uniformly over the mesh's triangles "
     "(fxval.fur_strands, with the fur's seed), not cells of the texture coordinates: an arbitrary mesh's "
     "texture coordinates (a cube's faces, a tetrahedron's planar projection) do not tile its skin evenly, "
     "and the reference grows the very same strands; each strand's random numbers are drawn with its root"),
    ("Each small square is then used to approximate a strand of hair",
     "the square is the strand: its side is the strands' spacing (the preset's, sqrt of the skin's area per "
     "strand at full coverage), not a fraction of it; the preset's thickness is not used"),
    ("the thickness of the hair can be altered in real time by modifying the random number generator",
     "thickness and spacing are one number, the preset's spacing, shared with the reference"),
    ("For example they can have different length, or not be drawn at all if the number lies outside a given "
     "interval to create more sparse fur",
     "lengths uniform in [0.6, 1] x the preset's length; the preset's coverage is the fraction of the "
     "squares that hold a strand (fewer roots), the others are see-through"),
    ("The brightness of this color is modulated a little for each strand",
     "one of four brightness steps, 0.85 to 1.15, times the skin's texel at the root (nearest)"),
    ("ambient occlusion is approximated by making the innermost layers darker than the tip layers",
     "colour x mix(1 - inner_dark, 1, k / n) on layer k of n, the same for every strand (inner_dark 0.4: no "
     "value is given; a sweep parameter)"),
    ("Instead this is modeled by decreasing the alpha value of the shells the farther away from the skin they "
     "are rendered",
     "alpha 1 - tip_fade x k / n, linear in the layer, not in each strand's own length (tip_fade 0.5: no value "
     "is given)"),
    ("The vertex shader then continues by moving the vertices in the normal direction so that the object is "
     "enlarged",
     "shell k at height k / n x the preset's length along the interpolated vertex normal, straight: no bend "
     "(the text describes none; its figure 8's 'combed' is not explained)"),
    ("Each strand gets its color from the skin, which is the geometric shape rendered with a texture as usual",
     "the skin drawn first, opaque; skin and strands lit alike, Lambert on the skin's normal under the "
     "spotlight plus the ambient light"),
)
_SHELLS_ONLY = (("only the shells were implemented here", "no fins"),)
_FINS = (("The fur shader would look better if the fins from the original paper were actually implemented",
          "fins (Lengyel et al. 2001) on the silhouette edges, from the skin to the preset's length, showing the "
          "strands whose squares the edge crosses; the silhouette test per frame in the fins' vertex shader "
          "('all of the work in this implementation of fur is being done in the vertex and fragment shaders')"),)

VARIANTS = {
    "seed": Variant("seed", HERE / "seed.glsl", _PARAMS, options={"bend": False}, origin="paper",
                    readings=_SEED_READINGS + _SHELLS_ONLY,
                    summary="the seed's shells as the paper writes them: the square is the strand, darkened "
                            "and faded by layer, no bend (paper's own)"),
    "seed_fins": Variant("seed_fins", HERE / "seed.glsl", _PARAMS, options={"bend": False, "fins": True},
                         readings=_SEED_READINGS + _FINS, origin="paper_fix",
                         summary="the seed + fins on silhouette edges (the paper's proposed fix)"),
    "shells": Variant("shells", HERE / "shells.glsl", _PARAMS,
                      summary="shells with thinner strands, faded over their own length, bent (fxval's)",
                      origin="fxval"),
    "shells_fins": Variant("shells_fins", HERE / "shells.glsl", _PARAMS, options={"fins": True},
                           summary="fxval's shells + fins on silhouette edges (Lengyel et al. 2001)",
                           origin="fxval"),
    "shells_lit": Variant(
        "shells_lit", HERE / "shells_lit.glsl",
        (_SHELL_COUNT,
         Param("tip_fade", 0.0, "alpha lost at the tips (0: opaque, as the strands are)", minimum=0.0, maximum=1.0)),
        options={"fins": True}, origin="fxval",
        summary="shells + fins, each fragment lit as a strand (Lambertian cylinder) through the fur above it"),
    "none": Variant("none", HERE / "none.glsl", options={"shells": False}, origin="identity",
                    summary="no fur: the bare mesh, its skin alone, unfurred (doing nothing, the zero of skill)"),
}
FINS = Option("fins", False, "draw fins on silhouette edges")
SHELLS = Option("shells", True, "draw the shells (and fins) above the skin; off: the skin alone, the bare mesh")
BEND = Option("bend", True, "bend the shells as the strands bend (the preset's comb and gravity); off: "
              "straight along the normal")

COMMON_UNIFORMS = {"coverage", "thickness", "spacing", "fur_length", "skin_tex", "camera_position",
                   "light", "ambient_radiance", "view_proj", "comb", "gravity", "bend_scale", "is_skin",
                   "coverage_only", "grid_origin", "grid_cell", "grid_mask", "grid_base", "grid_half_side",
                   "shell_height", "light.position", "light.direction", "light.intensity", "light.cutoff",
                   "light.beam_width", "light.cos_cutoff", "light.cos_beam_width"}
_HOOKS = (Hook("vec4 strand_shell(vec3 skin_point, float z)"),
          Hook("vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin)"))
SHELL_PASS = FrameShader("fur", (HERE / "fur_common.glsl", HERE / "shells.frag"), hooks=_HOOKS,
                         host_uniforms=frozenset(COMMON_UNIFORMS), host_params=frozenset({"shell_count"}),
                         vertex=HERE / "shells.vert")
FIN_PASS = FrameShader("fur fins", (HERE / "fur_common.glsl", HERE / "shells.frag"), hooks=_HOOKS,
                       host_uniforms=frozenset(COMMON_UNIFORMS), host_params=frozenset({"shell_count"}),
                       vertex=HERE / "fins.vert")


def fur_need(scene) -> str | None:
    """None where the fur effect applies to ``scene``, else why not."""
    furred = [m.name for m in scene.meshes if m.fur is not None]
    if not furred:
        return "no mesh declares fur"
    if len(furred) > 1:
        return f"fur is declared on {len(furred)} meshes ({', '.join(furred)}); the effect grows it on one"
    if not scene.lights:
        return "the scene has no lights"
    return None


def supersample_for(geometry, resolution, preset, mesh) -> int:
    """Samples per pixel along each axis for the fur of ``mesh``: enough that the thinnest strand on screen
    (a strand's width, ``thickness x spacing``, at the skin's vertex farthest from the camera) is crossed by
    :data:`SAMPLES_ACROSS_STRAND` of them, from :data:`MIN_SUPERSAMPLE` to :data:`MAX_SUPERSAMPLE`. The coverage a pixel
    averages is then sampled alike whatever the scene's scale and the resolution: a strand twice as wide on
    screen needs half the samples per pixel for the same aliasing at its edges."""
    view, proj = camera_matrices(geometry, resolution)
    depth = -(np.c_[mesh.positions, np.ones(len(mesh.positions))] @ np.asarray(view).T)[:, 2]
    depth = depth[depth > 0]
    if not len(depth):
        return MAX_SUPERSAMPLE
    pixels_per_metre = float(proj[0, 0]) * resolution[0] / 2.0 / float(depth.max())
    thinnest = preset.thickness * preset.spacing * pixels_per_metre
    return int(min(MAX_SUPERSAMPLE, max(MIN_SUPERSAMPLE, math.ceil(SAMPLES_ACROSS_STRAND / thinnest))))


class FurRenderer(Owned):
    """The skin, shells and fins of the scene's fur-bearing mesh, with the strands of ``preset`` and
    ``seed`` in storage buffers (the reference's very strands)."""

    def __init__(self, session, geometry, resolution, preset, seed: int):
        ctx = self.ctx = session.ctx
        self.session = session
        self.geometry, self.resolution, self.preset = geometry, resolution, preset
        self.mesh = mesh = fur_skin(geometry)
        self.supersample = supersample_for(geometry, resolution, preset, mesh)
        self.size = (resolution[0] * self.supersample, resolution[1] * self.supersample)
        texels = skin_texels(geometry, mesh.material)
        self.strands = grow(preset, mesh, texels, seed=seed)
        self.grids = strand_grids(self.strands, preset)
        starts, entries, self.grid_base = grid_buffers(self.strands, self.grids)
        self.buffers = [self.own(ctx.buffer(a.tobytes())) for a in (strand_table(self.strands), starts, entries)]
        self.color = self.own(ctx.texture(self.size, 4, dtype="f4"))
        self.depth = self.own(ctx.depth_texture(self.size))
        self.fbo = self.own(ctx.framebuffer(color_attachments=[self.color], depth_attachment=self.depth))
        self.skin = self.own(ctx.texture((texels.shape[1], texels.shape[0]), 3, texels.tobytes(), dtype="f4"))
        self.skin.filter = (0x2601, 0x2601)
        data = np.hstack([mesh.positions, mesh.normals, mesh.uvs, mesh.tangents]).astype("f4")
        self.vbo = self.own(ctx.buffer(data.tobytes()))
        self.ibo = self.own(ctx.buffer(mesh.indices.astype("u4").tobytes()))
        self.edges = self._edges(mesh.indices)
        self._draws: dict = {}  # (program, fin program) -> vertex arrays, made once

    @staticmethod
    def _edges(faces):
        """Every directed edge of every face, (vertex a, vertex b), and the face it belongs to; fin_vertices
        matches each edge with its twin by position, so seams (split vertices) close the mesh."""
        corners = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
        face_of = np.repeat(np.arange(len(faces)), 3)
        return corners, face_of

    def _uniforms(self, prog, params, options):
        scene, preset = self.geometry.scene, self.preset
        view, proj = camera_matrices(self.geometry, self.resolution)
        prog["view_proj"].write(gl_matrix(proj @ view))
        light = scene.lights[0]
        axis = np.subtract(light.target, light.position)
        axis = axis / np.linalg.norm(axis)
        cutoff, beam = math.radians(light.cutoff_angle), math.radians(light.beam_width)
        set_uniforms(prog, {
            "coverage": preset.coverage, "thickness": preset.thickness, "spacing": preset.spacing,
            "fur_length": preset.length, "comb": preset.comb, "gravity": preset.gravity,
            "bend_scale": 1.0 if options["bend"] else 0.0, "skin_tex": 0,
            "camera_position": tuple(scene.camera.position), "ambient_radiance": tuple(scene.ambient.radiance),
            "light.position": tuple(light.position), "light.direction": tuple(axis),
            "light.intensity": tuple(light.intensity), "light.cutoff": cutoff, "light.beam_width": beam,
            "light.cos_cutoff": math.cos(cutoff), "light.cos_beam_width": math.cos(beam),
            **SHELL_PASS.uniforms(params)})
        self.set_grid_uniforms(prog)

    def set_grid_uniforms(self, prog) -> None:
        """fur_common.glsl's uniform arrays of the strand grids (one element per grid) in ``prog``."""
        arrays = {"grid_origin": [tuple(float(x) for x in g.origin) for g in self.grids],
                  "grid_cell": [g.cell for g in self.grids], "grid_mask": [g.mask for g in self.grids],
                  "grid_base": list(self.grid_base), "grid_half_side": [g.half_side for g in self.grids]}
        for name, values in arrays.items():
            if name in prog:  # the compiler keeps only the elements the program reads (the first ones)
                used = prog[name].array_length
                prog[name].value = values[0] if used == 1 else values[:used]

    def edge_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every edge of the mesh once: its vertices (n, 2) and the normals of its two faces (n, 3) each (an
        edge of one face only, on an open mesh's border, gets that face's normal reversed as its other: it is
        a silhouette from everywhere). View-independent, found once; which edges are silhouettes is decided
        per frame on the GPU."""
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
                if j is None or j > i:
                    mine.append(i)
                    twin.append(j)
            mine = np.array(mine, dtype=int)
            other = np.array([fn[face_of[j]] if j is not None else -fn[face_of[i]] for i, j in zip(mine, twin)],
                             dtype="f4").reshape(-1, 3)
            self._edge_pairs = (corners[mine], fn[face_of[mine]], other)
        return self._edge_pairs

    def fin_vertices(self) -> np.ndarray:
        """A quad (two triangles) on every edge, interleaved, with the normals of the edge's two faces: the fin
        pass's vertex shader (fins.vert) keeps the quads of the edges that are silhouettes from the camera in
        this frame and collapses the others, so the timed frame holds all of the fins' work."""
        q, na, nb = self.edge_pairs()
        if not len(q):
            return np.zeros((0, 18), "f4")
        m = self.mesh

        def vert(idx, height):
            return np.hstack([m.positions[idx], m.normals[idx], m.uvs[idx], m.tangents[idx],
                              np.full((len(idx), 1), height, "f4"), na, nb])
        a0, b0 = vert(q[:, 0], 0.0), vert(q[:, 1], 0.0)
        a1, b1 = vert(q[:, 0], self.preset.length), vert(q[:, 1], self.preset.length)
        tris = np.stack([a0, b0, b1, a0, b1, a1], axis=1).reshape(-1, 18)
        return np.ascontiguousarray(tris, dtype="f4")

    def _vertex_arrays(self, prog, fin_prog):
        """The shells' vertex array of ``prog`` and the fins' of ``fin_prog`` (None: no fins), made once."""
        ctx = self.ctx
        key = (id(prog), id(fin_prog))
        if key not in self._draws:
            vao = self.own(ctx.vertex_array(prog, [(self.vbo, "3f 3f 2f 3f", "in_position", "in_normal", "in_uv",
                                                    "in_tangent")], index_buffer=self.ibo, index_element_size=4))
            fin_data = self.fin_vertices() if fin_prog is not None else None
            fin_vao = None
            if fin_data is not None and len(fin_data):
                fin_vbo = self.own(ctx.buffer(fin_data.tobytes()))
                fin_vao = self.own(ctx.vertex_array(fin_prog, [(fin_vbo, "3f 3f 2f 3f 1f 3f 3f", "in_position",
                                                                "in_normal", "in_uv", "in_tangent", "in_height",
                                                                "in_face_a", "in_face_b")]))
            self._draws[key] = (vao, fin_vao)
        return self._draws[key]

    def render(self, variant, params, frames, *, options: dict, coverage_only=False, skin_only=False):
        """(supersampled-down RGBA, pass ms) of the fur: RGB its radiance, A its transmittance (1 - coverage);
        ``coverage_only``: the transmittance alone, unlit; ``skin_only``: the skin pass alone (for its mask)."""
        ctx = self.ctx
        prog = self.session.program(SHELL_PASS, variant)
        fin_prog = self.session.program(FIN_PASS, variant) if options["fins"] else None
        vao, fin_vao = self._vertex_arrays(prog, fin_prog)
        skin_only = skin_only or not options["shells"]
        n, length = int(params["shell_count"]) if not skin_only else 0, self.preset.length
        ambient = tuple(self.geometry.scene.ambient.radiance)

        def target():
            self.fbo.use()
            ctx.viewport = (0, 0, *self.size)
            for binding, buffer in enumerate(self.buffers):
                buffer.bind_to_storage_buffer(binding)

        def skin():
            self.fbo.clear(*((0.0, 0.0, 0.0) if coverage_only else ambient), 1.0, depth=1.0)  # the ambient sky
            ctx.enable(ctx.DEPTH_TEST)
            ctx.disable(ctx.CULL_FACE)
            ctx.disable(ctx.BLEND)
            self.skin.use(location=0)
            for p in (prog, fin_prog) if fin_prog else (prog,):
                self._uniforms(p, params, options)
                set_uniforms(p, {"coverage_only": coverage_only})
            set_uniforms(prog, {"is_skin": True, "shell_height": 0.0})
            if coverage_only:
                ctx.blend_func = (ctx.ZERO, ctx.ONE)
                ctx.enable(ctx.BLEND)
            vao.render()

        def shells():
            ctx.enable(ctx.BLEND)
            # Shells and fins write depth: where a ray crosses a shell twice, its far crossing behind the
            # strands of the inner shells drawn before it is hidden, not blended over that nearer fur.
            # Alpha blends as transmittance, dst *= 1 - alpha, in the lit frame too: its alpha is the coverage
            # a coverage-only pass draws, so that one frame gives both.
            ctx.blend_func = ((ctx.ZERO, ctx.ONE_MINUS_SRC_ALPHA) if coverage_only
                              else (ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA, ctx.ZERO, ctx.ONE_MINUS_SRC_ALPHA))
            set_uniforms(prog, {"is_skin": False})
            for k in range(1, n + 1):
                set_uniforms(prog, {"shell_height": length * k / n})
                vao.render()

        def fin_pass():
            set_uniforms(fin_prog, {"is_skin": False})
            fin_vao.render()

        def done():
            ctx.disable(ctx.BLEND)

        passes = [(None, target), ("skin", skin)]
        if not skin_only:
            passes.append(("shells", shells))
            if fin_vao is not None:
                passes.append(("fins", fin_pass))
        timings = self.session.run_frames(frames, [*passes, (None, done)])
        return self._read(self.color, 4), timings

    def _read(self, texture, components: int) -> np.ndarray:
        """``texture`` read back (row 0 at the top) and box-filtered down to the resolution."""
        w, h = self.resolution
        dtype = "f4"
        ss = np.frombuffer(texture.read(), dtype=dtype).reshape(self.size[1], self.size[0], components)[::-1]
        s = self.supersample
        return ss.reshape(h, s, w, s, components).mean(axis=(1, 3))

    def read_depth_samples(self) -> np.ndarray:
        """The last frame's depth buffer at its supersampled size (row 0 at the top)."""
        return np.frombuffer(self.depth.read(), dtype="f4").reshape(self.size[1], self.size[0])[::-1]

    def skin_mask(self, variant, params, options) -> np.ndarray:
        """Pixels where the bare skin (no fur) covers any of the footprint."""
        self.render(variant, params, (0, 1), options=options, skin_only=True)
        return self._read(self.depth, 1)[..., 0] < 1.0 - 1e-7


def renderer_of(request: RealtimeRequest) -> FurRenderer:
    """The case's FurRenderer (made once per scene, resolution, preset and seed in the case's session)."""
    preset, seed = preset_of(request.geometry.scene, (request.effect_params or {}).get("preset"))
    gpu, geometry, res = request.gpu, request.geometry, tuple(request.resolution)
    return gpu.resource(("fur", geometry.digest, res, preset, seed),
                        lambda: FurRenderer(gpu, geometry, res, preset, seed))


def render(request: RealtimeRequest) -> RealtimeOutput:
    r = renderer_of(request)
    image, timings = r.render(request.variant, request.params, request.frames, options=request.options)
    return RealtimeOutput(image=np.ascontiguousarray(image[..., :3]), timings_ms=timings,
                          extras={"coverage": np.ascontiguousarray(1.0 - image[..., 3])})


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
    skin = _skin_mask(inputs.request)
    out = coverage_figures(ref["coverage"], rt.extras["coverage"], _silhouette_band(ref["coverage"], skin))
    # Downsampled past the strand spacing (about 4 pixels at 640 wide): the fur's look, not its strands.
    f = 4
    h, w = (inputs.resolution[1] // f) * f, (inputs.resolution[0] // f) * f
    down = lambda img: img[:h, :w].reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3))  # noqa: E731
    out["downsampled_ssim"] = compare.ssim(down(ref["color"]), down(rt.image), data_range=1.0)
    out["downsampled_flip"] = compare.flip(down(ref["color"]), down(rt.image))[0]
    if inputs.request.variant.is_identity:  # the bare mesh: no fur covers any pixel
        out[IDENTITY_FIGURE] = identity_deviation(rt.extras["coverage"], np.zeros_like(rt.extras["coverage"]))
    return out


def _skin_mask(request: RealtimeRequest) -> np.ndarray:
    """Pixels where the bare skin (no fur) is seen, drawn by the case's own FurRenderer."""
    variant = request.variant
    return renderer_of(request).skin_mask(variant, request.params, EFFECT.options_of(variant))


SHELL_COUNTS = (4, 8, 16, 32)


def plots(inputs: FigureInputs, folder: Path) -> dict[str, str]:
    """The shell-count sweep: coverage error and ms per frame for 4, 8, 16 and 32 shells.

    It asks how many shells a variant needs, which the default scene and a user's own answer; on the seed's
    failure scenes (``failure_scenes``: a cube's and a tetrahedron's sharp edges) the question is how the
    shells fail there, which the case's own frame and figures show, so no sweep is rendered for them (a user's
    own scene of one of their names is a scene of theirs: swept)."""
    from fxval.plots import pyplot, save_png

    req = inputs.request
    if not EFFECT.options_of(req.variant)["shells"]:
        return {}  # the bare mesh has no shells to count
    scene = inputs.geometry.scene
    if scene.name in EFFECT.failure_scenes and scene.base_dir is None:  # embedded: a user's file has a folder
        return {}
    plt = pyplot()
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
    HERE, VARIANTS, render, reference_params={"preset": DEFAULT_PRESET}, options=(FINS, BEND, SHELLS), figures=figures,
    frames=lambda options: (SHELL_PASS, FIN_PASS) if options["fins"] else (SHELL_PASS,), plots=plots,
    needs=(SceneNeed("a fur-bearing surface (one mesh declared with fur = PRESET) and a spotlight", fur_need),))
