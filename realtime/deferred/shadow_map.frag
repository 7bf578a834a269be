// Depth only; with ALPHA_TEST, alpha-tested surfaces cast no shadow where the G-buffer pass discards them
// (the same lookup: level 0, bilinear, as Mitsuba's bitmap).
#ifdef ALPHA_TEST
in vec2 v_uv;
uniform sampler2D albedo_map;
uniform float alpha_cutoff;
uniform mat2x3 albedo_uv;  // the base colour's uv' = M (u, v, 1) (identity for Blinn-Phong materials)
#endif
void main() {
#ifdef ALPHA_TEST
    if (textureLod(albedo_map, vec3(v_uv, 1.0) * albedo_uv, 0.0).a < alpha_cutoff) discard;
#endif
}
