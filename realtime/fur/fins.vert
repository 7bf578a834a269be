// Fins (Lengyel et al. 2001): quads standing on the silhouette edges, from the skin to the fur's length.
// Every edge of the mesh has its quad here; the silhouette test is made per frame, per vertex: an edge is a
// silhouette when one of its two faces faces the camera and the other does not, and the quads of the other
// edges are collapsed outside the clip volume (no fragment), so all of the fins' work is in the frame.
in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;
in vec3 in_tangent;
in float in_height;  // 0 at the skin, fur_length at the top
in vec3 in_face_a;   // the (unnormalised) normals of the edge's two faces
in vec3 in_face_b;

uniform mat4 view_proj;
uniform float comb;
uniform float gravity;
uniform float bend_scale;  // 1: the strands' bend; 0: straight along the normal (the variant's bend option)
uniform float fur_length;
uniform vec3 camera_position;

out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
out float v_height;
out vec3 v_strand;  // the strand's direction at this height
out vec3 v_skin;    // the skin point below

void main() {
    vec3 to_eye = camera_position - in_position;  // the edge's endpoint lies on both faces' planes
    if ((dot(in_face_a, to_eye) > 0.0) == (dot(in_face_b, to_eye) > 0.0)) {
        gl_Position = vec4(0.0, 0.0, 2.0, 1.0);  // not a silhouette: beyond the far plane, all three corners
        return;
    }
    float z = in_height;
    vec3 bend = bend_scale * (comb * in_tangent + gravity * vec3(0.0, -1.0, 0.0));
    v_position = in_position + in_normal * z + bend * z * z / fur_length;
    v_normal = in_normal;
    v_skin = in_position;
    v_uv = in_uv;
    v_height = z;
    v_strand = normalize(in_normal + 2.0 * bend * z / fur_length);
    gl_Position = view_proj * vec4(v_position, 1.0);
}
