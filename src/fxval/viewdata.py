"""HDR images for the report's in-browser viewer, as small script files that work from ``file://``.

A page opened from disk may not read pixels of images loaded from files (the canvas is "tainted"), nor
``fetch`` them, but it may run ``<script src>`` files and read pixels of ``data:`` images. So each image
is a script ``*.view.js`` beside the others of its case (``cases/CASE/realtime.view.js``, ``flip.view.js``,
``mask.view.js``; ``references/NAME.view.js``, one per reference however many cases use it) that hands the
viewer its data (a lossless WebP as a ``data:`` URI, or deflated half floats), under the name it is
loaded by (its path relative to the report)::

    fxvalView("cases/CASE/realtime.view.js", {"width": W, "height": H, "encoding": "rgbe",
                                              "image": "data:image/webp;base64,..."})

Encodings:

``rgbe`` (a report's reference and realtime images, :data:`IMAGE_VIEW`; a lossless WebP)
    Linear HDR values in Greg Ward's shared-exponent form, the one of Radiance ``.hdr`` files: the upper
    H rows hold the 8-bit mantissas (R, G, B), the lower H rows the exponent byte E (in all three
    channels). A channel is ``(m + 0.5) * 2**(E - 136)``, and 0 where E is 0 or the value is negative:
    each channel to within 1/256 of the pixel's brightest channel (at most 0.4%), and the range covers
    any float. Visually lossless: one step of an 8-bit sRGB display is at least 0.89% of a linear value,
    so at any exposure the viewer's picture is that of the exact values to within one display step; and
    less than half the size of ``half`` (deflate cannot pack the low mantissa bits of a rendering, WebP's
    predictors and entropy coder pack the shared-exponent bytes well). The metrics are computed on the
    exact images before any encoding; only what the viewer prints and computes (pixel values, error
    modes, rectangle statistics) carries this precision, so an error mode shows differences under 0.4%
    of a pixel as noise, and ``--exr`` writes the exact images as files.
``unorm8`` (a report's FLIP map and interior mask, :data:`MAP_VIEW`)
    Values in [0, 1] as 8-bit grey in an image of H rows (lossless WebP): to within 1/510, finer than the
    256 colours of the viewer's FLIP colour map; a fifth of the size of a FLIP map as ``half``.
``half`` (reports before these; still read and written on request)
    Linear values as IEEE half floats (11 significant bits: 1/2048 of each value, the precision the
    viewer's pixel values, error modes and rectangle statistics are computed in), ``channels`` (1 or 3)
    per pixel, row-major from the top. With ``"filter": "up"`` (absent in reports before it: none),
    each row holds its 16-bit patterns minus those of the row above, modulo 2**16, as PNG's "Up" filter
    does with bytes: a rendering's rows resemble each other, so the differences are mostly small (a
    report's realtime images deflate to 59% and its FLIP maps to 67% of their unfiltered size, shading
    and bloom at 640x360). Then the low bytes of every value, followed by their high bytes (bytes of one
    significance side by side compress better), deflated (zlib) and base64-encoded in ``data``. The
    browser inflates it with ``DecompressionStream``, which a page opened from ``file://`` may use, and
    adds the rows back up. NaN is written as 0 and values beyond the half range as +-65504 (the largest
    half).

The viewer decodes these in the page; :func:`decode` here does the same, for the tests. With ``--exr``
the obtained images of a case are also written as plain files for CI artefacts (:func:`write_case_obtained`,
and :func:`write_obtained` for the reference's, once per run).
"""

from __future__ import annotations

import base64
import io
import json
import zlib
from pathlib import Path

import numpy as np

from fxval.files import atomic_write_bytes

__all__ = ["IMAGE_VIEW", "MAP_VIEW", "encode_rgbe", "decode_rgbe", "encode_half", "decode_half", "write_view", "read_view", "decode",
           "copy_view", "write_obtained", "write_case_obtained"]

FUNCTION = "fxvalView"
IMAGE_VIEW = "rgbe"  # the encoding of a report's reference and realtime images (module docstring)
MAP_VIEW = "unorm8"  # and of its FLIP maps and masks
ENCODINGS = ("half", "rgbe", "unorm8")
HALF_MAX = float(np.finfo(np.float16).max)


