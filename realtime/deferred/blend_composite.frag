// The BLEND layers over the opaque frame: drawn with blend (ONE, ONE_MINUS_SRC_ALPHA), the HDR target becomes
// C + (1 - A) x opaque, C the layers' radiance (each alpha-weighted, front to back) and A their coverage.
uniform sampler2D blend_tex;
out vec4 frag_color;
void main() {
    frag_color = texelFetch(blend_tex, ivec2(gl_FragCoord.xy), 0);
}
