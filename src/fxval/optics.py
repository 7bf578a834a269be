"""Optics both sides share: field of view, the thin lens's circle of confusion, the glare PSF.

The realtime side (``realtime/dof``, ``realtime/bloom``) and the ground truth (``reference/thinlens``,
``reference/bloom``) compute these the same way because they call the same functions; neither side imports
the other. Nothing here renders.

Field of view. Mitsuba's ``fov`` spans the axis ``fov_axis``; GL projections want the vertical angle, the
thin lens's blur and the PSF's pixels per degree the horizontal one.

Circle of confusion. Mitsuba's thin lens has its aperture (a uniform disk of radius R) at the camera and
its plane of focus at distance d. A point at view depth z sends a cone of light into the aperture; the
rays that reach the aperture meet the plane of focus in a disk of radius R |z - d| / z (similar
triangles: the cone's apex at depth z, the aperture's radius R at depth 0). That plane, at distance d,
spans 2 d tan(phi/2) across the image's W pixels, phi the horizontal field of view. So the circle of
confusion has the diameter::

    c = 2 R |z - d| / z * W / (2 d tan(phi/2)) = R W |z - d| / (z d tan(phi/2))   pixels,

a flat disk (:func:`circle_of_confusion`). Points in front of the focal plane blur as much as those the
same dioptric distance behind it.

PSFs (bloom's ``psf`` parameter), evaluated in pixels through the camera's field of view:

* ``spencer``: the photopic glare PSF of Spencer et al. 1995, "Physically-based glare effects for digital
  images": P(t) = 0.384 f0 + 0.478 f1 + 0.138 f2 with t in degrees and
  f0 = 2.61e6 exp(-(t/0.02)^2), f1 = 20.91/(t + 0.02)^3, f2 = 72.37/(t + 0.02)^2;
* ``gaussians``: a plain sum of Gaussians, 80% unscattered, 15% with sigma 0.4 degrees, 5% with sigma 3.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

PSFS = ("spencer", "gaussians")
GAUSSIANS = ((0.15, 0.4), (0.05, 3.0))  # (weight, sigma in degrees); the rest (0.8) is unscattered


def vertical_fov(fov_deg: float, axis: str, aspect: float) -> float:
    """The vertical field of view in radians of a camera whose ``fov`` (degrees) spans ``axis``."""
    fov = math.radians(fov_deg)
    if axis == "y":
        return fov
    return 2 * math.atan(math.tan(fov / 2) / aspect)


def horizontal_fov(camera, resolution) -> float:
    """The camera's horizontal field of view in degrees, whichever axis ``fov`` is given along."""
    if camera.fov_axis == "x":
        return camera.fov
    aspect = resolution[0] / resolution[1]
    return math.degrees(2 * math.atan(math.tan(math.radians(camera.fov) / 2) * aspect))


def circle_of_confusion(z, *, focus_distance: float, aperture_radius: float, width: int,
                        fov_x_degrees: float):
    """Diameter in pixels of the thin lens's blur disk for view depth ``z`` (array or number)."""
    z = np.asarray(z, dtype=np.float64)
    t = math.tan(math.radians(fov_x_degrees) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = aperture_radius * width * np.abs(z - focus_distance) / (z * focus_distance * t)
    return np.where(z > 0, c, 0.0)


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


def target_psf(name: str, geometry, resolution) -> np.ndarray:
    """The PSF ``name`` of the scene's camera at ``resolution``: a (2H-1, 2W-1) kernel, sum 1."""
    ppd = pixels_per_degree(resolution[0], horizontal_fov(geometry.scene.camera, resolution))
    return psf_kernel(name, (resolution[1], resolution[0]), ppd)
