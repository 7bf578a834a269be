// Lambert + normalised Phong on the reflection vector, as the seed paper names its base shading ("a base
// of shaders consisting of Phong shading, angular falloff, distance falloff and shadow mapping"):
// albedo/pi + ks (n+2)/(2 pi) max(0, r.v)^n, r = the light direction mirrored about the normal; the
// (n+2)/(2 pi) normalisation makes the lobe reflect ks at normal incidence. Mitsuba's spot falloff (as
// realtime/deferred/blinn_phong.glsl): full inside the beam width, linear in angle to the cutoff, 1/d^2.
// Its ground truth is the Phong BSDF plugin of fxval.mitsuba_scene (PHONG_BSDF_NAME).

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
    vec3 r = reflect(-l, s.normal);
    vec3 brdf = s.albedo / 3.14159265358979
              + s.specular * (s.exponent + 2.0) / (2.0 * 3.14159265358979)
                * pow(max(dot(r, s.view_dir), 0.0), s.exponent);
    return brdf * L.intensity * spot_falloff(L, -l) / dist2 * n_dot_l;
}
