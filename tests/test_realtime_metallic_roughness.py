"""The realtime side of glTF's metallic-roughness materials against the contract's closed form.

Each test builds a SceneGeometry by hand (one quad in the plane z = 0, seen head-on, under one spotlight),
renders one frame of the ``shading`` effect (``render_direct``), and compares pixels with the BRDF of
:class:`fxval.scene.model.MetallicRoughness` computed here in numpy, independently of the GLSL: at each of
a pixel's 4x4 sub-samples (their world positions from the G-buffer), averaged as the box filter does.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fxval.scene.geometry import SceneGeometry, Texture, TriangleMesh
from fxval.scene.model import MIN_ROUGHNESS, MATERIAL_ADAPTER, Material, slot_key

RES = (48, 48)
SS = 4
LIGHT = {"name": "key", "position": [0.8, 0.6, 1.5], "target": [0.0, 0.0, 0.0], "intensity": [30.0, 27.0, 24.0],
         "cutoff_angle": 70.0, "beam_width": 60.0}
CAMERA = {"position": [0.0, 0.0, 2.5], "target": [0.0, 0.0, 0.0], "fov": 60.0}
_digests = itertools.count()


def quad(name: str, material: str, *, x=(-1.0, 1.0), y=(-1.0, 1.0), z=0.0, normal_z=1.0, tangent=None) -> TriangleMesh:
    """The rectangle x0 <= x <= x1, y0 <= y <= y1 at z; uv = ((x + 1) / 2, (1 - y) / 2) (v = 0 at the top)."""
    (x0, x1), (y0, y1) = x, y
    p = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=np.float32)
    uv = np.stack([(p[:, 0] + 1) / 2, (1 - p[:, 1]) / 2], axis=1).astype(np.float32)
    n = np.tile(np.float32([0, 0, normal_z]), (4, 1))
    t = None if tangent is None else np.tile(np.float32(tangent), (4, 1))
    return TriangleMesh(name, material, p, n, uv, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32), t)


def geometry(materials: dict, meshes, textures=None, *, ambient=(0.0, 0.0, 0.0), light=LIGHT) -> SceneGeometry:
    from fxval.scene.load import scene_from_dict

    scene = scene_from_dict({
        "name": "metallic_roughness_test", "camera": CAMERA, "lights": [light], "ambient": {"radiance": list(ambient)},
        "materials": materials,
        "meshes": [{"name": m.name, "shape": "plane", "material": m.material} for m in meshes],
    }, source="test")
    return SceneGeometry(scene=scene, meshes=tuple(meshes), textures=dict(textures or {}),
                         digest=f"metallic-roughness-test-{next(_digests)}",
                         materials={k: MATERIAL_ADAPTER.validate_python(v) for k, v in materials.items()})


def render(geom: SceneGeometry, *, ambient: bool = False):
    """One frame of the shading effect (no shadows) and the renderer's supersampled G-buffer."""
    from fxval.effects import RealtimeRequest, effect
    from fxval.gl import session
    from fxval.realtime.deferred import UNSHADOWED_LIGHTING, renderer_for, render_direct

    request = RealtimeRequest(geometry=geom, resolution=RES, variant=effect("shading").variant("blinn_phong"),
                              params={}, mode="end_to_end", frames=(0, 1))
    if ambient:
        r = renderer_for(session(), geom, RES)
        prog = session().program(UNSHADOWED_LIGHTING, request.variant)
        image, _ = r.render(prog, {}, frames=(0, 1), ambient=True)
    else:
        image = render_direct(request, UNSHADOWED_LIGHTING).image
    return image, renderer_for(session(), geom, RES).gbuffer()


# ---- the contract, in numpy ------------------------------------------------------------------------------

