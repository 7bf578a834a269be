"""The seed paper's base pipeline as a deferred renderer: G-buffer, shadow maps, per-spotlight lighting.

Not an effect itself: its lighting pass is a frame shader (:data:`LIGHTING`) with two hooks,
``spot_radiance`` and ``shadow_visibility`` (see ``lighting.frag``); the ``shading`` and ``shadows`` effects
each complete one with a variant and bind the other. It provides the realtime products later effects
read: :data:`LIT` (the lit HDR frame and its depth: Blinn-Phong, PCF shadows, its own GLSL here) and
:data:`GBUFFER` (normals and view depth, albedo).

Materials: a scene's Blinn-Phong :class:`~fxval.scene.model.Material` s are drawn by ``gbuffer.frag`` and
shaded by the variant's ``spot_radiance``; glTF's :class:`~fxval.scene.model.MetallicRoughness` by
``gbuffer_mr.frag`` (its slot textures, KHR_texture_transform, the normal map in the mesh's tangent frame)
and shaded by the pipeline's own ``metallic_roughness.glsl``, whatever the variant: the lighting pass picks
per pixel on the G-buffer's ``g_specular.a`` (0 Blinn-Phong, 1 + metallic metallic-roughness). Emitted
radiance (a G-buffer target of its own, allocated only where some material emits) is added once a frame,
where the camera sees the surface.

BLEND materials (glTF's alphaMode BLEND) are in neither the G-buffer nor the shadow maps: after each light's
lighting pass, and after ambient and emission, a forward pass (``blend_forward.frag``, :func:`forward_frame`:
the frame's own lighting.frag, BRDF and shadow_visibility, the opaque scene's shadow map) draws every BLEND
mesh, depth-tested against the opaque depth without writing it, nearest first with the "under" operator
into a target of its own; the layers are then composited over the opaque frame (``hdr = C + (1 - A) hdr``),
which is the "over" composite of the meshes back to front. Sorted per object (by each mesh's bounding-box
centre); within a mesh, its triangles that face the camera go first (nearest for a convex closed mesh), and
nothing is sorted further. Nothing of it exists where no material blends.

Pixel footprint: the scene is rasterised at ``supersample`` x ``supersample`` samples per pixel (a regular
grid, one sample at the centre of each sub-pixel) and box-filtered down, which integrates the same pixel
square that Mitsuba's box reconstruction filter does. The view-space depth in the G-buffer is the distance
along the camera's forward axis, in metres.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from fxval.effects import FromRealtime, MaskSpec, RealtimeOutput, RealtimeProduct
from fxval.gl import FrameShader, Hook, Owned, flip_rows, set_uniforms
from fxval.optics import vertical_fov
from fxval.pixeltest import PixelTest
from fxval.scene.geometry import SceneGeometry
from fxval.scene.model import MIN_ROUGHNESS, TEXTURE_SLOTS, is_metallic_roughness, slot_key
from fxval.scene.textures import code_table

HERE = Path(__file__).parent


def look_at(eye, target, up) -> np.ndarray:
    """World-to-view matrix (OpenGL convention: the camera looks down -Z)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.identity(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / math.tan(fov_y / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def camera_matrices(geometry: SceneGeometry, resolution: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    cam = geometry.scene.camera
    aspect = resolution[0] / resolution[1]
    view = look_at(cam.position, cam.target, cam.up)
    proj = perspective(vertical_fov(cam.fov, cam.fov_axis, aspect), aspect, cam.near, cam.far)
    return view, proj


def gl_matrix(m: np.ndarray) -> bytes:
    """numpy matrices are row-major; GLSL reads column-major."""
    return np.ascontiguousarray(m.T, dtype="f4").tobytes()


LIGHT_UNIFORMS = {
    "light.position", "light.direction", "light.intensity", "light.cutoff", "light.beam_width",
    "light.cos_cutoff", "light.cos_beam_width",
}
LIGHTING_UNIFORMS = LIGHT_UNIFORMS | {
    "g_albedo_tex", "g_normal_tex", "g_position_tex", "g_specular_tex", "camera_position",
    "shadow_map", "light_view_proj", "shadow_texel", "shadow_texel_size", "light", "min_roughness",
}

# The lighting pass: a shading variant defines spot_radiance, a shadows variant shadow_visibility.
# Its sources end with the pipeline's metallic-roughness BRDF (called per pixel where the G-buffer holds a
# metallic-roughness material), so every variant's frame shades glTF materials the same way.
METALLIC_ROUGHNESS = HERE / "metallic_roughness.glsl"
LIGHTING = FrameShader(
    "lighting pass", (HERE / "lighting.frag", METALLIC_ROUGHNESS),
    hooks=(Hook("vec3 spot_radiance(Surface s, SpotLight L)"), Hook("float shadow_visibility(Surface s, SpotLight L)")),
    host_uniforms=frozenset(LIGHTING_UNIFORMS))
GBUFFER_PASS = FrameShader(
    "deferred G-buffer pass", (HERE / "gbuffer.frag",), vertex=HERE / "gbuffer.vert",
    host_uniforms=frozenset({"view_proj", "camera_position", "camera_forward", "albedo", "has_albedo_map",
                             "albedo_map", "specular", "exponent", "object_id", "alpha_cutoff"}))
SHADOW_PASS = FrameShader("deferred shadow-map pass", (HERE / "shadow_map.frag",), vertex=HERE / "shadow_map.vert",
                          host_uniforms=frozenset({"light_view_proj", "albedo_map", "alpha_cutoff", "albedo_uv"}))
# The G-buffer pass of metallic-roughness materials: one sampler, flag and uv matrix (``SLOT_map``,
# ``has_SLOT_map``, ``SLOT_uv``) per texture slot, the material's own values where a slot has no texture.
GBUFFER_MR_UNIFORMS = frozenset({
    "view_proj", "camera_position", "camera_forward", "object_id", "alpha_cutoff", "base_color", "metallic",
    "roughness", "normal_scale", "emissive",
    *(f"{prefix}{slot}{suffix}" for slot in TEXTURE_SLOTS for prefix, suffix in (("", "_map"), ("has_", "_map"),
                                                                                  ("", "_uv"))),
})
GBUFFER_MR_PASS = FrameShader("deferred G-buffer pass, metallic-roughness", (HERE / "gbuffer_mr.frag",),
                              vertex=HERE / "gbuffer_mr.vert", host_uniforms=GBUFFER_MR_UNIFORMS)
# The same passes with the alpha test (``#define ALPHA_TEST``), for alpha-tested materials only: a shader that
# may discard costs every fragment its early depth test, which a software rasterizer feels the most.
ALPHA_TEST = HERE / "alpha_test.glsl"
GBUFFER_ALPHA_PASS = FrameShader("deferred G-buffer pass, alpha-tested", (ALPHA_TEST, HERE / "gbuffer.frag"),
                                 vertex=HERE / "gbuffer.vert", host_uniforms=GBUFFER_PASS.host_uniforms)
SHADOW_ALPHA_PASS = FrameShader("deferred shadow-map pass, alpha-tested", (ALPHA_TEST, HERE / "shadow_map.frag"),
                                vertex=HERE / "shadow_map.vert", host_uniforms=SHADOW_PASS.host_uniforms)
GBUFFER_MR_ALPHA_PASS = FrameShader("deferred G-buffer pass, metallic-roughness, alpha-tested",
                                    (ALPHA_TEST, HERE / "gbuffer_mr.frag"), vertex=HERE / "gbuffer_mr.vert",
                                    host_uniforms=GBUFFER_MR_UNIFORMS)
AMBIENT_PASS = FrameShader("deferred ambient pass", (HERE / "ambient.frag",),
                           host_uniforms=frozenset({"g_albedo_tex", "ambient_radiance"}))
EMISSION_PASS = FrameShader("deferred emission pass", (HERE / "emission.frag",),
                            host_uniforms=frozenset({"g_albedo_tex", "g_emission_tex"}))
RESOLVE_PASS = FrameShader("supersample resolve", (HERE / "resolve.frag",), host_uniforms=frozenset({"hdr_tex", "factor"}))
# BLEND materials (glTF's alphaMode BLEND): a forward pass after the opaque lighting (blend_forward.frag), made
# from the frame in use (its lighting.frag and BRDF, its shadow_visibility: forward_frame), and the composite
# of its layers over the opaque frame (blend_composite.frag).
BLEND_FORWARD_DEFINE = HERE / "blend_forward_define.glsl"
BLEND_FORWARD = HERE / "blend_forward.frag"
BLEND_FORWARD_UNIFORMS = (LIGHTING_UNIFORMS | GBUFFER_MR_UNIFORMS
                          | {"base_alpha", "ambient_pass", "ambient_radiance"}) - {"object_id", "alpha_cutoff",
                                                                                  "camera_forward"}
BLEND_COMPOSITE_PASS = FrameShader("BLEND composite", (HERE / "blend_composite.frag",),
                                   host_uniforms=frozenset({"blend_tex"}))
BLEND_RESET_PASS = FrameShader("BLEND coverage reset", (HERE / "blend_reset.frag",))
BLEND_MASK_PASS = FrameShader("BLEND layers for the interior mask", (HERE / "blend_mask.frag",),
                              vertex=HERE / "gbuffer_mr.vert", host_uniforms=GBUFFER_MR_UNIFORMS | {"base_alpha"})


def forward_frame(frame: FrameShader) -> FrameShader:
    """The forward pass of BLEND materials that goes with the lighting frame ``frame`` (:data:`LIGHTING`
    with its hooks bound or left to a variant): the same lighting.frag and BRDF sources, and the same
    ``shadow_visibility`` (bound, or the variant's when the frame leaves it open)."""
    import dataclasses

    hook = next(h for h in frame.hooks if h.name == "shadow_visibility")
    return dataclasses.replace(
        frame, label=f"{frame.label}, BLEND forward pass",
        fragment=(BLEND_FORWARD_DEFINE, *frame.fragment, BLEND_FORWARD),
        hooks=(hook,), bound=tuple(b for b in frame.bound if b.hook == "shadow_visibility"),
        vertex=HERE / "gbuffer_mr.vert", host_uniforms=frozenset(BLEND_FORWARD_UNIFORMS))

# The pipeline's own hook implementations: its standard BRDF and shadow filter (the shading and shadows
# effects declare them as their variants blinn_phong and pcf), and no shadows at all.
BLINN_PHONG = HERE / "blinn_phong.glsl"
PCF = HERE / "pcf.glsl"
# Offsets in shadow-map texels at the surface (shadow_texel_world() in lighting.frag): the same relative
# bias at 1 cm and at 100 m, where a bias in metres leaks light at one scale and shows acne at the other.
# PCF's taps reach radius + 1 texels (bilinear) from the lookup, so its offsets clear that footprint.
PCF_DEFAULTS = {"normal_offset": 2.0, "depth_bias": 2.0, "radius": 1}
UNSHADOWED = HERE / "unshadowed.glsl"

UNSHADOWED_LIGHTING = LIGHTING.bind("shadow_visibility", UNSHADOWED)  # for a shading variant
BLINN_PHONG_LIGHTING = LIGHTING.bind("spot_radiance", BLINN_PHONG)  # for a shadows variant
LIT_LIGHTING = BLINN_PHONG_LIGHTING.bind("shadow_visibility", PCF, PCF_DEFAULTS)  # the lit frame


GL_LINEAR_MIPMAP_LINEAR, GL_LINEAR = 0x2703, 0x2601
ANISOTROPY = 16.0
IDENTITY_UV = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def uv_matrix_bytes(rows) -> bytes:
    """A texture's uv_matrix (two rows of the 3x3 matrix applied to (u, v, 1)) as a GLSL ``mat2x3``, whose
    columns are those rows: ``vec3(uv, 1.0) * M`` is then M (u, v, 1)."""
    return np.asarray(rows, dtype="f4").reshape(2, 3).tobytes()


def upload_texture(ctx, tex):
    """A material's texture as the G-buffer samples it: linear RGB and alpha (1 where it has none),
    mipmapped by GL (box-filtered in linear light), trilinear and anisotropic; the alpha test reads level 0
    bilinearly, as Mitsuba's bitmap does (``gbuffer.frag``).

    A texture of float32 texels goes up as float32. One holding its image's 8-bit samples
    (:attr:`~fxval.scene.textures.Texture.compact`) goes up at 8 bits where they are linear (RGBA8: GL reads
    code / 255 exactly at level 0; its mip levels are stored at 8 bits, within one code of the exact mean on
    llvmpipe) and as half floats, decoded here, where they are sRGB: llvmpipe's SRGB8_ALPHA8 decode is an
    approximation (up to 2.5 % off at dark codes, 0.8 % RMS over the 256 codes, where the reference decodes
    exactly; its mipmap generation does average in linear light), and half floats hold the exact decode to a
    relative 2^-11 at 8 bytes a texel, half of float32's (tests/test_texture_memory.py).
    """
    h, w = tex.shape
    if tex.compact and not tex.srgb:
        image = tex.image
        t = ctx.texture((w, h), image.shape[2], image, alignment=1)
        if image.shape[2] == 4 and not tex.image_alpha:
            t.swizzle = "RGB1"
    elif tex.compact:
        t = ctx.texture((w, h), 4, half_float_rgba(tex), dtype="f2")
    else:
        alpha = tex.alpha if tex.alpha is not None else np.ones((h, w), dtype=np.float32)
        rgba = np.concatenate([tex.texels, alpha[..., None]], axis=2).astype("f4")
        t = ctx.texture((w, h), 4, rgba, dtype="f4")
    t.build_mipmaps()
    t.filter = (GL_LINEAR_MIPMAP_LINEAR, GL_LINEAR)
    t.anisotropy = ANISOTROPY
    t.repeat_x = t.repeat_y = tex.wrap == "repeat"
    return t


def half_float_rgba(tex) -> np.ndarray:
    """A compact sRGB texture's linear RGBA as float16 (H, W, 4): each code decoded exactly
    (:func:`~fxval.scene.textures.code_table`) and rounded once to half; alpha linear, or 1."""
    image = tex.image
    out = np.empty((*image.shape[:2], 4), dtype=np.float16)
    colour = code_table(np.dtype(np.uint8), srgb=True).astype(np.float16)
    for c in range(3):
        np.take(colour, image[..., c], out=out[..., c])
    if tex.image_alpha:
        np.take(code_table(np.dtype(np.uint8), srgb=False).astype(np.float16), image[..., 3], out=out[..., 3])
    else:
        out[..., 3] = 1.0
    return out


class SceneUpload(Owned):
    """A scene's GL textures and vertex and index buffers, which its renderers share (one per resolution
    and supersampling: the G-buffer SSAO reads is a renderer of its own), so that each image is uploaded,
    and held, once per session (:meth:`fxval.gl.GpuSession.acquire`)."""

    def __init__(self, session, geometry: SceneGeometry):
        super().__init__(session, (0, 0))
        ctx = self.ctx
        # One GL texture per image and the way it is read: materials and slots that share an image (and a wrap)
        # share it; the uv transform is each draw's uniform.
        uploaded: dict = {}
        self.textures = {}
        for name, tex in geometry.textures.items():
            key = (("image", id(tex.image), tex.srgb, tex.image_alpha, tex.wrap) if tex.compact
                   else ("texels", id(tex)))
            if key not in uploaded:
                uploaded[key] = self.own(upload_texture(ctx, tex))
            self.textures[name] = uploaded[key]
        self.buffers, self.has_tangents = [], []
        for mesh in geometry.meshes:
            mat = geometry.material(mesh.material)
            pbr = is_metallic_roughness(mat)
            # A metallic-roughness mesh's tangents (a normal map's frame) follow its uvs in the vertex buffer.
            tangents = pbr and mesh.tangents is not None
            if pbr and not tangents and slot_key(mesh.material, "normal") in geometry.textures:
                # The geometry code gives every normal-mapped mesh its tangents (the file's, or MikkTSpace's).
                self.release()
                raise ValueError(f"mesh '{mesh.name}': material '{mesh.material}' has a normal map but the mesh "
                                 "has no tangents")
            columns = [mesh.positions, mesh.normals, mesh.uvs] + ([mesh.tangents] if tangents else [])
            interleaved = np.hstack(columns).astype("f4")
            self.buffers.append((self.own(ctx.buffer(interleaved.tobytes())),
                                 self.own(ctx.buffer(mesh.indices.astype("u4").tobytes()))))
            self.has_tangents.append(tangents)


class DeferredRenderer(Owned):
    """Renders one scene at one resolution; its GL objects live as long as the renderer (a session
    resource, see :func:`renderer_for`), its programs as long as the session."""

    def __init__(self, session, geometry: SceneGeometry, resolution: tuple[int, int], *, supersample: int = 4,
                 shadow_map_size: int = 2048):
        self.session = session
        self.ctx = session.ctx
        self.geometry = geometry
        self.resolution = resolution
        self.supersample = supersample
        self.ss_size = (resolution[0] * supersample, resolution[1] * supersample)
        self.shadow_map_size = shadow_map_size
        self.view, self.proj = camera_matrices(geometry, resolution)
        cam = geometry.scene.camera
        self.camera_position = np.asarray(cam.position, dtype="f4")
        fwd = np.subtract(cam.target, cam.position)
        self.camera_forward = (fwd / np.linalg.norm(fwd)).astype("f4")
        self.gbuffer_prog = session.program(GBUFFER_PASS)
        self.shadow_prog = session.program(SHADOW_PASS)
        self.gbuffer_alpha_prog = session.program(GBUFFER_ALPHA_PASS)
        self.shadow_alpha_prog = session.program(SHADOW_ALPHA_PASS)
        self.ambient_prog = session.program(AMBIENT_PASS)
        self.resolve_prog = session.program(RESOLVE_PASS)
        materials = [geometry.material(mesh.material) for mesh in geometry.meshes]
        self.metallic_roughness = any(is_metallic_roughness(m) for m in materials)
        # BLEND materials: drawn only by the forward pass (not into the G-buffer nor the shadow maps); its
        # target and passes exist only where some material blends.
        self.blends = any(is_metallic_roughness(m) and m.blends for m in materials)
        if self.blends:
            self.blend_composite_prog = session.program(BLEND_COMPOSITE_PASS)
            self.blend_reset_prog = session.program(BLEND_RESET_PASS)
        self._forward_vaos: dict = {}
        # Emission's target and pass exist only where some material emits (glTF's emissive).
        self.emits = any(is_metallic_roughness(m) and m.emits for m in materials)
        if self.metallic_roughness:
            self.gbuffer_mr_prog = session.program(GBUFFER_MR_PASS)
            self.gbuffer_mr_alpha_prog = session.program(GBUFFER_MR_ALPHA_PASS)
        if self.emits:
            self.emission_prog = session.program(EMISSION_PASS)
        self._upload_meshes()
        self._allocate_targets()

    # ---- resources -------------------------------------------------------------------------------
    def _upload_meshes(self) -> None:
        ctx = self.ctx
        self._upload_key = ("deferred scene", self.geometry.digest)
        upload = self.session.acquire(self._upload_key, lambda: SceneUpload(self.session, self.geometry))
        self.textures = upload.textures
        self.draws, self.blend_draws = [], []
        for index, mesh in enumerate(self.geometry.meshes):
            mat = self.geometry.material(mesh.material)
            pbr = is_metallic_roughness(mat)
            tangents = upload.has_tangents[index]
            vbo, ibo = upload.buffers[index]
            if pbr and mat.blends:  # the forward pass's vertex arrays are made per program (_forward_vao)
                self.blend_draws.append((index + 1, mesh, mat, vbo, ibo, tangents))
                continue
            tested = self._alpha_tested(mesh, mat)
            if pbr:
                program = self.gbuffer_mr_alpha_prog if tested else self.gbuffer_mr_prog
            else:
                program = self.gbuffer_alpha_prog if tested else self.gbuffer_prog
            attributes = (vbo, "3f 3f 2f 4f", "in_position", "in_normal", "in_uv", "in_tangent") if tangents else (
                vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv")
            vao = self.own(ctx.vertex_array(program, [attributes], index_buffer=ibo, index_element_size=4))
            rest = "16x" if tangents else ""
            shadow_vao = self.own(ctx.vertex_array(
                self.shadow_alpha_prog if tested else self.shadow_prog,
                [(vbo, f"3f 12x 2f {rest}".strip(), "in_position", "in_uv") if tested
                 else (vbo, "3f 36x" if tangents else "3f 20x", "in_position")],
                index_buffer=ibo, index_element_size=4))
            self.draws.append((index + 1, mesh, mat, vao, shadow_vao))

    def release(self) -> None:
        super().release()
        key = self.__dict__.pop("_upload_key", None)
        if key is not None:  # the scene's textures and buffers go with the last of its renderers
            self.session.give_back(key)

    def _alpha_tested(self, mesh, mat) -> bool:
        tex = self.geometry.textures.get(mesh.material)
        return mat.alpha_cutoff is not None and tex is not None and tex.has_alpha

    def _allocate_targets(self) -> None:
        ctx = self.ctx
        size = self.ss_size
        self.g_textures = self.float_textures(size, 4, 4, 4, 4)
        self.g_depth = self.own(ctx.depth_texture(size))
        self.gbuffer_fbo = self.own(ctx.framebuffer(color_attachments=self.g_textures, depth_attachment=self.g_depth))
        self.g_emission = None
        if self.emits:
            # Location 4 of the metallic-roughness G-buffer pass; Blinn-Phong materials (which emit nothing and
            # write no location 4) are drawn into gbuffer_fbo, which shares the other targets and the depth.
            (self.g_emission,) = self.float_textures(size, 4)
            self.gbuffer_emission_fbo = self.own(ctx.framebuffer(color_attachments=[*self.g_textures, self.g_emission],
                                                                 depth_attachment=self.g_depth))
        (self.hdr_ss,) = self.float_textures(size, 4)
        self.hdr_fbo = self.own(ctx.framebuffer(color_attachments=[self.hdr_ss]))
        if self.blends:
            # The BLEND layers (rgb: their alpha-weighted radiance, a: their coverage), depth-tested against
            # the opaque scene's depth.
            (self.blend_ss,) = self.float_textures(size, 4)
            self.blend_fbo = self.own(ctx.framebuffer(color_attachments=[self.blend_ss], depth_attachment=self.g_depth))
            # Cleared through a framebuffer of its own: a clear of blend_fbo would clear the opaque depth too.
            self.blend_clear_fbo = self.own(ctx.framebuffer(color_attachments=[self.blend_ss]))
        self.hdr = self.own(ctx.texture(self.resolution, 4, dtype="f4"))
        self.resolve_fbo = self.own(ctx.framebuffer(color_attachments=[self.hdr]))
        n = self.shadow_map_size
        # One shadow map, drawn for each light just before that light's lighting pass: the memory held does
        # not grow with the lights (a map per light held at once took 16 MB a light at 2048x2048).
        self.shadow_map = self.own(ctx.depth_texture((n, n)))
        self.shadow_map.compare_func = "<="
        self.shadow_map.filter = (0x2601, 0x2601)  # hardware 2x2 PCF on a sampler2DShadow
        self.shadow_map.repeat_x = self.shadow_map.repeat_y = False
        self.shadow_fbo = self.own(ctx.framebuffer(depth_attachment=self.shadow_map))

    # ---- light frusta ----------------------------------------------------------------------------
    def light_view_proj(self, light) -> np.ndarray:
        lo, hi = self.geometry.bounds
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        far = float(np.max(np.linalg.norm(corners - np.asarray(light.position), axis=1))) * 1.01
        d = np.subtract(light.target, light.position)
        d /= np.linalg.norm(d)
        up = (1.0, 0.0, 0.0) if abs(d[1]) > 0.99 else (0.0, 1.0, 0.0)
        view = look_at(light.position, light.target, up)
        near = far * 1e-3  # relative, so that a 1 cm scene is not clipped (depth precision is relative too)
        return perspective(self.shadow_fov(light), 1.0, near, far) @ view

    def shadow_fov(self, light) -> float:
        """A square frustum whose inscribed cone is the spotlight's cutoff cone (plus a texel of margin)."""
        return min(2 * math.radians(light.cutoff_angle) + 2.0 / self.shadow_map_size, math.radians(179.0))

    def shadow_texel_size(self, light) -> float:
        """The world size of one shadow-map texel at unit depth along the light's axis."""
        return 2.0 * math.tan(self.shadow_fov(light) / 2) / self.shadow_map_size

    # ---- frame -----------------------------------------------------------------------------------
    def _draw_gbuffer(self) -> None:
        ctx = self.ctx
        # Cleared through the framebuffer that holds every target (the emission one too, where there is one).
        cleared = self.gbuffer_emission_fbo if self.emits else self.gbuffer_fbo
        cleared.use()
        cleared.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.gbuffer_fbo.use()
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)  # two-sided
        ctx.disable(ctx.BLEND)
        programs = [self.gbuffer_prog, self.gbuffer_alpha_prog]
        if self.metallic_roughness:
            programs += [self.gbuffer_mr_prog, self.gbuffer_mr_alpha_prog]
        for prog in programs:
            prog["view_proj"].write(gl_matrix(self.proj @ self.view))
            set_uniforms(prog, {"camera_position": tuple(self.camera_position),
                                "camera_forward": tuple(self.camera_forward)})
        for object_id, mesh, mat, vao, _ in self.draws:
            prog = vao.program
            if is_metallic_roughness(mat):
                (self.gbuffer_emission_fbo if self.emits else self.gbuffer_fbo).use()
                self._set_metallic_roughness(prog, mesh, mat, object_id)
                vao.render()
                self.gbuffer_fbo.use()
                continue
            textured = mesh.material in self.textures
            if textured:
                self.textures[mesh.material].use(location=0)
            set_uniforms(prog, {
                "albedo": tuple(mat.albedo) if mat.albedo is not None else (0.0, 0.0, 0.0),
                "has_albedo_map": textured, "albedo_map": 0, "specular": tuple(mat.specular),
                "exponent": float(mat.exponent), "object_id": float(object_id),
                **({"alpha_cutoff": float(mat.alpha_cutoff)} if prog is self.gbuffer_alpha_prog else {}),
            })
            vao.render()

    def _set_metallic_roughness(self, prog, mesh, mat, object_id: int) -> None:
        """The uniforms and texture units of a metallic-roughness material's G-buffer draw (gbuffer_mr.frag)."""
        values = {
            "object_id": float(object_id), "base_color": tuple(mat.base_color), "metallic": float(mat.metallic),
            "roughness": float(mat.roughness), "normal_scale": float(mat.normal_scale),
            "emissive": tuple(mat.emissive),
        }
        if mat.blends:  # the forward pass (blend_forward.frag): its coverage, no object id
            values = {k: v for k, v in values.items() if k != "object_id"}
            values["base_alpha"] = float(mat.base_alpha)
        if prog is self.gbuffer_mr_alpha_prog:
            values["alpha_cutoff"] = float(mat.alpha_cutoff)
        for unit, slot in enumerate(TEXTURE_SLOTS):
            key = slot_key(mesh.material, slot)
            tex = self.geometry.textures.get(key)
            values[f"has_{slot}_map"] = tex is not None
            values[f"{slot}_map"] = unit
            if tex is not None:
                self.textures[key].use(location=unit)
            if f"{slot}_uv" in prog:
                prog[f"{slot}_uv"].write(uv_matrix_bytes(tex.uv_matrix if tex is not None else IDENTITY_UV))
        set_uniforms(prog, values)

    def _draw_shadow_map(self, light_matrix) -> None:
        """The depth of the scene seen from one light, into the shared shadow map."""
        ctx = self.ctx
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND)
        self.shadow_fbo.use()
        self.shadow_fbo.clear(depth=1.0)
        for prog in (self.shadow_prog, self.shadow_alpha_prog):
            prog["light_view_proj"].write(gl_matrix(light_matrix))
        for _, mesh, mat, _, shadow_vao in self.draws:
            if shadow_vao.program is self.shadow_alpha_prog:
                self.textures[mesh.material].use(location=0)
                set_uniforms(self.shadow_alpha_prog, {"albedo_map": 0, "alpha_cutoff": float(mat.alpha_cutoff)})
                # The base colour's KHR_texture_transform (metallic-roughness); Blinn-Phong's uvs are its own.
                rows = self.geometry.textures[mesh.material].uv_matrix if is_metallic_roughness(mat) else IDENTITY_UV
                self.shadow_alpha_prog["albedo_uv"].write(uv_matrix_bytes(rows))
            shadow_vao.render()

    def _clear_lighting(self) -> None:
        self.hdr_fbo.use()
        self.hdr_fbo.clear(0.0, 0.0, 0.0, 0.0)
        if self.blends:
            self.blend_clear_fbo.use()
            self.blend_clear_fbo.clear(0.0, 0.0, 0.0, 0.0)

    # ---- BLEND materials -------------------------------------------------------------------------
    def _forward_vao(self, prog, index: int, vbo, ibo, tangents: bool):
        key = (id(prog), index)
        if key not in self._forward_vaos:
            attributes = (vbo, "3f 3f 2f 4f", "in_position", "in_normal", "in_uv", "in_tangent") if tangents else (
                vbo, "3f 3f 2f", "in_position", "in_normal", "in_uv")
            # skip_errors: the mask pass reads no normal nor tangent (optimised away)
            self._forward_vaos[key] = self.own(self.ctx.vertex_array(prog, [attributes], index_buffer=ibo,
                                                                     index_element_size=4, skip_errors=True))
        return self._forward_vaos[key]

    def blend_layers(self) -> np.ndarray | None:
        """The BLEND layers each sub-sample sees, for the interior mask (H*s, W*s, 4; row 0 at the top; see
        blend_mask.frag), None where no material blends. Drawn over the G-buffer's depth, after a frame."""
        if not self.blends:
            return None
        ctx = self.ctx
        prog = self.session.program(BLEND_MASK_PASS)
        self.blend_clear_fbo.use()
        self.blend_clear_fbo.clear(0.0, 0.0, 0.0, 0.0)
        self.blend_fbo.use()
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        self.blend_fbo.depth_mask = False
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE, ctx.ONE)
        prog["view_proj"].write(gl_matrix(self.proj @ self.view))
        for object_id, mesh, mat, vbo, ibo, tangents in self.blend_draws:
            self._set_metallic_roughness(prog, mesh, mat, object_id)
            set_uniforms(prog, {"object_id": float(object_id)})
            self._forward_vao(prog, object_id, vbo, ibo, tangents).render()
        self.blend_fbo.depth_mask = True
        ctx.disable(ctx.BLEND)
        h, w = self.ss_size[1], self.ss_size[0]
        return flip_rows(np.frombuffer(self.blend_ss.read(), dtype="f4").reshape(h, w, 4)).copy()

    def blend_order(self) -> list:
        """The BLEND meshes nearest the camera first, by the distance of each mesh's bounding-box centre
        (sorted per object; within a mesh, :meth:`_draw_blend` draws the faces towards the camera first)."""
        def distance(draw):
            mesh = draw[1]
            centre = (mesh.positions.min(axis=0) + mesh.positions.max(axis=0)) / 2.0
            return float(np.linalg.norm(centre - self.camera_position))
        return sorted(self.blend_draws, key=distance)

    def _draw_blend(self, prog, params: dict, light=None, light_matrix=None, ambient: bool = False) -> None:
        """One term of every BLEND mesh (a light's, or ambient and emission where ``light`` is None) into the
        layers' target: its coverage is reset to 0 first, then the meshes are drawn nearest first with the
        "under" operator (rgb += (1 - A) alpha L, A += (1 - A) alpha), which weights each mesh by the
        transmittance of those in front of it: the "over" composite of the meshes drawn back to front. Its
        coverage A is the same for every term, and the last term's is what the composite reads."""
        ctx = self.ctx
        fbo = self.blend_fbo
        fbo.use()
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ZERO, ctx.ONE, ctx.ZERO, ctx.ZERO)  # rgb kept, coverage 0
        self.session.draw_fullscreen(self.blend_reset_prog)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        fbo.depth_mask = False
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE_MINUS_DST_ALPHA, ctx.ONE, ctx.ONE_MINUS_DST_ALPHA, ctx.ONE)
        prog["view_proj"].write(gl_matrix(self.proj @ self.view))
        values = {"camera_position": tuple(self.camera_position), "min_roughness": MIN_ROUGHNESS,
                  "ambient_pass": light is None,
                  "ambient_radiance": tuple(self.geometry.scene.ambient.radiance) if ambient else (0.0, 0.0, 0.0)}
        if light is not None:
            self.shadow_map.use(location=len(TEXTURE_SLOTS))
            axis = np.subtract(light.target, light.position)
            axis = axis / np.linalg.norm(axis)
            cutoff, beam = math.radians(light.cutoff_angle), math.radians(light.beam_width)
            values.update({
                "shadow_map": len(TEXTURE_SLOTS), "shadow_texel": (1.0 / self.shadow_map_size,) * 2, **params,
                "light.position": tuple(light.position), "light.direction": tuple(axis),
                "light.intensity": tuple(light.intensity), "light.cutoff": cutoff, "light.beam_width": beam,
                "light.cos_cutoff": math.cos(cutoff), "light.cos_beam_width": math.cos(beam),
                "shadow_texel_size": self.shadow_texel_size(light)})
            if "light_view_proj" in prog:
                prog["light_view_proj"].write(gl_matrix(light_matrix))
        set_uniforms(prog, {k: v for k, v in values.items() if k in prog})
        ctx.enable(ctx.CULL_FACE)
        for object_id, mesh, mat, vbo, ibo, tangents in self.blend_order():
            self._set_metallic_roughness(prog, mesh, mat, object_id)
            vao = self._forward_vao(prog, object_id, vbo, ibo, tangents)
            # Within a mesh: its triangles that face the camera (counter-clockwise on screen) before those that
            # face away, each drawn once: nearest first for a convex closed mesh (whose faces are wound
            # outwards); otherwise in the mesh's own order.
            for culled in ("back", "front"):
                ctx.cull_face = culled
                vao.render()
        ctx.disable(ctx.CULL_FACE)
        ctx.cull_face = "back"
        fbo.depth_mask = True
        ctx.disable(ctx.BLEND)

    def _composite_blend(self) -> None:
        """The BLEND layers over the opaque frame: hdr = C + (1 - A) hdr."""
        ctx = self.ctx
        self.hdr_fbo.use()
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE, ctx.ONE_MINUS_SRC_ALPHA)
        self.blend_ss.use(location=0)
        set_uniforms(self.blend_composite_prog, {"blend_tex": 0})
        self.session.draw_fullscreen(self.blend_composite_prog)
        ctx.disable(ctx.BLEND)

    def _draw_light(self, prog, params: dict, light, light_matrix) -> None:
        """One light's contribution, added to the HDR target (the state is set anew: a shadow map pass may
        have been drawn since the last light)."""
        ctx = self.ctx
        self.hdr_fbo.use()
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE, ctx.ONE)
        for i, t in enumerate(self.g_textures):
            t.use(location=i)
        self.shadow_map.use(location=4)
        axis = np.subtract(light.target, light.position)
        axis = axis / np.linalg.norm(axis)
        cutoff, beam = math.radians(light.cutoff_angle), math.radians(light.beam_width)
        set_uniforms(prog, {"g_albedo_tex": 0, "g_normal_tex": 1, "g_position_tex": 2, "g_specular_tex": 3,
                            "camera_position": tuple(self.camera_position), "shadow_map": 4,
                            "shadow_texel": (1.0 / self.shadow_map_size,) * 2, "min_roughness": MIN_ROUGHNESS,
                            **params})
        set_uniforms(prog, {
            "light.position": tuple(light.position), "light.direction": tuple(axis),
            "light.intensity": tuple(light.intensity), "light.cutoff": cutoff, "light.beam_width": beam,
            "light.cos_cutoff": math.cos(cutoff), "light.cos_beam_width": math.cos(beam),
            "shadow_texel_size": self.shadow_texel_size(light),
        })
        if "light_view_proj" in prog:
            prog["light_view_proj"].write(gl_matrix(light_matrix))
        self.session.fullscreen(prog).render(vertices=3)
        ctx.disable(ctx.BLEND)

    def _draw_ambient(self, ambient: bool) -> None:
        if not (ambient and any(self.geometry.scene.ambient.radiance)):
            return
        ctx = self.ctx
        self.hdr_fbo.use()
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE, ctx.ONE)
        self.g_textures[0].use(location=0)
        set_uniforms(self.ambient_prog, {"g_albedo_tex": 0,
                                         "ambient_radiance": tuple(self.geometry.scene.ambient.radiance)})
        self.session.draw_fullscreen(self.ambient_prog)
        ctx.disable(ctx.BLEND)

    def _draw_emission(self) -> None:
        """Emitted radiance where the camera sees a surface, added once (skipped where nothing emits)."""
        if not self.emits:
            return
        ctx = self.ctx
        self.hdr_fbo.use()
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = (ctx.ONE, ctx.ONE)
        self.g_textures[0].use(location=0)
        self.g_emission.use(location=1)
        set_uniforms(self.emission_prog, {"g_albedo_tex": 0, "g_emission_tex": 1})
        self.session.draw_fullscreen(self.emission_prog)
        ctx.disable(ctx.BLEND)

    def _resolve(self) -> None:
        self.resolve_fbo.use()
        self.hdr_ss.use(location=0)
        set_uniforms(self.resolve_prog, {"hdr_tex": 0, "factor": self.supersample})
        self.session.draw_fullscreen(self.resolve_prog)

    def render(self, prog, params: dict, *, frames: tuple[int, int] = (1, 3), ambient: bool = False,
               shadows: bool = True, frame: FrameShader | None = None, variant=None):
        """Warm-up + timed frames of the lighting program ``prog`` (a :data:`LIGHTING` frame completed, its
        uniform values ``params``); returns (HDR image (H, W, 3), GPU ms per pass).

        A scene with BLEND materials needs the ``frame`` and ``variant`` ``prog`` was built from: its BLEND
        meshes are drawn by that frame's forward pass (:func:`forward_frame`), in every term the opaque frame
        has (each light after its lighting pass, with its shadow map; ambient and emission), and composited
        over the opaque frame before the resolve."""
        forward = None
        if self.blends:
            if frame is None:
                raise ValueError("a scene with BLEND materials renders with the lighting frame its program was "
                                 "built from (render(..., frame=, variant=))")
            fwd = forward_frame(frame)
            forward = self.session.program(fwd, variant if fwd.open_hooks else None)
            forward_params = {k: v for k, v in params.items() if k in forward}
        # Each light's shadow map is drawn just before its lighting pass, into the one shared map; the passes
        # of a name are timed together (one "shadow_maps", one "lighting" time a frame).
        passes = [("gbuffer", self._draw_gbuffer), ("lighting", self._clear_lighting)]
        for light in self.geometry.scene.lights:
            matrix = self.light_view_proj(light)
            if shadows:
                passes.append(("shadow_maps", lambda m=matrix: self._draw_shadow_map(m)))
            passes.append(("lighting", lambda l=light, m=matrix: self._draw_light(prog, params, l, m)))
            if forward is not None:
                passes.append(("lighting", lambda l=light, m=matrix: self._draw_blend(forward, forward_params, l, m)))
        passes.append(("lighting", lambda: self._draw_ambient(ambient)))
        if self.emits:
            passes.append(("lighting", self._draw_emission))
        if forward is not None:
            passes.append(("lighting", lambda: self._draw_blend(forward, forward_params, ambient=ambient)))
            passes.append(("lighting", self._composite_blend))
        passes.append(("resolve", self._resolve))
        timings = self.session.run_frames(frames, passes)
        image = np.frombuffer(self.hdr.read(), dtype="f4").reshape(self.resolution[1], self.resolution[0], 4)
        return flip_rows(image[..., :3]), timings

    def render_gbuffer(self, *, frames: tuple[int, int] = (1, 3)) -> dict[str, float]:
        """Only the G-buffer pass (for effects that start from it); returns its GPU ms."""
        return self.session.run_frames(frames, [("gbuffer", self._draw_gbuffer)])

    def shared_gbuffer(self, frames: tuple[int, int]) -> tuple[dict, dict[str, float]]:
        """The G-buffer's normal/depth target and albedo (read back, read-only) and the pass's GPU ms,
        rendered on the first call for ``frames`` and the same for every later one: the pass draws the
        same geometry from the same camera each time, so every variant that starts from it reads one
        render. Held by the renderer, so it goes when the renderer's targets do."""
        held = self.__dict__.get("_shared_gbuffer")
        if held is None or held[0] != frames:
            timings = self.render_gbuffer(frames=frames)
            albedo = np.ascontiguousarray(self.gbuffer()["albedo"])
            albedo.flags.writeable = False
            held = self._shared_gbuffer = (frames, {"normal_depth": self.normal_depth_texture, "albedo": albedo},
                                           timings)
        return dict(held[1]), dict(held[2])

    @property
    def normal_depth_texture(self):
        """The G-buffer target holding the world normal (xyz, facing the camera) and view depth (w)."""
        return self.g_textures[1]

    def object_ids(self) -> np.ndarray:
        """Object id of every supersample (H*s, W*s), 0 where no surface; row 0 at the top."""
        return np.rint(self.read_target(self.g_textures[0])[..., 3]).astype(np.int32)

    def read_target(self, texture) -> np.ndarray:
        """A supersampled float RGBA target read back, row 0 at the top: read straight into its array and
        turned by a view (each target is 4 x 4 bytes a sub-sample: 59 MB at 640x360, 4x4)."""
        data = np.empty((self.ss_size[1], self.ss_size[0], 4), dtype=np.float32)
        texture.read_into(data)
        return data[::-1]

    def gbuffer(self) -> dict[str, np.ndarray]:
        """The supersampled G-buffer read back (row 0 at the top)."""
        read = [self.read_target(t) for t in self.g_textures]
        # The normal target's length is the normal map's footprint coherence (gbuffer_mr.frag), 1 elsewhere;
        # 0 where no surface. The normal is made unit length in place.
        stored = read[1][..., :3]
        length = np.sqrt(np.sum(stored * stored, axis=-1, dtype=np.float32))
        normal = np.divide(stored, np.where(length > 0, length, np.float32(1.0))[..., None], out=stored)
        out = {"albedo": read[0][..., :3], "normal": normal, "normal_coherence": length, "depth": read[1][..., 3],
               "position": read[2][..., :3], "ids": np.rint(read[0][..., 3]).astype(np.int32),
               # Blinn-Phong: (ks, 0) and the exponent; metallic-roughness: (base colour, 1 + metallic) and
               # the roughness (see gbuffer_mr.frag).
               "specular": read[3], "exponent": read[2][..., 3]}
        if self.blends:  # not G-buffer targets: the BLEND layers in front of it (the interior mask's)
            out["blend"] = self.blend_layers()
        return out


