"""Per-vertex tangent frames for normal maps, where a file gives none (glTF requires MikkTSpace then).

This follows MikkTSpace's construction of a vertex's frame: each face's tangent and bitangent from its
positions and texture coordinates, projected onto the plane of the vertex normal, summed over the faces at
the vertex weighted by their angle there; the sign ``w`` says whether the bitangent ``w n x t`` runs along
the summed bitangent. Unlike MikkTSpace it does not split a vertex whose faces' frames disagree (a mirrored
seam welded into one vertex): such a vertex gets the frame of the majority of its faces' weight.

Texture space is MikkTSpace's as glTF uses it: the tangent runs along +u and the bitangent along -v of
glTF's texture coordinates (v = 0 at the top of the image, so -v is up the image, a normal map's +Y).
"""

from __future__ import annotations

import numpy as np


def _perpendicular(n: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit ``n`` (for faces whose texture coordinates are degenerate)."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = helper - n * np.sum(helper * n, axis=1, keepdims=True)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def vertex_tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(V, 4) float32 tangents: unit xyz perpendicular to each vertex's normal, and w = +1 or -1.

    Parameters
    ----------
    positions, normals : (V, 3) arrays
        The vertices; normals of unit length.
    uvs : (V, 2) array
        Texture coordinates, glTF's convention.
    indices : (M, 3) array
        Triangles.
    """
    p = positions.astype(np.float64)[indices]
    uv = uvs.astype(np.float64)[indices]
    n = normals.astype(np.float64)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    usable = np.abs(det) > 1e-20
    inv = np.where(usable, 1.0 / np.where(usable, det, 1.0), 0.0)[:, None]
    face_t = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv  # dP/du
    face_b = -(e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv  # -dP/dv: up the image
    tangent_sum = np.zeros_like(n)
    bitangent_sum = np.zeros_like(n)
    for corner in range(3):
        a = p[:, (corner + 1) % 3] - p[:, corner]
        b = p[:, (corner + 2) % 3] - p[:, corner]
        cos = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * usable[:, None]
        vertex = indices[:, corner]
        vn = n[vertex]
        for out, face in ((tangent_sum, face_t), (bitangent_sum, face_b)):
            projected = face - vn * np.sum(face * vn, axis=1, keepdims=True)
            length = np.linalg.norm(projected, axis=1, keepdims=True)
            np.add.at(out, vertex, angle * projected / np.maximum(length, 1e-300))
    t = tangent_sum - n * np.sum(tangent_sum * n, axis=1, keepdims=True)
    length = np.linalg.norm(t, axis=1, keepdims=True)
    fallback = _perpendicular(n)
    t = np.where(length > 1e-12, t / np.maximum(length, 1e-300), fallback)
    w = np.where(np.sum(np.cross(n, t) * bitangent_sum, axis=1) < 0.0, -1.0, 1.0)
    return np.ascontiguousarray(np.column_stack([t, w]), dtype=np.float32)
