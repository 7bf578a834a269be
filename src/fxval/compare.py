"""Image metrics: a realtime render (*test*) against its ground truth (*ref*).

Plain functions over arrays, one per metric, options keyword-only.

Conventions
-----------
Images
    ``(H, W, 3)`` arrays of **linear** HDR RGB (normally ``float32``, as
    returned by :func:`fxval.imageio.read_image`).  *ref* is always the
    reference (the Mitsuba ground truth), *test* the realtime image.  Both
    must have the same size and only finite values; anything else raises
    :class:`fxval.errors.InputError`.  What the images hold (NaN or Inf
    pixels, a mask that selects no pixels, a reference with no positive
    value) raises its subclass :class:`fxval.errors.CaseError`: in a run,
    that case cannot be computed and is recorded as an error.
Mask
    An optional ``(H, W)`` boolean array; ``True`` marks the pixels that
    count.  ``None`` means every pixel.  A metric is the mean of its
    per-pixel (per-channel) values over the masked pixels.  Metrics with a
    spatial neighbourhood (SSIM's 7x7 window, FLIP's filters) are computed
    on the whole image first, so pixels just outside the mask still affect
    values just inside it.
Linear HDR metrics
    :func:`psnr`, :func:`rmse` and :func:`relmse` work on the linear values
    as they are, with no tonemapping or clamping.
Display-value metrics
    :func:`ssim` and :func:`flip` work on display values in ``[0, 1]``
    made by :func:`tonemap`, the single tonemapping used by every
    display-value metric (and by :func:`compute_metrics`): scale by
    ``2**exposure``, clamp negatives to 0, sRGB-encode, clamp to ``[0, 1]``.
    The same *exposure* is applied to both images.
Error maps
    :func:`error_map_image` and :func:`error_map_png` turn a scalar
    per-pixel error (such as the FLIP map) into a false-colour picture.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from fxval.errors import CaseError, InputError
from fxval.imageio import srgb_encode, write_png
from fxval.memo import frozen, remembered

__all__ = [
    "Metrics",
    "compute_metrics",
    "error_map_image",
    "error_map_png",
    "error_thumbnail_png",
    "flip",
    "masked_mean",
    "psnr",
    "relmse",
    "rmse",
    "ssim",
    "tonemap",
]

_SSIM_WINDOW = 7  # skimage's default win_size without gaussian weights


# --------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------


def _size(shape: tuple[int, ...]) -> str:
    return f"{shape[1]}x{shape[0]}"


def _as_rgb(img, which: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise InputError(f"{which} image must be an HxWx3 RGB array, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise InputError(f"{which} image must hold real numbers, got dtype {arr.dtype}")
    return arr


def non_finite(image, what: str, *, locate: bool = False) -> str | None:
    """One line naming ``what`` and how many of its pixels hold a NaN or Inf (with ``locate``, the first
    one's x and y), or None when every value of ``image`` (``(H, W)`` or ``(H, W, C)``) is finite."""
    arr = np.asarray(image)
    if not np.issubdtype(arr.dtype, np.floating):
        return None  # integers (an 8-bit PNG) are always finite
    # Every value is finite exactly when their sum is (a NaN or an Inf makes the sum NaN or Inf), and
    # the sum is ten times cheaper than the elementwise test; a sum that overflows gets the full test.
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.add.reduce(arr, axis=None, dtype=np.float64)):
            return None
    bad = ~np.isfinite(arr)
    if arr.ndim == 3:
        bad = bad.any(axis=2)
    count = int(np.count_nonzero(bad))
    if not count:
        return None
    text = f"{what} has {count} non-finite {'pixel' if count == 1 else 'pixels'} (NaN or Inf)"
    if locate:
        y, x = (int(v) for v in np.argwhere(bad)[0][:2])
        text += f" of {bad.size}, the first at x={x}, y={y}"
    return text


