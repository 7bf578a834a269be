"""Translation of the scene model into a Mitsuba 3 scene dict, and the material model as a Mitsuba BSDF.

Geometry is handed over as the very triangles the rasterizer draws (``fxval.scene.geometry``); lights are
Mitsuba ``spot`` emitters, which *are* the scene model's light model; the camera is a ``perspective`` (or, for
depth of field, ``thinlens``) sensor with a box pixel filter and a float32 film, so each pixel integrates
its whole footprint, as the rasterizer's supersampling does.
"""

from __future__ import annotations

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.scene.geometry import SceneGeometry
from fxval.scene.model import TEXTURE_SLOTS, is_metallic_roughness, slot_key

BSDF_NAME = "fxval_blinn_phong"
PHONG_BSDF_NAME = "fxval_phong"  # the same materials read as reflection-vector Phong
METALLIC_ROUGHNESS_BSDF_NAME = "fxval_metallic_roughness"  # glTF's materials (fxval.scene.model.MetallicRoughness)
_REGISTERED = False


def register_bsdfs() -> None:
    """Register the material model's BSDF plugins (:mod:`fxval.mitsuba_bsdf`) once per process."""
    global _REGISTERED
    if _REGISTERED:
        return
    mi = mitsuba()
    # subclasses of the chosen variant's mi.BSDF
    from fxval.mitsuba_bsdf import BlinnPhongBSDF, MetallicRoughnessBSDF, PhongBSDF

    mi.register_bsdf(BSDF_NAME, lambda props: BlinnPhongBSDF(props))
    mi.register_bsdf(PHONG_BSDF_NAME, lambda props: PhongBSDF(props))
    mi.register_bsdf(METALLIC_ROUGHNESS_BSDF_NAME, lambda props: MetallicRoughnessBSDF(props))
    _REGISTERED = True


_INTEGRATORS: set[str] = set()


def register_integrator(name: str, define) -> None:
    """Register, once per process, the Python integrator class that ``define(mi, dr)`` returns (a subclass
    of the chosen variant's ``mi.SamplingIntegrator``, so it can only be defined once Mitsuba is loaded)
    under ``name``; a scene dict names it as ``{"type": name}``."""
    if name in _INTEGRATORS:
        return
    import drjit as dr

    mi = mitsuba()
    integrator = define(mi, dr)
    mi.register_integrator(name, lambda props: integrator(props))
    _INTEGRATORS.add(name)


def first_surface(scene, ray, active, sampler=None):
    """The first surface ``ray`` hits where the alpha test keeps it, and where there is one.

    BLEND surfaces (:func:`has_blend`): with a ``sampler``, the camera ray stops at one with probability its
    alpha and goes on through it otherwise (stochastic transparency: the mean over a pixel's samples is the
    "over" composite, exactly); without one, it passes through every BLEND surface (what a G-buffer holds:
    the AOVs, ambient occlusion)."""
    si = first_hit(scene, ray, active, has_alpha_test(scene), blend=_blend_mode(scene, sampler))
    return si, active & si.is_valid()


def _blend_mode(scene, sampler):
    """first_hit's ``blend``: None where the scene has no BLEND surface, else the sampler or "skip"."""
    if not has_blend(scene):
        return None
    return "skip" if sampler is None else sampler