def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def spot_irradiance(p, n, light=LIGHT):
    """Mitsuba's spot: intensity x falloff (linear in angle) / d^2 x max(n.l, 0); and l."""
    pos, target = np.array(light["position"]), np.array(light["target"])
    axis = _unit(target - pos)
    to_light = pos - p
    d2 = _dot(to_light, to_light)
    l = to_light / np.sqrt(d2)[..., None]
    cutoff, beam = math.radians(light["cutoff_angle"]), math.radians(light["beam_width"])
    angle = np.arccos(np.clip(_dot(-l, axis), -1, 1))
    falloff = np.clip((cutoff - angle) / (cutoff - beam), 0.0, 1.0)
    cos = _dot(n, l)
    e = np.array(light["intensity"]) * (falloff / d2 * np.maximum(cos, 0.0))[..., None]
    return np.where((cos > 0)[..., None], e, 0.0), l


def metallic_roughness(p, n, base, metallic, roughness, light=LIGHT):
    """Reflected radiance of the contract's BRDF (rule 4) at points p with shading normals n (facing the camera)."""
    v = _unit(np.array(CAMERA["position"]) - p)
    e, l = spot_irradiance(p, n, light)
    h = _unit(l + v)
    nl, nv, nh, vh = _dot(n, l), _dot(n, v), _dot(n, h), np.maximum(_dot(v, h), 0.0)
    r = np.maximum(roughness, MIN_ROUGHNESS)
    a2 = (r * r) ** 2
    metallic = np.asarray(metallic)[..., None]
    c_diff = base * (1 - metallic)
    f0 = 0.04 * (1 - metallic) + base * metallic
    f = f0 + (1 - f0) * ((1 - vh) ** 5)[..., None]
    d = a2 / (np.pi * (nh * nh * (a2 - 1) + 1) ** 2)
    vis = 0.5 / (nl * np.sqrt(nv * nv * (1 - a2) + a2) + nv * np.sqrt(nl * nl * (1 - a2) + a2))
    brdf = (1 - f) * c_diff / np.pi + f * (d * vis)[..., None]
    lit = (nl > 0) & (nv > 0)
    return np.where(lit[..., None], brdf * e, 0.0)


def lambert(p, n, albedo):
    e, _ = spot_irradiance(p, n)
    return albedo / np.pi * e


def uv_of(p):
    return np.stack([(p[..., 0] + 1) / 2, (1 - p[..., 1]) / 2], axis=-1)


def transformed(uv, rows):
    m = np.asarray(rows, dtype=np.float64)
    return uv @ m[:, :2].T + m[:, 2]


def per_pixel(values_ss):
    """Sub-sample values (H*s, W*s, ...) box-filtered to pixels."""
    h, w = values_ss.shape[0] // SS, values_ss.shape[1] // SS
    return values_ss.reshape(h, SS, w, SS, *values_ss.shape[2:]).mean(axis=(1, 3))


def covered(g, where=None):
    """Pixels all of whose sub-samples see the quad (and satisfy ``where``, a sub-sample mask)."""
    inside = g["ids"] > 0 if where is None else (g["ids"] > 0) & where
    h, w = inside.shape[0] // SS, inside.shape[1] // SS
    return inside.reshape(h, SS, w, SS).all(axis=(1, 3))


def assert_close(image, expected, mask, rtol=2e-4, min_pixels=100):
    assert mask.sum() >= min_pixels, mask.sum()
    err = np.abs(image[mask] - expected[mask])
    scale = np.maximum(np.abs(expected[mask]), 1e-3 * np.abs(expected[mask]).max())
    worst = float((err / scale).max())
    assert worst < rtol, worst


def constant(value, size=4) -> np.ndarray:
    return np.tile(np.float32(value), (size, size, 1))


QUADRANTS = np.float32([[[0.8, 0.2, 0.1], [0.1, 0.7, 0.2]], [[0.2, 0.3, 0.9], [0.9, 0.8, 0.3]]])  # [row][col]


def quadrant_texture(size=64) -> np.ndarray:
    """Four flat quadrants (row 0 at the top), each QUADRANTS[row][col]."""
    half = size // 2
    return np.repeat(np.repeat(QUADRANTS, half, axis=0), half, axis=1)


