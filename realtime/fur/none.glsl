// No fur: the skin alone, lit as every variant lights it (its shells and fins are not drawn: the variant's
// shells option is off), so the output is the bare mesh (doing nothing, the zero of skill).
vec4 strand_shell(vec3 skin_point, float z) {
    return vec4(0.0);
}

vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin) {
    return lit(albedo, P, N);
}
