// The skin (shell_height 0) and the shells above it. The variant's strand_shell() decides, per fragment of
// a shell, the strand's colour and alpha there, and its fur_radiance() the light it reflects.
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
in float v_height;
in vec3 v_strand;
in vec3 v_skin;  // the skin point below (the strands' field is looked up there)
uniform bool is_skin;
uniform bool coverage_only;
out vec4 frag;

vec4 strand_shell(vec3 skin_point, float z);
// albedo at P (skin normal N, strand direction T, height z; skin: the skin itself, z = 0)
vec3 fur_radiance(vec3 albedo, vec3 P, vec3 N, vec3 T, float z, bool skin);

void main() {
    vec4 c;
    if (is_skin) {
        c = vec4(texture(skin_tex, v_uv).rgb, 1.0);
    } else {
        c = strand_shell(v_skin, v_height);
        if (c.a <= 0.0) discard;
    }
    if (coverage_only) {  // blended as transmittance: dst *= 1 - alpha (skin counts as no fur)
        frag = vec4(0.0, 0.0, 0.0, is_skin ? 0.0 : c.a);
        return;
    }
    frag = vec4(fur_radiance(c.rgb, v_position, normalize(v_normal), normalize(v_strand), v_height, is_skin), c.a);
}
