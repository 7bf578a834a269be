// glTF 2.0's metallic-roughness BRDF (Appendix B of the specification; fxval.scene.model.MetallicRoughness)
// under a spotlight, owned by the deferred pipeline: the lighting pass calls it for every pixel whose
// G-buffer holds a metallic-roughness material (g_specular.a >= 1), whatever the shading variant.
// The irradiance (spot falloff, 1/d^2 and the cosine on the shading normal) is spot_irradiance's.
uniform float min_roughness;  // fxval.scene.model.MIN_ROUGHNESS: both renderers clamp the roughness there

vec3 metallic_roughness_radiance(Surface s, SpotLight L) {
    vec3 l;
    vec3 irradiance = spot_irradiance(s, L, l);  // 0 unless n'.l > 0 (and inside the cone)
    if (irradiance == vec3(0.0)) return vec3(0.0);
    vec3 v = s.view_dir;
    float n_dot_v = dot(s.normal, v);
    if (n_dot_v <= 0.0) return vec3(0.0);
    float n_dot_l = dot(s.normal, l);
    vec3 h = normalize(l + v);
    float n_dot_h = dot(s.normal, h);
    float v_dot_h = max(dot(v, h), 0.0);
    float r = max(s.roughness, min_roughness);
    float a = r * r;
    float a2 = a * a;
    const float PI = 3.14159265358979;
    vec3 c_diff = s.base_color * (1.0 - s.metallic);
    vec3 f0 = 0.04 * (1.0 - s.metallic) + s.base_color * s.metallic;
    float q = 1.0 - v_dot_h;
    float q2 = q * q;
    vec3 F = f0 + (1.0 - f0) * (q2 * q2 * q);
    // (n.h)^2 (a^2 - 1) + 1 as |n x h|^2 + a^2 (n.h)^2: the same number, without the cancellation of
    // 1 - (n.h)^2 in float32, which at the lobe's peak of a smooth surface is most of D (Filament's form).
    vec3 n_x_h = cross(s.normal, h);
    float d = dot(n_x_h, n_x_h) + a2 * n_dot_h * n_dot_h;
    float D = a2 / (PI * d * d);
    float V = 0.5 / (n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - a2) + a2)
                     + n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - a2) + a2));
    vec3 brdf = (1.0 - F) * c_diff / PI + F * (D * V);
    return brdf * irradiance;
}