def quadrant_of(uv, size=64, margin=2.0):
    """The QUADRANTS colour at uv (repeat wrap), and whether uv is over `margin` texels from every edge."""
    t = (uv % 1.0) * size
    col, row = (t[..., 0] >= size / 2).astype(int), (t[..., 1] >= size / 2).astype(int)
    inner = np.ones(uv.shape[:-1], dtype=bool)
    for k in (0, 1):
        d = np.minimum.reduce([np.abs(t[..., k] - e) for e in (0.0, size / 2, size)])
        inner &= d > margin
    return QUADRANTS[row, col].astype(np.float64), inner


# ---- tests ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("base,metallic,roughness", [((0.8, 0.5, 0.2), 0.0, 0.5), ((0.9, 0.7, 0.3), 1.0, 0.25),
                                                     ((0.3, 0.6, 0.9), 0.4, 0.02)])
def test_an_untextured_quad_is_the_closed_form(base, metallic, roughness):
    mat = {"model": "metallic_roughness", "base_color": list(base), "metallic": metallic, "roughness": roughness}
    image, g = render(geometry({"m": mat}, [quad("q", "m")]))
    p = g["position"].astype(np.float64)
    expected = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), np.array(base), metallic, roughness))
    assert_close(image, expected, covered(g))
    assert image.max() > 0.05  # lit, with a highlight on the metals


def test_metallic_and_roughness_come_from_the_texture_where_the_factors_are_absent():
    """glTF's defaults (metallic and roughness factors 1) with a texture: the texture's blue and green."""
    mr = np.zeros((64, 64, 3), np.float32)
    mr[:, :32] = (0.0, 0.3, 0.9)   # left: metal, fairly smooth
    mr[:, 32:] = (0.0, 0.7, 0.02)  # right: dielectric, rough
    mat = {"model": "metallic_roughness", "base_color": [0.7, 0.6, 0.5],
           "metallic_roughness_texture": {"image": "mr.png"}}
    geom = geometry({"m": mat}, [quad("q", "m")], {slot_key("m", "metallic_roughness"): Texture("mr", mr)})
    image, g = render(geom)
    p = g["position"].astype(np.float64)
    u = uv_of(p)[..., 0] * 64
    left = u < 32
    metallic, roughness = np.where(left, 0.9, 0.02), np.where(left, 0.3, 0.7)
    expected = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), np.array([0.7, 0.6, 0.5]), metallic, roughness))
    inner = np.abs(u - 32) > 2
    assert_close(image, expected, covered(g, inner))
    # The material's own values (metal, roughness 1) would be far off.
    wrong = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), np.array([0.7, 0.6, 0.5]), 1.0, 1.0))
    assert np.abs(image - wrong)[covered(g, inner)].max() > 0.1 * image.max()


