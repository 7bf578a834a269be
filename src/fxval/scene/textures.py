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


IDENTITY_UV = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


class Texture:
    """A texture both renderers sample, row 0 at the top; ``wrap``: 'repeat' or 'clamp' (to the edge), on both
    axes; ``uv_matrix``: the first two rows of the 3x3 matrix both renderers apply to (u, v, 1) before they
    sample (KHR_texture_transform's).

    It holds its texels one of two ways:

    * as float32 arrays: ``texels`` (H, W, 3), linear RGB with the material's factors applied, and ``alpha``
      (H, W) or None (opaque): a texture whose factors change its values (or a 16-bit or grey image);
    * as the image's stored 8-bit samples, ``image`` (H, W, 3 or 4) uint8, shared by every texture made of
      the same file (:func:`fxval.imageio.decoding_once`): one whose factors are all 1 (a glTF texture
      without factors, the common case). ``srgb`` says whether the colour channels are sRGB-encoded (base
      colour, emissive) or linear (metallic-roughness, normal); ``image_alpha`` whether channel 3 is its
      alpha (linear). Each renderer reads the samples at their own depth (:attr:`compact`); ``texels`` and
      ``alpha`` are then decoded on each access (the float32 values the first form would hold, to the bit),
      and not kept.
    """

    __slots__ = ("name", "wrap", "uv_matrix", "image", "srgb", "image_alpha", "float_texels", "float_alpha")

    def __init__(self, name: str, texels: np.ndarray | None = None, alpha: np.ndarray | None = None,
                 wrap: str = "repeat", uv_matrix=IDENTITY_UV, *, image: np.ndarray | None = None, srgb: bool = True,
                 image_alpha: bool = False):
        if (texels is None) == (image is None):
            raise ValueError("a Texture holds either float texels or an 8-bit image")
        if image is not None and (image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4)):
            raise ValueError(f"a Texture's image is 8-bit RGB or RGBA, not {image.dtype} {image.shape}")
        self.name, self.wrap, self.uv_matrix = name, wrap, uv_matrix
        self.image, self.srgb, self.image_alpha = image, srgb, bool(image_alpha and image is not None
                                                                    and image.shape[2] == 4)
        self.float_texels, self.float_alpha = texels, alpha

    @property
    def compact(self) -> bool:
        """Whether it holds its image's 8-bit samples (not float32 texels)."""
        return self.image is not None

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        source = self.image if self.image is not None else self.float_texels
        return int(source.shape[0]), int(source.shape[1])

    @property
    def has_alpha(self) -> bool:
        return self.image_alpha if self.image is not None else self.float_alpha is not None

    @property
    def texels(self) -> np.ndarray:
        """Linear RGB float32 (H, W, 3) (decoded from ``image`` on each access where it is compact)."""
        if self.image is None:
            return self.float_texels
        table = code_table(np.dtype(np.uint8), srgb=self.srgb).astype(np.float32)
        return table[self.image[..., :3]]

    @property
    def alpha(self) -> np.ndarray | None:
        """Linear alpha float32 (H, W), or None (opaque)."""
        if self.image is None:
            return self.float_alpha
        if not self.image_alpha:
            return None
        return code_table(np.dtype(np.uint8), srgb=False).astype(np.float32)[self.image[..., 3]]

    @property
    def nbytes(self) -> int:
        """The bytes it holds (an image shared with other textures counted in each)."""
        if self.image is not None:
            return self.image.nbytes
        return self.float_texels.nbytes + (0 if self.float_alpha is None else self.float_alpha.nbytes)

    def __repr__(self) -> str:
        h, w = self.shape
        kind = f"8-bit {'sRGB' if self.srgb else 'linear'}" if self.compact else "float32"
        return f"Texture({self.name!r}, {w}x{h} {kind}, {self.wrap}{', alpha' if self.has_alpha else ''})"