IDENTITY_UV = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def bitmap_texture(texels: np.ndarray, wrap: str, uv_matrix=IDENTITY_UV, *, raw: bool = True):
    """A bilinear bitmap texture of ``texels``, sampled at ``uv_matrix`` (u, v, 1) (a Texture's ``uv_matrix``:
    KHR_texture_transform, as Mitsuba's ``to_uv``); ``raw``: the values as they are (float texels, decoded
    once for both renderers, or linear 8-bit samples: code / 255), else 8-bit sRGB samples Mitsuba decodes."""
    mi = mitsuba()
    # Mitsuba's "clamp" is GL's CLAMP_TO_EDGE. Bitmap takes writeable arrays only, and copies what it takes
    # (a shared image is read-only: the copy is passing, the texture keeps its own).
    data = np.ascontiguousarray(texels)
    d = {"type": "bitmap", "bitmap": mi.Bitmap(data if data.flags.writeable else data.copy()), "raw": raw,
         "filter_type": "bilinear", "wrap_mode": wrap}
    rows = tuple(tuple(float(x) for x in row) for row in uv_matrix)
    if rows != IDENTITY_UV:
        d["to_uv"] = mi.ScalarTransform3f([list(rows[0]), list(rows[1]), [0.0, 0.0, 1.0]])
    return mi.load_dict(d)


def texture_plugin(tex, part: str = "colour", shared: dict | None = None):
    """The Mitsuba bitmap texture of a :class:`~fxval.scene.textures.Texture`: its ``part`` "colour" (RGB),
    "red" (channel 0) or "alpha". One holding its image's 8-bit samples
    (:attr:`~fxval.scene.textures.Texture.compact`) stays 8-bit in Mitsuba (its bitmap texture keeps uint8
    data and decodes sRGB per texel before it filters, to float32 precision), and ``shared`` (a dict the
    caller keeps for one scene) holds one plugin per image, part, wrap and uv transform, for every material
    and slot that reads it."""
    key = (("image", id(tex.image)) if tex.compact else ("texels", id(tex)), part, tex.wrap, tex.uv_matrix)
    if shared is not None and key in shared:
        return shared[key][1]
    if tex.compact:
        image = tex.image
        samples = {"colour": image[..., :3], "red": image[..., :1], "alpha": image[..., 3:4]}[part]
        plugin = bitmap_texture(samples, tex.wrap, tex.uv_matrix, raw=part == "alpha" or not tex.srgb)
    else:
        values = {"colour": lambda: tex.texels, "red": lambda: tex.texels[..., :1], "alpha": lambda: tex.alpha[..., None]}
        plugin = bitmap_texture(values[part](), tex.wrap, tex.uv_matrix)
    if shared is not None:
        shared[key] = (tex, plugin)  # the texture too: its id stays its own while the plugin is kept
    return plugin


def _metallic_roughness_bsdf(geometry: SceneGeometry, material_name: str, shared: dict | None = None):
    """The metallic-roughness plugin of a :class:`fxval.scene.model.MetallicRoughness` material, its slots'
    textures read from ``geometry.textures[slot_key(material_name, slot)]`` (factors already applied)."""
    mi = mitsuba()
    mat = geometry.material(material_name)
    textures = {slot: geometry.textures.get(slot_key(material_name, slot)) for slot in TEXTURE_SLOTS}
    base = textures["base_color"]
    d = {"type": METALLIC_ROUGHNESS_BSDF_NAME,
         "base_color": texture_plugin(base, shared=shared) if base is not None else mi.load_dict(
             {"type": "rgb", "value": list(mat.base_color)}),
         "metallic": float(mat.metallic), "roughness": float(mat.roughness),
         "normal_scale": float(mat.normal_scale)}
    if base is not None and base.has_alpha and mat.alpha_cutoff is not None:
        d.update(alpha=texture_plugin(base, "alpha", shared), alpha_cutoff=float(mat.alpha_cutoff))
    if mat.blends:  # coverage: the base colour's alpha (texture alpha x base_alpha, already multiplied)
        d["coverage"] = (texture_plugin(base, "alpha", shared) if base is not None and base.has_alpha else
                         mi.load_dict({"type": "rgb", "value": [float(mat.base_alpha if base is None else 1.0)] * 3}))
    if textures["metallic_roughness"] is not None:
        d["metallic_roughness"] = texture_plugin(textures["metallic_roughness"], shared=shared)
    if textures["normal"] is not None:
        d["normal"] = texture_plugin(textures["normal"], shared=shared)
    if textures["occlusion"] is not None:
        d["occlusion"] = texture_plugin(textures["occlusion"], "red", shared)  # channel 0 only
    if textures["emissive"] is not None:
        d["emissive"] = texture_plugin(textures["emissive"], shared=shared)
    elif any(mat.emissive):
        # "srgb" unbounded: radiance may exceed 1 ("rgb" refuses a reflectance above 1)
        d["emissive"] = mi.load_dict({"type": "srgb", "color": [float(c) for c in mat.emissive], "unbounded": True})
    return mi.load_dict(d)