@pytest.mark.parametrize("facing", [1.0, -1.0], ids=["front", "back"])
def test_a_normal_map_tilts_the_shading_normal_in_the_tangent_frame(facing):
    """A constant tangent-space normal on the quad: n' = normalize(t c.x + b c.y + n c.z), b = w n x t, the
    tangent made orthogonal to n first; seen from its back (normals away from the camera), n' turns over."""
    c = np.array([0.35, -0.25, 0.9])
    c /= np.linalg.norm(c)
    texel = np.float32((c + 1) / 2)
    scale = 0.8
    tangent = (1.0, 0.0, 0.4, -1.0)  # not orthogonal to n; w < 0 turns the bitangent
    mat = {"model": "metallic_roughness", "base_color": [0.8, 0.8, 0.8], "metallic": 0.0, "roughness": 0.3,
           "normal_texture": {"image": "n.png"}, "normal_scale": scale}
    geom = geometry({"m": mat}, [quad("q", "m", normal_z=facing, tangent=tangent)],
                    {slot_key("m", "normal"): Texture("n", constant(texel))})
    image, g = render(geom)
    n = np.array([0.0, 0.0, facing])
    t_i = np.array(tangent[:3])
    t = _unit(t_i - n * np.dot(n, t_i))
    b = np.sign(tangent[3]) * np.cross(n, t)
    cc = 2.0 * texel.astype(np.float64) - 1.0
    cc[:2] *= scale
    shading = _unit(t * cc[0] + b * cc[1] + n * cc[2])
    if facing < 0:
        shading = -shading  # two-sided: the interpolated normal faces away from the viewer
    p = g["position"].astype(np.float64)
    expected = per_pixel(metallic_roughness(p, shading, np.array([0.8, 0.8, 0.8]), 0.0, 0.3))
    assert_close(image, expected, covered(g))
    # The lobe moved: the flat quad's highlight is elsewhere.
    flat = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), np.array([0.8, 0.8, 0.8]), 0.0, 0.3))
    mask = covered(g)
    lum = lambda im: im.sum(axis=-1)  # noqa: E731
    assert np.argmax(np.where(mask, lum(image), 0)) != np.argmax(np.where(mask, lum(flat), 0))


def test_a_normal_map_tilted_away_from_the_viewer_is_dark_not_turned_over():
    """Rule 3 turns n' over on the interpolated normal only: where the mapped normal faces away from the
    viewer (and the light is behind it too) the BRDF is zero (rule 4), where a turned-over one would be lit."""
    light = {**LIGHT, "position": [-0.6, 0.3, 1.5], "target": [0.5, 0.0, 0.0], "cutoff_angle": 85.0,
             "beam_width": 80.0}
    c = np.array([0.95, 0.0, 0.3])
    c /= np.linalg.norm(c)
    texel = np.float32((c + 1) / 2)
    mat = {"model": "metallic_roughness", "base_color": [0.8, 0.8, 0.8], "metallic": 0.0, "roughness": 0.5,
           "normal_texture": {"image": "n.png"}}
    geom = geometry({"m": mat}, [quad("q", "m", tangent=(1.0, 0.0, 0.0, 1.0))],
                    {slot_key("m", "normal"): Texture("n", constant(texel))}, light=light)
    image, g = render(geom)
    shading = _unit(2.0 * texel.astype(np.float64) - 1.0)  # t = x, b = y, n = z
    p = g["position"].astype(np.float64)
    expected = per_pixel(metallic_roughness(p, shading, np.array([0.8, 0.8, 0.8]), 0.0, 0.5, light))
    mask = covered(g)
    assert_close(image, expected, mask)
    dark = mask & (expected.max(axis=-1) == 0)
    assert dark.sum() > 50 and (mask & (expected.min(axis=-1) > 0)).sum() > 50
    turned = per_pixel(metallic_roughness(p, -shading, np.array([0.8, 0.8, 0.8]), 0.0, 0.5, light))
    assert turned[dark].max() > 0.01


@pytest.mark.parametrize("offset,rotation,scale", [((0.25, 0.0), 0.0, (1.0, 1.0)),
                                                   ((0.1, -0.2), 0.6, (1.5, 0.75))])
def test_a_base_colour_texture_is_sampled_through_its_uv_matrix(offset, rotation, scale):
    """KHR_texture_transform: the texture is read at M (u, v, 1), M the Texture's uv_matrix (rule 1)."""
    from fxval.scene.model import TextureSlot

    slot = TextureSlot(image="q.png", offset=offset, rotation=rotation, scale=scale)
    rows = slot.uv_matrix()
    mat = {"model": "metallic_roughness", "metallic": 0.0, "roughness": 1.0, "base_color_texture": slot.model_dump()}
    geom = geometry({"m": mat}, [quad("q", "m")], {"m": Texture("q", quadrant_texture(), uv_matrix=rows)})
    image, g = render(geom)
    p = g["position"].astype(np.float64)
    base, inner = quadrant_of(transformed(uv_of(p), rows))
    expected = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), base, 0.0, 1.0))
    assert_close(image, expected, covered(g, inner), min_pixels=60)
    # Untransformed, the quadrants would be elsewhere.
    plain, plain_inner = quadrant_of(uv_of(p))
    wrong = per_pixel(metallic_roughness(p, np.array([0, 0, 1.0]), plain, 0.0, 1.0))
    both = covered(g, inner & plain_inner)
    assert np.abs(image - wrong)[both].max() > 0.2 * image[both].max()


