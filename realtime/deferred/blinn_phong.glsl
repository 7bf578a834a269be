// Lambert + normalised Blinn-Phong under a spotlight: the irradiance (Mitsuba's spot falloff, inverse-square
// distance falloff and the cosine) is the lighting pass's spot_irradiance, the light model both sides share.

vec3 spot_radiance(Surface s, SpotLight L) {
    vec3 l;
    vec3 irradiance = spot_irradiance(s, L, l);
    if (irradiance == vec3(0.0)) return vec3(0.0);  // behind the surface, or outside the cone
    vec3 h = normalize(l + s.view_dir);
    vec3 brdf = s.albedo / 3.14159265358979
              + s.specular * (s.exponent + 8.0) / (8.0 * 3.14159265358979)
                * pow(max(dot(s.normal, h), 0.0), s.exponent);
    return brdf * irradiance;
}