def geometry_mask(ids_ss: np.ndarray, supersample: int) -> np.ndarray:
    """Pixels where any sub-sample sees a surface (the background, an open sky, is left out)."""
    h, w = ids_ss.shape[0] // supersample, ids_ss.shape[1] // supersample
    return ids_ss.reshape(h, supersample, w, supersample).max(axis=(1, 3)) > 0


# Where a surface "breaks" between two adjacent sub-samples: the shading normal turns by more than
# MAX_TURN_DEG (a crease, or a silhouette against another surface), or the step between their positions
# leaves the tangent plane of either by more than MAX_STEP_OUT (sin of the angle between the step and the
# plane: a depth discontinuity). Both are ratios and angles, so the mask does not depend on the scene's
# scale, and it uses no object ids, so it does not depend on how a scene is split into meshes.
# A texture edge (or a uv seam) is a break too: the albedo of adjacent sub-samples differs by more than
# MAX_ALBEDO_STEP of the brighter one. Box-filtering a step with 4x4 fixed samples and with Mitsuba's
# stratified random ones gives different pixel values there, however exact both renderers are.
MAX_TURN_DEG = 25.0
MAX_STEP_OUT = 0.35
MAX_ALBEDO_STEP = 0.15
# A normal map whose texels spread in direction under one sub-sample's lookup (its mip-filtered vector
# shorter than MIN_NORMAL_COHERENCE, Toksvig's measure: 1 - |mean n| is about half the spread's mean square
# angle, here about 8 degrees RMS) is a footprint difference too: GL shades the normalised mean normal, the
# reference the mean of each ray's shading, and shading is not linear in the normal (a highlight, and the
# normalisation itself). A single 8-bit texel's vector is within 0.5 % of unit length, so the bound sees
# only spread, not quantisation. It is a length in texture space: it does not depend on the scene's scale.
MIN_NORMAL_COHERENCE = 0.99