def material_bsdf(geometry: SceneGeometry, material_name: str, plugin: str = BSDF_NAME, shared: dict | None = None):
    """The plugin of a material: a MetallicRoughness material's own, whatever ``plugin`` (which names the
    Blinn-Phong family's plugin for ``Material``s: BSDF_NAME or PHONG_BSDF_NAME); ``shared``: the textures
    of the scene's materials made so far (:func:`texture_plugin`)."""
    mi = mitsuba()
    mat = geometry.material(material_name)
    if is_metallic_roughness(mat):
        return _metallic_roughness_bsdf(geometry, material_name, shared)
    tex = geometry.textures.get(material_name)
    albedo = texture_plugin(tex, shared=shared) if tex is not None else mi.load_dict(
        {"type": "rgb", "value": list(mat.albedo)})
    d = {"type": plugin, "albedo": albedo, "specular": list(mat.specular), "exponent": float(mat.exponent)}
    if tex is not None and tex.has_alpha and mat.alpha_cutoff is not None:
        d.update(alpha=texture_plugin(tex, "alpha", shared), alpha_cutoff=float(mat.alpha_cutoff))
    return mi.load_dict(d)


OPACITY = "opacity"
BLEND_ALPHA = "blend_alpha"  # a BLEND material's coverage alpha (a fxval BSDF's attribute; -1: it does not blend)
EMISSION = "emission"  # the attribute (eval_attribute_3) of a fxval BSDF's emitted radiance, W/(m^2 sr)
TANGENT = "vertex_tangent"  # the mesh attributes of the tangent frame of a normal map (TriangleMesh.tangents)
TANGENT_SIGN = "vertex_tangent_sign"
# Alpha-tested (or BLEND) surfaces a ray passes through before it counts as a miss that far (the realtime side
# has no limit; a stack of more cut-away or see-through surfaces than this along one ray is taken as opaque).
MAX_ALPHA_LAYERS = 16


def has_alpha_test(scene) -> bool:
    """Whether any shape of a loaded Mitsuba scene has an alpha-tested fxval BSDF."""
    return any(getattr(shape.bsdf(), "alpha", None) is not None for shape in scene.shapes())


def has_blend(scene) -> bool:
    """Whether any shape of a loaded Mitsuba scene has a BLEND material (decided once per scene: scenes
    without one trace exactly as before)."""
    return any(getattr(shape.bsdf(), "coverage", None) is not None for shape in scene.shapes())


def has_emission(scene) -> bool:
    """Whether any shape of a loaded Mitsuba scene has a fxval BSDF that emits (a metallic-roughness
    material's ``emissive``)."""
    return any(getattr(shape.bsdf(), "emissive", None) is not None for shape in scene.shapes())


def emission(si, ray, active):
    """The radiance the first surface ``si`` emits towards the ray's origin (0 where none)."""
    return si.bsdf(ray).eval_attribute_3(EMISSION, si, active)


def _cut_away(si, ray, active, masked: bool = True, blend=None):
    """Where the ray goes on through the surface it hit: the alpha test cuts it away (``masked``), or it is
    a BLEND surface (``blend``: "skip", every one; a sampler, with probability 1 - alpha; None: none)."""
    valid = active & si.is_valid()
    cut = valid & (si.bsdf(ray).eval_attribute_1(OPACITY, si, valid) < 0.5) if masked else mitsuba().Bool(False)
    if blend is not None:
        alpha = si.bsdf(ray).eval_attribute_1(BLEND_ALPHA, si, valid)
        through = alpha >= 0.0  # a BLEND surface
        if not isinstance(blend, str):
            through &= blend.next_1d(valid) >= alpha  # stops with probability alpha
        cut |= valid & through
    return cut