def check_inputs(ref, test, mask=None, *, files: tuple | None = None):
    """Validate a pair of images and a mask (see the module's conventions); return them as arrays.

    ``files``: the (reference, test, mask) files they were read from, which the messages then name, with
    the first non-finite pixel (``fxval compare``); otherwise they say "reference" and "test".
    """
    ref_name, test_name = (str(files[0]), str(files[1])) if files else ("reference", "test")
    mask_name = f"mask {files[2]}" if files and files[2] is not None else "mask"
    ref = _as_rgb(ref, "reference")
    test = _as_rgb(test, "test")
    if ref.shape != test.shape:
        raise InputError(f"images differ in size: {ref_name} {_size(ref.shape)}, {test_name} {_size(test.shape)}")
    if ref.shape[0] == 0 or ref.shape[1] == 0:
        raise InputError(f"images are empty: {_size(ref.shape)}")
    for name, img in ((ref_name, ref), (test_name, test)):
        problem = non_finite(img, name if files else f"{name} image", locate=bool(files))
        if problem:
            raise CaseError(problem)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.dtype != np.bool_:
            raise InputError(f"{mask_name} must be a boolean HxW array, got dtype {mask.dtype}")
        if mask.shape != ref.shape[:2]:
            shown = _size(mask.shape) if mask.ndim == 2 else str(mask.shape)
            raise InputError(f"{mask_name} is {shown} but the images are {_size(ref.shape)}")
        if not mask.any():
            raise CaseError(f"{mask_name} selects no pixels (all False)")
    return ref, test, mask


def masked_mean(values: np.ndarray, mask: np.ndarray | None) -> float:
    """Mean of an (H, W) or (H, W, C) array over the masked pixels (all of them where ``mask`` is None): the
    mean every metric of this module takes of its per-pixel map, so that a map already computed (the FLIP
    map :func:`compute_metrics` returns) gives a sub-region's value without computing the map again."""
    selected = values if mask is None else values[mask]
    return float(np.mean(selected, dtype=np.float64))


def _positive(name: str, value) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return value


# --------------------------------------------------------------------------
# Tonemapping
# --------------------------------------------------------------------------


def tonemap(hdr, *, exposure: float = 0.0) -> np.ndarray:
    """Map linear HDR values to display values in ``[0, 1]``.

    This is the one tonemapping in fxval: every metric on display values
    (:func:`ssim`, :func:`flip`, :func:`compute_metrics`) uses it, and so
    should anything that shows an image for comparison.

    The steps are: multiply by ``2**exposure``, clamp below at 0, encode
    with the sRGB OETF (:func:`fxval.imageio.srgb_encode`), clamp to
    ``[0, 1]``.  There is no highlight compression: linear values at or
    above ``2**-exposure`` all map to 1.

    Parameters
    ----------
    hdr : array_like
        Linear values, any shape (normally ``(H, W, 3)``).  NaN stays NaN.
    exposure : float, optional
        Exposure adjustment in stops; 0 leaves the values unscaled.

    Returns
    -------
    numpy.ndarray
        ``float32`` display values of the same shape, sRGB-encoded.
    """
    scaled = np.asarray(hdr, dtype=np.float64) * (2.0 ** float(exposure))
    encoded = srgb_encode(np.maximum(scaled, 0.0))
    return np.clip(encoded, 0.0, 1.0).astype(np.float32)


# --------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------


def ssim(ref, test, *, data_range: float, mask=None, exposure: float = 0.0) -> float:
    """Structural similarity of the tonemapped images (see the module's conventions for the images,
    the mask and the errors raised).

    Both images go through :func:`tonemap` with *exposure*, then
    :func:`skimage.metrics.structural_similarity` (7x7 uniform window,
    colour channels separately, ``full=True``) gives a per-pixel,
    per-channel SSIM map, whose mean over the masked pixels is returned:
    1 for identical images, lower otherwise.  With ``mask=None`` this is
    the mean of the whole map, while skimage's own mean leaves out a
    3-pixel border, so the two differ slightly.  *data_range* is the
    dynamic range of the tonemapped values: pass 1.0.  Images smaller than
    7x7 raise :class:`~fxval.errors.InputError`; a *data_range* that is
    not a positive number, ``ValueError``.
    """
    ref, test, mask = check_inputs(ref, test, mask)
    return _ssim(ref, test, mask, _positive("data_range", data_range), exposure)


def _ssim(ref, test, mask, data_range: float, exposure: float) -> float:
    return _ssim_of_display(tonemap(ref, exposure=exposure), tonemap(test, exposure=exposure), mask, data_range)


def _ssim_of_display(ref_display, test_display, mask, data_range: float) -> float:
    """:func:`ssim` of images already tonemapped (:func:`tonemap`)."""
    from skimage.metrics import structural_similarity

    if min(ref_display.shape[:2]) < _SSIM_WINDOW:
        raise InputError(f"SSIM needs images of at least {_SSIM_WINDOW}x{_SSIM_WINDOW} pixels, "
                         f"got {_size(ref_display.shape)}")
    _, ssim_map = structural_similarity(
        ref_display.astype(np.float64),
        test_display.astype(np.float64),
        data_range=data_range,
        channel_axis=-1,
        full=True,
    )
    return masked_mean(ssim_map, mask)


