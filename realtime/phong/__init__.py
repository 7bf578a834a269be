"""Direct shading with reflection-vector Phong, the seed paper's base shading, against Mitsuba's direct
lighting with the same material read as Phong (the ``fxval_phong`` BSDF plugin of ``fxval.mitsuba_scene``).

An effect of its own beside ``shading`` (Blinn-Phong) because the ground truth's BSDF differs: a reference
product's parameters belong to the effect (``reference_params``), so the Phong reference is this effect's.
The pairing and the bound are ``shading``'s: ``calibration``, the interior mask, relMSE <= 1e-4.
"""

from pathlib import Path

from fxval.effects import Effect, Variant
from fxval.realtime.deferred import DIRECT_SHADING_CLAIM, INTERIOR, UNSHADOWED_LIGHTING, render_direct

HERE = Path(__file__).parent

VARIANTS = {
    "phong": Variant(
        "phong", HERE / "phong.glsl",
        summary="Lambert + normalised reflection-vector Phong, Mitsuba's spot falloff (the paper's own)",
        origin="paper",
        readings=(("a base of shaders consisting of Phong shading, angular falloff, distance falloff and shadow "
                   "mapping",
                   "Phong's lobe on the reflection vector, max(0, r.v)^n, normalised by (n+2)/(2 pi) so that the "
                   "material's ks is the lobe's albedo at normal incidence (the paper gives no formula), over a "
                   "Lambert base; angular and distance falloff are Mitsuba's spot model, as everywhere in fxval"),),
    ),
}


def render(request):
    return render_direct(request, UNSHADOWED_LIGHTING)  # no shadow maps, as `shading` (see there)


EFFECT = Effect.declared(HERE, VARIANTS, render, frames=lambda options: (UNSHADOWED_LIGHTING,), mask=INTERIOR,
                         pixel_test=DIRECT_SHADING_CLAIM)  # the deferred pipeline's claim, with Phong's lobe
