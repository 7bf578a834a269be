"""Ground truth of direct lighting from the scene's spotlights, with ray-traced visibility.

The estimator is Mitsuba's ``direct`` integrator restricted to the scene's delta lights, with one change:
every spotlight is evaluated at every sample, where the stock integrator picks one emitter at random. For
point lights that random choice is the only source of noise apart from the pixel footprint, so evaluating
all of them leaves the expectation unchanged and removes light-selection noise; a test checks that both
agree. Shadows are exact: one shadow ray per light, ``ray_test`` from the shading point to the light.

Ambient is off: the realtime ambient term is unoccluded and is validated by the SSAO effect. Emissive
(metallic-roughness) materials add their emitted radiance where the camera sees them (primary hits only: it
lights nothing else, as the realtime side has it). A BLEND material (``fxval.scene.model.MetallicRoughness``)
is stochastic transparency: the camera ray stops at it with probability its alpha and goes on otherwise,
which converges to the "over" composite; shadow rays pass through it.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import (BSDF_NAME, PHONG_BSDF_NAME, emission, first_surface, has_alpha_test, has_blend,
                                 has_emission, occluded, register_integrator, scene_dict)
from fxval.references import ReferenceJob, ReferenceProduct

INTEGRATOR = "fxval_direct_all_lights"


def define_direct_all_lights(mi, dr):
    class DirectAllLights(mi.SamplingIntegrator):
        def __init__(self, props):
            mi.SamplingIntegrator.__init__(self, props)
            self.shadows = props.get("shadows", True)

        def sample(self, scene, sampler, ray, medium=None, active=True):
            masked = has_alpha_test(scene)  # alpha-tested surfaces: rays pass where the test cuts them
            blend = has_blend(scene)  # BLEND surfaces: no shadow; the camera ray goes on with probability 1 - alpha
            si, valid = first_surface(scene, ray, active, sampler)
            bsdf = si.bsdf(ray)
            ctx = mi.BSDFContext()
            result = mi.Spectrum(0.0)
            if has_emission(scene):  # emissive materials: their radiance where the camera sees them, once
                result += dr.select(valid, emission(si, ray, valid), 0.0)
            for emitter in scene.emitters():
                ds, weight = emitter.sample_direction(si, sampler.next_2d(), valid)
                lit = valid & (ds.pdf > 0)
                if self.shadows:
                    lit &= ~occluded(scene, si.spawn_ray_to(ds.p), lit, masked, blend)
                f = bsdf.eval(ctx, si, si.to_local(ds.d), lit)
                result += dr.select(lit, f * weight, 0.0)
            return result, valid, []

        def aov_names(self):
            return []

        def to_string(self):
            return f"DirectAllLights[shadows={self.shadows}]"

    return DirectAllLights


# Registers the integrator once per process (bloom and thinlens render their images with it too).
register = partial(register_integrator, INTEGRATOR, define_direct_all_lights)


def prepare(job: ReferenceJob):
    mi = mitsuba()
    register()
    integrator = {"type": INTEGRATOR, "shadows": bool(job.params["shadows"])}
    bsdf = {"blinn_phong": BSDF_NAME, "phong": PHONG_BSDF_NAME}[job.params["brdf"]]  # the material model
    scene = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator=integrator, bsdf=bsdf))

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        img = mi.render(scene, spp=spp, seed=seed)
        return {"color": np.array(img, dtype=np.float32)[..., :3]}

    return render_pass


REFERENCE = ReferenceProduct(
    name="direct",
    summary="direct light of every spotlight, ray-traced shadows, box pixel filter",
    prepare=prepare,
    outputs=("color",),
    defaults={"shadows": True, "brdf": "blinn_phong"},  # brdf: "blinn_phong" or "phong" (the BSDF plugin)
    spp={"draft": 64, "final": 256},
    pass_spp=64,  # one stratified (multijitter) pattern per pass
)
