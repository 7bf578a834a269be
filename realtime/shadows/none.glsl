// No shadows: every surface sees every light, as the deferred pipeline's unshadowed frame has it (its own
// copy here: a variant's GLSL lies in its effect's folder, so that editing it re-renders this variant alone).
float shadow_visibility(Surface s, SpotLight L) {
    return 1.0;
}
