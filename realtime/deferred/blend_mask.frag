// What the interior mask needs of the BLEND layers (drawn additively over the opaque depth, no depth write):
// rgb: the sum of alpha x base colour of the layers a sub-sample sees (a step is a texture edge of theirs),
// a: the sum of their object ids (a step is a layer's silhouette), as G-buffer steps are the opaque surface's.
in vec3 v_position;
in vec2 v_uv;

uniform vec3 base_color;
uniform float base_alpha;
uniform bool has_base_color_map;
uniform sampler2D base_color_map;
uniform mat2x3 base_color_uv;
uniform float object_id;

out vec4 frag_color;

void main() {
    vec4 b = has_base_color_map ? texture(base_color_map, vec3(v_uv, 1.0) * base_color_uv)
                                : vec4(base_color, base_alpha);
    frag_color = vec4(b.rgb * b.a, object_id);
}
