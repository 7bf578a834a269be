// The G-buffer pass of metallic-roughness materials: gbuffer.vert with the mesh's tangents (xyz, and w the
// sign of the bitangent), which a normal-mapped material needs (a mesh without them reads (0, 0, 0, 1)).
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec4 in_tangent;

uniform mat4 view_proj;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out vec4 v_tangent;

void main() {
    // Geometry is already in world space (baked once for both renderers).
    v_position = in_position;
    v_normal = in_normal;
    v_uv = in_uv;
    v_tangent = in_tangent;
    gl_Position = view_proj * vec4(in_position, 1.0);
}
