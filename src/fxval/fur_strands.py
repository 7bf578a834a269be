"""The strand field both sides grow fur from, on any mesh: the strands' roots, directions, lengths and colours,
computed once here and handed as they are to both renderers (the realtime shells read them from a storage
buffer, the reference makes its curves of them), so both see the very same strands.

A scene puts fur on a mesh with ``fur = PRESET`` (or ``fur = {preset = PRESET, seed = N}``). The strands'
roots are drawn area-uniformly over the mesh's world-space triangles with the random ``seed``: one root per
``spacing^2`` of skin, times ``coverage``. A strand rises from its root along the skin's normal there (the
vertex normals interpolated, as the shells' are) to height z = length x (0.6 + 0.4 h1), bending by
(comb x t + gravity x down) x z^2 / length, t the comb direction (the skin's texture u direction, dP/du,
interpolated): the same bend the shells apply to the whole skin at height z. Its cross-section is a square
about the root in the tangent plane (t, n x t); its colour is the skin's texel at the root (nearest, wrapped)
times one of four brightness steps, 0.85 + 0.1 x floor(4 h2). h1, h2 and the roots come from one
``numpy.random.Generator`` seeded with ``seed``.

The shells find a strand from a point of the skin through a spatial hash of these strands
(``realtime/fur/grid.py``); the reference does not need one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fxval.errors import InputError
from fxval.scene.model import is_metallic_roughness


@dataclass(frozen=True)
class FurPreset:
    length: float  # metres, the longest strand
    spacing: float  # metres: one strand per spacing^2 of skin (times coverage); a strand's square side scale
    thickness: float  # the side of a strand's square as a fraction of ``spacing``
    coverage: float  # strands per spacing^2 of skin
    comb: float  # bend along the skin's texture u direction, per unit of height
    gravity: float  # bend downwards (world -Y), per unit of height


PRESETS = {
    # After the seed's figures 7 and 8. The spacings are those of the former torus-parametrised cells
    # (320 x 110 and 420 x 140 cells over the embedded torus's 13.8 m^2), so the torus keeps its density.
    "long_uncombed": FurPreset(length=0.22, spacing=0.0198, thickness=0.45, coverage=0.8, comb=0.0, gravity=0.35),
    "short_combed": FurPreset(length=0.09, spacing=0.0153, thickness=0.55, coverage=0.9, comb=0.7, gravity=0.0),
}
@dataclass(frozen=True)
class FurSkin:
    """The fur-bearing mesh entry's triangles (all its baked primitives), world space, with comb tangents."""

    name: str
    material: str
    positions: np.ndarray  # (V, 3) float32
    normals: np.ndarray
    uvs: np.ndarray  # (V, 2)
    tangents: np.ndarray  # (V, 3) unit, orthogonal to the normals: the comb direction
    indices: np.ndarray  # (F, 3) uint32


@dataclass(frozen=True)
class Strands:
    root: np.ndarray  # (N, 3) world-space roots, on the skin's triangles
    normal: np.ndarray  # (N, 3) unit: the skin's interpolated normal there
    tangent: np.ndarray  # (N, 3) unit, orthogonal to ``normal``: the comb direction there
    length: np.ndarray  # (N,) metres
    colour: np.ndarray  # (N, 3) linear RGB albedo
    triangle: np.ndarray  # (N,) the skin triangle each root lies on
    points: np.ndarray  # (N, K, 3) world-space control points, root first (the reference's curves)
    radius: float  # the reference's round cross-section: half the side of the preset's square
    spacing: float

    @property
    def colours(self) -> np.ndarray:
        """The distinct colours (G, 3), for one Mitsuba shape per colour."""
        return self._groups()[0]

    @property
    def group(self) -> np.ndarray:
        """(N,) each strand's index into :attr:`colours`."""
        return self._groups()[1]

    def _groups(self):
        colours, group = np.unique(np.round(self.colour, 6), axis=0, return_inverse=True)
        return colours, group.ravel()


def comb_tangents(positions, normals, uvs, indices) -> np.ndarray:
    """Per-vertex unit tangents along the texture's u (dP/du, summed over the faces at each vertex), made
    orthogonal to the normals; where u does not vary, any direction orthogonal to the normal."""
    p, t = positions[indices].astype(np.float64), uvs[indices].astype(np.float64)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    safe = np.where(np.abs(det) > 1e-20, det, np.inf)
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) / safe[:, None]
    dpdu /= np.maximum(np.linalg.norm(dpdu, axis=1, keepdims=True), 1e-30)  # each face counts once
    acc = np.zeros((len(positions), 3))
    for k in range(3):
        np.add.at(acc, indices[:, k], dpdu)
    return _orthonormal(acc, normals.astype(np.float64)).astype(np.float32)


