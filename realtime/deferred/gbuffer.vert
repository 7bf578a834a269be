in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;

uniform mat4 view_proj;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;

void main() {
    // Geometry is already in world space (baked once for both renderers).
    v_position = in_position;
    v_normal = in_normal;
    v_uv = in_uv;
    gl_Position = view_proj * vec4(in_position, 1.0);
}