@pytest.mark.parametrize("textured", [False, True], ids=["factor", "texture"])
def test_emission_is_added_where_the_camera_sees_the_surface(textured):
    emissive = np.array([0.3, 0.15, 0.05])
    mat = {"model": "metallic_roughness", "base_color": [0.5, 0.5, 0.5], "metallic": 0.0, "roughness": 0.6,
           "emissive": [1.0, 1.0, 1.0] if textured else list(emissive)}
    textures = {}
    if textured:
        mat["emissive_texture"] = {"image": "e.png"}
        textures[slot_key("m", "emissive")] = Texture("e", constant(emissive))
    # A Blinn-Phong quad beside it emits nothing (drawn without the emission target).
    geom = geometry({"m": mat, "plain": {"albedo": [0.5, 0.5, 0.5]}},
                    [quad("q", "m", x=(-1.0, 0.0)), quad("p", "plain", x=(0.0, 1.0))], textures)
    image, g = render(geom)
    p = g["position"].astype(np.float64)
    left = p[..., 0] < 0
    direct = metallic_roughness(p, np.array([0, 0, 1.0]), np.array([0.5, 0.5, 0.5]), 0.0, 0.6) + emissive
    plain = lambert(p, np.array([0, 0, 1.0]), np.array([0.5, 0.5, 0.5]))
    expected = per_pixel(np.where(left[..., None], direct, plain))
    inner = np.abs(p[..., 0]) > 0.05
    assert_close(image, expected, covered(g, inner & left))
    assert_close(image, expected, covered(g, inner & ~left))
    empty = per_pixel((g["ids"] > 0).astype(float)) == 0  # the background emits nothing
    assert empty.sum() > 100 and np.all(image[empty] == 0)


def test_ambient_sees_the_diffuse_colour_times_occlusion():
    """Rule 5: the ambient term's albedo is base (1 - metallic) x occlusion; the direct light ignores occlusion."""
    base, metallic, occlusion = np.array([0.9, 0.6, 0.3]), 0.3, 0.55
    ambient = np.array([0.2, 0.25, 0.3])
    mat = {"model": "metallic_roughness", "base_color": list(base), "metallic": metallic, "roughness": 0.5,
           "occlusion_texture": {"image": "o.png"}}
    occlusion_map = {slot_key("m", "occlusion"): Texture("o", constant((occlusion,) * 3))}
    geom = geometry({"m": mat}, [quad("q", "m")], occlusion_map, ambient=tuple(ambient))
    image, g = render(geom, ambient=True)
    p = g["position"].astype(np.float64)
    direct = metallic_roughness(p, np.array([0, 0, 1.0]), base, metallic, 0.5)
    expected = per_pixel(direct + base * (1 - metallic) * occlusion * ambient)
    assert_close(image, expected, covered(g))
    assert np.allclose(g["albedo"][g["ids"] > 0], base * (1 - metallic) * occlusion, rtol=1e-6)


