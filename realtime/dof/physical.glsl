// Physically based depth of field: each pixel of the sharp image spreads its light uniformly over the thin
// lens's circle of confusion; gathered here (scatter-as-gather) over a disk of `max_coc` pixels with a
// per-sample CoC test, after Jimenez 2014 and Unreal's DiaphragmDOF. Near and far fields are kept apart:
// the background (samples at or behind the pixel) is gathered with the smaller of the two CoCs, so a sharp
// foreground does not bleed into a blurred background; the foreground (samples in front of the pixel and
// of the focal plane) is gathered with its own CoC and composited over it with the coverage it scatters,
// so a blurred foreground covers a sharp background.
uniform int samples;    // gather taps on a Vogel spiral
uniform float max_coc;  // pixels: the largest CoC diameter gathered

const float GOLDEN_ANGLE = 2.39996323;
const float PI = 3.14159265358979;

vec3 depth_of_field(ivec2 px) {
    float z_p = depth_at(px);
    float coc_p = min(coc_diameter(z_p), max_coc);
    float gather_radius = 0.5 * max_coc;
    // The area (pixels) each tap stands for, and a disk's coverage of a tap at distance r.
    float tap_area = PI * gather_radius * gather_radius / float(samples);
    // The pixel itself, standing for its own 1 pixel of area (a spiral tap stands for tap_area): without
    // it, a CoC of 1-2 pixels would take its colour from the nearest spiral tap alone, a one-pixel shift.
    float radius_p = 0.5 * max(coc_p, 1.0);
    float far_weight = 1.0 / (PI * radius_p * radius_p * tap_area);
    vec3 far_sum = far_weight * color_at(px), near_sum = vec3(0.0);
    float near_weight = 0.0, near_coverage = 0.0;
    for (int i = 0; i < samples; ++i) {
        float r = gather_radius * sqrt((float(i) + 0.5) / float(samples));
        float a = float(i) * GOLDEN_ANGLE;
        ivec2 q = px + ivec2(round(r * vec2(cos(a), sin(a))));
        float z_q = depth_at(q);
        float coc_q = min(coc_diameter(z_q), max_coc);
        vec3 c = color_at(q);
        bool near = z_q < z_p && z_q < focus_distance;
        // Background taps spread no wider than the pixel's own CoC (a sharp pixel hides what is behind it).
        float radius_q = 0.5 * max(near ? coc_q : min(coc_q, coc_p), 1.0);
        float covers = clamp(radius_q - r + 0.5, 0.0, 1.0);     // antialiased disk edge
        float weight = covers / (PI * radius_q * radius_q);       // energy per pixel of the tap's disk
        if (near) {
            near_sum += weight * c;
            near_weight += weight;
            near_coverage += weight * tap_area;
        } else {
            far_sum += weight * c;
            far_weight += weight;
        }
    }
    vec3 far = far_sum / far_weight;
    if (near_weight <= 0.0) return far;
    vec3 near = near_sum / near_weight;
    return mix(far, near, clamp(near_coverage, 0.0, 1.0));
}
