// Emitted radiance where the camera sees a surface (metallic-roughness materials' emissive), added to the
// HDR target once a frame: it lights nothing else (fxval's reference is direct light from spotlights).
uniform sampler2D g_albedo_tex;
uniform sampler2D g_emission_tex;
out vec4 frag_color;
void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    if (texelFetch(g_albedo_tex, px, 0).w < 0.5) discard;  // no surface
    frag_color = vec4(texelFetch(g_emission_tex, px, 0).rgb, 1.0);
}
