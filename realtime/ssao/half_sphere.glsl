// The seed paper's first proposed fix of its SSAO (its discussion 4.3): the seed's random points in a sphere
// (sphere.glsl) restricted to the half sphere "with the z-axis in the direction of the surface normal":
// directions uniform over the normal's hemisphere, distances uniform in the half ball's volume, the same
// depth test. Two additions of fxval's, each behind its own switch so each is measured alone:
//   cosine = 1: cosine-weighted directions (the ground truth's integrand has max(0, n.w));
//   range_check = 1: an occluder much farther from P than the radius does not count.
uniform float radius;
uniform int samples;
uniform float bias;
uniform int cosine;
uniform int range_check;

float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    mat3 frame = tangent_frame(N);
    vec3 t = frame[0], b = frame[1];
    float occluded = 0.0;
    for (int i = 0; i < samples; ++i) {
        float u = random01(px, i, 0), phi = 6.2831853 * random01(px, i, 1);
        float z = cosine == 1 ? sqrt(max(0.0, 1.0 - u)) : u;  // cos(theta): cosine-weighted, or uniform
        float s = sqrt(max(0.0, 1.0 - z * z));
        vec3 w = s * cos(phi) * t + s * sin(phi) * b + z * N;
        vec3 q = P + radius * pow(random01(px, i, 2), 1.0 / 3.0) * w;
        vec2 pixel;
        float scene_depth = depth_under(q, pixel);
        if (scene_depth <= 0.0 || scene_depth >= -q.z - bias) continue;
        occluded += range_check == 1 ? smoothstep(0.0, 1.0, radius / abs(-P.z - scene_depth)) : 1.0;
    }
    return 1.0 - occluded / float(samples);
}
