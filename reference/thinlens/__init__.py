"""Ground truth of depth of field: Mitsuba's ``thinlens`` sensor with the scene camera's aperture radius and
focus distance, under the direct light of every spotlight (the estimator of ``reference/direct``).

Outputs: ``color`` (the thin-lens image); ``pinhole`` and ``depth``, the same view through a pinhole with
its view depth, which the realtime pass takes as input in isolated mode; ``coverage``.

The blur to match. Mitsuba's thin lens has its aperture (a uniform disk of radius R) at the camera and
its plane of focus at distance d. A point at view depth z sends a cone of light into the aperture; the
rays that reach the aperture meet the plane of focus in a disk of radius R |z - d| / z (similar
triangles: the cone's apex at depth z, the aperture's radius R at depth 0). That plane, at distance d,
spans 2 d tan(phi/2) across the image's W pixels, phi the horizontal field of view. So the circle of
confusion has the diameter::

    c = 2 R |z - d| / z * W / (2 d tan(phi/2)) = R W |z - d| / (z d tan(phi/2))   pixels,

a flat disk (:func:`circle_of_confusion`). Points in front of the focal plane blur as much as those the
same dioptric distance behind it.
"""

from __future__ import annotations

import math

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import render_aovs, scene_dict
from fxval.references import ReferenceJob, ReferenceProduct


def circle_of_confusion(z, *, focus_distance: float, aperture_radius: float, width: int,
                        fov_x_degrees: float):
    """Diameter in pixels of the thin lens's blur disk for view depth ``z`` (array or number)."""
    z = np.asarray(z, dtype=np.float64)
    t = math.tan(math.radians(fov_x_degrees) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = aperture_radius * width * np.abs(z - focus_distance) / (z * focus_distance * t)
    return np.where(z > 0, c, 0.0)


def horizontal_fov(camera, resolution) -> float:
    """The camera's horizontal field of view in degrees, whichever axis ``fov`` is given along."""
    if camera.fov_axis == "x":
        return camera.fov
    aspect = resolution[0] / resolution[1]
    return math.degrees(2 * math.atan(math.tan(math.radians(camera.fov) / 2) * aspect))


def prepare(job: ReferenceJob):
    from fxval.reference.direct import INTEGRATOR, register

    mi = mitsuba()
    register()
    integrator = {"type": INTEGRATOR, "shadows": True}
    lens = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator=integrator, thin_lens=True))
    pinhole = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator=integrator))
    aovs = []

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        out = {"color": np.array(mi.render(lens, spp=spp, seed=seed), dtype=np.float32)[..., :3],
               # The pinhole image converges much faster (footprint noise only): a quarter of the samples.
               "pinhole": np.array(mi.render(pinhole, spp=max(4, spp // 4), seed=seed), dtype=np.float32)[..., :3]}
        if not aovs:
            aovs.append(render_aovs(job.geometry, job.resolution, spp=16, seed=seed))
        out.update({"depth": aovs[0]["depth"], "coverage": aovs[0]["coverage"]})
        return out

    return render_pass


REFERENCE = ReferenceProduct(
    name="thinlens",
    summary="thin-lens camera (Mitsuba's thinlens sensor), direct light of every spotlight; pinhole view and depth",
    prepare=prepare,
    spp={"draft": 128, "final": 512},  # atrium 640x360: noise-floor SSIM 0.997 at 128 spp, 13 s
    pass_spp=64,
)