def test_blinn_phong_beside_metallic_roughness_keeps_its_own_brdf():
    """The lighting pass picks the BRDF per pixel (g_specular.a): a Blinn-Phong quad next to a glTF one."""
    geom = geometry({"m": {"model": "metallic_roughness", "base_color": [0.6, 0.6, 0.6], "metallic": 0.8,
                           "roughness": 0.3},
                     "bp": {"albedo": [0.4, 0.5, 0.6], "specular": [0.2, 0.2, 0.2], "exponent": 20.0}},
                    [quad("q", "m", x=(-1.0, 0.0)), quad("b", "bp", x=(0.0, 1.0))])
    image, g = render(geom)
    p = g["position"].astype(np.float64)
    n = np.array([0, 0, 1.0])
    v = _unit(np.array(CAMERA["position"]) - p)
    e, l = spot_irradiance(p, n)
    h = _unit(l + v)
    bp = (np.array([0.4, 0.5, 0.6]) / np.pi
          + 0.2 * (20.0 + 8) / (8 * np.pi) * (np.maximum(_dot(n, h), 0) ** 20.0)[..., None]) * e
    mr = metallic_roughness(p, n, np.array([0.6, 0.6, 0.6]), 0.8, 0.3)
    left = p[..., 0] < 0
    expected = per_pixel(np.where(left[..., None], mr, bp))
    inner = np.abs(p[..., 0]) > 0.05
    assert_close(image, expected, covered(g, inner & left))
    assert_close(image, expected, covered(g, inner & ~left))
    assert isinstance(geom.material("bp"), Material)


def test_alpha_tested_metallic_roughness_discards_by_the_base_colour_alpha_through_its_uv_matrix():
    """Rule 7: the base colour texture's alpha (level 0, bilinear) >= alpha_cutoff, at the transformed uv."""
    from fxval.scene.model import TextureSlot

    alpha = np.zeros((64, 64), np.float32)
    alpha[:, :32] = 1.0  # the left half of the texture exists
    slot = TextureSlot(image="a.png", offset=(0.5, 0.0))  # ... which the offset moves to the quad's right half
    mat = {"model": "metallic_roughness", "metallic": 0.0, "roughness": 1.0, "base_color_texture": slot.model_dump(),
           "alpha_mode": "MASK", "alpha_cutoff": 0.5}
    geom = geometry({"m": mat}, [quad("q", "m")],
                    {"m": Texture("a", constant((0.5, 0.5, 0.5), 64), alpha=alpha, uv_matrix=slot.uv_matrix())})
    _, g = render(geom)
    p = g["position"]
    seen = g["ids"] > 0
    u = (p[..., 0] + 1) / 2
    assert seen.sum() > 1000
    assert np.all(u[seen] > 0.45)  # only the right half: u + 0.5 wraps onto the texture's opaque left half