def encode_rgbe(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` linear values (negative clamped to 0) as a ``(2H, W, 3)`` uint8 RGBE image."""
    rgb = np.maximum(np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0, posinf=0.0), 0.0)
    peak = rgb.max(axis=-1)
    mantissa, exponent = np.frexp(peak)  # peak = mantissa * 2**exponent, mantissa in [0.5, 1)
    visible = peak > 2.0 ** -128
    exponent = np.clip(exponent, -127, 127)
    scale = np.where(visible, 256.0 / np.exp2(exponent), 0.0)
    m = np.clip(np.floor(rgb * scale[..., None]), 0, 255).astype(np.uint8)
    e = np.where(visible, exponent + 128, 0).astype(np.uint8)
    return np.concatenate([m, np.repeat(e[..., None], 3, axis=-1)], axis=0)


def decode_rgbe(packed: np.ndarray) -> np.ndarray:
    """The inverse of :func:`encode_rgbe` (as the viewer decodes it), float32 ``(H, W, 3)``."""
    h = packed.shape[0] // 2
    m = packed[:h].astype(np.float64)
    e = packed[h:, :, :1].astype(np.float64)
    values = np.where(e > 0, (m + 0.5) * np.exp2(e - 136.0), 0.0)
    return values.astype(np.float32)


ROW_FILTER = "up"  # what encode_half writes; decode_half also reads "none" (reports before it)
# zlib's level 9 was 1% smaller than 6 on the filtered data of a report's 640x360 images, and 3 times slower.
DEFLATE_LEVEL = 6


def encode_half(values: np.ndarray) -> str:
    """``(H, W)`` or ``(H, W, C)`` values as the base64 text of the ``half`` encoding with the ``"up"`` row
    filter (module docstring)."""
    arr = np.nan_to_num(np.asarray(values, dtype=np.float32), nan=0.0, posinf=HALF_MAX, neginf=-HALF_MAX)
    bits = np.clip(arr, -HALF_MAX, HALF_MAX).astype("<f2").reshape(arr.shape[0], -1).view("<u2")
    filtered = bits.copy()
    filtered[1:] -= bits[:-1]  # uint16: modulo 2**16
    planes = filtered.reshape(-1).view(np.uint8).reshape(-1, 2).T  # row 0: low bytes, row 1: high bytes
    return base64.b64encode(zlib.compress(np.ascontiguousarray(planes).tobytes(), DEFLATE_LEVEL)).decode("ascii")


def decode_half(text: str, shape: tuple[int, ...], *, row_filter: str = ROW_FILTER) -> np.ndarray:
    """The inverse of :func:`encode_half` (as the viewer decodes it), float32 of ``shape``; ``row_filter``
    ``"none"`` for the data of reports before the filter."""
    if row_filter not in ("up", "none"):
        raise ValueError(f"unknown row filter '{row_filter}' (up, none)")
    # Inflated no further than the shape needs: a record's data may come from a report fxval did not write.
    needed = 2 * int(np.prod(shape, dtype=np.int64))
    raw = zlib.decompressobj().decompress(base64.b64decode(text), needed)
    if len(raw) != needed:
        raise ValueError(f"view data holds {len(raw)} bytes, not the {needed} of a {shape} half-float image")
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(2, -1)
    bits = np.ascontiguousarray(planes.T).view("<u2").reshape(shape[0], -1)
    if row_filter == "up":
        bits = np.cumsum(bits, axis=0, dtype=np.uint16)  # each row plus the ones above it, modulo 2**16
    return bits.view("<f2").reshape(shape).astype(np.float32)


def _webp(pixels: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    # Lossless: exact bytes back in the browser. This effort is within about 5% of the smallest libwebp
    # makes, at a small part of the time of its highest (and half that of the next effort up).
    Image.fromarray(pixels).save(buf, format="WEBP", lossless=True, quality=25, method=2, exact=True)
    return buf.getvalue()


def write_view(path: Path, name: str, image: np.ndarray, *, encoding: str = "half") -> None:
    """Write the viewer script ``path`` for ``image`` (``(H, W, 3)`` or ``(H, W)``), atomically.

    Parameters
    ----------
    path : Path
        The script file to write.
    name : str
        The name the script registers its data under: its path relative to the report.
    image : numpy.ndarray
        Linear values, ``(H, W, 3)`` or ``(H, W)``.
    encoding : str
        ``"half"`` (the default), ``"rgbe"`` or ``"unorm8"`` (see the module docstring).
    """
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if encoding not in ENCODINGS:
        raise ValueError(f"unknown view encoding '{encoding}' ({', '.join(ENCODINGS)})")
    if encoding == "half":
        record = {"width": int(arr.shape[1]), "height": int(arr.shape[0]), "encoding": encoding,
                  "channels": 1 if arr.ndim == 2 else int(arr.shape[2]), "filter": ROW_FILTER,
                  "data": encode_half(arr)}
        _write_record(Path(path), name, record)
        return
    if encoding == "rgbe":
        rgb = arr if arr.ndim == 3 else np.repeat(arr[..., None], 3, axis=-1)
        pixels = encode_rgbe(rgb)
    elif encoding == "unorm8":
        grey = arr if arr.ndim == 2 else arr.mean(axis=-1)
        grey = np.clip(np.nan_to_num(np.asarray(grey, dtype=np.float64)), 0.0, 1.0)
        pixels = np.repeat(np.round(grey * 255.0).astype(np.uint8)[..., None], 3, axis=-1)
    record = {
        "width": int(arr.shape[1]), "height": int(arr.shape[0]), "encoding": encoding,
        "image": "data:image/webp;base64," + base64.b64encode(_webp(pixels)).decode("ascii"),
    }
    _write_record(Path(path), name, record)


def _write_record(path: Path, name: str, record: dict) -> None:
    text = f"{FUNCTION}({json.dumps(name)}, {json.dumps(record)});\n"
    atomic_write_bytes(path, text.encode("ascii"))


def copy_view(source: Path, path: Path, name: str) -> None:
    """The viewer script ``source`` (of another report, which is only read) as ``path``, registered
    under ``name``: a script's data is looked up by the name it registers, so a copy needs its own."""
    _, record = read_view(source)
    _write_record(Path(path), name, record)


def read_view(path: Path) -> tuple[str, dict]:
    """The name and record of a viewer script written by :func:`write_view`."""
    text = Path(path).read_text(encoding="ascii").strip()
    prefix = f"{FUNCTION}("
    if not (text.startswith(prefix) and text.endswith(");")):
        raise ValueError(f"{path}: not an fxval view script")
    name, record = json.loads("[" + text[len(prefix):-2] + "]")
    return name, record


def decode(record: dict) -> np.ndarray:
    """The values a view record carries, float32: ``(H, W, C)`` (``(H, W)`` for one channel) for half,
    ``(H, W, 3)`` for rgbe, ``(H, W)`` in [0, 1] for unorm8."""
    from fxval.imageio import read_pixels

    if record["encoding"] == "half":
        shape = (record["height"], record["width"], record["channels"])
        values = decode_half(record["data"], shape, row_filter=record.get("filter", "none"))
        return values[..., 0] if record["channels"] == 1 else values

    data = base64.b64decode(record["image"].split(",", 1)[1])
    pixels = read_pixels(data, "a view record's image")
    if pixels.ndim == 2:
        pixels = np.repeat(pixels[..., None], 3, axis=-1)
    pixels = pixels[..., :3]
    if record["encoding"] == "rgbe":
        return decode_rgbe(pixels)
    return pixels[..., 0].astype(np.float32) / 255.0


def write_obtained(folder: Path, *, side: str, stem: str, image: np.ndarray,
                   exact: bool = False) -> dict[str, str]:
    """One side's obtained image as files in ``folder``, for CI artefacts and other viewers.

    Parameters
    ----------
    folder : Path
        Where they go (it exists): the case's folder for the realtime side, ``references/`` for the
        reference (once per run, however many cases compare with it).
    side : str
        ``"realtime"`` or ``"reference"``: the ``results.json`` image keys, ``SIDE`` and ``SIDE_png``.
    stem : str
        The files' name without its extension.
    image : numpy.ndarray
        The linear ``(H, W, 3)`` image compared.
    exact : bool
        float32 EXR (``--exr``) rather than half floats (11 significant bits, the viewer's precision, a
        fifth of the size; :func:`fxval.imageio.write_exr`).

    Returns
    -------
    dict
        File names in ``folder`` by ``results.json`` image key: ``SIDE`` (``STEM.exr``, linear) and
        ``SIDE_png`` (``STEM.png``, display values: :func:`fxval.compare.tonemap`, as the metrics see them).
    """
    from fxval.compare import tonemap
    from fxval.imageio import write_exr, write_png

    names = {side: f"{stem}.exr", f"{side}_png": f"{stem}.png"}
    write_exr(Path(folder) / names[side], image, precision="float" if exact else "half")
    finite = np.nan_to_num(np.asarray(image, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    write_png(Path(folder) / names[f"{side}_png"], tonemap(finite))
    return names


def write_case_obtained(folder: Path, *, realtime: np.ndarray, flip_map: np.ndarray,
                        exact: bool = False) -> dict[str, str]:
    """A case's obtained images in its ``folder``: the realtime side's (:func:`write_obtained`), and with
    ``exact`` (``--exr``) the FLIP map as a float32 ``error.exr`` (``results.json`` key ``error_exr``).

    Without ``exact`` the FLIP map is not written as an EXR: it is derived from the two sides' images
    (``fxval compare REFERENCE.exr realtime.exr`` recomputes it), the report shows it (``error.png`` in
    false colour, and its values in the viewer, from ``flip.view.js``), and as a float32 EXR it was a
    third of a report's size.
    """
    from fxval.imageio import write_exr

    names = write_obtained(folder, side="realtime", stem="realtime", image=realtime, exact=exact)
    if exact:
        names["error_exr"] = "error.exr"
        write_exr(Path(folder) / names["error_exr"], flip_map, precision="float")
    return names
