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
from fxval.imageio import charge_pixels, memory_for, read_pixels
from fxval.inputfiles import file_problem
from fxval.scene.limits import TEXTURE_PIXELS


@dataclass(frozen=True)
class Texture:
    """Linear-RGB float32 texels (H, W, 3), row 0 at the top; ``alpha`` (H, W) float32 or None (opaque);
    ``wrap``: 'repeat' or 'clamp' (to the edge), on both axes; ``uv_matrix``: the first two rows of the 3x3
    matrix both renderers apply to (u, v, 1) before they sample (KHR_texture_transform's)."""

    name: str
    texels: np.ndarray
    alpha: np.ndarray | None = None
    wrap: str = "repeat"
    uv_matrix: tuple[tuple[float, float, float], tuple[float, float, float]] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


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


ROWS_PIXELS = 1 << 20  # pixels of the rows looked up at once: their index copy takes 8 bytes a pixel


@dataclass(frozen=True)
class Channel:
    """One channel of an image as its stored codes ``(H, W)`` and the float64 value of every code
    (``table[code]``): an image is decoded to float32 through the table, never held in float64."""

    codes: np.ndarray
    table: np.ndarray

    def scaled(self, factor: float) -> Channel:
        """The channel with every value multiplied by ``factor`` (in float64, as the values would be)."""
        return Channel(self.codes, self.table * factor)

    def all_at_least(self, bound: float) -> bool:
        """Whether every value the image holds is at least ``bound``."""
        present = np.zeros(len(self.table), dtype=bool)
        for rows in self._row_blocks():
            present[self.codes[rows]] = True
        return bool(np.all(self.table[present] >= bound))

    def float32(self) -> np.ndarray:
        """The values as float32 ``(H, W)``: ``float32(table[code])`` for every pixel."""
        lut = self.table.astype(np.float32)
        out = np.empty(self.codes.shape, dtype=np.float32)
        for rows in self._row_blocks():
            out[rows] = lut[self.codes[rows]]
        return out

    def _row_blocks(self) -> list[slice]:
        height, width = self.codes.shape
        step = max(1, ROWS_PIXELS // max(width, 1))
        return [slice(start, start + step) for start in range(0, height, step)]


def code_table(dtype: np.dtype, srgb: bool) -> np.ndarray:
    """The float64 value of every code of an 8- or 16-bit sample: ``code / top``, sRGB-decoded
    (:func:`srgb_to_linear`) when ``srgb``."""
    top = 255.0 if dtype == np.uint8 else 65535.0
    values = np.arange(int(top) + 1, dtype=np.float64) / top
    return srgb_to_linear(values) if srgb else values


def image_channels(data: np.ndarray, where: str) -> tuple[list[Channel], Channel | None]:
    """8- or 16-bit grey, grey+alpha, RGB or RGBA pixels as their (linear) red, green and blue channels and
    their linear alpha channel (None without one), 1 to 2 bytes a sample as stored."""
    if data.ndim == 2:
        data = data[..., None]
    if data.ndim != 3 or data.shape[2] not in (1, 2, 3, 4) or data.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{where}: expected an 8- or 16-bit RGB image, got {data.dtype} {data.shape}")
    colour_table = code_table(data.dtype, srgb=True)
    colour = [Channel(data[..., c if data.shape[2] >= 3 else 0], colour_table) for c in range(3)]
    alpha = Channel(data[..., -1], code_table(data.dtype, srgb=False)) if data.shape[2] in (2, 4) else None
    return colour, alpha


def decode_image(data: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """8- or 16-bit grey, grey+alpha, RGB or RGBA pixels -> (linear RGB float64, linear alpha or None).
    24 to 32 bytes a pixel: :func:`texture_from_pixels` makes a texture in 16."""
    colour, alpha = image_channels(data, where)
    rgb = np.stack([channel.table[channel.codes] for channel in colour], axis=-1)
    return rgb, None if alpha is None else alpha.table[alpha.codes]


def texture_from_pixels(name: str, pixels: np.ndarray, material, where: str, *, opacity: np.ndarray | None = None,
                        dissolve: float = 1.0) -> Texture:
    """The texture of ``material`` made of stored samples (:func:`fxval.imageio.read_pixels`): its colour
    factor applied, its alpha (``opacity``'s alpha, else its first channel, when given: an MTL ``map_d``)
    times ``dissolve`` kept when the material has an alpha test and some texel's alpha is below 1.

    The texels are those of :func:`make_texture` of :func:`decode_image` to the bit, made channel by channel
    through each code's value: 12 bytes a pixel for the texels and 4 for the alpha, with the samples.
    """
    with memory_for(where, TEXTURE_PIXELS.variable):
        return _texture(name, pixels, material, where, opacity, dissolve)


def _texture(name: str, pixels: np.ndarray, material, where: str, opacity: np.ndarray | None,
             dissolve: float) -> Texture:
    colour, alpha = image_channels(pixels, where)
    if opacity is not None:
        own, separate = image_channels(opacity, f"{where} map_d")
        alpha = separate if separate is not None else own[0]
        if alpha.codes.shape != colour[0].codes.shape:
            raise InputError(f"{where}: its opacity map is {alpha.codes.shape[1]}x{alpha.codes.shape[0]}, its colour "
                             f"map {colour[0].codes.shape[1]}x{colour[0].codes.shape[0]}")
    if material.alpha_cutoff is None:
        alpha_texels = None
    elif dissolve < 1.0:
        alpha_texels = (np.full(colour[0].codes.shape, np.float32(dissolve)) if alpha is None
                        else alpha.scaled(dissolve).float32())
    else:
        alpha_texels = None if alpha is None or alpha.all_at_least(1.0) else alpha.float32()
    factor = np.asarray(material.albedo_factor, dtype=np.float64)
    texels = np.empty((*colour[0].codes.shape, 3), dtype=np.float32)
    for c, channel in enumerate(colour):
        texels[..., c] = channel.scaled(factor[c]).float32()
    return Texture(name=name, texels=texels, alpha=alpha_texels, wrap=material.wrap)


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


def builtin_pixels(ref: str, where: str) -> np.ndarray:
    """The pixels of a ``builtin:NAME`` texture, charged to the scene's pixel budget."""
    name = ref.split(":", 1)[1]
    if name not in BUILTIN_TEXTURES:
        raise InputError(f"{where}: unknown builtin texture (known: {', '.join(BUILTIN_TEXTURES)})")
    data = _builtin_texture(name)
    charge_pixels(data.shape[0] * data.shape[1], where)  # each material holds its own copy
    return data


def load_texture(scene, material_name: str, ref: str) -> Texture:
    where = f"material '{material_name}' albedo_texture '{ref}'"
    material = scene.materials[material_name]
    if ref.startswith("builtin:"):
        data = builtin_pixels(ref, where)
    else:
        data = read_image(scene.resolve(ref), where)
    return texture_from_pixels(ref, data, material, where)


def slot_texture(name: str, pixels: np.ndarray, material, slot: str, where: str) -> Texture:
    """The texture of slot ``slot`` of a :class:`~fxval.scene.model.MetallicRoughness` ``material`` made of
    stored samples, with the material's factors applied, as both renderers read it:

    * ``base_color``: sRGB-decoded x ``base_color``; its alpha x ``base_alpha``, kept for MASK and BLEND;
    * ``metallic_roughness``: linear; green x ``roughness``, blue x ``metallic`` (red is not read);
    * ``normal``: the stored values, linear in [0, 1] (a renderer decodes 2c - 1);
    * ``occlusion``: ``1 + occlusion_strength x (red - 1)`` in every channel, the ambient term's factor;
    * ``emissive``: sRGB-decoded x ``emissive`` (radiance).
    """
    with memory_for(where, TEXTURE_PIXELS.variable):
        colour, alpha = image_channels(pixels, where)
        if slot == "base_color":
            factors, keep_alpha = material.base_color, material.alpha_mode != "OPAQUE"
        elif slot == "emissive":
            factors, keep_alpha = material.emissive, False
        else:
            colour, keep_alpha = [Channel(c.codes, code_table(c.codes.dtype, srgb=False)) for c in colour], False
            if slot == "metallic_roughness":
                factors = (1.0, material.roughness, material.metallic)
            elif slot == "occlusion":
                red = colour[0]
                colour = [Channel(red.codes, 1.0 + material.occlusion_strength * (red.table - 1.0))] * 3
                factors = (1.0, 1.0, 1.0)
            else:
                factors = (1.0, 1.0, 1.0)
        texels = np.empty((*colour[0].codes.shape, 3), dtype=np.float32)
        for c, channel in enumerate(colour):
            texels[..., c] = channel.scaled(float(factors[c])).float32()
        alpha_texels = None
        if keep_alpha:
            if material.base_alpha < 1.0:
                alpha_texels = (np.full(colour[0].codes.shape, np.float32(material.base_alpha)) if alpha is None
                                else alpha.scaled(material.base_alpha).float32())
            elif alpha is not None and not alpha.all_at_least(1.0):
                alpha_texels = alpha.float32()
        spec = material.slots()[slot]
        return Texture(name=name, texels=texels, alpha=alpha_texels, wrap=spec.wrap, uv_matrix=spec.uv_matrix())


def load_slot_textures(scene, material_name: str, material, images: dict[str, np.ndarray] | None = None,
                       where: str | None = None) -> dict[str, Texture]:
    """Every texture of a metallic-roughness ``material``, by :func:`fxval.scene.model.slot_key`: from
    ``images`` (slot -> stored pixels, a file's own images) or else from the image file each slot names
    (relative to the scene file)."""
    from fxval.scene.model import slot_key

    out = {}
    for slot, spec in material.slots().items():
        here = f"{where or f'material {material_name!r}'} {slot}_texture {spec.image!r}"
        if images is not None and slot in images:
            data = images[slot]
        elif spec.image.startswith("builtin:"):
            data = builtin_pixels(spec.image, here)
        else:
            data = read_image(scene.resolve(spec.image), here)
        out[slot_key(material_name, slot)] = slot_texture(spec.image, data, material, slot, here)
    return out
