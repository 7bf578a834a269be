// The strand field (realtime/fur/strands.py, bit for bit) and the light of the shells.
uniform int cells_u;
uniform int cells_v;
uniform float coverage;
uniform float thickness;
uniform float fur_length;  // metres
uniform sampler2D skin_tex;
uniform vec3 camera_position;
uniform float torus_major;  // world units: the tube's centre-line radius and the tube's radius
uniform float torus_minor;

struct SpotLight {
    vec3 position; vec3 direction; vec3 intensity; float cutoff; float beam_width; float cos_cutoff;
    float cos_beam_width;
};
uniform SpotLight light;
uniform vec3 ambient_radiance;

uint fx_hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352dU; x ^= x >> 15; x *= 0x846ca68bU; x ^= x >> 16;
    return x;
}
float cell_random(ivec2 cell, int stream) {
    uint key = (uint(cell.x) * 73856093U) ^ (uint(cell.y) * 19349663U) ^ (uint(stream) * 83492791U);
    return float(fx_hash(key) >> 8) / 16777216.0;
}
ivec2 cell_of(vec2 uv) {
    vec2 c = floor(fract(uv) * vec2(cells_u, cells_v));
    return ivec2(c) % ivec2(cells_u, cells_v);
}
// The side of a strand cell in world units at texture coordinate v (the geometric mean of its extents).
float cell_size(float v) {
    float around = 6.28318530718 * (torus_major + torus_minor * cos(6.28318530718 * v)) / float(cells_u);
    return sqrt(around * 6.28318530718 * torus_minor / float(cells_v));
}
bool strand_present(ivec2 cell) { return cell_random(cell, 0) < coverage; }
float strand_length(ivec2 cell) { return fur_length * (0.6 + 0.4 * cell_random(cell, 1)); }
// Whether height z above texture coordinate uv is inside a strand of square cross-section of half-side
// half_width (in cells): its cell has a strand, long enough, and uv is within it. Sets the cell and length.
bool in_strand(vec2 uv, float z, float half_width, out ivec2 cell, out float len) {
    cell = cell_of(uv);
    len = strand_length(cell);
    if (!strand_present(cell) || z > len) return false;
    vec2 local = fract(uv * vec2(cells_u, cells_v)) - 0.5;
    return all(lessThanEqual(abs(local), vec2(half_width)));
}
vec3 strand_colour(ivec2 cell) {
    vec2 root = (vec2(cell) + 0.5) / vec2(cells_u, cells_v);
    ivec2 size = textureSize(skin_tex, 0);
    vec3 texel = texelFetch(skin_tex, min(ivec2(root * vec2(size)), size - 1), 0).rgb;  // nearest, as the reference
    return texel * (0.85 + 0.1 * floor(4.0 * cell_random(cell, 2)));
}

float spot_falloff(SpotLight L, vec3 to_surface_unit) {
    float cos_theta = dot(to_surface_unit, L.direction);
    if (cos_theta <= L.cos_cutoff) return 0.0;
    if (cos_theta >= L.cos_beam_width) return 1.0;
    return (L.cutoff - acos(cos_theta)) / (L.cutoff - L.beam_width);
}

// Lambert under the spotlight (no shadows) plus the ambient radiance reflected by a Lambertian surface.
vec3 lit(vec3 albedo, vec3 P, vec3 N) {
    vec3 to_light = light.position - P;
    float d2 = dot(to_light, to_light);
    vec3 l = to_light * inversesqrt(d2);
    vec3 n = dot(N, camera_position - P) < 0.0 ? -N : N;
    float direct = max(dot(n, l), 0.0) * spot_falloff(light, -l) / d2;
    return albedo / 3.14159265358979 * light.intensity * direct + albedo * ambient_radiance;
}
