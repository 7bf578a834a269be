"""Image files: OpenEXR (linear HDR) and PNG (sRGB-encoded display values).

Conventions
-----------
* In memory, images are ``float32`` arrays of shape ``(H, W, 3)`` holding
  *linear* RGB.  :func:`read_image` always returns that layout.
* ``.exr`` files hold linear values, written as 32-bit floats (unchanged) or
  as half floats (:func:`write_exr`'s ``precision``); half-float files are
  widened to ``float32`` on read.
* ``.png`` files hold sRGB-encoded display values.  :func:`read_image`
  decodes them to linear with the sRGB EOTF (:func:`srgb_decode`);
  :func:`write_png` expects values that are already display-encoded in
  ``[0, 1]`` (e.g. the output of :func:`fxval.compare.tonemap`) and only
  quantises them to 8 bits.
* Every writer is atomic: the data goes to a temporary file in the
  destination folder which then replaces the destination with
  :func:`os.replace`, so an interrupted run leaves either the old file or the
  complete new one, never a half-written file.
* Problems with the files themselves (missing, unreadable, not an image, no
  RGB channels) raise :class:`fxval.errors.InputError` with a one-line
  message that names the file.
* Every image fxval decodes (compared images, textures of scene files and
  glTFs, baselines, report data) goes through :func:`read_pixels` or
  :func:`read_exr_channels`, which read the declared size from the header
  first and refuse an image of more than :func:`max_image_pixels` pixels
  (``FXVAL_MAX_PIXELS``) before any pixel is decoded; decoding then takes
  memory in proportion to the declared size, whatever the file's
  compressed data would inflate to.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import io
import math
import os
import struct
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.files import atomic_target
from fxval.inputfiles import file_problem

__all__ = ["read_image", "read_pixels", "pillow_pixels", "pixel_allowance", "charge_pixels", "read_exr_channels",
           "image_header", "image_size", "max_image_pixels", "check_pixel_budget", "memory_for", "MAX_IMAGE_SIDE",
           "ImageHeader", "linear_rgb",
           "write_exr", "stored_precision", "exr_precision", "write_png", "srgb_encode", "srgb_decode"]

_EXR_MAGIC = b"\x76\x2f\x31\x01"

# The pixel budget of every image read: 64 Mpixel (8192x8192) unless FXVAL_MAX_PIXELS says otherwise. The
# largest image fxval renders is 8K (7680x4320), so every image worth comparing fits; its float32 RGB is
# 0.8 GB. The header is checked before any pixel is decoded: a 430 KB PNG may declare 12000x12000 pixels.
MAX_PIXELS_VARIABLE = "FXVAL_MAX_PIXELS"
DEFAULT_MAX_PIXELS = 8192 * 8192
# The longest side of any image read, whatever the pixel budget: a 16-bit PNG's row filters are undone one
# anti-diagonal at a time (width + height - 1 steps), so the side, not the pixel count, bounds that work.
# No texture or render fxval reads is longer.
MAX_IMAGE_SIDE = 32768
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# The raster formats read through Pillow: those a texture or a glTF image is stored in. Pillow would try
# every format it knows otherwise, some of which run an external program (EPS: Ghostscript).
PILLOW_FORMATS = ("PNG", "JPEG", "WEBP", "BMP", "TGA", "TIFF", "GIF")

PathLike = str | os.PathLike


# --------------------------------------------------------------------------
# sRGB transfer functions
# --------------------------------------------------------------------------


def _float_array(x) -> tuple[np.ndarray, np.dtype]:
    arr = np.asarray(x)
    out_dtype = arr.dtype if arr.dtype in (np.float32, np.float64) else np.dtype(np.float64)
    return arr.astype(np.float64, copy=False), out_dtype


def srgb_encode(linear) -> np.ndarray:
    """Encode linear values with the sRGB OETF (IEC 61966-2-1).

    ``12.92 * x`` for ``x <= 0.0031308``, else ``1.055 * x**(1/2.4) - 0.055``.

    Parameters
    ----------
    linear : array_like
        Linear values.  Nothing is clamped: values above 1 follow the power
        segment and negative values the linear segment.

    Returns
    -------
    numpy.ndarray
        Encoded values, ``float32`` for ``float32`` input, else ``float64``.
    """
    x, dtype = _float_array(linear)
    power = 1.055 * np.power(np.maximum(x, 0.0031308), 1.0 / 2.4) - 0.055
    return np.where(x <= 0.0031308, 12.92 * x, power).astype(dtype, copy=False)


def srgb_decode(encoded) -> np.ndarray:
    """Decode sRGB-encoded values to linear with the sRGB EOTF (IEC 61966-2-1).

    ``c / 12.92`` for ``c <= 0.04045``, else ``((c + 0.055) / 1.055)**2.4``;
    the inverse of :func:`srgb_encode`.

    Parameters
    ----------
    encoded : array_like
        Encoded values, normally in ``[0, 1]``.

    Returns
    -------
    numpy.ndarray
        Linear values, ``float32`` for ``float32`` input, else ``float64``.
    """
    c, dtype = _float_array(encoded)
    power = np.power((np.maximum(c, 0.04045) + 0.055) / 1.055, 2.4)
    return np.where(c <= 0.04045, c / 12.92, power).astype(dtype, copy=False)


REC709_LUMINANCE = (0.2126, 0.7152, 0.0722)  # relative luminance of linear Rec.709 RGB


def luminance(rgb, dtype=np.float32) -> np.ndarray:
    """Rec.709 relative luminance of linear RGB ``(..., 3)``, weights of type ``dtype`` (the result's type
    for float32 input)."""
    return np.asarray(rgb) @ np.array(REC709_LUMINANCE, dtype=dtype)


# --------------------------------------------------------------------------
# Atomic writes
# --------------------------------------------------------------------------


@contextlib.contextmanager
def _atomic_target(path: PathLike) -> Iterator[str]:
    """:func:`fxval.files.atomic_target` (flushed to disk) of *path*, whose folder must exist."""
    target = Path(os.path.abspath(os.fspath(path)))
    if not target.parent.is_dir():
        raise InputError(f"{os.fspath(path)}: output folder {target.parent} does not exist")
    with atomic_target(target, fsync=True) as tmp:
        yield str(tmp)


# --------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------


HALF_MAX = float(np.finfo(np.float16).max)  # 65504: a larger value would be written as infinity
PRECISIONS = ("float", "half")


def stored_precision(values, precision: str) -> str:
    """The precision :func:`write_exr` stores ``values`` in: ``"float"`` when asked for, or when a finite
    value lies beyond half range (it would become infinity); else ``"half"``."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown EXR precision '{precision}' ({', '.join(PRECISIONS)})")
    finite = np.abs(np.asarray(values, dtype=np.float32))
    finite = finite[np.isfinite(finite)]
    return "half" if precision == "half" and float(finite.max(initial=0.0)) <= HALF_MAX else "float"