def compact_texture(name: str, pixels: np.ndarray, *, srgb: bool, keep_alpha: bool, wrap: str,
                    uv_matrix=IDENTITY_UV) -> Texture | None:
    """A texture holding ``pixels`` (stored samples) as they are, or None where they are not 8-bit RGB or
    RGBA; its alpha kept where ``keep_alpha`` and some texel's alpha is below 1."""
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        return None
    alpha = keep_alpha and pixels.shape[2] == 4 and bool(np.any(pixels[..., 3] < 255))
    return Texture(name, image=np.ascontiguousarray(pixels), srgb=srgb, image_alpha=alpha, wrap=wrap,
                   uv_matrix=uv_matrix)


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
                        dissolve: float = 1.0, compact: bool = True) -> Texture:
    """The texture of ``material`` made of stored samples (:func:`fxval.imageio.read_pixels`): its colour
    factor applied, its alpha (``opacity``'s alpha, else its first channel, when given: an MTL ``map_d``)
    times ``dissolve`` kept when the material has an alpha test and some texel's alpha is below 1.

    The texels are those of :func:`make_texture` of :func:`decode_image` to the bit, made channel by channel
    through each code's value: 12 bytes a pixel for the texels and 4 for the alpha, with the samples. Where
    ``compact`` and the colour factor is 1, with neither an opacity map nor a dissolve, it holds the 8-bit
    samples themselves (:class:`Texture`).
    """
    if compact and opacity is None and dissolve >= 1.0 and all(f == 1.0 for f in material.albedo_factor):
        made = compact_texture(name, pixels, srgb=True, keep_alpha=material.alpha_cutoff is not None,
                               wrap=material.wrap)
        if made is not None:
            return made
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
        # Builtins (256x256, the embedded scenes') stay float32: the path their approved figures come from.
        return texture_from_pixels(ref, builtin_pixels(ref, where), material, where, compact=False)
    return texture_from_pixels(ref, read_image(scene.resolve(ref), where), material, where)


def compact_slot(name: str, pixels: np.ndarray, material, slot: str) -> Texture | None:
    """The texture of ``slot`` holding ``pixels`` as stored (:func:`compact_texture`) where the material's
    factors leave its values as they are (all 1: base colour, emissive, metallic-roughness; a normal map's
    are its own), else None."""
    spec = material.slots()[slot]
    if slot == "base_color" and tuple(material.base_color) == (1.0, 1.0, 1.0) and material.base_alpha == 1.0:
        srgb, keep_alpha = True, material.alpha_mode != "OPAQUE"
    elif slot == "emissive" and tuple(material.emissive) == (1.0, 1.0, 1.0):
        srgb, keep_alpha = True, False
    elif slot == "metallic_roughness" and material.roughness == 1.0 and material.metallic == 1.0:
        srgb, keep_alpha = False, False
    elif slot == "normal":
        srgb, keep_alpha = False, False
    else:
        return None
    return compact_texture(name, pixels, srgb=srgb, keep_alpha=keep_alpha, wrap=spec.wrap,
                           uv_matrix=spec.uv_matrix())


def slot_texture(name: str, pixels: np.ndarray, material, slot: str, where: str, *, compact: bool = True) -> Texture:
    """The texture of slot ``slot`` of a :class:`~fxval.scene.model.MetallicRoughness` ``material`` made of
    stored samples, with the material's factors applied, as both renderers read it:

    * ``base_color``: sRGB-decoded x ``base_color``; its alpha x ``base_alpha``, kept for MASK and BLEND;
    * ``metallic_roughness``: linear; green x ``roughness``, blue x ``metallic`` (red is not read);
    * ``normal``: the stored values, linear in [0, 1] (a renderer decodes 2c - 1);
    * ``occlusion``: ``1 + occlusion_strength x (red - 1)`` in every channel, the ambient term's factor;
    * ``emissive``: sRGB-decoded x ``emissive`` (radiance).

    Where ``compact`` and those factors are 1, it holds the 8-bit samples themselves (:func:`compact_slot`).
    """
    made = compact_slot(name, pixels, material, slot) if compact else None
    if made is not None:
        return made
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
        builtin = (images is None or slot not in images) and spec.image.startswith("builtin:")
        if images is not None and slot in images:
            data = images[slot]
        elif builtin:
            data = builtin_pixels(spec.image, here)
        else:
            data = read_image(scene.resolve(spec.image), here)
        out[slot_key(material_name, slot)] = slot_texture(spec.image, data, material, slot, here,
                                                          compact=not builtin)
    return out
