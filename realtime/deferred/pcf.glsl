// Percentage-closer filtering: the mean of (2 radius + 1)^2 bilinear depth comparisons around the lookup.
// normal_offset and depth_bias: in shadow-map texels at the surface, along the normal and towards the light.
uniform float normal_offset;
uniform float depth_bias;
uniform int radius;

float shadow_visibility(Surface s, SpotLight L) {
    vec3 uvz = shadow_map_coord(s, L, normal_offset, depth_bias);
    float sum = 0.0;
    for (int y = -radius; y <= radius; ++y)
        for (int x = -radius; x <= radius; ++x)
            sum += texture(shadow_map, vec3(uvz.xy + vec2(x, y) * shadow_texel, uvz.z));
    float n = float(2 * radius + 1);
    return sum / (n * n);
}