def test_shadows_fall_from_the_alpha_tested_part_of_a_metallic_roughness_occluder():
    """The shadow map of meshes with tangents in their vertex buffers, and the alpha test of the shadow pass
    through the base colour's uv matrix: the wall behind a half-cut occluder is dark exactly where the ray to
    the light meets the occluder's opaque half (hard shadows, the shadows effect's frame)."""
    from fxval.effects import RealtimeRequest, effect
    from fxval.realtime.deferred import BLINN_PHONG_LIGHTING, render_direct
    from fxval.scene.model import TextureSlot

    alpha = np.zeros((64, 64), np.float32)
    alpha[:, :32] = 1.0
    slot = TextureSlot(image="a.png", offset=(0.5, 0.0))  # opaque where u + 0.5 wraps to [0, 0.5): x in [0, 0.5]
    flat = np.float32([0.5, 0.5, 1.0])
    geom = geometry(
        {"wall": {"model": "metallic_roughness", "base_color": [0.7, 0.7, 0.7], "metallic": 0.0, "roughness": 0.8,
                  "normal_texture": {"image": "n.png"}},
         "leaf": {"model": "metallic_roughness", "metallic": 0.0, "roughness": 0.8, "alpha_mode": "MASK",
                  "alpha_cutoff": 0.5, "base_color_texture": slot.model_dump()}},
        [quad("wall", "wall", tangent=(1.0, 0.0, 0.0, 1.0)),
         quad("leaf", "leaf", x=(-0.5, 0.5), y=(-0.5, 0.5), z=0.5, tangent=(1.0, 0.0, 0.0, 1.0))],
        {slot_key("wall", "normal"): Texture("n", constant(flat)),
         "leaf": Texture("a", constant((0.4, 0.6, 0.3), 64), alpha=alpha, uv_matrix=slot.uv_matrix())})
    variant = effect("shadows").variant("hard")
    request = RealtimeRequest(geometry=geom, resolution=RES, variant=variant,
                              params={p.name: p.default for p in variant.params}, mode="end_to_end", frames=(0, 1))
    out = render_direct(request, BLINN_PHONG_LIGHTING, also_unshadowed=True)
    from fxval.gl import session
    from fxval.realtime.deferred import renderer_for

    r = renderer_for(session(), geom, RES)
    g = r.gbuffer()
    assert r.draws[1][4].program is r.shadow_alpha_prog and r.draws[0][4].program is r.shadow_prog
    p = g["position"].astype(np.float64)
    q = p + (np.array(LIGHT["position"]) - p) * (0.5 / LIGHT["position"][2])  # the ray's point at z = 0.5
    inside = np.minimum.reduce([q[..., 0], 0.5 - q[..., 0], q[..., 1] + 0.5, 0.5 - q[..., 1]])
    wall = g["ids"] == 1
    shadowed, lit = covered(g, wall & (inside > 0.03)), covered(g, wall & (inside < -0.03))
    assert shadowed.sum() > 30 and lit.sum() > 200, (shadowed.sum(), lit.sum())
    unshadowed = out.extras["unshadowed"]
    assert unshadowed[shadowed].min() > 0.01
    assert np.all(out.image[shadowed] == 0)
    assert np.array_equal(out.image[lit], unshadowed[lit])


def test_the_interior_mask_leaves_out_steps_of_roughness_and_of_a_metals_base_colour():
    """A roughness step and a metal's base colour step leave c_diff (the albedo) flat, yet the two renderers'
    sample patterns integrate their highlights differently: the interior mask leaves them out too."""
    from fxval.realtime.deferred import interior_mask, texture_edges

    mr = np.zeros((64, 64, 3), np.float32)
    mr[:, :32], mr[:, 32:] = (0.0, 0.25, 1.0), (0.0, 0.6, 1.0)  # all metal; roughness steps at u = 0.5
    base = np.zeros((64, 64, 3), np.float32)
    base[:32], base[32:] = (0.9, 0.6, 0.3), (0.5, 0.8, 0.9)  # base colour steps at v = 0.5
    mat = {"model": "metallic_roughness", "base_color_texture": {"image": "b.png"},
           "metallic_roughness_texture": {"image": "mr.png"}}
    geom = geometry({"m": mat}, [quad("q", "m")], {"m": Texture("b", base), slot_key("m", "metallic_roughness"):
                                                   Texture("mr", mr)})
    _, g = render(geom)
    assert not texture_edges(g["albedo"]).any()  # c_diff = 0 everywhere: the albedo shows no step
    mask = interior_mask(g, SS)
    uv = uv_of(g["position"].astype(np.float64))
    # Pixels holding a sub-sample next to a step (the sub-samples are 1/132 apart in u and v).
    step = (g["ids"] > 0) & ((np.abs(uv[..., 0] - 0.5) < 0.006) | (np.abs(uv[..., 1] - 0.5) < 0.006))
    near = per_pixel(step.astype(float)) > 0
    off = np.abs(uv - 0.5)
    far = covered(g, np.all((off > 0.06) & (off < 0.42), axis=-1))  # off the steps and the quad's silhouette
    assert near.sum() > 100 and not np.any(mask & near)
    assert far.sum() > 300 and mask[far].all()


