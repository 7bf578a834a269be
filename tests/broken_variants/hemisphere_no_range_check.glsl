// Deliberately broken copy of realtime/ssao/hemisphere.glsl: the range check is removed, so occluders
// far in front of the surface (a column before a wall) darken it. The hemisphere thresholds must reject it.
// The seed's first proposed fix: points in the normal-oriented hemisphere (cosine-distributed directions,
// distances spread over the radius), with a range check that ignores occluders farther than the radius.
uniform float radius;
uniform int samples;
uniform float bias;

float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    vec3 t = normalize(abs(N.z) < 0.999 ? cross(N, vec3(0.0, 0.0, 1.0)) : cross(N, vec3(1.0, 0.0, 0.0)));
    vec3 b = cross(N, t);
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
        float range = 1.0;  // broken on purpose: no range check
        occluded += range;
    }
    return 1.0 - occluded / float(samples);
}
