// fxval's shells (the seed's method, with its strands made thinner, faded by their own height, and bent):
// each strand of the field a square cross-section of a fraction `thickness` of the spacing, its colour
// darkened towards the skin (ambient occlusion by eye) and its alpha falling towards its tip, both over the
// strand's own length; lit like the skin.
uniform float tip_fade;    // how much alpha the tips lose (0 = opaque strands)
uniform float inner_dark;  // how much darker the innermost shell is

vec4 strand_shell(vec3 S, float z) {
    Strand s;
    if (!in_strand(S, z, 0.5 * thickness * spacing, s)) return vec4(0.0);
    float h = z / s.len;
    vec3 colour = s.colour * mix(1.0 - inner_dark, 1.0, h);
    return vec4(colour, 1.0 - tip_fade * h);
}

vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin) {
    return lit(albedo, P, N);
}
