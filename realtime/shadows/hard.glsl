// Shadow mapping, one depth comparison per pixel (the seed paper's shadow maps).
// The lookup moves off the surface by normal_offset and depth_bias shadow-map texels (shadow_map_coord of
// the lighting pass), so the same offsets hold at 1 cm and at 100 m.
uniform float normal_offset;
uniform float depth_bias;

float shadow_visibility(Surface s, SpotLight L) {
    vec3 uvz = shadow_map_coord(s, L, normal_offset, depth_bias);
    // Snap to the texel centre: the hardware's 2x2 filter would otherwise turn this into PCF.
    vec2 uv = (floor(uvz.xy / shadow_texel) + 0.5) * shadow_texel;
    return texture(shadow_map, vec3(uv, uvz.z));
}
