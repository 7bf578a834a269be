// The seed paper's bloom: samples in a square area around the pixel; every sample brighter than a
// threshold adds intensity to the pixel, the outer samples weighted more ("it gave the best result").
// Not energy-conserving: light is added, none is taken from where it came.
uniform float threshold;  // luminance
uniform int radius;       // pixels: half-size of the square
uniform float strength;

vec3 bloom(ivec2 px) {
    vec3 added = vec3(0.0);
    for (int y = -radius; y <= radius; ++y)
        for (int x = -radius; x <= radius; ++x) {
            vec3 s = color_at(px + ivec2(x, y));
            if (luminance(s) > threshold)
                added += s * (length(vec2(x, y)) / float(radius));  // outer samples weigh more
        }
    float n = float((2 * radius + 1) * (2 * radius + 1));
    return color_at(px) + strength * added / n;
}