def _mse(ref, test, mask) -> float:
    diff = np.asarray(test, dtype=np.float64) - np.asarray(ref, dtype=np.float64)
    return masked_mean(diff * diff, mask)


def psnr(ref, test, *, data_range: float, mask=None) -> float:
    """Peak signal-to-noise ratio on the linear HDR values, in dB: ``10 * log10(data_range**2 / MSE)``,
    the MSE over all channels of the masked pixels; ``inf`` for identical images.

    *data_range* is the peak value (:func:`compute_metrics` uses the maximum of the reference over the
    mask); one that is not a positive number raises ``ValueError``.
    """
    ref, test, mask = check_inputs(ref, test, mask)
    return _psnr(ref, test, mask, _positive("data_range", data_range))


def _psnr(ref, test, mask, data_range: float) -> float:
    mse = _mse(ref, test, mask)
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(data_range * data_range / mse)


def rmse(ref, test, *, mask=None) -> float:
    """Root mean squared error on the linear HDR values: ``sqrt(mean((test - ref)**2))`` over all
    channels of the masked pixels; 0 for identical images."""
    ref, test, mask = check_inputs(ref, test, mask)
    return math.sqrt(_mse(ref, test, mask))


def relmse(ref, test, *, mask=None, epsilon: float = 0.01) -> float:
    """Relative mean squared error on the linear HDR values: ``mean((x - y)**2 / (y**2 + epsilon))``
    with *y* the reference and *x* the test value, per channel, over all channels of the masked pixels;
    0 for identical images.

    Dividing by the reference's square weights errors in dark regions like those in bright ones;
    *epsilon* (positive, else ``ValueError``) keeps black pixels from dominating.
    """
    ref, test, mask = check_inputs(ref, test, mask)
    return _relmse(ref, test, mask, _positive("epsilon", epsilon))


def _relmse(ref, test, mask, epsilon: float) -> float:
    y = np.asarray(ref, dtype=np.float64)
    diff = np.asarray(test, dtype=np.float64) - y
    return masked_mean(diff * diff / (y * y + epsilon), mask)


def flip(ref, test, *, mask=None, exposure: float = 0.0) -> tuple[float, np.ndarray]:
    """LDR-FLIP difference of the tonemapped images: ``(mean over the mask, error map)``.

    Both images go through :func:`tonemap` with *exposure* and are compared with
    ``flip_evaluator.evaluate(ref, test, "LDR")`` at its default viewing condition (67 pixels per
    degree). FLIP filters the whole image; the mean, in ``[0, 1]`` (0 for identical images), is taken
    over the mask. The error map is the ``float32`` ``(H, W)`` per-pixel FLIP error of the whole image.
    """
    ref, test, mask = check_inputs(ref, test, mask)
    return _flip(ref, test, mask, exposure)


def _flip(ref, test, mask, exposure: float) -> tuple[float, np.ndarray]:
    return _flip_of_display(tonemap(ref, exposure=exposure), tonemap(test, exposure=exposure), mask)


def _flip_of_display(ref_display, test_display, mask) -> tuple[float, np.ndarray]:
    """:func:`flip` of images already tonemapped (:func:`tonemap`)."""
    import flip_evaluator

    error_map, _, _ = flip_evaluator.evaluate(  # it takes writable C-ordered arrays only
        np.require(ref_display, requirements=["C", "W"]),
        np.require(test_display, requirements=["C", "W"]),
        "LDR",
        applyMagma=False,
        computeMeanError=False,
        parameters={},
    )
    error_map = np.ascontiguousarray(np.asarray(error_map, dtype=np.float32).reshape(ref_display.shape[:2]))
    return masked_mean(error_map, mask), error_map


@dataclasses.dataclass(frozen=True)
class Metrics:
    """All metrics of one comparison, as computed by :func:`compute_metrics`.

    Attributes
    ----------
    ssim : float
        :func:`ssim` of the tonemapped images, ``data_range=1.0``.
    psnr : float
        :func:`psnr` on linear HDR, in dB (``inf`` if identical).
    rmse : float
        :func:`rmse` on linear HDR.
    relmse : float
        :func:`relmse` on linear HDR, ``epsilon=0.01``.
    flip : float
        Mean of :func:`flip` of the tonemapped images.
    """

    ssim: float
    psnr: float
    rmse: float
    relmse: float
    flip: float

    def as_dict(self) -> dict[str, float]:
        """Return the metrics as ``{name: value}``, in field order."""
        return dataclasses.asdict(self)