def first_hit(scene, ray, active, masked: bool, blend=None):
    """``scene.ray_intersect`` that passes through surfaces the alpha test cuts away (``masked``: the scene
    has such surfaces, :func:`has_alpha_test`) and through BLEND surfaces as ``blend`` says (None: the scene
    has none; "skip": through every one; a sampler: through each with probability 1 - its alpha); else the
    plain intersection."""
    import drjit as dr

    si = scene.ray_intersect(ray, active)
    if not masked and blend is None:
        return si
    if blend is None or isinstance(blend, str):
        # One symbolic loop: the render stays one kernel, with no wavefront of surface interactions held
        # in memory for each layer.
        def passes_through(si, cut, layer):
            return cut & (layer < MAX_ALPHA_LAYERS)

        def next_layer(si, cut, layer):
            nxt = scene.ray_intersect(si.spawn_ray(ray.d), cut)
            si = dr.select(cut, nxt, si)
            return si, _cut_away(si, ray, cut, masked, blend), layer + 1

        first = _cut_away(si, ray, mitsuba().Bool(active), masked, blend)
        si, _, _ = dr.while_loop((si, first, mitsuba().UInt32(0)), passes_through, next_layer,
                                 labels=("si", "cut", "layer"), label="fxval.first_hit")
        return si
    # A stochastic BLEND draws from the sampler at each layer: evaluated layer by layer, so that every ray
    # draws the same number of samples whichever layer it stops at.
    pending = mitsuba().Bool(active)  # rays not yet stopped (a BLEND surface's draw is made once per hit)
    for _ in range(MAX_ALPHA_LAYERS):
        cut = _cut_away(si, ray, pending, masked, blend)
        if not dr.any(cut):
            break
        nxt = scene.ray_intersect(si.spawn_ray(ray.d), cut)
        si = dr.select(cut, nxt, si)
        pending = cut
    return si


def occluded(scene, ray, active, masked: bool, blend: bool = False):
    """``scene.ray_test`` through the alpha test (``masked``) and through every BLEND surface (``blend``:
    the scene has some, :func:`has_blend`; they cast no shadow and occlude no AO ray): occluded when an
    opaque surface lies within ``ray.maxt``."""
    import drjit as dr

    if not masked and not blend:
        return scene.ray_test(ray, active)
    mi = mitsuba()

    def more(hit, pending, r, layer):
        return pending & (layer < MAX_ALPHA_LAYERS)

    def next_layer(hit, pending, r, layer):
        si = scene.ray_intersect(r, pending)
        valid = pending & si.is_valid()
        cut = _cut_away(si, r, valid, masked, "skip" if blend else None)
        hit |= valid & ~cut
        nxt = si.spawn_ray(r.d)
        nxt.maxt = r.maxt - si.t
        return hit, cut, dr.select(cut, nxt, r), layer + 1

    # One symbolic loop (see first_hit); a ray still pending after MAX_ALPHA_LAYERS counts as occluded.
    hit, pending, _, _ = dr.while_loop((mi.Bool(False), mi.Bool(active), mi.Ray3f(ray), mi.UInt32(0)), more,
                                       next_layer, labels=("hit", "pending", "ray", "layer"),
                                       label="fxval.occluded")
    return hit | pending


