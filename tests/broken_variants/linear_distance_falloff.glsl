// Deliberately wrong: distance falloff 1/d instead of the physical 1/d^2 (a common "artistic" falloff).
// The shading effect's regression threshold must reject it.
uniform float reference_distance;  // metres; where 1/d and 1/d^2 agree

float spot_falloff(SpotLight L, vec3 to_surface_unit) {
    float cos_theta = dot(to_surface_unit, L.direction);
    if (cos_theta <= L.cos_cutoff) return 0.0;
    if (cos_theta >= L.cos_beam_width) return 1.0;
    return (L.cutoff - acos(cos_theta)) / (L.cutoff - L.beam_width);
}

vec3 spot_radiance(Surface s, SpotLight L) {
    vec3 to_light = L.position - s.position;
    float dist = length(to_light);
    vec3 l = to_light / dist;
    float n_dot_l = dot(s.normal, l);
    if (n_dot_l <= 0.0) return vec3(0.0);
    vec3 h = normalize(l + s.view_dir);
    vec3 brdf = s.albedo / 3.14159265358979
              + s.specular * (s.exponent + 8.0) / (8.0 * 3.14159265358979)
                * pow(max(dot(s.normal, h), 0.0), s.exponent);
    // Normalised to agree with 1/d^2 at reference_distance, so only the shape of the falloff is wrong.
    return brdf * L.intensity * spot_falloff(L, -l) / (dist * reference_distance) * n_dot_l;
}
