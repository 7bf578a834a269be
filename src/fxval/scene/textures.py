"""Textures both renderers sample: decoded from sRGB once, multiplied by the material's colour factor, with
the alpha channel (linear, as glTF defines it) kept for the alpha test.

Row 0 of ``texels`` is the top of the image, and texture coordinate v = 0 samples it, in both renderers
(Mitsuba's bitmap and the GL texture upload agree on that): glTF's convention. Formats whose v = 0 is the
bottom of the image (OBJ, PLY) are flipped once, when they are read (``fxval.scene.files``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fxval.errors import InputError
from fxval.imageio import charge_pixels, read_pixels
from fxval.inputfiles import file_problem


@dataclass(frozen=True)
class Texture:
    """Linear-RGB float32 texels (H, W, 3), row 0 at the top; ``alpha`` (H, W) float32 or None (opaque);
    ``wrap``: 'repeat' or 'clamp' (to the edge), on both axes."""

    name: str
    texels: np.ndarray
    alpha: np.ndarray | None = None
    wrap: str = "repeat"


def _builtin_texture(name: str) -> np.ndarray:
    """Deterministic procedural sRGB textures (uint8) for the embedded scenes."""
    n = 256
    y, x = np.mgrid[0:n, 0:n] / n
    if name == "tiles":
        # Stone tiles with darker grout and a per-tile tint.
        tile = (np.floor(x * 4) + 7 * np.floor(y * 4)) % 5
        grout = (np.minimum((x * 4) % 1, (y * 4) % 1) < 0.06)
        base = np.stack([190 - 9 * tile, 170 - 7 * tile, 140 - 5 * tile], axis=-1)
        base[grout] = (90, 80, 70)
        return base.astype(np.uint8)
    if name == "checker":
        c = ((np.floor(x * 8) + np.floor(y * 8)) % 2).astype(bool)
        img = np.where(c[..., None], np.array([230, 210, 60]), np.array([40, 90, 200]))
        return img.astype(np.uint8)
    if name == "fabric":
        stripe = (np.sin(2 * np.pi * 12 * x) > 0.3)
        img = np.where(stripe[..., None], np.array([170, 30, 35]), np.array([120, 20, 25]))
        return img.astype(np.uint8)
    if name == "fur":
        # Two-tone pelt: ginger with dark brown patches (two colours only: strands take one each).
        patches = (np.sin(2 * np.pi * 3 * x) * np.sin(2 * np.pi * 2 * y + 1.3) > 0.35)
        img = np.where(patches[..., None], np.array([70, 45, 30]), np.array([205, 120, 55]))
        return img.astype(np.uint8)
    raise KeyError(name)


BUILTIN_TEXTURES = ("tiles", "checker", "fabric", "fur")


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    c = encoded.astype(np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def decode_image(data: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """8- or 16-bit grey, grey+alpha, RGB or RGBA pixels -> (linear RGB float64, linear alpha or None)."""
    if data.ndim == 2:
        data = data[..., None]
    if data.ndim != 3 or data.shape[2] not in (1, 2, 3, 4) or data.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{where}: expected an 8- or 16-bit RGB image, got {data.dtype} {data.shape}")
    scale = 255.0 if data.dtype == np.uint8 else 65535.0
    colour = data[..., :3] if data.shape[2] >= 3 else np.repeat(data[..., :1], 3, axis=2)
    alpha = data[..., -1] / scale if data.shape[2] in (2, 4) else None
    return srgb_to_linear(colour / scale), alpha


def read_image(path, where: str) -> np.ndarray:
    """The pixels of an image file (:data:`fxval.imageio.PILLOW_FORMATS`), as stored, read within the
    pixel budget (:func:`fxval.imageio.read_pixels`)."""
    from fxval.scene.files import note_read

    problem = file_problem(path)
    if problem is not None:
        raise InputError(f"{where}: {problem} ({path})")
    note_read(path)
    return read_pixels(path, f"{where} ({path})")


def make_texture(name: str, colour: np.ndarray, alpha: np.ndarray | None, material) -> Texture:
    """A texture of ``material``: its colour factor applied to the decoded texels (once, for both sides)."""
    texels = colour * np.asarray(material.albedo_factor, dtype=np.float64)
    if alpha is not None and np.all(alpha >= 1.0):
        alpha = None
    return Texture(name=name, texels=np.ascontiguousarray(texels, dtype=np.float32),
                   alpha=None if alpha is None else np.ascontiguousarray(alpha, dtype=np.float32),
                   wrap=material.wrap)


def load_texture(scene, material_name: str, ref: str) -> Texture:
    where = f"material '{material_name}' albedo_texture '{ref}'"
    material = scene.materials[material_name]
    if ref.startswith("builtin:"):
        name = ref.split(":", 1)[1]
        if name not in BUILTIN_TEXTURES:
            raise InputError(f"{where}: unknown builtin texture (known: {', '.join(BUILTIN_TEXTURES)})")
        data = _builtin_texture(name)
        charge_pixels(data.shape[0] * data.shape[1], where)  # each material holds its own copy
    else:
        data = read_image(scene.resolve(ref), where)
    colour, alpha = decode_image(data, where)
    if material.alpha_cutoff is None:
        alpha = None
    return make_texture(ref, colour, alpha, material)
