// Ground-truth-based ambient occlusion (Jimenez et al. 2016, "Practical Realtime Strategies for Accurate
// Indirect Occlusion"), following the structure of Intel's XeGTAO: per slice of the view hemisphere,
// search the two horizons in screen space (occluders within `radius` only), then integrate the
// cosine-weighted visible arc between them analytically, with the normal projected onto the slice.
uniform float radius;
uniform int slices;
uniform int steps;
uniform float falloff;  // fraction of the radius over which an occluder fades out

const float PI = 3.14159265358979;
const float HALF_PI = 1.57079632679490;

float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    vec3 V = normalize(-P);
    // The radius in pixels at this depth.
    float screen_radius = radius * projection[1][1] * 0.5 * resolution.y / -P.z;
    if (screen_radius < 1.0) return 1.0;
    float slice_noise = random01(px, 0, 0), step_noise = random01(px, 0, 1);
    float visibility = 0.0;
    for (int slice = 0; slice < slices; ++slice) {
        float phi = (float(slice) + slice_noise) * PI / float(slices);
        vec2 omega = vec2(cos(phi), sin(phi));
        vec3 direction = vec3(omega, 0.0);
        vec3 ortho = direction - dot(direction, V) * V;
        vec3 axis = normalize(cross(ortho, V));
        vec3 projected = N - axis * dot(N, axis);
        float projected_length = length(projected);
        if (projected_length < 1e-6) continue;
        float cos_n = clamp(dot(projected, V) / projected_length, -1.0, 1.0);
        float n = sign(dot(ortho, projected)) * acos(cos_n);
        // Lowest possible horizons: the tangent plane of the slice.
        float low0 = cos(n + HALF_PI), low1 = cos(n - HALF_PI);
        float horizon0 = low0, horizon1 = low1;
        for (int s = 0; s < steps; ++s) {
            float t = (float(s) + step_noise) / float(steps);
            vec2 offset = max(t * t * screen_radius, 1.0 + float(s)) * omega;
            for (int side = 0; side < 2; ++side) {
                vec2 pixel = gl_FragCoord.xy + (side == 0 ? offset : -offset);
                if (any(lessThan(pixel, vec2(0.0))) || any(greaterThanEqual(pixel, resolution))) continue;
                if (texelFetch(normal_depth, ivec2(pixel), 0).w <= 0.0) continue;
                vec3 delta = view_position(pixel) - P;
                float dist = length(delta);
                float weight = clamp((radius - dist) / max(falloff * radius, 1e-4), 0.0, 1.0);
                float c = dot(delta / dist, V);
                if (side == 0) horizon0 = max(horizon0, mix(low0, c, weight));
                else horizon1 = max(horizon1, mix(low1, c, weight));
            }
        }
        // Side 0 searched along +omega: its horizon angle is positive.
        float h1 = n + clamp(acos(horizon0) - n, -HALF_PI, HALF_PI);
        float h0 = n + clamp(-acos(horizon1) - n, -HALF_PI, HALF_PI);
        float arc0 = (cos_n + 2.0 * h0 * sin(n) - cos(2.0 * h0 - n)) * 0.25;
        float arc1 = (cos_n + 2.0 * h1 * sin(n) - cos(2.0 * h1 - n)) * 0.25;
        visibility += projected_length * (arc0 + arc1);
    }
    return visibility / float(slices);
}
