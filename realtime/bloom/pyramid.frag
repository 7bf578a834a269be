// The passes of a pyramid bloom: `stage` 0 downsamples `src` into the next level; stage 1 upsamples the
// coarser accumulated level `src` and adds this level (`level_tex`) times its weight.
uniform sampler2D src;
uniform sampler2D level_tex;
uniform vec2 src_texel;   // 1 / size of src
uniform vec2 dst_size;    // pixels of the target
uniform int stage;
uniform float level_weight;
uniform float coarse_weight;  // 1, or 0 for the coarsest level (nothing coarser to add)
out vec4 frag_color;

vec3 downsample(sampler2D src, vec2 uv, vec2 texel);
vec3 upsample(sampler2D src, vec2 uv, vec2 texel);

void main() {
    vec2 uv = gl_FragCoord.xy / dst_size;
    if (stage == 0) {
        frag_color = vec4(downsample(src, uv, src_texel), 1.0);
    } else {
        vec3 coarse = coarse_weight > 0.0 ? upsample(src, uv, src_texel) : vec3(0.0);
        frag_color = vec4(coarse + level_weight * texture(level_tex, uv).rgb, 1.0);
    }
}