def compute_metrics(ref, test, *, mask=None, exposure: float = 0.0) -> tuple[Metrics, np.ndarray]:
    """Compute all metrics of *test* against *ref*.

    * SSIM: :func:`ssim` on the tonemapped images with ``data_range=1.0``
      (display values lie in ``[0, 1]``).
    * PSNR: :func:`psnr` on linear HDR with ``data_range`` set to the
      maximum of the reference over the masked pixels (all channels).
    * RMSE, relMSE: :func:`rmse`, :func:`relmse` (``epsilon=0.01``) on
      linear HDR.
    * FLIP: :func:`flip` of the tonemapped images.

    Parameters
    ----------
    ref, test : array_like
        ``(H, W, 3)`` linear HDR images, at least 7x7 pixels.
    mask : array_like of bool, optional
        ``(H, W)``; True marks the pixels that count.  Default: all pixels.
    exposure : float, optional
        Exposure in stops for the tonemapped metrics (SSIM, FLIP).

    Returns
    -------
    metrics : Metrics
        The five metrics.
    flip_map : numpy.ndarray
        ``float32`` ``(H, W)`` FLIP error map of the whole image.

    Raises
    ------
    fxval.errors.InputError
        Images differ in size, have non-finite pixels, are smaller than
        7x7, the mask is bad, or the reference is not positive anywhere in
        the mask (no peak value for PSNR).
    """
    ref, test, mask = check_inputs(ref, test, mask)
    peak = float(np.max(ref if mask is None else ref[mask]))
    if not peak > 0:
        where = "image" if mask is None else "masked pixels"
        raise CaseError(f"reference image has no positive value over the {where} (max {peak:g}); PSNR needs a positive peak")
    # Each image tonemapped once for SSIM and FLIP both; a reference that many cases compare with (a
    # read-only array: fxval.memo.remembered) once per run.
    ref_display = remembered(ref, ("tonemap", float(exposure)), lambda a: frozen(tonemap(a, exposure=exposure)))
    test_display = tonemap(test, exposure=exposure)
    flip_mean, flip_map = _flip_of_display(ref_display, test_display, mask)
    metrics = Metrics(
        ssim=_ssim_of_display(ref_display, test_display, mask, 1.0),
        psnr=_psnr(ref, test, mask, peak),
        rmse=math.sqrt(_mse(ref, test, mask)),
        relmse=_relmse(ref, test, mask, 0.01),
        flip=flip_mean,
    )
    return metrics, flip_map


# --------------------------------------------------------------------------
# Error maps
# --------------------------------------------------------------------------


def _as_error(error) -> np.ndarray:
    err = np.asarray(error)
    if err.ndim == 3 and err.shape[2] == 1:
        err = err[:, :, 0]
    if err.ndim != 2:
        raise ValueError(f"error map must be an HxW array, got shape {err.shape}")
    bad = int(np.count_nonzero(~np.isfinite(err)))
    if bad:
        raise ValueError(f"error map has {bad} non-finite values")
    return err


def error_map_image(error, *, vmax: float = 1.0, cmap: str = "magma") -> np.ndarray:
    """False-colour picture of a scalar error map.

    Values are scaled by ``1 / vmax``, clipped to ``[0, 1]`` and looked up
    in a matplotlib colormap, so 0 gets the colormap's first colour and
    everything at or above *vmax* its last.

    Parameters
    ----------
    error : array_like
        ``(H, W)`` finite error values (e.g. the FLIP map).
    vmax : float, optional
        The error shown with the top colour.
    cmap : str, optional
        Name of a matplotlib colormap.

    Returns
    -------
    numpy.ndarray
        ``uint8`` ``(H, W, 3)`` RGB picture, one pixel per error value.

    Raises
    ------
    ValueError
        *error* is not 2-D or not finite, or *vmax* is not positive.
    """
    import matplotlib

    err = _as_error(error)
    vmax = _positive("vmax", vmax)
    colormap = matplotlib.colormaps[cmap]
    scaled = np.clip(err.astype(np.float64) / vmax, 0.0, 1.0)
    return np.ascontiguousarray(colormap(scaled, bytes=True)[:, :, :3])


_BAR_HEIGHT = 50  # pixels of the scale bar strip under the picture
_BAR_DPI = 100


