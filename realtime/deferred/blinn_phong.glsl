// Lambert + normalised Blinn-Phong under a spotlight with Mitsuba's falloff: full intensity inside the
// beam width, linear in angle down to zero at the cutoff, and inverse-square distance falloff.

float spot_falloff(SpotLight L, vec3 to_surface_unit) {
    float cos_theta = dot(to_surface_unit, L.direction);
    if (cos_theta <= L.cos_cutoff) return 0.0;
    if (cos_theta >= L.cos_beam_width) return 1.0;
    return (L.cutoff - acos(cos_theta)) / (L.cutoff - L.beam_width);
}

vec3 spot_radiance(Surface s, SpotLight L) {
    vec3 to_light = L.position - s.position;
    float dist2 = dot(to_light, to_light);
    vec3 l = to_light * inversesqrt(dist2);
    float n_dot_l = dot(s.normal, l);
    if (n_dot_l <= 0.0) return vec3(0.0);
    vec3 h = normalize(l + s.view_dir);
    vec3 brdf = s.albedo / 3.14159265358979
              + s.specular * (s.exponent + 8.0) / (8.0 * 3.14159265358979)
                * pow(max(dot(s.normal, h), 0.0), s.exponent);
    vec3 irradiance = L.intensity * spot_falloff(L, -l) / dist2 * n_dot_l;
    return brdf * irradiance;
}
