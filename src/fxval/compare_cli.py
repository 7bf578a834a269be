"""``fxval compare REF TEST``: metrics and error maps of any two EXR or PNG images.

The command reports; it does not judge: it exits 0 whatever the numbers are.  Bad input (a missing or
unreadable file, images of different sizes, a non-finite pixel, a bad mask) raises
:class:`fxval.errors.InputError` with one line naming the file(s), which ``fxval.cli.main`` turns into
``fxval: error: ...`` and exit status 2.  Everything is read, checked and computed before ``--out DIR``
is touched, so nothing is written for bad input.

Wiring (in ``fxval.cli``)::

    from fxval import compare_cli
    compare_cli.add_parser(sub)          # sets func=compare_cli.run
    COMMANDS["compare"] = compare_cli.run

``--out DIR`` is a folder that fxval replaces whole, by the rule of :mod:`fxval.outdir`: a new or empty
folder, or one ``fxval compare`` wrote before (its marker lists its files); the current folder, a folder
with anything else in it, or one that holds an input is refused before anything is computed. It holds:

``metrics.json``
    ``{"schema_version": 1, "reference": ..., "test": ..., "mask": ... or null, "exposure": ...,
    "pixels": ..., "metrics": {"ssim", "psnr", "rmse", "relmse", "flip"}, "domains": {...},
    "files": {...}}``; paths are absolute; PSNR of identical images (infinite) is written as null, as in
    ``results.json``.  ``--json`` prints the same object on stdout.
``error.png``
    The FLIP error map with its colour scale (:func:`fxval.compare.error_map_png`, 0..1).
``reference.png``, ``test.png``
    The two images through :func:`fxval.compare.tonemap` with ``--exposure``, the same display values
    that SSIM and FLIP compare.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from fxval.errors import InputError
from fxval.results import json_safe, strict_json_dumps

__all__ = ["add_parser", "run", "exposure_stops", "MAX_EXPOSURE"]

SCHEMA_VERSION = 1
HELP = "metrics and error maps of any two EXR or PNG images of the same size"
MASK_THRESHOLD = 0.5
OUTPUT_KIND = "compare"  # the kind of fxval's marker in a --out folder (fxval.outdir)
OUTPUT_FILES = {"metrics": "metrics.json", "error_map": "error.png", "reference": "reference.png", "test": "test.png"}

# Which values each metric is computed on (see fxval.compare).
LINEAR, DISPLAY = "linear HDR", "display values"
DOMAINS = {"ssim": DISPLAY, "psnr": LINEAR, "rmse": LINEAR, "relmse": LINEAR, "flip": DISPLAY}


# Stops of --exposure: 2**128 spans float32's whole range (2**-149 to 2**128), so beyond it every pixel
# is 0 or 1; and 2**5000 would overflow float64 itself (an OverflowError, not a tonemap).
MAX_EXPOSURE = 128.0


def exposure_stops(text: str) -> float:
    """``--exposure STOPS`` of every command that tonemaps (an argparse ``type``): a finite number of stops
    within :data:`MAX_EXPOSURE` either way, else an ``ArgumentTypeError`` (one line, exit status 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number of stops") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number of stops")
    if abs(value) > MAX_EXPOSURE:
        raise argparse.ArgumentTypeError(
            f"'{text}' stops overflows: 2^{text} is beyond float32's range (at most {MAX_EXPOSURE:g} either way)")
    return value


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand to *subparsers*; it sets ``func=run``.  Returns the new parser."""
    p = subparsers.add_parser("compare", help=HELP, description=HELP[0].upper() + HELP[1:] + ".")
    p.add_argument("ref", metavar="REF", help="reference image (.exr linear, or .png sRGB-decoded to linear)")
    p.add_argument("test", metavar="TEST", help="test image, the same size as REF")
    p.add_argument("--mask", metavar="M",
                   help="PNG or EXR of the same size; pixels with any channel > 0.5 (after reading) count")
    p.add_argument("--out", metavar="DIR",
                   help="write metrics.json, error.png (FLIP map), reference.png and test.png (tonemapped) here")
    p.add_argument("--exposure", metavar="STOPS", type=exposure_stops, default=0.0,
                   help="exposure in stops for the tonemap of SSIM, FLIP and the PNGs (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)
    return p


# --------------------------------------------------------------------------
# Reading and checking
# --------------------------------------------------------------------------


def _load(ref_path: str, test_path: str, mask_path: str | None):
    """The two images and the mask, checked by :func:`fxval.compare.check_inputs` (messages name the files)."""
    from fxval.compare import check_inputs, non_finite
    from fxval.imageio import image_size, read_image

    # Every header first: images that cannot be compared are refused before a pixel of either is decoded.
    sizes = [image_size(path) for path in (ref_path, test_path, mask_path) if path is not None]
    if sizes[0] != sizes[1]:
        raise InputError(f"images differ in size: {ref_path} {sizes[0][0]}x{sizes[0][1]}, "
                         f"{test_path} {sizes[1][0]}x{sizes[1][1]}")
    ref, test = read_image(ref_path), read_image(test_path)
    mask = None
    if mask_path is not None:
        values = read_image(mask_path)
        problem = non_finite(values, str(mask_path), locate=True)
        if problem:
            raise InputError(problem)
        mask = (values > MASK_THRESHOLD).any(axis=2)
    return check_inputs(ref, test, mask, files=(ref_path, test_path, mask_path))


def _output_dir(out: str | None, inputs: list[str]):
    """``--out DIR`` checked before anything is computed (:class:`fxval.outdir.OutputFolder`: a new or
    empty folder, or one ``fxval compare`` wrote, that holds none of the inputs); None without ``--out``."""
    from fxval.outdir import OutputFolder

    if out is None:
        return None
    return OutputFolder(Path(out), option="--out", kind=OUTPUT_KIND, inputs=inputs)


# --------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------


def _document(args, metrics: dict[str, float], pixels: int, out: Path | None) -> dict:
    doc = {
        "schema_version": SCHEMA_VERSION,
        "reference": str(Path(args.ref).resolve()),
        "test": str(Path(args.test).resolve()),
        "mask": str(Path(args.mask).resolve()) if args.mask is not None else None,
        "exposure": args.exposure,
        "pixels": pixels,
        "metrics": json_safe(metrics),  # PSNR of identical images: null
        "domains": dict(DOMAINS),
    }
    if out is not None:
        doc["files"] = {key: str((out / name).resolve()) for key, name in OUTPUT_FILES.items()}
    return doc


def _table(args, metrics: dict[str, float], pixels: int, total: int) -> str:
    display = f"{DISPLAY} (tonemapped, exposure {args.exposure:g})"
    shown = {
        "ssim": (f"{metrics['ssim']:.4f}", display),
        "psnr": (f"{metrics['psnr']:.2f} dB", f"{LINEAR} (peak: reference max)"),
        "rmse": (f"{metrics['rmse']:.4g}", LINEAR),
        "relmse": (f"{metrics['relmse']:.4g}", LINEAR),
        "flip": (f"{metrics['flip']:.4f}", display),
    }
    mask = "none (all pixels)" if args.mask is None else f"{args.mask} ({pixels} of {total} pixels)"
    lines = [f"reference: {args.ref}", f"test:      {args.test}", f"mask:      {mask}", ""]
    rows = [("metric", "value", "on")] + [(name, v, d) for name, (v, d) in shown.items()]
    w0, w1 = (max(len(r[i]) for r in rows) for i in (0, 1))
    lines += [f"{a:<{w0}}  {b:>{w1}}  {c}".rstrip() for a, b, c in rows]
    return "\n".join(lines)


def _write(output, doc: dict, flip_map: np.ndarray, ref_display, test_display) -> None:
    """Write the four files into the output folder's staging folder, then land it whole
    (:class:`fxval.outdir.OutputFolder`: it replaces only a folder ``fxval compare`` wrote)."""
    from fxval.compare import error_map_png
    from fxval.files import atomic_write_bytes
    from fxval.imageio import write_png

    with output:
        staging = output.stage()
        try:
            error_map_png(staging / OUTPUT_FILES["error_map"], flip_map, vmax=1.0, label="FLIP")
            write_png(staging / OUTPUT_FILES["reference"], ref_display)
            write_png(staging / OUTPUT_FILES["test"], test_display)
            atomic_write_bytes(staging / OUTPUT_FILES["metrics"], (strict_json_dumps(doc, indent=2) + "\n").encode())
        except OSError as exc:
            raise InputError(f"--out {output.target}: cannot write the output ({exc.strerror or exc})") from exc
        output.land()


# --------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------


def run(args) -> int:
    """Run ``fxval compare`` for parsed *args*; print the metrics, write ``--out``; return 0."""
    from fxval.compare import compute_metrics, tonemap

    inputs = [args.ref, args.test] + ([args.mask] if args.mask is not None else [])
    out = _output_dir(args.out, inputs)
    ref, test, mask = _load(args.ref, args.test, args.mask)
    try:
        result, flip_map = compute_metrics(ref, test, mask=mask, exposure=args.exposure)
    except InputError as err:  # e.g. smaller than 7x7, or no positive reference value: name the files
        raise InputError(f"{args.ref} vs {args.test}: {err}") from err
    metrics = result.as_dict()
    total = ref.shape[0] * ref.shape[1]
    pixels = total if mask is None else int(np.count_nonzero(mask))
    doc = _document(args, metrics, pixels, out.target if out is not None else None)
    if out is not None:
        _write(out, doc, flip_map, tonemap(ref, exposure=args.exposure), tonemap(test, exposure=args.exposure))

    if args.json:
        print(strict_json_dumps(doc))
    else:
        print(_table(args, metrics, pixels, total))
        if out is not None:
            print(f"wrote: {out.target}/ ({', '.join(OUTPUT_FILES.values())})")
    return 0