def _adjacent_pairs(shape: tuple[int, int]):
    """Index pairs (a, b) of horizontally and vertically adjacent entries of an (H, W) grid."""
    for axis in (0, 1):
        a, b = [slice(None)] * 2, [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        yield tuple(a), tuple(b)


# The masks below are computed over bands of BAND_ROWS sub-sample rows (each band one row deeper, so the
# vertical pairs across a band's edge are tested too), on each channel as its own contiguous plane: numpy
# is slow on an innermost axis of 3 and on temporaries that leave the CPU cache, which bands of a few
# rows keep within it. It gives the same bits as the whole-image form: each sub-sample's arithmetic is
# the same float32 operations in the same order (tests/test_accuracy.py checks the masks against that form).
BAND_ROWS = 32


def _in_bands(flags_of, *arrays: np.ndarray) -> np.ndarray:
    """``flags_of(*arrays)``, a boolean (H, W) grid from (H, W, ...) arrays whose flags come from pairs of
    adjacent entries, computed over bands of rows and combined."""
    height = arrays[0].shape[0]
    out = np.zeros(arrays[0].shape[:2], dtype=bool)
    for top in range(0, height, BAND_ROWS):
        band = slice(top, min(top + BAND_ROWS + 1, height))
        out[band] |= flags_of(*(a[band] for a in arrays))
    return out


def _planes(v: np.ndarray) -> list[np.ndarray]:
    """The channels of an (H, W, C) array as C contiguous (H, W) planes."""
    return [np.ascontiguousarray(v[..., c]) for c in range(v.shape[-1])]


def _dot(p: list[np.ndarray], q: list[np.ndarray]) -> np.ndarray:
    # Summed left to right, as np.sum(p * q, axis=-1) sums a 3-vector.
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


def surface_breaks(normal_ss: np.ndarray, position_ss: np.ndarray, covered_ss: np.ndarray) -> np.ndarray:
    """Sub-samples (H*s, W*s) at a break of the surface they see with a 4-neighbour, or that see none."""
    return _in_bands(_surface_breaks, normal_ss, position_ss, covered_ss)


def _surface_breaks(normal_ss: np.ndarray, position_ss: np.ndarray, covered_ss: np.ndarray) -> np.ndarray:
    broken = ~covered_ss
    cos_turn = math.cos(math.radians(MAX_TURN_DEG))
    normal, position = _planes(normal_ss), _planes(position_ss)
    normal_length = np.sqrt(_dot(normal, normal))
    for a, b in _adjacent_pairs(covered_ss.shape):
        na, nb = [c[a] for c in normal], [c[b] for c in normal]
        step = [c[b] - c[a] for c in position]
        length = np.sqrt(_dot(step, step)) + 1e-30
        out_a = np.abs(_dot(na, step)) / length
        out_b = np.abs(_dot(nb, step)) / length
        cos = _dot(na, nb) / (normal_length[a] * normal_length[b] + 1e-30)
        pair = (cos < cos_turn) | (out_a > MAX_STEP_OUT) | (out_b > MAX_STEP_OUT) | ~covered_ss[a] | ~covered_ss[b]
        broken[a] |= pair
        broken[b] |= pair
    return broken


def texture_edges(albedo_ss: np.ndarray) -> np.ndarray:
    """Sub-samples (H*s, W*s) whose albedo differs from a 4-neighbour's by more than MAX_ALBEDO_STEP."""
    return _in_bands(_texture_edges, albedo_ss)


def _texture_edges(albedo_ss: np.ndarray) -> np.ndarray:
    edges = np.zeros(albedo_ss.shape[:2], dtype=bool)
    albedo = _planes(albedo_ss)
    brightest = np.maximum(np.maximum(albedo[0], albedo[1]), albedo[2])
    for a, b in _adjacent_pairs(edges.shape):
        brighter = np.maximum(brightest[a], brightest[b])
        step = [np.abs(c[a] - c[b]) for c in albedo]
        pair = np.maximum(np.maximum(step[0], step[1]), step[2]) > MAX_ALBEDO_STEP * np.maximum(brighter, 1e-3)
        edges[a] |= pair
        edges[b] |= pair
    return edges


def material_edges(gbuffer: dict) -> np.ndarray | None:
    """Sub-samples (H*s, W*s) at a step of a metallic-roughness material's base colour, or of its metallic or
    roughness (:func:`texture_edges` of each), which its albedo (c_diff, 0 on a metal) need not show; None
    where no sub-sample sees such a material (a Blinn-Phong scene's mask is the albedo's alone)."""
    spec = gbuffer.get("specular")
    if spec is None:
        return None
    pbr = spec[..., 3] >= 1.0
    if not pbr.any():
        return None
    edges = texture_edges(np.where(pbr[..., None], spec[..., :3], np.float32(0.0)))
    # Metallic mixes two lobes linearly, so its step counts on the full range (an 8-bit texture's 1/255
    # around 0 is no edge); roughness's is relative to the roughness, no finer than the clamp.
    for value, floor in ((spec[..., 3] - np.float32(1.0), 1.0), (gbuffer["exponent"], MIN_ROUGHNESS)):
        edges |= parameter_steps(np.where(pbr, value, np.float32(0.0)), floor=floor)
    return edges


def parameter_steps(value_ss: np.ndarray, *, floor: float) -> np.ndarray:
    """Sub-samples (H*s, W*s) whose scalar material parameter differs from a 4-neighbour's by more than
    MAX_ALBEDO_STEP times the larger of the two values, or of ``floor`` where both are below it."""
    return _in_bands(functools.partial(_parameter_steps, floor=np.float32(floor)), value_ss)


def _parameter_steps(value: np.ndarray, *, floor: np.float32) -> np.ndarray:
    edges = np.zeros(value.shape, dtype=bool)
    for a, b in _adjacent_pairs(edges.shape):
        pair = np.abs(value[a] - value[b]) > MAX_ALBEDO_STEP * np.maximum(np.maximum(value[a], value[b]), floor)
        edges[a] |= pair
        edges[b] |= pair
    return edges


def normal_map_spreads(coherence_ss: np.ndarray) -> np.ndarray:
    """Sub-samples (H*s, W*s) whose normal-map lookup averaged texels of spread directions.

    Parameters
    ----------
    coherence_ss : numpy.ndarray
        The G-buffer's ``normal_coherence`` (H*s, W*s): the length of each sub-sample's mip-filtered
        tangent-space normal-map vector, 1 where its material has no normal map, 0 where no surface.

    Returns
    -------
    numpy.ndarray
        Boolean (H*s, W*s), true where a surface's coherence is below :data:`MIN_NORMAL_COHERENCE`.
    """
    return (coherence_ss > 0) & (coherence_ss < np.float32(MIN_NORMAL_COHERENCE))


def blend_silhouettes(ids_ss: np.ndarray) -> np.ndarray:
    """Sub-samples (H*s, W*s) where the BLEND layers in front (the sum of their object ids) differ from a
    4-neighbour's: a layer's silhouette, a step of the composite however smooth the surface behind."""
    out = np.zeros(ids_ss.shape, dtype=bool)
    for a, b in _adjacent_pairs(ids_ss.shape):
        pair = ids_ss[a] != ids_ss[b]
        out[a] |= pair
        out[b] |= pair
    return out


def interior_mask(gbuffer: dict, supersample: int) -> np.ndarray:
    """Pixels on smooth, continuous surface: no sub-sample of the pixel or of its 8 neighbours is at a
    break of the surface (:func:`surface_breaks`: a silhouette, a depth discontinuity, a crease, the
    background) or looks up a normal map's texels of spread directions, which its filtered lookup
    averaged (:func:`normal_map_spreads`, where ``gbuffer`` has ``normal_coherence``), and no sub-sample
    of the pixel itself is at a texture edge (:func:`texture_edges`; for metallic-roughness materials
    also of base colour, metallic and roughness, :func:`material_edges`).

    BLEND layers (``gbuffer["blend"]``, where some material blends) add their silhouettes to the breaks and
    their alpha x base colour's steps to the texture edges.

    This is the mask of exactness checks: across a break the two renderers integrate the same footprint
    with different sample patterns, which is footprint noise, not a shading difference. It is computed
    from per-pixel geometry only (``gbuffer``: the supersampled ``normal``, ``position``, ``albedo``,
    ``normal_coherence`` and ``ids`` of :meth:`DeferredRenderer.gbuffer`, ids only for coverage), so one
    mesh or the same surface cut into a hundred gives one mask, and it does not depend on the scene's scale.
    """
    s = supersample

    def per_pixel(sub: np.ndarray) -> np.ndarray:
        h, w = sub.shape[0] // s, sub.shape[1] // s
        return sub.reshape(h, s, w, s).any(axis=(1, 3))

    bad = per_pixel(surface_breaks(gbuffer["normal"], gbuffer["position"], gbuffer["ids"] > 0))
    layers = gbuffer.get("blend")  # BLEND layers in front (DeferredRenderer.blend_layers): theirs are breaks too
    if layers is not None:
        bad |= per_pixel(blend_silhouettes(layers[..., 3]))
    coherence = gbuffer.get("normal_coherence")
    if coherence is not None:
        # As large an error as a break's (tens of percent at a highlight), so its neighbours go too: their
        # comparison windows (SSIM's 7x7) would see it.
        bad |= per_pixel(normal_map_spreads(coherence))
    h, w = bad.shape
    padded = np.pad(bad, 1, constant_values=True)
    out = ~per_pixel(texture_edges(gbuffer["albedo"])) if "albedo" in gbuffer else np.ones_like(bad)
    edges = material_edges(gbuffer)
    if edges is not None:
        out &= ~per_pixel(edges)
    if layers is not None:
        out &= ~per_pixel(texture_edges(np.ascontiguousarray(layers[..., :3])))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out &= ~padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
    return out


def renderer_for(session, geometry: SceneGeometry, resolution: tuple[int, int], *, supersample: int = 4,
                 shadow_map_size: int = 2048) -> DeferredRenderer:
    """The session's renderer of (scene, resolution, settings), shared by every variant of every effect."""
    key = ("deferred", geometry.digest, tuple(resolution), supersample, shadow_map_size)
    return session.resource(key, lambda: DeferredRenderer(session, geometry, tuple(resolution),
                                                          supersample=supersample, shadow_map_size=shadow_map_size))


def render_direct(request, frame: FrameShader, *, ambient: bool = False, also_unshadowed: bool = False,
                  shadow_maps: bool | None = None):
    """Direct light of the scene's spotlights through the deferred pipeline: ``frame`` (:data:`LIGHTING`
    with one hook bound) completed by the request's variant, as an effect's output.

    ``also_unshadowed`` adds the same frame without shadow lookups (extras["unshadowed"], one untimed
    frame), from which effects measure visibility. ``shadow_maps``: whether the frame draws its shadow maps
    (None: unless its shadow lookup is bound to the unshadowed one; False for a variant that looks none up).
    """
    gpu = request.gpu
    r = renderer_for(gpu, request.geometry, request.resolution)
    prog = gpu.program(frame, request.variant)
    params = {**frame.bound_params, **frame.uniforms(request.params)}
    extras = {}
    if also_unshadowed:
        unshadowed = LIGHTING.bind("shadow_visibility", UNSHADOWED)
        for b in frame.bound:
            if b.hook != "shadow_visibility":
                unshadowed = unshadowed.bind(b.hook, b.glsl, dict(b.params))
        extras["unshadowed"], _ = r.render(gpu.program(unshadowed), unshadowed.bound_params, frames=(0, 1),
                                           ambient=ambient, shadows=False, frame=unshadowed)
    shadowed = not any(b.glsl == UNSHADOWED for b in frame.bound) if shadow_maps is None else shadow_maps
    image, timings = r.render(prog, params, frames=request.frames, ambient=ambient, shadows=shadowed, frame=frame,
                              variant=request.variant)
    g = r.gbuffer()
    extras.update({"ids_ss": g["ids"], "supersample": np.array(r.supersample),
                   "interior": interior_mask(g, r.supersample)})
    return RealtimeOutput(image=image, timings_ms=timings, extras=extras)


def _mask_spec(name: str, doc: str, compute):
    return MaskSpec(name=name, doc=doc,
                    compute=lambda out, ref: compute(out.extras["ids_ss"], int(out.extras["supersample"])))


def _interior_spec():
    return MaskSpec(name="interior", doc="pixels on smooth, continuous surface: no silhouette, depth step, crease, "
                    "background or minified normal-map detail among the 4x4 sub-samples of the pixel and its 8 "
                    "neighbours",
                    compute=lambda out, ref: out.extras["interior"].astype(bool))


INTERIOR = _interior_spec()


# The deferred pipeline's claim of exactness where it renders direct light alone (the shading and phong
# effects): per pixel, the realtime image is the reference's expectation but for the pipeline's known,
# systematic differences, which this margin covers (0.2% of the pixel's value plus 0.2% of the image's mean;
# fxval.pixeltest). On `calibration` at 640x360 the realtime is 1.8e-4 brighter at the median pixel (p99
# 2.5e-3), where the reference's own noise at draft is 4e-6 to 4e-5 of the value.
DIRECT_SHADING_CLAIM = PixelTest(
    tolerance=0.002,
    why="a 4x4 grid of shading points per pixel where the reference integrates the pixel's footprint, float32 GL "
        "arithmetic and GL's interpolation of vertex normals; where a spotlight's falloff ramps to its cutoff the "
        "two sides differ by a small absolute amount (about 5e-4 of the image's mean on calibration)")
GEOMETRY = _mask_spec("geometry", "pixels where any 4x4 sub-sample sees a surface (the open sky is left out)",
                      geometry_mask)


def _lit_frame(session, geometry, resolution, frames):
    """The direct-lit frame (Blinn-Phong, PCF shadows) and its view depth at each pixel's centre sub-sample
    (0 where no surface), as post-process effects (DoF, bloom) start from."""
    r = renderer_for(session, geometry, resolution)
    image, timings = r.render(session.program(LIT_LIGHTING), LIT_LIGHTING.bound_params, frames=frames,
                              frame=LIT_LIGHTING)
    s = r.supersample
    centre = (slice(s // 2, None, s), slice(s // 2, None, s))
    depth = r.read_target(r.normal_depth_texture)[..., 3][centre]
    depth = np.where(r.object_ids()[centre] > 0, depth, 0.0).astype(np.float32)
    return {"color": image, "depth": depth}, timings


def _gbuffer(session, geometry, resolution, frames):
    """The G-buffer at one sample per pixel: its normal/depth target (a GL texture, world normal facing the
    camera and view depth) and albedo (read back)."""
    r = renderer_for(session, geometry, resolution, supersample=1)
    return r.shared_gbuffer(tuple(frames))


# Every variant of every effect that reads it gets the same lit frame, rendered once per session.
LIT = RealtimeProduct("lit", ("color", "depth"), _lit_frame)
# Not the session's memo: its normal/depth output is a texture of its renderer, so the renderer holds the one
# render every variant reads (DeferredRenderer.shared_gbuffer), and it cannot outlive the texture.
GBUFFER = RealtimeProduct("gbuffer", ("normal_depth", "albedo"), _gbuffer, shared=False)
LIT_COLOR, LIT_DEPTH = FromRealtime(LIT, "color"), FromRealtime(LIT, "depth")
