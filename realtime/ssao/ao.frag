// Screen-space ambient occlusion: one variant's ambient_occlusion() per pixel, written to an R32F target.
// Conventions: GL view space (the camera looks down -Z); `normal_depth` holds the world normal (xyz,
// facing the camera) and the view depth in metres (w, 0 = no surface).

uniform sampler2D normal_depth;
uniform mat4 projection;       // view -> clip
uniform mat3 world_to_view;    // rotation part of the view matrix
uniform vec2 resolution;       // pixels
uniform vec2 tan_half_fov;     // tan(fov/2) along x and y

out vec4 frag_ao;

// View-space position of the surface seen at a pixel position (pixel units, gl_FragCoord convention).
vec3 view_position(vec2 pixel) {
    float depth = texelFetch(normal_depth, ivec2(pixel), 0).w;
    vec2 ndc = pixel / resolution * 2.0 - 1.0;
    return vec3(ndc * tan_half_fov * depth, -depth);
}

// View depth stored at the pixel under a view-space point (0 where no surface), and its pixel.
float depth_under(vec3 q, out vec2 pixel) {
    vec4 clip = projection * vec4(q, 1.0);
    vec2 ndc = clip.xy / clip.w;
    pixel = (ndc * 0.5 + 0.5) * resolution;
    if (any(lessThan(pixel, vec2(0.0))) || any(greaterThanEqual(pixel, resolution))) return 0.0;
    return texelFetch(normal_depth, ivec2(pixel), 0).w;
}

// Deterministic per-pixel, per-sample random numbers in [0, 1).
uint fx_hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352dU; x ^= x >> 15; x *= 0x846ca68bU; x ^= x >> 16;
    return x;
}
float random01(ivec2 px, int index, int stream) {
    uint h = fx_hash(uint(px.x) * 1973U + uint(px.y) * 9277U + uint(index) * 26699U + uint(stream) * 104729U);
    return float(h >> 8) / 16777216.0;
}

// An orthonormal frame about the unit normal N: (t, b, N), for variants that sample around the normal.
mat3 tangent_frame(vec3 N) {
    vec3 t = normalize(abs(N.z) < 0.999 ? cross(N, vec3(0.0, 0.0, 1.0)) : cross(N, vec3(1.0, 0.0, 0.0)));
    return mat3(t, cross(N, t), N);
}

float ambient_occlusion(vec3 P, vec3 N, ivec2 px);

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 nd = texelFetch(normal_depth, px, 0);
    if (nd.w <= 0.0) { frag_ao = vec4(1.0); return; }
    vec3 P = view_position(gl_FragCoord.xy);
    vec3 N = normalize(world_to_view * nd.xyz);
    frag_ao = vec4(clamp(ambient_occlusion(P, N, px), 0.0, 1.0));
}
