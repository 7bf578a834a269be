// Lambert + normalised Phong on the reflection vector, as the seed paper names its base shading ("a base
// of shaders consisting of Phong shading, angular falloff, distance falloff and shadow mapping"):
// albedo/pi + ks (n+2)/(2 pi) max(0, r.v)^n, r = the light direction mirrored about the normal; the
// (n+2)/(2 pi) normalisation makes the lobe reflect ks at normal incidence. The irradiance (Mitsuba's spot
// falloff, 1/d^2, the cosine) is the lighting pass's spot_irradiance.
// Its ground truth is the Phong BSDF plugin of fxval.mitsuba_scene (PHONG_BSDF_NAME).

vec3 spot_radiance(Surface s, SpotLight L) {
    vec3 l;
    vec3 irradiance = spot_irradiance(s, L, l);
    if (irradiance == vec3(0.0)) return vec3(0.0);  // behind the surface, or outside the cone
    vec3 r = reflect(-l, s.normal);
    vec3 brdf = s.albedo / 3.14159265358979
              + s.specular * (s.exponent + 2.0) / (2.0 * 3.14159265358979)
                * pow(max(dot(r, s.view_dir), 0.0), s.exponent);
    return brdf * irradiance;
}
