"""Ground truth of ambient occlusion: ray-traced, cosine-weighted, rays limited to the radius r.

    AO(p) = (1/pi) * integral over the hemisphere of V_r(p, w) max(0, n.w) dw

V_r is 1 when no geometry lies within distance r along w; 1 means unoccluded. The estimator samples
directions with the cosine-weighted density cos/pi around the shading normal (turned to face the viewer,
as the materials are two-sided), so each sample's weight is V itself. The hemisphere is stratified (the
``multijitter`` sampler), which makes the estimate converge several times faster than independent
samples.

Outputs per pixel, each the mean over the pixel's footprint (box filter):

* ``ao``: the AO above;
* ``color``: the ambient-lit image, albedo x ambient radiance x V (averaged per sample, so silhouettes mix
  exactly as a render would);
* ``coverage``: the fraction of the footprint that sees a surface;
* ``depth``, ``normal``, ``albedo``: pinhole AOVs of the same view, for the realtime pass in isolated mode.

BLEND surfaces are not there: camera rays and AO rays pass through them, as the realtime G-buffer (which
SSAO reads) does not hold them.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from fxval.mitsuba_env import mitsuba
from fxval.mitsuba_scene import (first_surface, has_alpha_test, has_blend, occluded, register_integrator,
                                 render_aovs, scene_dict)
from fxval.references import OncePerReference, ReferenceJob, ReferenceProduct

INTEGRATOR = "fxval_ambient_occlusion"


def _ambient_occlusion(mi, dr):
    class AmbientOcclusion(mi.SamplingIntegrator):
        def __init__(self, props):
            mi.SamplingIntegrator.__init__(self, props)
            self.radius = float(props.get("radius", 1.0))
            self.ambient = mi.Color3f(props.get("ambient", [1.0, 1.0, 1.0]))

        def sample(self, scene, sampler, ray, medium=None, active=True):
            masked = has_alpha_test(scene)  # alpha-tested surfaces: rays pass where the test cuts them
            si, valid = first_surface(scene, ray, active)  # through BLEND surfaces: not in the G-buffer
            n = si.sh_frame.n
            n = dr.select(dr.dot(n, -ray.d) < 0, -n, n)  # two-sided: the hemisphere the viewer sees
            direction = mi.Frame3f(n).to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d()))
            occlusion_ray = si.spawn_ray(direction)
            occlusion_ray.maxt = self.radius
            visible = valid & ~occluded(scene, occlusion_ray, valid, masked, has_blend(scene))
            v = dr.select(visible | ~valid, 1.0, 0.0)  # no surface: unoccluded, as the realtime side reports
            albedo = si.bsdf(ray).eval_diffuse_reflectance(si, valid)
            return self.ambient * albedo * dr.select(valid, v, 0.0), valid, [v, dr.select(valid, 1.0, 0.0)]

        def aov_names(self):
            return ["ao", "coverage"]

        def to_string(self):
            return f"AmbientOcclusion[radius={self.radius}]"

    return AmbientOcclusion


# Registers the integrator once per process (tests load it into scenes of their own).
register = partial(register_integrator, INTEGRATOR, _ambient_occlusion)


def prepare(job: ReferenceJob):
    mi = mitsuba()
    register()
    ambient = [float(v) for v in job.geometry.scene.ambient.radiance]
    integrator = {"type": INTEGRATOR, "radius": float(job.params["radius"]), "ambient": ambient}
    scene = mi.load_dict(scene_dict(job.geometry, job.resolution, seed=0, integrator=integrator, lights=False))
    # The pinhole AOVs converge fast: one render of 16 spp per reference, weighted like the passes.
    aovs = OncePerReference(lambda seed: render_aovs(job.geometry, job.resolution, spp=16, seed=seed, scene=scene))

    def render_pass(seed: int, spp: int) -> dict[str, np.ndarray]:
        img = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)
        out = {"color": img[..., :3], "ao": img[..., -2], "coverage": img[..., -1]}
        out.update({k: aovs(seed)[k] for k in ("depth", "normal", "albedo")})
        return out

    return render_pass


REFERENCE = ReferenceProduct(
    name="ao",
    summary="ray-traced ambient occlusion (cosine-weighted, rays limited to the radius) and the ambient-lit image",
    prepare=prepare,
    outputs=("color", "ao", "coverage", "depth", "normal", "albedo"),
    defaults={"radius": 1.0},
    spp={"draft": 128, "final": 512},
    pass_spp=64,
    scene_reads=("camera", "ambient", "materials", "meshes"),  # rendered without the scene's lights
    convention=("a definition, not ambient light: binary visibility of cosine-weighted rays within the radius "
                "(1 m), no sky radiance and no interreflection"),
)
