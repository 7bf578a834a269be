// The seed paper's SSAO (variants `seed`, `seed_blur`): random points in a sphere around the pixel's
// view-space position; a point counts as occluded when the depth buffer at its projection lies in front
// of it. The ambient factor falls with the occluded fraction. No range check, and half of the sphere lies
// below any surface, so flat surfaces come out occluded: the drawback the paper's discussion names.
uniform float radius;
uniform int samples;
uniform float bias;

float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    float occluded = 0.0;
    for (int i = 0; i < samples; ++i) {
        // A uniform point in the unit ball: direction from two numbers, radius from the cube root.
        float z = 1.0 - 2.0 * random01(px, i, 0);
        float phi = 6.2831853 * random01(px, i, 1);
        float r = pow(random01(px, i, 2), 1.0 / 3.0);
        vec3 offset = r * vec3(sqrt(max(0.0, 1.0 - z * z)) * vec2(cos(phi), sin(phi)), z);
        vec3 q = P + radius * offset;
        vec2 pixel;
        float scene_depth = depth_under(q, pixel);
        if (scene_depth > 0.0 && scene_depth < -q.z - bias) occluded += 1.0;
    }
    return 1.0 - occluded / float(samples);
}
