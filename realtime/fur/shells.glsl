// The seed paper's shells: strand cells from hashed texture coordinates, each cell one strand with its own
// length and presence, square cross-section, the skin's colour with a small brightness change per strand,
// inner shells darker (ambient occlusion by eye) and alpha falling towards the tips; lit like the skin.
uniform float tip_fade;    // how much alpha the tips lose (0 = opaque strands)
uniform float inner_dark;  // how much darker the innermost shell is

vec4 strand_shell(vec2 uv, float z) {
    ivec2 cell;
    float len;
    if (!in_strand(uv, z, 0.5 * thickness, cell, len)) return vec4(0.0);
    float h = z / len;
    vec3 colour = strand_colour(cell) * mix(1.0 - inner_dark, 1.0, h);
    return vec4(colour, 1.0 - tip_fade * h);
}

vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin) {
    return lit(albedo, P, N);
}
