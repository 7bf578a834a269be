in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec3 in_tangent;  // surface tangent along u (the comb direction)

uniform mat4 view_proj;
uniform float shell_height;  // metres above the skin
uniform float comb;
uniform float gravity;
uniform float bend_scale;  // 1: the strands' bend; 0: straight along the normal (the variant's bend option)
uniform float fur_length;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out float v_height;
out vec3 v_strand;  // the strand's direction at this height
out vec3 v_skin;    // the skin point below

void main() {
    float z = shell_height;
    vec3 bend = bend_scale * (comb * in_tangent + gravity * vec3(0.0, -1.0, 0.0));
    v_position = in_position + in_normal * z + bend * z * z / fur_length;  // the strands' own bend
    v_normal = in_normal;
    v_skin = in_position;
    v_uv = in_uv;
    v_height = z;
    v_strand = normalize(in_normal + 2.0 * bend * z / fur_length);
    gl_Position = view_proj * vec4(v_position, 1.0);
}