def _orthonormal(t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``t`` less its component along the unit ``n``, unit length; where nothing is left, n x (the world
    axis least aligned with n)."""
    t = t - n * np.sum(t * n, axis=1, keepdims=True)
    size = np.linalg.norm(t, axis=1, keepdims=True)
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    fallback = np.cross(n, axis)
    t = np.where(size > 1e-8, t / np.maximum(size, 1e-30), fallback / np.linalg.norm(fallback, axis=1, keepdims=True))
    return t


def fur_mesh(scene):
    """The scene's one fur-bearing mesh entry (``fur`` declared), or None."""
    furred = [m for m in scene.meshes if m.fur is not None]
    return furred[0] if len(furred) == 1 else None


def fur_parts(geometry) -> list:
    """The baked meshes (:class:`fxval.scene.geometry.TriangleMesh`) of the scene's fur-bearing entry."""
    spec = fur_mesh(geometry.scene)
    return [m for m in geometry.meshes if m.name == spec.name or m.name.startswith(spec.name + "/")]


def fur_skin(geometry) -> FurSkin:
    """The fur-bearing mesh of ``geometry``'s scene: its baked primitives as one mesh, with comb tangents."""
    spec = fur_mesh(geometry.scene)
    parts = fur_parts(geometry)
    materials = sorted({m.material for m in parts})
    if len(materials) != 1:
        raise InputError(f"mesh '{spec.name}': fur is grown on a mesh of one material (it has "
                         f"{', '.join(materials)})")
    offsets = np.cumsum([0] + [len(m.positions) for m in parts])[:-1]
    positions = np.concatenate([m.positions for m in parts]).astype(np.float32)
    normals = np.concatenate([m.normals for m in parts]).astype(np.float32)
    uvs = np.concatenate([m.uvs for m in parts]).astype(np.float32)
    indices = np.concatenate([m.indices.astype(np.int64) + o for m, o in zip(parts, offsets)]).astype(np.uint32)
    return FurSkin(spec.name, materials[0], positions, normals, uvs,
                   comb_tangents(positions, normals, uvs, indices.astype(np.int64)), indices)


def skin_texels(geometry, material: str) -> np.ndarray:
    """The skin's albedo texels (H, W, 3), linear: its texture's, or one texel of its constant albedo."""
    tex = geometry.textures.get(material)
    if tex is not None:
        return np.asarray(tex.texels, dtype=np.float32)
    mat = geometry.material(material)
    albedo = [c * (1.0 - mat.metallic) for c in mat.base_color] if is_metallic_roughness(mat) else mat.albedo
    return np.asarray(albedo, dtype=np.float32).reshape(1, 1, 3)


def _roots(skin: FurSkin, count: int, rng: np.random.Generator):
    """``count`` points area-uniform over the skin: (triangle, barycentric weights (count, 3))."""
    p = skin.positions[skin.indices].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    triangle = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)  # uniform over a triangle (Osada et al. 2002)
    return triangle, np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)


def skin_area(skin: FurSkin) -> float:
    p = skin.positions[skin.indices].astype(np.float64)
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def grow(preset: FurPreset, skin: FurSkin, texels: np.ndarray, *, seed: int, segments: int = 4) -> Strands:
    """The strands of ``preset`` on ``skin`` (see the module), roots drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    count = int(round(preset.coverage * skin_area(skin) / preset.spacing**2))
    triangle, w = _roots(skin, count, rng)
    corners = skin.indices[triangle].astype(np.int64)

    def at_root(attribute):
        return np.einsum("nk,nkc->nc", w, attribute[corners].astype(np.float64))
    normal = at_root(skin.normals)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tangent = _orthonormal(at_root(skin.tangents), normal)
    root = at_root(skin.positions)
    length = preset.length * (0.6 + 0.4 * rng.random(count))
    brightness = 0.85 + 0.1 * np.floor(4 * rng.random(count))
    z = np.linspace(0.0, 1.0, segments + 1)[None, :, None] * length[:, None, None]
    bend = preset.comb * tangent[:, None, :] + preset.gravity * np.array([0.0, -1.0, 0.0])
    points = root[:, None, :] + normal[:, None, :] * z + bend * z**2 / preset.length
    h, wide, _ = texels.shape
    uv = at_root(skin.uvs) % 1.0  # wrapped, as the skin's sampler (repeat)
    texel = texels[np.minimum((uv[:, 1] * h).astype(int), h - 1), np.minimum((uv[:, 0] * wide).astype(int), wide - 1)]
    return Strands(root=root, normal=normal, tangent=tangent, length=length, colour=texel * brightness[:, None],
                   triangle=triangle, points=points, radius=0.5 * preset.thickness * preset.spacing,
                   spacing=preset.spacing)


def strand_table(strands: Strands) -> np.ndarray:
    """The strands as the shells' storage buffer reads them: per strand 4 x vec4, (root, length), (normal,
    0), (tangent, 0), (colour, 0), float32."""
    n = len(strands.length)
    table = np.zeros((n, 4, 4), dtype=np.float32)
    table[:, 0, :3], table[:, 0, 3] = strands.root, strands.length
    table[:, 1, :3], table[:, 2, :3], table[:, 3, :3] = strands.normal, strands.tangent, strands.colour
    return table


def preset_of(scene, override: str | None) -> tuple[FurPreset, int]:
    """The preset (``override`` when given and not 'mesh', else the fur mesh's) and the roots' seed."""
    spec = fur_mesh(scene)
    name = spec.fur.preset if override in (None, "", "mesh") else override
    if name not in PRESETS:
        raise InputError(f"fur: unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name], spec.fur.seed


def cell_world_size(preset: FurPreset) -> float:
    """The strand spacing in world units, for downsampling."""
    return preset.spacing
