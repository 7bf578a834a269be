"""Ground truth of bloom: the HDR reference image convolved with the optics' point-spread function.

Bloom is light scattered by the optics: the image is the scene's radiance convolved with the system's PSF.
The convolution is exact, by FFT (``scipy.fft``) over the whole image (every pixel reaches every other),
with the PSF integrated over each pixel and normalised to sum to 1 so energy is conserved.

The PSFs (``psf`` parameter: ``spencer``, the glare PSF of Spencer et al. 1995, or ``gaussians``) and
their pixels per degree are :mod:`fxval.optics`' (:func:`fxval.optics.target_psf`), which the realtime bloom
fits its pyramid to as well.

Outputs: ``color`` (the convolved image) and ``sharp`` (the unconvolved HDR image, the realtime input in
isolated mode).
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import scene_dict
from fxval.optics import target_psf
from fxval.references import ReferenceJob, ReferenceProduct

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
    outputs=("sharp", "color"),
    defaults={"psf": "spencer"},
    spp={"draft": 64, "final": 256},
    pass_spp=64,
    convention=("a choice of optics: the convolution is exact, the kernel is the Spencer et al. 1995 glare PSF "
                "of the human eye (a camera's lens blurs otherwise), and mipchain's weights are fitted to it"),
)
