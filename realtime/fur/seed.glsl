// The seed paper's shells as it writes them (its section 2.4; the readings are declared with the variant):
// each strand's square is the strand, as wide as the spacing of the strands ("Each small square is then used
// to approximate a strand of hair"); the innermost layers darker and the layers' alpha falling with their
// height over the fur's length, by layer ("making the innermost layers darker than the tip layers",
// "decreasing the alpha value of the shells the farther away from the skin they are rendered"), the same for
// every strand; lit like the skin. No bend: the shells move "in the normal direction" (the variant's bend
// option is off).
uniform float tip_fade;    // alpha lost by the outermost layer
uniform float inner_dark;  // darkening of the innermost layer

vec4 strand_shell(vec3 S, float z) {
    Strand s;
    if (!in_strand(S, z, 0.5 * spacing, s)) return vec4(0.0);
    float layer = z / fur_length;  // k / n on shell k of n
    return vec4(s.colour * mix(1.0 - inner_dark, 1.0, layer), 1.0 - tip_fade * layer);
}

vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin) {
    return lit(albedo, P, N);
}