def write_exr(path: PathLike, rgb, *, precision: str = "float") -> str:
    """Write a linear image to an OpenEXR file, atomically.

    Pixels are stored with lossless ZIP compression, as 32-bit floats (``precision="float"``:
    :func:`read_image` returns exactly the ``float32`` values written) or as half floats
    (``precision="half"``: each value rounded to 11 significant bits; a fifth of the file on fxval's
    renders, whose float32 low mantissa bits ZIP cannot compress; an image with a finite value beyond
    half range, 65504, is stored as 32-bit floats instead, never clipped). ZIP rather than PIZ: on
    fxval's renders it was 8 to 35% smaller in half floats, and every EXR reader has it.

    Parameters
    ----------
    path : str or os.PathLike
        Destination ``.exr`` file; replaced if it exists.
    rgb : array_like
        ``(H, W, 3)`` RGB, written as channels R, G, B; or ``(H, W)`` (or
        ``(H, W, 1)``) single-channel data, written as channel Y.
    precision : {"float", "half"}
        See above.

    Returns
    -------
    str
        The precision stored: ``"float"`` or ``"half"``.

    Raises
    ------
    ValueError
        If *rgb* has another shape, or *precision* is unknown.
    fxval.errors.InputError
        If the destination folder does not exist.
    """
    import OpenEXR

    arr = np.asarray(rgb)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise ValueError(f"write_exr expects an HxWx3 or HxW array, got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"write_exr got an empty image of shape {arr.shape}")
    stored = stored_precision(arr, precision)
    data = np.ascontiguousarray(arr, dtype=np.float16 if stored == "half" else np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with _atomic_target(path) as tmp:
        with OpenEXR.File(header, {"RGB" if arr.ndim == 3 else "Y": data}) as exr:
            exr.write(tmp)
    return stored


def write_png(path: PathLike, display_rgb_0_1, *, pnginfo=None) -> None:
    """Write display values to an 8-bit PNG file, atomically.

    No transfer function is applied: the values are taken to be display
    (sRGB-encoded) values already, e.g. from :func:`fxval.compare.tonemap`.

    Parameters
    ----------
    path : str or os.PathLike
        Destination ``.png`` file; replaced if it exists.
    display_rgb_0_1 : array_like
        ``(H, W, 3)`` RGB, ``(H, W, 4)`` RGBA or ``(H, W)`` grey.  Floating
        point values are clipped to ``[0, 1]`` and rounded to ``0..255``;
        ``uint8`` arrays are written unchanged. An RGB image of at most 256 colours is written as
        a palette PNG (the same pixels, fewer bytes).
    pnginfo : PIL.PngImagePlugin.PngInfo, optional
        Text chunks to write before the image data (fxval's mark: :func:`fxval.outdir.png_mark`).

    Raises
    ------
    ValueError
        If the array has another shape, or non-finite values.
    fxval.errors.InputError
        If the destination folder does not exist.
    """
    import imageio.v3 as iio

    arr = np.asarray(display_rgb_0_1)
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (3, 4))):
        raise ValueError(f"write_png expects an HxWx3, HxWx4 or HxW array, got shape {arr.shape}")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(f"write_png expects float values in [0, 1] or uint8, got {arr.dtype}")
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        if bad:
            raise ValueError(f"write_png got {bad} non-finite values")
        arr = np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    indexed = _palette_of(arr)
    with _atomic_target(path) as tmp:
        extra = {} if pnginfo is None else {"pnginfo": pnginfo}
        if indexed is None:
            iio.imwrite(tmp, np.ascontiguousarray(arr), extension=".png", **extra)
        else:  # the same pixels, in a third of the bytes or less
            from PIL import Image

            picture = Image.fromarray(indexed[0], mode="P")
            picture.putpalette(indexed[1].reshape(-1).tolist())
            picture.save(tmp, format="PNG", **extra)


