// Shells lit as strands: the seed's shells, with each shell fragment shaded as the bit of strand it is, a
// thin Lambertian cylinder along the strand (the reference's curves), lit through the fur above it.
//  * direct: the cylinder's diffuse reflection, averaged over its visible width (below), times the
//    transmittance of the fur between this height and the light;
//  * ambient: the constant environment over the half-space above the skin (the skin's body hides the rest),
//    through the fur above.
// The fur above height z is a layer of strands along the normal with density coverage / s^2 and width
// thickness * s (s the spacing): a ray at angle theta to the normal meets them with optical depth
// coverage * thickness / s * H(z) * tan(theta), H(z) the strand length above z summed over strands.
// Strands are opaque (no tip fade): their cross-section is the reference's all the way up.
uniform float tip_fade;  // alpha lost at the tips; 0: opaque, as the reference's curves

const float PI = 3.14159265358979;
const int AMBIENT_STEPS = 8;

vec4 strand_shell(vec3 S, float z) {
    Strand s;
    if (!in_strand(S, z, 0.5 * thickness * spacing, s)) return vec4(0.0);
    return vec4(s.colour, 1.0 - tip_fade * z / s.len);
}

// Strand length above height z, per strand: lengths are uniform in [0.6, 1] x fur_length.
float length_above(float z) {
    float lo = 0.6 * fur_length, span = 0.4 * fur_length;
    if (z <= lo) return (lo - z) + 0.5 * span;
    float t = max(fur_length - z, 0.0);
    return t * t / (2.0 * span);
}

// Transmittance of the fur above height z along a direction at cos_theta to the normal.
float through_fur(float depth, float cos_theta) {
    if (cos_theta <= 0.0) return 0.0;  // below the skin's tangent plane: the body itself
    float tan_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0)) / cos_theta;
    return exp(-depth * tan_theta);
}

// A Lambertian cylinder of axis T: its radiance, averaged over its visible width, per unit albedo and per
// unit irradiance (on a plane facing the light): sin(T, l) ((pi - a) cos a + sin a) / (4 pi), a the angle
// between light and view around the axis.
float cylinder_diffuse(vec3 T, vec3 l, vec3 v) {
    vec3 lp = l - dot(l, T) * T, vp = v - dot(v, T) * T;
    float sl = length(lp), sv = length(vp);
    if (sl < 1e-5 || sv < 1e-5) return 0.0;
    float ca = clamp(dot(lp, vp) / (sl * sv), -1.0, 1.0);
    float a = acos(ca);
    return sl * ((PI - a) * ca + sin(a)) / (4.0 * PI);
}

vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin) {
    vec3 to_light = light.position - P;
    float d2 = dot(to_light, to_light);
    vec3 l = to_light * inversesqrt(d2);
    vec3 v = normalize(camera_position - P);
    vec3 irradiance = light.intensity * spot_falloff(light, -l) / d2;
    float depth = coverage * thickness / spacing * length_above(z);
    float shadow = through_fur(depth, dot(N, l));
    float direct = skin ? max(dot(N, l), 0.0) / PI : cylinder_diffuse(T, l, v);
    // Ambient: (1/pi) of the environment's irradiance kernel over the half-space above the skin, through
    // the fur: a plane (skin) weighs directions by cos, a cylinder along N by sin(theta) / pi.
    float ambient = 0.0;
    for (int i = 0; i < AMBIENT_STEPS; ++i) {
        float theta = (float(i) + 0.5) / float(AMBIENT_STEPS) * 0.5 * PI;
        float kernel = skin ? 2.0 * cos(theta) * sin(theta) : 2.0 / PI * sin(theta) * sin(theta);
        ambient += kernel * through_fur(depth, cos(theta));
    }
    ambient *= 0.5 * PI / float(AMBIENT_STEPS);
    return albedo * (irradiance * direct * shadow + ambient_radiance * ambient);
}
