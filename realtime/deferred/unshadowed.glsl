// No shadow lookup: every surface sees every light. The shading effect uses it on `calibration`, where
// no surface the camera sees is shadowed, so that only the BRDF and the light falloff are compared.
float shadow_visibility(Surface s, SpotLight L) {
    return 1.0;
}
