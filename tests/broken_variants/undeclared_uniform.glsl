// Deliberately wrong: uses a uniform its declaration does not list.
uniform float secret_gain;
vec3 spot_radiance(Surface s, SpotLight L) {
    return s.albedo * secret_gain;
}
