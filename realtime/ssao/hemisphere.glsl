// The seed's first proposed fix: points in the normal-oriented hemisphere (cosine-distributed directions,
// distances spread over the radius), with a range check that ignores occluders farther than the radius.
uniform float radius;
uniform int samples;
uniform float bias;

float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    mat3 frame = tangent_frame(N);
    vec3 t = frame[0], b = frame[1];
    float occluded = 0.0;
    for (int i = 0; i < samples; ++i) {
        float u = random01(px, i, 0), v = random01(px, i, 1);
        float sin_theta = sqrt(u), phi = 6.2831853 * v;  // cosine-weighted direction
        vec3 w = sin_theta * cos(phi) * t + sin_theta * sin(phi) * b + sqrt(max(0.0, 1.0 - u)) * N;
        float dist = radius * (0.1 + 0.9 * random01(px, i, 2));
        vec3 q = P + dist * w;
        vec2 pixel;
        float scene_depth = depth_under(q, pixel);
        if (scene_depth <= 0.0 || scene_depth >= -q.z - bias) continue;
        // Range check: an occluder much farther from P than the radius does not count.
        float range = smoothstep(0.0, 1.0, radius / abs(-P.z - scene_depth));
        occluded += range;
    }
    return 1.0 - occluded / float(samples);
}
