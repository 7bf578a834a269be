"""Ground truth of depth of field: Mitsuba's ``thinlens`` sensor with the scene camera's aperture radius and
focus distance, under the direct light of every spotlight (the estimator of ``reference/direct``).

Outputs: ``color`` (the thin-lens image); ``pinhole`` and ``depth``, the same view through a pinhole with
its view depth, which the realtime pass takes as input in isolated mode; ``coverage``.

The blur to match is :func:`fxval.optics.circle_of_confusion` (derived there), which the realtime pass
and its figures use too.
"""

from __future__ import annotations

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import render_aovs, scene_dict, sensor_dict
from fxval.references import OncePerReference, ReferenceJob, ReferenceProduct


def prepare(job: ReferenceJob):
    from fxval.reference.direct import INTEGRATOR, register

    mi = mitsuba()
    register()
    integrator = {"type": INTEGRATOR, "shadows": True}
    # One scene for the three images: the pinhole view is the same scene through another sensor.
    scene = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator=integrator, thin_lens=True))
    pinhole = mi.load_dict(sensor_dict(job.geometry, job.resolution, seed=0))
    aovs = OncePerReference(lambda seed: render_aovs(job.geometry, job.resolution, spp=16, seed=seed, scene=scene))

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        out = {"color": np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)[..., :3],
               # The pinhole image converges much faster (footprint noise only): a quarter of the samples.
               "pinhole": np.array(mi.render(scene, sensor=pinhole, spp=max(4, spp // 4), seed=seed),
                                   dtype=np.float32)[..., :3]}
        out.update({"depth": aovs(seed)["depth"], "coverage": aovs(seed)["coverage"]})
        return out

    return render_pass


REFERENCE = ReferenceProduct(
    name="thinlens",
    summary="thin-lens camera (Mitsuba's thinlens sensor), direct light of every spotlight; pinhole view and depth",
    prepare=prepare,
    outputs=("color", "pinhole", "depth", "coverage"),
    spp={"draft": 128, "final": 512},  # atrium 640x360: noise-floor SSIM 0.997 at 128 spp, 13 s
    pass_spp=64,
)
