// Percentage-closer filtering: the mean of (2 radius + 1)^2 bilinear depth comparisons around the lookup.
// normal_offset and depth_bias: in shadow-map texels at the surface, along the normal and towards the light.
uniform float normal_offset;
uniform float depth_bias;
uniform int radius;

float shadow_visibility(Surface s, SpotLight L) {
    float texel = shadow_texel_world(s, L);
    vec3 p = s.position + (s.normal * normal_offset + normalize(L.position - s.position) * depth_bias) * texel;
    vec4 clip = light_view_proj * vec4(p, 1.0);
    vec3 uvz = (clip.xyz / clip.w) * 0.5 + 0.5;
    float sum = 0.0;
    for (int y = -radius; y <= radius; ++y)
        for (int x = -radius; x <= radius; ++x)
            sum += texture(shadow_map, vec3(uvz.xy + vec2(x, y) * shadow_texel, uvz.z));
    float n = float(2 * radius + 1);
    return sum / (n * n);
}
