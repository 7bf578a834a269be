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
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.files import atomic_target

__all__ = ["read_image", "write_exr", "stored_precision", "exr_precision", "write_png", "srgb_encode", "srgb_decode"]

_EXR_MAGIC = b"\x76\x2f\x31\x01"

# The largest PNG read: 8K x 8K pixels. The largest image fxval renders is 8K (7680x4320), so every image
# worth comparing fits; its float32 RGB is 0.8 GB, and decoding a 16-bit RGBA PNG of it takes a few GB
# more. The header (IHDR, always the first chunk) is checked before any pixel is decoded: a 5 MB file may
# declare 30000x30000 pixels, whose decoding would take 23 GB.
MAX_PNG_PIXELS = 8192 * 8192
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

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
        ``uint8`` arrays are written unchanged.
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
    with _atomic_target(path) as tmp:
        extra = {} if pnginfo is None else {"pnginfo": pnginfo}
        iio.imwrite(tmp, np.ascontiguousarray(arr), extension=".png", **extra)


# --------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------


def read_image(path: PathLike) -> np.ndarray:
    """Read an ``.exr`` or ``.png`` file as linear RGB.

    * ``.exr``: channels R, G, B of the first part (any extra channels such
      as A or Z are ignored); a luminance-only file (channel Y) is returned
      as grey RGB.  Half floats are widened to ``float32``.
    * ``.png``: 8- or 16-bit, grey, grey+alpha, palette, RGB or RGBA; the
      values are taken as sRGB-encoded and decoded to linear with
      :func:`srgb_decode`.  Alpha is dropped.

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
        extension says, or has no RGB channels.
    """
    name = os.fspath(path)
    if not os.path.exists(name):
        raise InputError(f"{name}: file does not exist")
    if os.path.isdir(name):
        raise InputError(f"{name}: is a folder, not an image file")
    ext = Path(name).suffix.lower()
    if ext not in (".exr", ".png"):
        raise InputError(f"{name}: unsupported image format {ext or '(no extension)'!r}, expected .exr or .png")
    try:
        with open(name, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise InputError(f"{name}: cannot read file ({exc.strerror or exc})") from exc
    if ext == ".exr":
        if magic[:4] != _EXR_MAGIC:
            raise InputError(f"{name}: not an OpenEXR image")
        return _read_exr(name)
    if magic != _PNG_MAGIC:
        raise InputError(f"{name}: not a PNG image")
    return _read_png(name)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _read_exr(name: str) -> np.ndarray:
    import OpenEXR

    try:
        with OpenEXR.File(name, separate_channels=True) as exr:
            channels = {key: np.asarray(ch.pixels) for key, ch in exr.channels().items()}
    except Exception as exc:
        raise InputError(f"{name}: cannot read OpenEXR file, corrupt or truncated ({_one_line(exc)})") from exc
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
    import OpenEXR

    name = os.fspath(path)
    try:
        with OpenEXR.File(name, separate_channels=True) as exr:  # a header alone does not know the types
            types = {channel.type() for channel in exr.channels().values()}
    except Exception as exc:
        raise InputError(f"{name}: cannot read OpenEXR file, corrupt or truncated ({_one_line(exc)})") from exc
    known = {OpenEXR.HALF: "half", OpenEXR.FLOAT: "float"}
    if len(types) != 1 or next(iter(types)) not in known:
        raise InputError(f"{name}: OpenEXR channels are not all half or all float")
    return known[types.pop()]


def _read_png(name: str) -> np.ndarray:
    try:
        with open(name, "rb") as fh:
            head = fh.read(33)
        # IHDR is always the first chunk: length, "IHDR", width, height,
        # bit depth, colour type, compression, filter, interlace.
        if len(head) < 33 or head[12:16] != b"IHDR":
            raise ValueError("missing IHDR header")
        width, height = struct.unpack(">II", head[16:24])
        if width == 0 or height == 0:
            raise InputError(f"{name}: PNG header declares an empty image ({width}x{height})")
        if width * height > MAX_PNG_PIXELS:
            raise InputError(f"{name}: PNG header declares {width}x{height} pixels, more than fxval reads "
                             f"({MAX_PNG_PIXELS // 1_000_000} million, 8192x8192)")
        depth, colour_type = head[24], head[25]
        if depth == 16 and colour_type in (2, 4, 6):
            # Pillow (imageio's PNG backend) silently reduces 16-bit colour
            # PNGs to 8 bits, so those are decoded here instead.
            values = _decode_png16(name)
        else:
            import imageio.v3 as iio

            values = iio.imread(name, extension=".png")
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{name}: cannot read PNG file, corrupt or truncated ({_one_line(exc)})") from exc

    if values.dtype == np.bool_:
        scaled = values.astype(np.float32)
    elif values.dtype == np.uint8:
        scaled = values.astype(np.float32) / np.float32(255.0)
    elif values.dtype == np.uint16:
        scaled = values.astype(np.float32) / np.float32(65535.0)
    else:
        raise InputError(f"{name}: unsupported PNG sample type {values.dtype}")
    if scaled.ndim == 2:
        scaled = np.repeat(scaled[:, :, None], 3, axis=2)
    elif scaled.shape[2] == 2:  # grey + alpha
        scaled = np.repeat(scaled[:, :, :1], 3, axis=2)
    else:  # RGB or RGBA
        scaled = scaled[:, :, :3]
    return np.ascontiguousarray(srgb_decode(scaled), dtype=np.float32)


def _decode_png16(name: str) -> np.ndarray:
    """Decode a non-interlaced 16-bit grey+alpha, RGB or RGBA PNG to uint16."""
    with open(name, "rb") as fh:
        data = fh.read()
    pos = len(_PNG_MAGIC)
    idat = []
    width = height = colour_type = None
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if len(body) != length:
            raise ValueError("image file is truncated")
        pos += 12 + length
        if kind == b"IHDR":
            width, height, _, colour_type, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if interlace:
                raise InputError(f"{name}: interlaced 16-bit PNG is not supported; save it without interlacing")
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if width is None or not idat:
        raise ValueError("no image data")
    samples = {2: 3, 4: 2, 6: 4}[colour_type]
    bpp = 2 * samples  # bytes per pixel
    raw = zlib.decompress(b"".join(idat))
    stride = 1 + width * bpp
    if len(raw) < stride * height:
        raise ValueError("image file is truncated")
    rows = np.frombuffer(raw, dtype=np.uint8, count=stride * height).reshape(height, stride)
    filters = rows[:, 0].astype(np.int32)
    if filters.max(initial=0) > 4:
        raise ValueError(f"invalid PNG row filter {filters.max()}")
    filt = rows[:, 1:].reshape(height, width, bpp).astype(np.int32)
    out = _unfilter(filt, filters).reshape(height, width, samples, 2)
    # Samples are big-endian: high byte first.
    return ((out[..., 0] << 8) | out[..., 1]).astype(np.uint16)


def _unfilter(filt: np.ndarray, filters: np.ndarray) -> np.ndarray:
    """Undo PNG row filters; *filt* is ``(H, W, bytes_per_pixel)``.

    Pixel ``(y, x)`` depends on its left, upper and upper-left neighbours
    only, so all pixels on one anti-diagonal ``x + y = k`` are independent
    and are reconstructed together.
    """
    height, width, bpp = filt.shape
    # Zero border on top and left: a, b and c read as 0 outside the image.
    out = np.zeros((height + 1, width + 1, bpp), dtype=np.int32)
    if np.all(filters <= 2):
        # None, Sub and Up only: whole rows at once.
        for y in range(height):
            row = filt[y]
            if filters[y] == 1:
                row = np.cumsum(row, axis=0)
            elif filters[y] == 2:
                row = row + out[y, 1:]
            out[y + 1, 1:] = row & 0xFF
        return out[1:, 1:]
    kinds = filters[:, None]
    for k in range(height + width - 1):
        ys = np.arange(max(0, k - width + 1), min(height, k + 1))
        xs = k - ys
        r = filt[ys, xs]
        a = out[ys + 1, xs]
        b = out[ys, xs + 1]
        c = out[ys, xs]
        f = kinds[ys]
        p = a + b - c
        pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
        paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        pred = np.select([f == 1, f == 2, f == 3, f == 4], [a, b, (a + b) >> 1, paeth], 0)
        out[ys + 1, xs + 1] = (r + pred) & 0xFF
    return out[1:, 1:]
