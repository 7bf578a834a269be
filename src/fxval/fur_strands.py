"""The strand field both sides grow fur from: which texture-space cells hold a strand, and each strand's
root, length, bend and colour. The realtime shells evaluate the same hash in GLSL (``fur_common.glsl``);
the reference builds explicit curves from this module, so both see the very same strands.

Cells: ``cells_u`` x ``cells_v`` over the torus's (u, v) in [0, 1)^2; a cell holds a strand when its hash
is below ``coverage``. A strand rises from the surface point at its cell's centre, along the normal to
height z = length x (0.6 + 0.4 h1), bending by (comb x t_u + gravity x down) x z^2 / length (t_u the
surface tangent along u): the same bend the shells apply to the whole surface at height z. Its colour is
the skin texel at its root (nearest) times one of four brightness steps, 0.85 + 0.1 x floor(4 h2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fxval.scene.geometry import transform_matrix


@dataclass(frozen=True)
class FurPreset:
    length: float  # metres, the longest strand
    cells_u: int
    cells_v: int
    thickness: float  # strand width as a fraction of the cell
    coverage: float  # fraction of cells with a strand
    comb: float  # bend along the surface's u direction, per unit of height
    gravity: float  # bend downwards (world -Y), per unit of height


PRESETS = {
    # After the seed's figures 7 and 8.
    "long_uncombed": FurPreset(length=0.22, cells_u=320, cells_v=110, thickness=0.45, coverage=0.8, comb=0.0,
                               gravity=0.35),
    "short_combed": FurPreset(length=0.09, cells_u=420, cells_v=140, thickness=0.55, coverage=0.9, comb=0.7,
                              gravity=0.0),
}

_M1, _M2 = np.uint32(0x7FEB352D), np.uint32(0x846CA68B)


def fx_hash(x: np.ndarray) -> np.ndarray:
    """The 32-bit integer hash of fur_common.glsl, bit for bit (uint32 arithmetic wraps in both)."""
    x = np.asarray(x, dtype=np.uint32)
    with np.errstate(over="ignore"):
        x = x ^ (x >> np.uint32(16))
        x = x * _M1
        x = x ^ (x >> np.uint32(15))
        x = x * _M2
        x = x ^ (x >> np.uint32(16))
    return x


def cell_random(i: np.ndarray, j: np.ndarray, stream: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        key = (np.asarray(i, np.uint32) * np.uint32(73856093)) ^ (np.asarray(j, np.uint32) * np.uint32(19349663)) \
            ^ (np.uint32(stream) * np.uint32(83492791))
    return (fx_hash(key) >> np.uint32(8)).astype(np.float64) / 16777216.0


@dataclass
class Strands:
    points: np.ndarray  # (N, K, 3) world-space control points, root first
    radius: np.ndarray  # (N,) world radius of each strand
    colour: np.ndarray  # (N, 3) linear RGB albedo
    group: np.ndarray  # (N,) index into the distinct colours (for one Mitsuba shape per colour)
    colours: np.ndarray  # (G, 3)


def grow(preset: FurPreset, spec, texture: np.ndarray, *, segments: int = 4) -> Strands:
    """Explicit strands for a torus mesh spec (``major_radius``, ``minor_radius``, ``transform``)."""
    i, j = np.meshgrid(np.arange(preset.cells_u), np.arange(preset.cells_v), indexing="ij")
    i, j = i.ravel(), j.ravel()
    present = cell_random(i, j, 0) < preset.coverage
    i, j = i[present], j[present]
    u, v = (i + 0.5) / preset.cells_u, (j + 0.5) / preset.cells_v
    length = preset.length * (0.6 + 0.4 * cell_random(i, j, 1))
    brightness = 0.85 + 0.1 * np.floor(4 * cell_random(i, j, 2))
    R, r = spec.major_radius, spec.minor_radius
    phi, theta = 2 * np.pi * u, 2 * np.pi * v
    root = np.stack([(R + r * np.cos(theta)) * np.cos(phi), (R + r * np.cos(theta)) * np.sin(phi),
                     r * np.sin(theta)], axis=1)
    normal = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], axis=1)
    tangent = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1)
    m = transform_matrix(spec.transform)
    lin = m[:3, :3]
    root_w = root @ lin.T + m[:3, 3]
    normal_w = normal @ np.linalg.inv(lin)
    normal_w /= np.linalg.norm(normal_w, axis=1, keepdims=True)
    tangent_w = tangent @ lin.T
    tangent_w /= np.linalg.norm(tangent_w, axis=1, keepdims=True)
    down = np.array([0.0, -1.0, 0.0])
    z = np.linspace(0.0, 1.0, segments + 1)[None, :, None] * length[:, None, None]
    bend = preset.comb * tangent_w[:, None, :] + preset.gravity * down[None, None, :]
    points = root_w[:, None, :] + normal_w[:, None, :] * z + bend * z**2 / preset.length
    # Cell size on the surface: the geometric mean of its extents along u and v, in world units.
    scale = abs(np.linalg.det(lin)) ** (1 / 3)
    cell_u = 2 * np.pi * (R + r * np.cos(theta)) / preset.cells_u * scale
    cell_v = 2 * np.pi * r / preset.cells_v * scale
    radius = 0.5 * preset.thickness * np.sqrt(cell_u * cell_v)
    h, w, _ = texture.shape
    texel = texture[np.minimum((v * h).astype(int), h - 1), np.minimum((u * w).astype(int), w - 1)]
    colour = texel * brightness[:, None]
    colours, group = np.unique(np.round(colour, 6), axis=0, return_inverse=True)
    return Strands(points=points, radius=radius, colour=colour, group=group.ravel(), colours=colours)


def cell_world_size(preset: FurPreset, spec) -> float:
    """A typical strand spacing in world units (at the tube's outer equator), for downsampling."""
    return 2 * math.pi * (spec.major_radius + spec.minor_radius) / preset.cells_u
