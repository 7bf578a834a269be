"""Ground truth of bloom: the HDR reference image convolved with the optics' point-spread function.

Bloom is light scattered by the optics: the image is the scene's radiance convolved with the system's PSF.
The convolution is exact, by FFT (``scipy.fft``) over the whole image (every pixel reaches every other),
with the PSF integrated over each pixel and normalised to sum to 1 so energy is conserved.

PSFs (``psf`` parameter), evaluated in pixels through the camera's field of view (pixels per degree):

* ``spencer``: the photopic glare PSF of Spencer et al. 1995, "Physically-based glare effects for digital
  images": P(t) = 0.384 f0 + 0.478 f1 + 0.138 f2 with t in degrees and
  f0 = 2.61e6 exp(-(t/0.02)^2), f1 = 20.91/(t + 0.02)^3, f2 = 72.37/(t + 0.02)^2;
* ``gaussians``: a plain sum of Gaussians, 80% unscattered, 15% with sigma 0.4 degrees, 5% with sigma 3.

Outputs: ``color`` (the convolved image), ``sharp`` (the unconvolved HDR image, the realtime input in
isolated mode), ``coverage``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import scipy.fft

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import scene_dict
from fxval.references import ReferenceJob, ReferenceProduct

PSFS = ("spencer", "gaussians")
GAUSSIANS = ((0.15, 0.4), (0.05, 3.0))  # (weight, sigma in degrees); the rest (0.8) is unscattered


def pixels_per_degree(width: int, fov_x_degrees: float) -> float:
    """Pixels per degree at the image centre of a pinhole camera."""
    return width / (2 * math.degrees(math.atan(math.tan(math.radians(fov_x_degrees) / 2))))


def spencer(theta_deg: np.ndarray) -> np.ndarray:
    t = np.asarray(theta_deg, dtype=np.float64)
    f0 = 2.61e6 * np.exp(-((t / 0.02) ** 2))
    f1 = 20.91 / (t + 0.02) ** 3
    f2 = 72.37 / (t + 0.02) ** 2
    return 0.384 * f0 + 0.478 * f1 + 0.138 * f2


@lru_cache(maxsize=8)
def psf_kernel(name: str, shape: tuple[int, int], ppd: float) -> np.ndarray:
    """The PSF on a (2H-1, 2W-1) pixel grid centred on its middle pixel, integrated per pixel, sum 1."""
    h, w = shape
    ys = np.arange(-(h - 1), h, dtype=np.float64)
    xs = np.arange(-(w - 1), w, dtype=np.float64)
    if name == "gaussians":
        r2 = ys[:, None] ** 2 + xs[None, :] ** 2
        k = np.zeros((2 * h - 1, 2 * w - 1))
        k[h - 1, w - 1] = 1.0 - sum(wt for wt, _ in GAUSSIANS)
        for weight, sigma_deg in GAUSSIANS:
            g = np.exp(-r2 / (2 * (sigma_deg * ppd) ** 2))
            k += weight * g / g.sum()
        return k / k.sum()
    if name != "spencer":
        raise ValueError(name)
    # Integrate over each pixel: at its centre beyond 32 pixels (where the tail ~ 1/t^2 is so smooth that
    # the midpoint rule's relative error is ~0.25/r^2 < 3e-4), with 4x4 sub-samples within 32 pixels, with
    # 64x64 in the central 5x5 pixels, where the PSF is steep; and the core f0 (0.02 degrees wide, far
    # below a pixel) analytically, into the centre pixel.
    def integrate(yc, xc, n):
        o = (np.arange(n) + 0.5) / n - 0.5
        yy = yc[:, None, None, None] + o[None, None, :, None]
        xx = xc[None, :, None, None] + o[None, None, None, :]
        theta = np.sqrt(yy**2 + xx**2) / ppd
        tail = 0.478 * 20.91 / (theta + 0.02) ** 3 + 0.138 * 72.37 / (theta + 0.02) ** 2
        return tail.mean(axis=(2, 3)) / ppd**2  # per-degree^2 density times pixel area in degree^2

    k = integrate(ys, xs, 1)
    near = slice(max(0, h - 33), h + 32), slice(max(0, w - 33), w + 32)
    k[near] = integrate(ys[near[0]], xs[near[1]], 4)
    c = slice(h - 3, h + 2), slice(w - 3, w + 2)
    k[c] = integrate(ys[c[0]], xs[c[1]], 64)
    k[h - 1, w - 1] += 0.384 * 2.61e6 * math.pi * 0.02**2  # the Gaussian core's whole mass
    return k / k.sum()


_KERNEL_SPECTRA: dict = {}


def _kernel_spectrum(kernel: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The kernel's transform for circular convolution of ``size``: its centre moved to index (0, 0)."""
    key = (id(kernel), kernel.shape, size)
    if key not in _KERNEL_SPECTRA:
        h, w = (kernel.shape[0] + 1) // 2, (kernel.shape[1] + 1) // 2
        wrapped = np.zeros(size, dtype=np.float64)
        ys = np.arange(-(h - 1), h) % size[0]
        xs = np.arange(-(w - 1), w) % size[1]
        wrapped[np.ix_(ys, xs)] = kernel
        if len(_KERNEL_SPECTRA) >= 4:
            _KERNEL_SPECTRA.pop(next(iter(_KERNEL_SPECTRA)))
        _KERNEL_SPECTRA[key] = (kernel, scipy.fft.rfft2(wrapped, workers=-1))  # keep kernel: id() stays valid
    return _KERNEL_SPECTRA[key][1]


def convolve(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Linear (not circular) convolution of an (H, W, C) image with a (2H-1, 2W-1) centred kernel, by FFT.

    A circular convolution of size N >= 2H - 1 (and M >= 2W - 1) is exact on the image's own H x W pixels:
    the offsets between two of its pixels span 2H - 1 values, which a period of N keeps apart. Transforms
    are float64: the PSF's tail is ~1e-7 of its peak per pixel, the size of float32 round-off.
    """
    h, w = image.shape[:2]
    size = (scipy.fft.next_fast_len(2 * h - 1, real=True), scipy.fft.next_fast_len(2 * w - 1, real=True))
    kf = _kernel_spectrum(kernel, size)
    spectrum = scipy.fft.rfft2(image.astype(np.float64), s=size, axes=(0, 1), workers=-1)
    spectrum *= kf[..., None]
    full = scipy.fft.irfft2(spectrum, s=size, axes=(0, 1), workers=-1)
    return np.ascontiguousarray(full[:h, :w], dtype=np.float32)


def target_psf(name: str, geometry, resolution) -> np.ndarray:
    from fxval.reference.thinlens import horizontal_fov

    ppd = pixels_per_degree(resolution[0], horizontal_fov(geometry.scene.camera, resolution))
    return psf_kernel(name, (resolution[1], resolution[0]), ppd)


def prepare(job: ReferenceJob):
    from fxval.reference.direct import INTEGRATOR, register

    mi = mitsuba()
    register()
    scene = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator={"type": INTEGRATOR}))
    kernel = target_psf(job.params["psf"], job.geometry, job.resolution)

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        sharp = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)[..., :3]
        # Convolution is linear: the mean of convolved passes is the convolution of the mean.
        return {"sharp": sharp, "color": convolve(sharp, kernel)}

    return render_pass


REFERENCE = ReferenceProduct(
    name="bloom",
    summary="the HDR reference image convolved exactly (FFT) with the optics' PSF (Spencer 1995 or Gaussians)",
    prepare=prepare,
    defaults={"psf": "spencer"},
    spp={"draft": 64, "final": 256},
    pass_spp=64,
)