def _palette_of(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(indices, palette)`` of an ``(H, W, 3)`` uint8 image of at most 256 colours (a false-colour map):
    ``palette[indices]`` is the image; None for any other image."""
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.size == 0:
        return None
    packed = (arr[..., 0].astype(np.uint32) << 16) | (arr[..., 1].astype(np.uint32) << 8) | arr[..., 2]
    colours, indices = np.unique(packed.reshape(-1), return_inverse=True)
    if len(colours) > 256:
        return None
    palette = np.stack([(colours >> 16) & 255, (colours >> 8) & 255, colours & 255], axis=-1).astype(np.uint8)
    return indices.reshape(arr.shape[:2]).astype(np.uint8), palette


# --------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------


def max_image_pixels() -> int:
    """The pixel budget of one image read: ``FXVAL_MAX_PIXELS`` if set, else :data:`DEFAULT_MAX_PIXELS`.

    Raises
    ------
    fxval.errors.InputError
        If ``FXVAL_MAX_PIXELS`` is not a positive integer.
    """
    text = os.environ.get(MAX_PIXELS_VARIABLE)
    if text is None or not text.strip():
        return DEFAULT_MAX_PIXELS
    try:
        value = int(text.strip().replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise InputError(f"{MAX_PIXELS_VARIABLE}={text!r}: expected a positive whole number of pixels")
    return value


@dataclass(frozen=True)
class ImageHeader:
    """What an image file declares before any pixel is decoded: its size, channels and bytes per sample."""

    width: int
    height: int
    channels: int
    sample_bytes: int
    format: str

    @property
    def pixels(self) -> int:
        return self.width * self.height


@contextlib.contextmanager
def memory_for(name: str, variable: str = MAX_PIXELS_VARIABLE) -> Iterator[None]:
    """Within the block, running out of memory while decoding the image ``name`` is an InputError naming
    it, with the limit ``variable`` that refuses such images before they are decoded: an image within the
    budget may still not fit the memory at hand."""
    try:
        yield
    except MemoryError:
        raise InputError(f"{name}: not enough memory to decode this image (set {variable} lower to refuse "
                         "images of its size before decoding, or free memory)") from None


def check_pixel_budget(header: ImageHeader, name: str) -> None:
    """An :class:`InputError` naming ``name`` if ``header`` declares an empty image, a side longer than
    :data:`MAX_IMAGE_SIDE` or more pixels than :func:`max_image_pixels`, with how to raise the budget."""
    if header.width <= 0 or header.height <= 0:
        raise InputError(f"{name}: the image declares an empty size ({header.width}x{header.height})")
    budget = max_image_pixels()
    if header.pixels > budget:
        side = math.isqrt(budget)
        square = f"{side}x{side}, " if side * side == budget else ""
        raise InputError(f"{name}: the image declares {header.width}x{header.height} = {header.pixels} pixels, "
                         f"more than the budget of {budget} pixels ({square}set {MAX_PIXELS_VARIABLE} to raise it)")
    if max(header.width, header.height) > MAX_IMAGE_SIDE:
        raise InputError(f"{name}: the image declares {header.width}x{header.height} pixels, a side longer than "
                         f"fxval's limit of {MAX_IMAGE_SIDE} pixels")


@dataclass
class PixelAllowance:
    """Pixels that the images read within :func:`pixel_allowance` may hold together."""

    limit: int
    what: str
    variable: str
    used: int = 0


_ALLOWANCE: contextvars.ContextVar[PixelAllowance | None] = contextvars.ContextVar("pixel_allowance", default=None)


@contextlib.contextmanager
def pixel_allowance(limit: int, what: str, variable: str) -> Iterator[PixelAllowance]:
    """Within the block, every image :func:`read_pixels` decodes is charged (:func:`charge_pixels`) its
    declared pixels before it is decoded, and refused once they come to more than ``limit`` together:
    the textures of one scene. ``what`` and ``variable`` name the limit and how to raise it in the message."""
    token = _ALLOWANCE.set(PixelAllowance(limit, what, variable))
    try:
        yield _ALLOWANCE.get()
    finally:
        _ALLOWANCE.reset(token)


def charge_pixels(pixels: int, name: str) -> None:
    """Charge ``pixels`` (of the image ``name``) to the :func:`pixel_allowance` in force, if any; an
    InputError naming ``name`` if that takes it past its limit."""
    allowance = _ALLOWANCE.get()
    if allowance is None:
        return
    allowance.used += pixels
    if allowance.used > allowance.limit:
        raise InputError(f"{name}: with this image, {allowance.used} {allowance.what}, more than the limit of "
                         f"{allowance.limit} (set {allowance.variable} to raise it)")


def _source_bytes(source) -> io.BufferedIOBase:
    """A binary stream of ``source`` (a path or bytes), for the caller to close."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source))
    problem = file_problem(Path(source))
    if problem is not None:
        raise InputError(f"{os.fspath(source)}: {problem}")
    try:
        return open(source, "rb")
    except OSError as exc:
        raise InputError(f"{os.fspath(source)}: cannot read file ({exc.strerror or exc})") from None


def _png_ihdr(head: bytes) -> tuple[int, int, int, int, int] | None:
    """(width, height, bit depth, colour type, interlace) of a PNG's first chunk, or None if not a PNG."""
    if len(head) < 33 or head[:8] != _PNG_MAGIC or head[12:16] != b"IHDR":
        return None
    width, height, depth, colour_type, _, _, interlace = struct.unpack(">IIBBBBB", head[16:29])
    return width, height, depth, colour_type, interlace


_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def image_header(source, name: str) -> ImageHeader:
    """The declared size of an image (a path, or the bytes of one) without decoding a pixel: OpenEXR's
    header, a PNG's IHDR, or what Pillow reads of the other formats' headers (:data:`PILLOW_FORMATS`).

    Raises
    ------
    fxval.errors.InputError
        If the source cannot be read or is not an image of those formats.
    """
    stream = _source_bytes(source)
    with stream:
        head = stream.read(64)
        if head[:4] == _EXR_MAGIC:
            if not isinstance(source, (str, os.PathLike)):
                raise InputError(f"{name}: an OpenEXR image is read from a file only")
            return _exr_header(os.fspath(source), name)
        ihdr = _png_ihdr(head)
        if ihdr is not None:
            width, height, depth, colour_type, _ = ihdr
            if colour_type not in _PNG_CHANNELS:
                raise InputError(f"{name}: PNG header declares an unknown colour type {colour_type}")
            return ImageHeader(width, height, _PNG_CHANNELS[colour_type], 2 if depth == 16 else 1, "PNG")
        stream.seek(0)
        image = _pillow_open(stream, name)
        with image:
            return ImageHeader(image.width, image.height, len(image.getbands()), 2 if "16" in image.mode else 1,
                               image.format or "?")


def _pillow_open(stream, name: str, known_format: str | None = None):
    """Pillow's lazy image of ``stream`` (its header read, no pixel decoded); ``known_format`` when the
    magic bytes already say which format it is."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            # The pixel budget is checked on the header; Pillow's own, lower one would warn on its way.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            return Image.open(stream, formats=(known_format,) if known_format else PILLOW_FORMATS)
    except UnidentifiedImageError as exc:
        if known_format:
            raise InputError(f"{name}: cannot read {known_format} file, corrupt or truncated ({_one_line(exc)})"
                             ) from None
        raise InputError(f"{name}: cannot be read as an image, not of a known format ({', '.join(('OpenEXR',) + PILLOW_FORMATS)})"
                         ) from None
    except Image.DecompressionBombError as exc:
        raise InputError(f"{name}: {_one_line(exc)}") from None
    except Exception as exc:
        raise InputError(f"{name}: cannot read the image header, corrupt or truncated ({_one_line(exc)})") from None


_DECODED: contextvars.ContextVar[dict[bytes, np.ndarray] | None] = contextvars.ContextVar("decoded", default=None)


@contextlib.contextmanager
def decoding_once() -> Iterator[None]:
    """Within the block, :func:`read_pixels` decodes each image content once: a source whose bytes equal
    those of one read before (the same file, a copy of it, or the same bytes embedded twice) returns that
    image's array, read-only. A scene's bake holds it, so every material, slot and renderer that names an
    image shares one array of its samples. Each read is still charged to the pixel allowance: the limit
    counts the texels the scene's materials read, however they are stored."""
    token = _DECODED.set({})
    try:
        yield
    finally:
        _DECODED.reset(token)


def read_pixels(source, name: str) -> np.ndarray:
    """:func:`decode_pixels` of ``source``, or the array of the same content decoded before within
    :func:`decoding_once` (read-only)."""
    seen = _DECODED.get()
    if seen is None:
        return decode_pixels(source, name)
    if not isinstance(source, (bytes, bytearray, memoryview)):
        with _source_bytes(source) as stream:
            source = stream.read()
    key = hashlib.sha256(source).digest()
    if key in seen:
        charge_pixels(seen[key].shape[0] * seen[key].shape[1], name)
        return seen[key]
    pixels = decode_pixels(source, name)
    pixels.flags.writeable = False
    seen[key] = pixels
    return pixels


def decode_pixels(source, name: str) -> np.ndarray:
    """The samples of a raster image (a path, or the bytes of one) as stored, decoded within the pixel
    budget: ``uint8`` or ``uint16`` (16-bit PNG), ``(H, W)`` grey or ``(H, W, C)`` with C = 2 (grey and
    alpha), 3 (RGB) or 4 (RGBA). A palette image is expanded to RGB (RGBA if it has transparency), other
    colour spaces (CMYK, YCbCr) converted to RGB, a bilevel image to 0 and 255.

    The declared size is checked (:func:`check_pixel_budget`) before any pixel is decoded, and decoding
    stops once the declared pixels are filled: compressed data beyond them is never inflated.

    Parameters
    ----------
    source : str, os.PathLike or bytes
        The image file, or its bytes (a glTF's embedded image).
    name : str
        How messages name the image.

    Raises
    ------
    fxval.errors.InputError
        If the source cannot be read, is not an image of :data:`PILLOW_FORMATS`, is corrupt or truncated,
        or declares more pixels than the budget.
    """
    stream = _source_bytes(source)
    with stream, memory_for(name):
        head = stream.read(64)
        stream.seek(0)
        ihdr = _png_ihdr(head)
        if ihdr is not None:
            width, height, depth, colour_type, interlace = ihdr
            header = ImageHeader(width, height, _PNG_CHANNELS.get(colour_type, 1), 2 if depth == 16 else 1, "PNG")
            check_pixel_budget(header, name)
            charge_pixels(header.pixels, name)
            if depth == 16 and colour_type in (2, 4, 6):
                # Pillow reduces 16-bit colour PNGs to 8 bits, so those are decoded here instead.
                if interlace:
                    raise InputError(f"{name}: interlaced 16-bit PNG is not supported; save it without interlacing")
                try:
                    return decode_png16(stream, width, height, _PNG_CHANNELS[colour_type])
                except (ValueError, zlib.error, struct.error) as exc:
                    raise InputError(f"{name}: cannot read PNG file, corrupt or truncated ({_one_line(exc)})"
                                     ) from None
        with _pillow_open(stream, name, "PNG" if ihdr is not None else None) as image:
            return pillow_pixels(image, name, charged=ihdr is not None)


def pillow_pixels(image, name: str, *, charged: bool = False) -> np.ndarray:
    """The samples of a Pillow image opened (lazily) elsewhere, as :func:`read_pixels` returns them, its
    declared size checked against the pixel budget (and charged to the :func:`pixel_allowance` in force
    unless ``charged`` already) before it is decoded: for the textures of an OBJ's MTL, which trimesh opens."""
    check_pixel_budget(ImageHeader(image.width, image.height, len(image.getbands()), 1, image.format or "?"), name)
    if not charged:
        charge_pixels(image.width * image.height, name)
    try:
        image.load()
        return _pillow_samples(image, name)
    except (InputError, MemoryError):
        raise
    except Exception as exc:
        raise InputError(f"{name}: cannot read {image.format or 'the'} image, corrupt or truncated "
                         f"({_one_line(exc)})") from None


def _pillow_samples(image, name: str) -> np.ndarray:
    """A loaded Pillow image's samples as :func:`read_pixels` returns them."""
    mode = image.mode
    if mode == "P":
        image = image.convert("RGBA" if "transparency" in image.info else "RGB")
    elif mode == "PA":
        image = image.convert("RGBA")
    elif mode == "1":
        image = image.convert("L")
    elif mode in ("I;16", "I;16L", "I;16B", "I;16N"):
        return np.asarray(image, dtype=np.uint16)
    elif mode not in ("L", "LA", "RGB", "RGBA"):
        if mode in ("I", "F", "I;16S"):
            raise InputError(f"{name}: {mode!r} (32-bit or signed) images are not supported; expected 8- or "
                             "16-bit grey, RGB or RGBA")
        image = image.convert("RGB")
    return np.asarray(image)


def _exr_header(name: str, label: str) -> ImageHeader:
    import OpenEXR

    try:
        with OpenEXR.File(name, header_only=True) as exr:  # its header is emptied when the file closes
            header = exr.header()
            (xmin, ymin), (xmax, ymax) = header["dataWindow"]
            channels = len(header["channels"])
    except Exception as exc:
        raise InputError(f"{label}: cannot read OpenEXR file, corrupt or truncated ({_one_line(exc)})") from None
    return ImageHeader(int(xmax) - int(xmin) + 1, int(ymax) - int(ymin) + 1, max(channels, 1), 4, "OpenEXR")


def read_exr_channels(path: PathLike, name: str | None = None) -> dict[str, np.ndarray]:
    """The channels of an OpenEXR file's first part, by name, after its header's data window has been
    checked against the pixel budget (:func:`check_pixel_budget`).

    Raises
    ------
    fxval.errors.InputError
        If the file cannot be read as OpenEXR, or declares more pixels than the budget.
    """
    import OpenEXR

    path = os.fspath(path)
    name = name or path
    problem = file_problem(Path(path))
    if problem is not None:
        raise InputError(f"{name}: {problem}")
    check_pixel_budget(_exr_header(path, name), name)
    try:
        with OpenEXR.File(path, separate_channels=True) as exr:
            return {key: np.asarray(ch.pixels) for key, ch in exr.channels().items()}
    except Exception as exc:
        raise InputError(f"{name}: cannot read OpenEXR file, corrupt or truncated ({_one_line(exc)})") from None


def read_image(path: PathLike) -> np.ndarray:
    """Read an ``.exr`` or ``.png`` file as linear RGB.

    * ``.exr``: channels R, G, B of the first part (any extra channels such
      as A or Z are ignored); a luminance-only file (channel Y) is returned
      as grey RGB.  Half floats are widened to ``float32``.
    * ``.png``: 8- or 16-bit, grey, grey+alpha, palette, RGB or RGBA; the
      values are taken as sRGB-encoded and decoded to linear with
      :func:`srgb_decode`.  Alpha is dropped.

    Both are read within the pixel budget (:func:`read_pixels`,
    :func:`read_exr_channels`).

    Parameters
    ----------
    path : str or os.PathLike
        The image file; the format is chosen by the extension.

    Returns
    -------
    numpy.ndarray
        ``float32`` array of shape ``(H, W, 3)``, linear RGB.

    Raises
    ------
    fxval.errors.InputError
        If the file is missing, unreadable, not an image of the format its
        extension says, has no RGB channels, or declares more pixels than
        the budget.
    """
    name = os.fspath(path)
    with memory_for(name):
        if _checked_image_file(name) == ".exr":
            return _read_exr(name)
        return linear_rgb(read_pixels(name, name), name)


def _checked_image_file(name: str) -> str:
    """The extension of an image file that :func:`read_image` reads, ``.exr`` or ``.png``, after checking
    that it exists, is a regular file and starts as its format does; else an InputError naming it."""
    if not os.path.exists(name):
        raise InputError(f"{name}: file does not exist")
    if os.path.isdir(name):
        raise InputError(f"{name}: is a folder, not an image file")
    ext = Path(name).suffix.lower()
    if ext not in (".exr", ".png"):
        raise InputError(f"{name}: unsupported image format {ext or '(no extension)'!r}, expected .exr or .png")
    problem = file_problem(Path(name))
    if problem is not None:
        raise InputError(f"{name}: {problem}")
    try:
        with open(name, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise InputError(f"{name}: cannot read file ({exc.strerror or exc})") from exc
    if ext == ".exr" and magic[:4] != _EXR_MAGIC:
        raise InputError(f"{name}: not an OpenEXR image")
    if ext == ".png" and magic != _PNG_MAGIC:
        raise InputError(f"{name}: not a PNG image")
    return ext


def image_size(path: PathLike) -> tuple[int, int]:
    """``(width, height)`` that an ``.exr`` or ``.png`` file of :func:`read_image` declares, within the
    pixel budget, with nothing decoded: to refuse images that cannot be compared before decoding any.

    Raises
    ------
    fxval.errors.InputError
        As :func:`read_image` for the file itself, or if it declares more pixels than the budget.
    """
    name = os.fspath(path)
    _checked_image_file(name)
    header = image_header(name, name)
    check_pixel_budget(header, name)
    return header.width, header.height


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _read_exr(name: str) -> np.ndarray:
    channels = read_exr_channels(name)
    if all(k in channels for k in "RGB"):
        planes = [channels[k] for k in "RGB"]
    elif "Y" in channels:
        planes = [channels["Y"]] * 3
    else:
        found = ", ".join(sorted(channels)) or "none"
        raise InputError(f"{name}: OpenEXR file has no RGB channels (R, G, B or Y); found: {found}")
    if any(p.dtype == object or p.ndim != 2 for p in planes):
        raise InputError(f"{name}: OpenEXR file holds deep data, not a flat image")
    return np.ascontiguousarray(np.stack(planes, axis=-1), dtype=np.float32)


def exr_precision(path: PathLike) -> str:
    """What an OpenEXR file of :func:`write_exr` stores: ``"half"`` or ``"float"`` (its channels' type).

    Raises
    ------
    fxval.errors.InputError
        If the file cannot be read as OpenEXR, or its channels are of mixed or other types.
    """
    name = os.fspath(path)
    types = {np.asarray(pixels).dtype for pixels in read_exr_channels(name).values()}
    known = {np.dtype(np.float16): "half", np.dtype(np.float32): "float"}
    if len(types) != 1 or next(iter(types)) not in known:
        raise InputError(f"{name}: OpenEXR channels are not all half or all float")
    return known[types.pop()]


def _srgb_table(levels: int) -> np.ndarray:
    """Linear float32 of every sample value ``0 .. levels - 1``, as :func:`srgb_decode` of ``value / top``
    in float32 gives it: decoding by table takes 4 bytes a sample, where the formula takes several float64
    copies of the image."""
    codes = np.arange(levels, dtype=np.float32) / np.float32(levels - 1)
    return np.ascontiguousarray(srgb_decode(codes), dtype=np.float32)


def linear_rgb(values: np.ndarray, name: str) -> np.ndarray:
    """Stored sRGB samples of :func:`read_pixels` as linear ``float32`` RGB ``(H, W, 3)``: grey repeated
    on the three channels, alpha dropped."""
    if values.dtype == np.bool_:
        values = values.astype(np.uint8) * np.uint8(255)
    if values.dtype == np.uint8:
        table = _srgb_table(256)
    elif values.dtype == np.uint16:
        table = _srgb_table(65536)
    else:
        raise InputError(f"{name}: unsupported sample type {values.dtype}")
    if values.ndim == 2:
        values = values[:, :, None]
    colour = values[:, :, :3] if values.shape[2] >= 3 else values[:, :, :1]
    linear = table[colour]
    if linear.shape[2] == 1:
        linear = np.repeat(linear, 3, axis=2)
    return np.ascontiguousarray(linear, dtype=np.float32)


def decode_png16(stream, width: int, height: int, samples: int) -> np.ndarray:
    """Decode a non-interlaced 16-bit PNG (``stream`` at its start; ``samples`` channels) to uint16
    ``(H, W, samples)``.

    The chunks are read one at a time and the image data inflated only as far as the declared size needs:
    a file whose compressed stream would inflate to far more is read no further than that.
    """
    bpp = 2 * samples  # bytes per pixel
    stride = 1 + width * bpp
    needed = stride * height
    raw = bytearray(needed)
    filled = 0
    inflate = zlib.decompressobj()
    stream.seek(len(_PNG_MAGIC))
    while filled < needed:
        head = stream.read(8)
        if len(head) < 8:
            raise ValueError("image file is truncated")
        length, kind = struct.unpack(">I4s", head)
        if kind == b"IEND":
            break
        if kind != b"IDAT":
            stream.seek(length + 4, os.SEEK_CUR)  # the chunk and its CRC
            continue
        remaining = length
        while remaining and filled < needed:
            block = stream.read(min(remaining, 1 << 20))
            if not block:
                raise ValueError("image file is truncated")
            remaining -= len(block)
            pending = block
            while pending and filled < needed:
                out = inflate.decompress(pending, min(needed - filled, 1 << 24))  # 16 MB at a time
                raw[filled:filled + len(out)] = out
                filled += len(out)
                pending = inflate.unconsumed_tail
                if inflate.eof:
                    break
            if inflate.eof:
                break
        if inflate.eof:
            break
        stream.seek(remaining + 4, os.SEEK_CUR)
    if filled < needed:
        raise ValueError("image file is truncated")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride)
    filters = rows[:, 0]
    if int(filters.max(initial=0)) > 4:
        raise ValueError(f"invalid PNG row filter {int(filters.max())}")
    # The filtered bytes of every row, viewed (not copied) as (H, W, bytes per pixel).
    filtered = np.lib.stride_tricks.as_strided(rows[:, 1:], shape=(height, width, bpp), strides=(stride, bpp, 1),
                                               writeable=False)
    out = np.ascontiguousarray(_unfilter(filtered, filters))
    # Samples are big-endian: high byte first.
    return out.view(">u2").reshape(height, width, samples).astype(np.uint16)


def _unfilter(filt: np.ndarray, filters: np.ndarray) -> np.ndarray:
    """Undo PNG row filters; *filt* is ``(H, W, bytes_per_pixel)`` uint8, the result too.

    Pixel ``(y, x)`` depends on its left, upper and upper-left neighbours
    only, so all pixels on one anti-diagonal ``x + y = k`` are independent
    and are reconstructed together. Whole images are held as bytes; only one
    diagonal at a time is widened to compute on.
    """
    height, width, bpp = filt.shape
    # Zero border on top and left: a, b and c read as 0 outside the image.
    out = np.zeros((height + 1, width + 1, bpp), dtype=np.uint8)
    if np.all(filters <= 2):
        # None, Sub and Up only: whole rows at once (uint8 arithmetic wraps modulo 256, as PNG's does).
        for y in range(height):
            row = filt[y]
            if filters[y] == 1:
                row = np.cumsum(row, axis=0, dtype=np.uint8)
            elif filters[y] == 2:
                row = row + out[y, 1:]
            out[y + 1, 1:] = row
        return out[1:, 1:]
    kinds = filters[:, None]
    for k in range(height + width - 1):
        ys = np.arange(max(0, k - width + 1), min(height, k + 1))
        xs = k - ys
        r = filt[ys, xs].astype(np.int16)
        a = out[ys + 1, xs].astype(np.int16)
        b = out[ys, xs + 1].astype(np.int16)
        c = out[ys, xs].astype(np.int16)
        f = kinds[ys]
        p = a + b - c
        pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
        paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        pred = np.select([f == 1, f == 2, f == 3, f == 4], [a, b, (a + b) >> 1, paeth], 0)
        out[ys + 1, xs + 1] = (r + pred) & 0xFF
    return out[1:, 1:]
