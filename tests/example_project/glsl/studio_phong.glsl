// A user's own Blinn-Phong, written without looking at fxval's: it must still match Mitsuba.
uniform float light_gain;

const float PI = 3.14159265358979;

float cone(SpotLight L, vec3 light_to_surface) {
    float angle = acos(clamp(dot(light_to_surface, L.direction), -1.0, 1.0));
    if (angle >= L.cutoff) return 0.0;
    return clamp((L.cutoff - angle) / max(L.cutoff - L.beam_width, 1e-6), 0.0, 1.0);
}

vec3 spot_radiance(Surface s, SpotLight L) {
    vec3 d = L.position - s.position;
    float r2 = dot(d, d);
    vec3 l = d / sqrt(r2);
    float cos_i = max(dot(s.normal, l), 0.0);
    vec3 h = normalize(l + s.view_dir);
    float lobe = (s.exponent + 8.0) / (8.0 * PI) * pow(max(dot(s.normal, h), 0.0), s.exponent);
    vec3 f = s.albedo / PI + s.specular * lobe;
    return light_gain * f * L.intensity * cone(L, -l) * cos_i / r2;
}
