// The flat ambient term (AO = 1 everywhere): the baseline the seed paper compared its SSAO with.
float ambient_occlusion(vec3 P, vec3 N, ivec2 px) {
    return 1.0;
}
