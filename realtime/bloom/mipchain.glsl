// A downsample/upsample pyramid (Jimenez 2014, "Next Generation Post Processing in Call of Duty: Advanced
// Warfare"): a 13-tap downsample that keeps bright pixels from flickering, a 3x3 tent upsample. The
// per-level weights are fitted on the host to the target PSF (see realtime/bloom/__init__.py); there is no
// threshold, and the weights sum the energy to 1.

// 13 bilinear taps around uv, in units of the source texel.
vec3 downsample(sampler2D src, vec2 uv, vec2 texel) {
    vec3 a = texture(src, uv + texel * vec2(-2.0, 2.0)).rgb;
    vec3 b = texture(src, uv + texel * vec2(0.0, 2.0)).rgb;
    vec3 c = texture(src, uv + texel * vec2(2.0, 2.0)).rgb;
    vec3 d = texture(src, uv + texel * vec2(-2.0, 0.0)).rgb;
    vec3 e = texture(src, uv).rgb;
    vec3 f = texture(src, uv + texel * vec2(2.0, 0.0)).rgb;
    vec3 g = texture(src, uv + texel * vec2(-2.0, -2.0)).rgb;
    vec3 h = texture(src, uv + texel * vec2(0.0, -2.0)).rgb;
    vec3 i = texture(src, uv + texel * vec2(2.0, -2.0)).rgb;
    vec3 j = texture(src, uv + texel * vec2(-1.0, 1.0)).rgb;
    vec3 k = texture(src, uv + texel * vec2(1.0, 1.0)).rgb;
    vec3 l = texture(src, uv + texel * vec2(-1.0, -1.0)).rgb;
    vec3 m = texture(src, uv + texel * vec2(1.0, -1.0)).rgb;
    return e * 0.125 + (a + c + g + i) * 0.03125 + (b + d + f + h) * 0.0625 + (j + k + l + m) * 0.125;
}

// 3x3 tent around uv, in units of the source (coarser) texel.
vec3 upsample(sampler2D src, vec2 uv, vec2 texel) {
    vec3 s = texture(src, uv).rgb * 4.0;
    s += (texture(src, uv + texel * vec2(-1.0, 0.0)).rgb + texture(src, uv + texel * vec2(1.0, 0.0)).rgb
        + texture(src, uv + texel * vec2(0.0, -1.0)).rgb + texture(src, uv + texel * vec2(0.0, 1.0)).rgb) * 2.0;
    s += texture(src, uv + texel * vec2(-1.0, -1.0)).rgb + texture(src, uv + texel * vec2(1.0, -1.0)).rgb
       + texture(src, uv + texel * vec2(-1.0, 1.0)).rgb + texture(src, uv + texel * vec2(1.0, 1.0)).rgb;
    return s / 16.0;
}
