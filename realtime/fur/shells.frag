// The skin (shell_height 0) and the shells above it. The variant's strand_shell() decides, per fragment of
// a shell, the strand's colour and alpha there.
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
in float v_height;
uniform bool is_skin;
uniform bool coverage_only;
out vec4 frag;

vec4 strand_shell(vec2 uv, float z);

void main() {
    vec4 c;
    if (is_skin) {
        c = vec4(texture(skin_tex, v_uv).rgb, 1.0);
    } else {
        c = strand_shell(v_uv, v_height);
        if (c.a <= 0.0) discard;
    }
    if (coverage_only) {  // blended as transmittance: dst *= 1 - alpha (skin counts as no fur)
        frag = vec4(0.0, 0.0, 0.0, is_skin ? 0.0 : c.a);
        return;
    }
    frag = vec4(lit(c.rgb, v_position, normalize(v_normal)), c.a);
}
