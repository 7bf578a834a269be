"""HDR images for the report's in-browser viewer, as small script files that work from ``file://``.

A page opened from disk may not read pixels of images loaded from files (the canvas is "tainted"), nor
``fetch`` them, but it may run ``<script src>`` files and read pixels of ``data:`` images. So each image
is a script ``*.view.js`` beside the others of its case (``cases/CASE/realtime.view.js``, ``flip.view.js``,
``mask.view.js``; ``references/NAME.view.js``, one per reference however many cases use it) that hands the
viewer a lossless WebP as a ``data:`` URI, under the name it is loaded by (its path relative to the report)::

    fxvalView("cases/CASE/realtime.view.js", {"width": W, "height": H, "encoding": "rgbe",
                                              "image": "data:image/webp;base64,..."})

Encodings:

``rgbe``
    Linear HDR values in Greg Ward's shared-exponent form, the one of Radiance ``.hdr`` files: the upper
    H rows hold the 8-bit mantissas (R, G, B), the lower H rows the exponent byte E (in all three
    channels). A channel is ``(m + 0.5) * 2**(E - 136)``, and 0 where E is 0: 1/256 of the pixel's
    brightest channel is the precision, about a third of a percent, and the range covers any float.
``unorm8``
    Values in [0, 1] (the FLIP map, a mask) as 8-bit grey in an image of H rows.

The viewer decodes these on a canvas; ``decode`` here does the same, for the tests.
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import numpy as np

from fxval.files import atomic_write_bytes

__all__ = ["encode_rgbe", "decode_rgbe", "write_view", "read_view", "decode"]

FUNCTION = "fxvalView"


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


def _webp(pixels: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    # Lossless: exact bytes back in the browser. This effort is 0.2 s for 640x360, within 6% of the smallest.
    Image.fromarray(pixels).save(buf, format="WEBP", lossless=True, quality=50, method=2, exact=True)
    return buf.getvalue()


def write_view(path: Path, name: str, image: np.ndarray, *, encoding: str = "rgbe") -> None:
    """Write the viewer script ``path`` for ``image`` (``(H, W, 3)`` or ``(H, W)``), atomically."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if encoding == "rgbe":
        rgb = arr if arr.ndim == 3 else np.repeat(arr[..., None], 3, axis=-1)
        pixels = encode_rgbe(rgb)
    elif encoding == "unorm8":
        grey = arr if arr.ndim == 2 else arr.mean(axis=-1)
        grey = np.clip(np.nan_to_num(np.asarray(grey, dtype=np.float64)), 0.0, 1.0)
        pixels = np.repeat(np.round(grey * 255.0).astype(np.uint8)[..., None], 3, axis=-1)
    else:
        raise ValueError(f"unknown view encoding '{encoding}' (rgbe, unorm8)")
    record = {
        "width": int(arr.shape[1]), "height": int(arr.shape[0]), "encoding": encoding,
        "image": "data:image/webp;base64," + base64.b64encode(_webp(pixels)).decode("ascii"),
    }
    text = f"{FUNCTION}({json.dumps(name)}, {json.dumps(record)});\n"
    atomic_write_bytes(Path(path), text.encode("ascii"))


def read_view(path: Path) -> tuple[str, dict]:
    """The name and record of a viewer script written by :func:`write_view`."""
    text = Path(path).read_text(encoding="ascii").strip()
    prefix = f"{FUNCTION}("
    if not (text.startswith(prefix) and text.endswith(");")):
        raise ValueError(f"{path}: not an fxval view script")
    name, record = json.loads("[" + text[len(prefix):-2] + "]")
    return name, record


def decode(record: dict) -> np.ndarray:
    """The values a view record carries: float32 ``(H, W, 3)`` for rgbe, ``(H, W)`` in [0, 1] for unorm8."""
    from PIL import Image

    data = base64.b64decode(record["image"].split(",", 1)[1])
    pixels = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    if record["encoding"] == "rgbe":
        return decode_rgbe(pixels)
    return pixels[..., 0].astype(np.float32) / 255.0
