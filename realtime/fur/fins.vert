// Fins (Lengyel et al. 2001): quads standing on the silhouette edges, from the skin to the fur's length.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec3 in_tangent;
in float in_height;  // 0 at the skin, fur_length at the top

uniform mat4 view_proj;
uniform float comb;
uniform float gravity;
uniform float fur_length;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out float v_height;
out vec3 v_strand;  // the strand's direction at this height

void main() {
    float z = in_height;
    vec3 bend = comb * in_tangent + gravity * vec3(0.0, -1.0, 0.0);
    v_position = in_position + in_normal * z + bend * z * z / fur_length;
    v_normal = in_normal;
    v_uv = in_uv;
    v_height = z;
    v_strand = normalize(in_normal + 2.0 * bend * z / fur_length);
    gl_Position = view_proj * vec4(v_position, 1.0);
}
