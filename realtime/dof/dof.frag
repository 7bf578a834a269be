// Depth of field as a post-process: a variant's depth_of_field() per pixel, from a sharp (pinhole) HDR
// colour buffer and its view depth in metres (0 = no surface, treated as infinitely far).

uniform sampler2D color_tex;
uniform sampler2D depth_tex;
uniform vec2 resolution;
uniform float focus_distance;   // metres
uniform float aperture_radius;  // metres
uniform float tan_half_fov_x;
uniform float near_plane;
uniform float far_plane;

out vec4 frag_color;

const float FAR_AWAY = 1e4;  // metres: the depth of the background

vec3 color_at(ivec2 p) {
    return texelFetch(color_tex, clamp(p, ivec2(0), ivec2(resolution) - 1), 0).rgb;
}

float depth_at(ivec2 p) {
    float z = texelFetch(depth_tex, clamp(p, ivec2(0), ivec2(resolution) - 1), 0).r;
    return z > 0.0 ? z : FAR_AWAY;
}

// The thin lens's circle of confusion, diameter in pixels (see reference/thinlens).
float coc_diameter(float z) {
    return aperture_radius * resolution.x * abs(z - focus_distance) / (z * focus_distance * tan_half_fov_x);
}

// The value a GL depth buffer stores for view depth z (the window-space depth in [0, 1]).
float depth_buffer_value(float z) {
    float ndc = (far_plane + near_plane) / (far_plane - near_plane)
              - 2.0 * far_plane * near_plane / ((far_plane - near_plane) * z);
    return clamp(ndc * 0.5 + 0.5, 0.0, 1.0);
}

vec3 depth_of_field(ivec2 px);

void main() {
    frag_color = vec4(depth_of_field(ivec2(gl_FragCoord.xy)), 1.0);
}
