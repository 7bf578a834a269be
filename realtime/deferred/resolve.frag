// Box-filters factor x factor samples into one pixel: the pixel footprint of Mitsuba's box filter.
uniform sampler2D hdr_tex;
uniform int factor;
out vec4 frag_color;
void main() {
    ivec2 base = ivec2(gl_FragCoord.xy) * factor;
    vec3 sum = vec3(0.0);
    for (int y = 0; y < factor; ++y)
        for (int x = 0; x < factor; ++x)
            sum += texelFetch(hdr_tex, base + ivec2(x, y), 0).rgb;
    frag_color = vec4(sum / float(factor * factor), 1.0);
}