@functools.lru_cache(maxsize=16)
def _scale_bar(width: int, *, vmax: float, cmap: str, label: str) -> np.ndarray:
    """Render a horizontal colour scale bar, ``uint8`` ``(_BAR_HEIGHT, width, 3)``, read-only: one per
    width, range, colour map and label (drawing it takes matplotlib tens of milliseconds; a run's error
    maps mostly share one)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / _BAR_DPI, _BAR_HEIGHT / _BAR_DPI), dpi=_BAR_DPI, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    # Layout in pixels: the colour strip, then ticks, tick labels and label.
    margin = min(24.0, 0.1 * width)
    strip_top, strip_height = 4.0, 12.0
    ax = fig.add_axes(
        (
            margin / width,
            1.0 - (strip_top + strip_height) / _BAR_HEIGHT,
            max(width - 2 * margin, 1.0) / width,
            strip_height / _BAR_HEIGHT,
        )
    )
    ticks = [0.0, vmax / 2, vmax]
    bar = fig.colorbar(
        ScalarMappable(norm=Normalize(0.0, vmax), cmap=matplotlib.colormaps[cmap]),
        cax=ax,
        orientation="horizontal",
        ticks=ticks,
    )
    bar.ax.set_xticklabels([f"{t:g}" for t in ticks], fontsize=7)
    bar.ax.tick_params(length=3, pad=1)
    bar.outline.set_linewidth(0.5)
    bar.set_label(label, fontsize=7, labelpad=1)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[:, :, :3]
    # Agg rounds the canvas size; make it exactly (_BAR_HEIGHT, width).
    out = np.full((_BAR_HEIGHT, width, 3), 255, dtype=np.uint8)
    h, w = min(_BAR_HEIGHT, pixels.shape[0]), min(width, pixels.shape[1])
    out[:h, :w] = pixels[:h, :w]
    return frozen(out)


def error_map_png(path, error, *, vmax: float = 1.0, label: str = "FLIP", cmap: str = "magma") -> None:
    """Write :func:`error_map_image` of *error* (same *vmax* and *cmap*) to a PNG, atomically.

    The top of the PNG is that picture pixel for pixel (no resampling); under it is a white strip of
    ``_BAR_HEIGHT`` pixels (50) with a horizontal colour bar ticked at 0, ``vmax / 2`` and *vmax* and
    titled *label*, drawn in the colours the picture leaves of 256 where it leaves enough: a palette PNG. *path* is replaced if it exists; a destination folder that does not exist raises
    :class:`~fxval.errors.InputError`, a bad *error* or *vmax* ``ValueError``.
    """
    picture = error_map_image(error, vmax=vmax, cmap=cmap)
    bar = _scale_bar(picture.shape[1], vmax=float(vmax), cmap=cmap, label=label)
    write_png(path, np.concatenate([picture, _bar_in_room(bar, picture)], axis=0))


THUMBNAIL_WIDTH = 192  # pixels: twice the report matrix's thumbnail width, sharp on a high-density screen


def error_thumbnail_png(path, error, *, vmax: float = 1.0, width: int = THUMBNAIL_WIDTH, cmap: str = "magma") -> None:
    """Write a thumbnail of :func:`error_map_image` of *error* at most *width* pixels wide, atomically.

    Each thumbnail pixel shows the largest error of the block of *error* it covers (blocks of
    ``ceil(W / width)`` pixels a side, the last row and column of blocks cut short), so that a small spot
    of large error stays visible at a glance. *error* and *vmax* as :func:`error_map_image`.
    """
    error = np.asarray(error, dtype=np.float32)
    if error.ndim != 2 or error.size == 0:
        raise ValueError(f"error_thumbnail_png expects a non-empty 2-D error map, got shape {error.shape}")
    if width < 1:
        raise ValueError(f"width must be at least 1, got {width}")
    step = -(-error.shape[1] // width)
    h, w = -(-error.shape[0] // step), -(-error.shape[1] // step)
    padded = np.full((h * step, w * step), -np.inf, dtype=np.float32)
    padded[: error.shape[0], : error.shape[1]] = error
    blocks = padded.reshape(h, step, w, step).max(axis=(1, 3))
    write_png(path, error_map_image(blocks, vmax=vmax, cmap=cmap))


def _bar_in_room(bar: np.ndarray, picture: np.ndarray) -> np.ndarray:
    """``bar`` in as many colours as ``picture`` leaves of 256, when that is at least 64, so that the two
    are one palette PNG, about a third of the bytes of an RGB one (:func:`fxval.imageio.write_png`);
    the picture keeps its every pixel, the bar's anti-aliased edges and gradient come within a few
    levels. ``bar`` itself otherwise."""
    from PIL import Image

    colours = Image.fromarray(np.ascontiguousarray(picture)).getcolors(256)  # None: more than 256
    room = 0 if colours is None else 256 - len(colours)
    if room < 64:
        return bar
    fewer = Image.fromarray(np.ascontiguousarray(bar)).quantize(room, method=Image.Quantize.MEDIANCUT,
                                                                 dither=Image.Dither.NONE)
    return np.asarray(fewer.convert("RGB"))
