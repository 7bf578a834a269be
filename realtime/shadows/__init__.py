"""Shadow mapping from each spotlight, against ray-traced shadows (one shadow ray per light in Mitsuba)."""

from pathlib import Path

from fxval.effects import Effect, Param, Variant
from fxval.realtime.deferred import render_direct, slot

HERE = Path(__file__).parent

_OFFSET = Param("normal_offset", 0.01, "lookup offset along the normal, metres", minimum=0.0, maximum=1.0)
_BIAS = Param("depth_bias", 0.01, "lookup offset towards the light, metres", minimum=0.0, maximum=1.0)

VARIANTS = {
    "hard": Variant("hard", HERE / "hard.glsl", (_OFFSET, _BIAS), summary="one depth test per pixel"),
    "pcf": Variant(
        "pcf", HERE / "pcf.glsl",
        (_OFFSET, _BIAS, Param("radius", 1, "PCF kernel radius in texels", minimum=0, maximum=8)),
        summary="percentage-closer filtering, (2r+1)^2 bilinear taps",
    ),
}


def render(request):
    from fxval.realtime.shading import VARIANTS as SHADING_VARIANTS

    return render_direct(
        request,
        brdf=slot(SHADING_VARIANTS["blinn_phong"], {}),
        shadow=slot(request.variant, request.params),
    )


EFFECT = Effect(
    name="shadows",
    summary="shadow mapping of spotlights against ray-traced shadows",
    default_scene="atrium",
    reference="direct",
    variants=VARIANTS,
    render=render,
    thresholds_file=HERE / "thresholds.toml",
)
