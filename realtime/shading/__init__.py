"""Direct shading: Lambert + Blinn-Phong under spotlights with angular and inverse-square distance falloff.

Compared with Mitsuba's direct lighting on ``calibration``, where no surface the camera sees is shadowed, so
the comparison pins the pairing itself: camera, units, light falloff, BRDF and colour.
"""

from pathlib import Path

from fxval.effects import Effect, Variant
from fxval.realtime.deferred import BLINN_PHONG, DIRECT_SHADING_CLAIM, INTERIOR, UNSHADOWED_LIGHTING, render_direct

HERE = Path(__file__).parent

VARIANTS = {
    # The deferred pipeline's own BRDF (its lit frame's): its GLSL lies with the pipeline.
    "blinn_phong": Variant(
        "blinn_phong", BLINN_PHONG,
        summary="Lambert + normalised Blinn-Phong, Mitsuba's spot falloff (linear in angle, 1/d^2)",
        origin="fxval",
    ),
}


def render(request):
    # No shadow maps: shadow-map artefacts (acne at the terminator) would confound the BRDF and falloff
    # that this effect pins. The shadows effect measures them.
    return render_direct(request, UNSHADOWED_LIGHTING)


# The variant defines spot_radiance; no shadows on either side (see effect.toml).
EFFECT = Effect.declared(HERE, VARIANTS, render, frames=lambda options: (UNSHADOWED_LIGHTING,), mask=INTERIOR,
                         pixel_test=DIRECT_SHADING_CLAIM)