def mesh_shape(geometry: SceneGeometry, tri, bsdf):
    mi = mitsuba()
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh(
        tri.name,
        vertex_count=len(tri.positions),
        face_count=len(tri.indices),
        props=props,
        has_vertex_normals=True,
        has_vertex_texcoords=True,
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(tri.positions.ravel())
    params["vertex_normals"] = mi.Float(tri.normals.ravel())
    params["vertex_texcoords"] = mi.Float(tri.uvs.ravel())
    params["faces"] = mi.UInt32(tri.indices.ravel())
    params.update()
    if tri.tangents is not None:  # the tangent frame of a normal map: xyz, and w the bitangent's sign
        tangents = np.asarray(tri.tangents, dtype=np.float32)
        mesh.add_attribute(TANGENT, 3, mi.Float(np.ascontiguousarray(tangents[:, :3]).ravel()))
        mesh.add_attribute(TANGENT_SIGN, 1, mi.Float(np.ascontiguousarray(tangents[:, 3])))
        if getattr(bsdf, "normal", None) is not None:  # a normal-mapped metallic-roughness material
            bsdf.add_tangents(mesh, tri.positions, tri.indices, tangents)
    return mesh


def sensor_dict(geometry: SceneGeometry, resolution: tuple[int, int], *, seed: int, thin_lens: bool = False) -> dict:
    mi = mitsuba()
    cam = geometry.scene.camera
    sensor = {
        "type": "thinlens" if thin_lens else "perspective",
        "fov": float(cam.fov),
        "fov_axis": cam.fov_axis,
        "near_clip": float(cam.near),
        "far_clip": float(cam.far),
        "to_world": mi.ScalarTransform4f().look_at(
            origin=list(cam.position), target=list(cam.target), up=list(cam.up)
        ),
        "film": {
            "type": "hdrfilm",
            "width": int(resolution[0]),
            "height": int(resolution[1]),
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
            "component_format": "float32",
        },
        "sampler": {"type": "multijitter", "seed": int(seed)},  # stratified: the footprint converges fast
    }
    if thin_lens:
        sensor["aperture_radius"] = float(cam.aperture_radius)
        sensor["focus_distance"] = float(cam.focus_distance)
    return sensor


def light_dicts(geometry: SceneGeometry) -> dict:
    mi = mitsuba()
    out = {}
    # Keys by index: Mitsuba reserves '.' in object keys (a Blender name like 'Spot.001' would be refused);
    # the user's name stays in the scene model, for messages.
    for i, light in enumerate(geometry.scene.lights):
        out[f"light_{i}"] = {
            "type": "spot",
            "intensity": {"type": "rgb", "value": list(light.intensity)},
            "cutoff_angle": float(light.cutoff_angle),
            "beam_width": float(light.beam_width),
            "to_world": mi.ScalarTransform4f().look_at(
                origin=list(light.position), target=list(light.target), up=_any_up(light)
            ),
        }
    return out


def _any_up(light) -> list[float]:
    d = np.subtract(light.target, light.position)
    d = d / np.linalg.norm(d)
    return [1.0, 0.0, 0.0] if abs(d[1]) > 0.99 else [0.0, 1.0, 0.0]


def scene_dict(
    geometry: SceneGeometry,
    resolution: tuple[int, int],
    *,
    seed: int,
    integrator: dict,
    lights: bool = True,
    ambient: bool = False,
    thin_lens: bool = False,
    bsdf: str = BSDF_NAME,  # the materials' plugin: BSDF_NAME, or PHONG_BSDF_NAME (the same read as Phong)
) -> dict:
    """The Mitsuba scene dict of ``geometry`` as seen by the scene camera at ``resolution``."""
    register_bsdfs()
    shared: dict = {}  # one Mitsuba texture per image, however many materials read it
    bsdfs = {name: material_bsdf(geometry, name, bsdf, shared)
             for name in sorted({tri.material for tri in geometry.meshes})}
    d: dict = {
        "type": "scene",
        "integrator": integrator,
        "sensor": sensor_dict(geometry, resolution, seed=seed, thin_lens=thin_lens),
    }
    for i, tri in enumerate(geometry.meshes):
        d[f"mesh_{i}"] = mesh_shape(geometry, tri, bsdfs[tri.material])
    if lights:
        d.update(light_dicts(geometry))
    if ambient and any(geometry.scene.ambient.radiance):
        d["ambient"] = {"type": "constant", "radiance": {"type": "rgb", "value": list(geometry.scene.ambient.radiance)}}
    return d


AOV_INTEGRATOR = "fxval_pinhole_aovs"


def _pinhole_aovs(mi, dr):
    class PinholeAovs(mi.SamplingIntegrator):
        """Per sample: view depth, shading normal, albedo and 1 for a hit (0 for a miss), as AOVs."""

        def __init__(self, props):
            mi.SamplingIntegrator.__init__(self, props)
            self.origin = mi.Point3f(props["origin"])
            self.forward = mi.Vector3f(props["forward"])

        def sample(self, scene, sampler, ray, medium=None, active=True):
            si, valid = first_surface(scene, ray, active)
            depth = dr.select(valid, dr.dot(si.p - self.origin, self.forward), 0.0)
            n = dr.select(valid, si.sh_frame.n, 0.0)
            albedo = dr.select(valid, si.bsdf(ray).eval_diffuse_reflectance(si, valid), 0.0)
            hit = dr.select(valid, 1.0, 0.0)
            return mi.Spectrum(0.0), valid, [depth, n.x, n.y, n.z, albedo.x, albedo.y, albedo.z, hit]

        def aov_names(self):
            return ["depth", "nx", "ny", "nz", "ar", "ag", "ab", "coverage"]

        def to_string(self):
            return "PinholeAovs[]"

    return PinholeAovs


def render_aovs(geometry: SceneGeometry, resolution: tuple[int, int], *, spp: int = 16, seed: int = 0,
                scene=None) -> dict:
    """Pinhole AOVs: view depth (metres along the camera's forward axis, what a rasterizer's view-space z
    holds; not Mitsuba's ``depth`` AOV, which is the ray distance), world shading normals, albedo, coverage.

    Each is a mean over the pixel's footprint; depth and normal are means over the part of the footprint
    that sees a surface (so a pixel half covered by a small object has that object's depth, not half of
    it); albedo is the footprint mean. Pixels that see no surface have coverage 0 and depth 0.

    ``scene``: a Mitsuba scene of ``geometry`` (:func:`scene_dict`) already loaded, whatever its sensor,
    lights and integrator, rendered with the AOV integrator through the pinhole camera; None: a scene is
    loaded for them (on a large scene, seconds and a copy of every mesh and texture, which a product with
    a scene of its own spares). The images are the same either way.
    """
    mi = mitsuba()
    register_integrator(AOV_INTEGRATOR, _pinhole_aovs)
    cam = geometry.scene.camera
    forward = np.subtract(cam.target, cam.position)
    forward = forward / np.linalg.norm(forward)
    integrator = {"type": AOV_INTEGRATOR, "origin": [float(v) for v in cam.position],
                  "forward": [float(v) for v in forward]}
    if scene is None:
        scene = mi.load_dict(scene_dict(geometry, resolution, seed=seed, integrator=integrator, lights=False))
    pinhole = mi.load_dict(sensor_dict(geometry, resolution, seed=seed))  # its sampler's seed, as its own scene's
    img = np.array(mi.render(scene, spp=spp, seed=seed, integrator=mi.load_dict(integrator), sensor=pinhole),
                   dtype=np.float32)
    raw = img[..., -8:]
    coverage = raw[..., 7]
    inside = np.maximum(coverage, 1e-12)[..., None]
    depth = np.where(coverage > 0, raw[..., 0] / inside[..., 0], 0.0).astype(np.float32)
    normal = np.where(coverage[..., None] > 0, raw[..., 1:4] / inside, 0.0)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    normal = np.where(length > 0, normal / np.maximum(length, 1e-12), 0.0).astype(np.float32)
    return {"depth": depth, "normal": normal, "albedo": raw[..., 4:7].copy(), "coverage": coverage.copy()}