def test_the_interior_mask_keeps_an_8_bit_metallic_texture_s_noise_and_leaves_out_its_steps():
    """Real metallic-roughness maps of dielectrics hold metallic 0 or 1/255 texel by texel (the Khronos
    Sponza's blue channel averages 0.001-0.004): metallic mixes the two lobes linearly, so that is no edge
    and the surface stays in the mask; a step from dielectric to metal is one."""
    from fxval.realtime.deferred import interior_mask

    rng = np.random.default_rng(3)
    mr = np.zeros((64, 64, 3), np.float32)
    mr[..., 1] = 0.7
    mr[..., 2] = rng.integers(0, 2, (64, 64)) / 255.0  # quantisation noise around metallic 0
    mr[:, 48:, 2] = 1.0  # metal from u = 0.75
    mat = {"model": "metallic_roughness", "base_color": [0.6, 0.5, 0.4],
           "metallic_roughness_texture": {"image": "mr.png"}}
    geom = geometry({"m": mat}, [quad("q", "m")], {slot_key("m", "metallic_roughness"): Texture("mr", mr)})
    _, g = render(geom)
    mask = interior_mask(g, SS)
    uv = uv_of(g["position"].astype(np.float64))
    step = (g["ids"] > 0) & (np.abs(uv[..., 0] - 0.75) < 0.006)
    near = per_pixel(step.astype(float)) > 0
    off = np.abs(uv - 0.5)
    noisy = covered(g, np.all(off < 0.42, axis=-1) & (uv[..., 0] < 0.69) & (uv[..., 0] > 0.08))
    assert near.sum() > 25 and not np.any(mask & near)  # one line across the quad
    assert noisy.sum() > 300 and mask[noisy].all()


def test_the_interior_mask_leaves_out_a_minified_normal_map_s_spread_and_keeps_a_uniform_one():
    """Texel columns tilted 20 degrees either way, 8 texels to a sub-sample: GL's filtered lookup averages
    them to a flat normal of length cos 20 degrees (the G-buffer's normal coherence), which the reference's
    rays never see, and the mask leaves it out; the same map tilted one way only keeps its coherence 1 and
    stays in. The G-buffer's normal is unit length either way."""
    from fxval.realtime.deferred import MIN_NORMAL_COHERENCE, interior_mask

    size = 1024
    tilt = math.radians(20.0)
    left, right = (math.sin(tilt), 0.0, math.cos(tilt)), (-math.sin(tilt), 0.0, math.cos(tilt))
    c = np.empty((size, size, 3), np.float32)
    c[:, 0::2], c[:, 1::2] = left, right
    c[:, size // 2:] = left  # u >= 0.5: one direction
    mat = {"model": "metallic_roughness", "base_color": [0.7, 0.7, 0.7], "metallic": 0.0, "roughness": 0.4,
           "normal_texture": {"image": "n.png"}}
    geom = geometry({"m": mat}, [quad("q", "m", tangent=(1.0, 0.0, 0.0, 1.0))],
                    {slot_key("m", "normal"): Texture("n", (c + 1.0) / 2.0)})
    _, g = render(geom)
    on = g["ids"] > 0
    assert np.allclose(np.linalg.norm(g["normal"][on], axis=-1), 1.0, atol=1e-6)
    uv = uv_of(g["position"].astype(np.float64))
    off = np.abs(uv - 0.5)
    inside = np.all(off < 0.42, axis=-1)
    spread, uniform = on & inside & (uv[..., 0] < 0.45), on & inside & (uv[..., 0] > 0.55)
    coherence = g["normal_coherence"]
    assert np.allclose(coherence[spread], math.cos(tilt), atol=0.01)
    assert np.all(np.abs(coherence[uniform] - 1.0) < 1.0 - MIN_NORMAL_COHERENCE)
    mask = interior_mask(g, SS)
    spread_pixels, uniform_pixels = covered(g, spread), covered(g, uniform)
    assert spread_pixels.sum() > 300 and not np.any(mask & spread_pixels)
    assert uniform_pixels.sum() > 300 and mask[uniform_pixels].all()
