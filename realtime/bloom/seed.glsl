// The seed paper's bloom (its section 2.1): samples in a square area around the pixel; every sample whose
// intensity exceeds a threshold adds light to the pixel, the outer samples weighted more ("it gave the best
// result"). Not energy-conserving: light is added, none is taken from where it came. Each reading of the
// paper's text is declared, with its sentence, in realtime/bloom/__init__.py.
uniform float threshold;  // luminance
uniform int radius;       // pixels: half-size of the square
uniform float strength;
uniform int inner_weighted;  // 0: weight r / radius (outer samples more); 1: the same ramp reversed

vec3 bloom(ivec2 px) {
    vec3 added = vec3(0.0);
    float far_corner = sqrt(2.0) * float(radius);
    for (int y = -radius; y <= radius; ++y)
        for (int x = -radius; x <= radius; ++x) {
            vec3 s = color_at(px + ivec2(x, y));
            float r = length(vec2(x, y));
            float w = inner_weighted == 1 ? (far_corner - r) / float(radius) : r / float(radius);
            if (luminance(s) > threshold)
                added += s * w;
        }
    float n = float((2 * radius + 1) * (2 * radius + 1));
    return color_at(px) + strength * added / n;
}
