// Single-pass bloom: a variant's bloom() per pixel, from the HDR colour buffer.
uniform sampler2D color_tex;
uniform vec2 resolution;
out vec4 frag_color;

vec3 color_at(ivec2 p) {
    return texelFetch(color_tex, clamp(p, ivec2(0), ivec2(resolution) - 1), 0).rgb;
}

float luminance(vec3 c) {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));
}

vec3 bloom(ivec2 px);

void main() {
    frag_color = vec4(bloom(ivec2(gl_FragCoord.xy)), 1.0);
}
