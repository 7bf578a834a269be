"""Shadow mapping from each spotlight, against ray-traced shadows (one shadow ray per light in Mitsuba)."""

from pathlib import Path

import numpy as np

from fxval.effects import IDENTITY_FIGURE, Effect, FigureInputs, Param, SceneNeed, Variant, identity_deviation
from fxval.imageio import luminance
from fxval.realtime.deferred import BLINN_PHONG_LIGHTING, GEOMETRY, PCF, PCF_DEFAULTS, render_direct

HERE = Path(__file__).parent

def _offsets(normal_offset: float, depth_bias: float) -> tuple[Param, Param]:
    """The lookup's offsets, in shadow-map texels at the surface (so the same at every scene scale)."""
    return (Param("normal_offset", normal_offset, "lookup offset along the normal, shadow-map texels at the surface",
                  minimum=0.0, maximum=32.0),
            Param("depth_bias", depth_bias, "lookup offset towards the light, shadow-map texels at the surface",
                  minimum=0.0, maximum=32.0))

VARIANTS = {
    "hard": Variant("hard", HERE / "hard.glsl", _offsets(1.0, 1.0), summary="one depth test per pixel",
                    origin="paper"),
    # The deferred pipeline's own shadow filter (its lit frame's): its GLSL lies with the pipeline.
    "pcf": Variant(
        "pcf", PCF,
        (*_offsets(PCF_DEFAULTS["normal_offset"], PCF_DEFAULTS["depth_bias"]),
         Param("radius", PCF_DEFAULTS["radius"], "PCF kernel radius in texels", minimum=0, maximum=8)),
        summary="percentage-closer filtering, (2r+1)^2 bilinear taps", origin="fxval",
    ),
    "none": Variant("none", HERE / "none.glsl", origin="identity",
                    summary="no shadows: the unshadowed image (doing nothing, the zero of skill)"),
}


def render(request):
    # Doing nothing looks no shadow up: it draws no shadow maps either.
    return render_direct(request, BLINN_PHONG_LIGHTING, also_unshadowed=True,
                         shadow_maps=not request.variant.is_identity)


def _visibility(shadowed: np.ndarray, unshadowed: np.ndarray, lit: np.ndarray) -> np.ndarray:
    """The fraction of the direct light that reaches each pixel: shadowed over unshadowed luminance."""
    return np.clip(luminance(shadowed)[lit] / np.maximum(luminance(unshadowed)[lit], 1e-6), 0.0, 1.0)


def figures(inputs: FigureInputs) -> dict[str, float]:
    """Shadow-specific figures against ray-traced visibility.

    * ``visibility_mae``: mean |V_realtime - V_reference| over lit pixels, V the fraction of the direct
      light that is not shadowed (shadowed / unshadowed luminance, each renderer against itself).
    * ``shadow_mismatch``: the fraction of lit pixels where one side is mostly lit (V > 0.5) and the
      other mostly shadowed: missing or false shadows, acne, peter-panning.
    * ``light_leak``: mean of max(0, V_realtime - V_reference): light where the reference has shadow.

    Lit pixels: the unshadowed reference's luminance is above 1e-3.
    """
    ref_unshadowed = inputs.reference_with({"shadows": False})["color"]
    lit = luminance(ref_unshadowed) > 1e-3
    v_ref = _visibility(inputs.reference["color"], ref_unshadowed, lit)
    v_rt = _visibility(inputs.realtime.image, inputs.realtime.extras["unshadowed"], lit)
    found = {
        "visibility_mae": float(np.mean(np.abs(v_rt - v_ref))),
        "shadow_mismatch": float(np.mean((v_rt > 0.5) != (v_ref > 0.5))),
        "light_leak": float(np.mean(np.maximum(0.0, v_rt - v_ref))),
    }
    if inputs.request.variant.is_identity:  # no shadows: the unshadowed frame itself
        found[IDENTITY_FIGURE] = identity_deviation(inputs.realtime.image, inputs.realtime.extras["unshadowed"])
    return found


EFFECT = Effect.declared(  # the variant defines shadow_visibility
    HERE, VARIANTS, render, frames=lambda options: (BLINN_PHONG_LIGHTING,), figures=figures, mask=GEOMETRY,
    needs=(SceneNeed("a spotlight", lambda scene: None if scene.lights else "the scene has no lights"),))
