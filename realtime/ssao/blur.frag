// Depth-aware blur of the AO buffer (the seed's second proposed fix): a box of (2 r + 1)^2 taps whose
// weights fall with the relative depth difference, so occlusion does not bleed across silhouettes.
uniform sampler2D ao_tex;
uniform sampler2D normal_depth;
uniform int blur_radius;
uniform float depth_sigma;  // relative depth difference at which a tap's weight falls to 1/e
out vec4 frag_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    ivec2 size = textureSize(ao_tex, 0);
    float z = texelFetch(normal_depth, px, 0).w;
    if (z <= 0.0) { frag_ao = vec4(1.0); return; }
    float sum = 0.0, weights = 0.0;
    for (int y = -blur_radius; y <= blur_radius; ++y)
        for (int x = -blur_radius; x <= blur_radius; ++x) {
            ivec2 q = clamp(px + ivec2(x, y), ivec2(0), size - 1);
            float zq = texelFetch(normal_depth, q, 0).w;
            if (zq <= 0.0) continue;
            float dz = (zq - z) / (z * depth_sigma);
            float w = exp(-dz * dz);
            sum += w * texelFetch(ao_tex, q, 0).r;
            weights += w;
        }
    frag_ao = vec4(sum / max(weights, 1e-6));
}
