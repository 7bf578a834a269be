"""Direct shading: Lambert + Blinn-Phong under spotlights with angular and inverse-square distance falloff.

Compared with Mitsuba's direct lighting on ``calibration``, where no surface the camera sees is shadowed, so
the comparison pins the pairing itself: camera, units, light falloff, BRDF and colour.
"""

from pathlib import Path

from fxval.effects import Effect, Variant
from fxval.pixeltest import PixelTest
from fxval.realtime.deferred import BLINN_PHONG, INTERIOR, UNSHADOWED_LIGHTING, render_direct

HERE = Path(__file__).parent

VARIANTS = {
    # The deferred pipeline's own BRDF (its lit frame's): its GLSL lies with the pipeline.
    "blinn_phong": Variant(
        "blinn_phong", BLINN_PHONG,
        summary="Lambert + normalised Blinn-Phong, Mitsuba's spot falloff (linear in angle, 1/d^2)",
        origin="fxval",
    ),
}


# Direct shading claims exactness: per pixel, the realtime image is the reference's expectation but for the
# deferred pipeline's known, systematic differences, which this margin covers (0.2% of the pixel's value plus
# 0.2% of the image's mean). Measured on `calibration` at 640x360: the realtime is 1.8e-4 brighter at the
# median pixel (p99 2.5e-3), where the reference's own noise at draft is 4e-6 to 4e-5 of the value.
DIRECT_SHADING_CLAIM = PixelTest(
    tolerance=0.002,
    why="a 4x4 grid of shading points per pixel where the reference integrates the pixel's footprint, float32 GL "
        "arithmetic and GL's interpolation of vertex normals; where a spotlight's falloff ramps to its cutoff the "
        "two sides differ by a small absolute amount (about 5e-4 of the image's mean on calibration)")


def render(request):
    # No shadow maps: shadow-map artefacts (acne at the terminator) would confound the BRDF and falloff
    # that this effect pins. The shadows effect measures them.
    return render_direct(request, UNSHADOWED_LIGHTING)


# The variant defines spot_radiance; no shadows on either side (see effect.toml).
EFFECT = Effect.declared(HERE, VARIANTS, render, frames=lambda options: (UNSHADOWED_LIGHTING,), mask=INTERIOR,
                         pixel_test=DIRECT_SHADING_CLAIM)
