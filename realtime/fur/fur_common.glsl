// The strand field (fxval.fur_strands): the strands themselves, read from storage buffers (the very arrays
// the reference makes its curves of), found through a spatial hash of the skin; and the light of the shells.
uniform float coverage;    // strands per spacing^2 of skin
uniform float thickness;   // the side of a strand's square, in spacings (the preset's)
uniform float spacing;     // metres
uniform float fur_length;  // metres, the longest strand
uniform sampler2D skin_tex;
uniform vec3 camera_position;
// realtime/fur/grid.py strand_grids: one spatial hash per size of square, narrowest first, each in its own
// buckets of grid_start (from grid_base); a lookup searches the first grid that serves its square.
const int GRIDS = 2;
uniform vec3 grid_origin[GRIDS];
uniform float grid_cell[GRIDS];
uniform uint grid_mask[GRIDS];
uniform uint grid_base[GRIDS];
uniform float grid_half_side[GRIDS];  // the widest square each grid finds every strand of

struct SpotLight {
    vec3 position; vec3 direction; vec3 intensity; float cutoff; float beam_width; float cos_cutoff;
    float cos_beam_width;
};
uniform SpotLight light;
uniform vec3 ambient_radiance;

layout(std430, binding = 0) readonly buffer StrandTable { vec4 strand_table[]; };  // 4 per strand
layout(std430, binding = 1) readonly buffer GridStart { uint grid_start[]; };
layout(std430, binding = 2) readonly buffer GridItems { vec4 grid_items[]; };  // (root, strand index)

struct Strand { vec3 root; float len; vec3 normal; vec3 tangent; vec3 colour; };

uint fx_hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352dU; x ^= x >> 15; x *= 0x846ca68bU; x ^= x >> 16;
    return x;
}
uint cell_bucket(ivec3 c, uint mask) {
    uint key = (uint(c.x) * 73856093U) ^ (uint(c.y) * 19349663U) ^ (uint(c.z) * 83492791U);
    return fx_hash(key) & mask;
}
// The bucket of skin point S in the first grid that serves squares of half-side half_side (the last, widest
// grid where none does: the seed's squares are the widest any variant draws). The 0.1% forgives float32
// rounding of half_side; a grid's reach has 4% to spare (realtime/fur/grid.py REACH).
uint strand_bucket(vec3 S, float half_side) {
    int g = 0;
    while (g < GRIDS - 1 && half_side > 1.001 * grid_half_side[g]) ++g;
    return grid_base[g] + cell_bucket(ivec3(floor((S - grid_origin[g]) / grid_cell[g])), grid_mask[g]);
}
Strand strand_at(uint k) {
    vec4 a = strand_table[4u * k], n = strand_table[4u * k + 1u], t = strand_table[4u * k + 2u];
    return Strand(a.xyz, a.w, n.xyz, t.xyz, strand_table[4u * k + 3u].rgb);
}
// Whether height z above the skin point S is inside a strand: one at least z long whose square cross-section
// (half-side half_side, metres, about its root in the root's tangent plane, sides along its comb tangent and
// normal x tangent) holds S, S within half_side of that plane. Where squares overlap, the lowest strand
// index wins (each bucket lists its strands in order). Sets the strand. Each bucket entry holds its strand's
// root, so that the many candidates too far away are rejected without reading their strand.
bool in_strand(vec3 S, float z, float half_side, out Strand s) {
    uint b = strand_bucket(S, half_side);
    float reach2 = 3.0 * half_side * half_side;  // the square's corners, half_side off its plane
    for (uint i = grid_start[b]; i < grid_start[b + 1u]; ++i) {
        vec4 item = grid_items[i];  // (root, strand index)
        vec3 d = S - item.xyz;
        if (dot(d, d) > reach2) continue;
        s = strand_at(uint(item.w));
        if (z > s.len || abs(dot(d, s.normal)) > half_side) continue;
        if (abs(dot(d, s.tangent)) <= half_side && abs(dot(d, cross(s.normal, s.tangent))) <= half_side)
            return true;
    }
    return false;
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
