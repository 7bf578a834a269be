// Shadow mapping, one depth comparison per pixel (the seed paper's shadow maps).
// The lookup moves off the surface by normal_offset along the normal and depth_bias towards the light,
// both in shadow-map texels at the surface (a bias in metres would depend on the scene's scale).
uniform float normal_offset;
uniform float depth_bias;

float shadow_visibility(Surface s, SpotLight L) {
    float texel = shadow_texel_world(s, L);
    vec3 p = s.position + (s.normal * normal_offset + normalize(L.position - s.position) * depth_bias) * texel;
    vec4 clip = light_view_proj * vec4(p, 1.0);
    vec3 ndc = clip.xyz / clip.w;
    vec3 uvz = ndc * 0.5 + 0.5;
    // Snap to the texel centre: the hardware's 2x2 filter would otherwise turn this into PCF.
    vec2 uv = (floor(uvz.xy / shadow_texel) + 0.5) * shadow_texel;
    return texture(shadow_map, vec3(uv, uvz.z));
}
