// Constant ambient radiance reflected by a Lambertian surface: albedo x radiance (no occlusion).
uniform sampler2D g_albedo_tex;
uniform vec3 ambient_radiance;
out vec4 frag_color;
void main() {
    vec4 a = texelFetch(g_albedo_tex, ivec2(gl_FragCoord.xy), 0);
    if (a.w < 0.5) discard;
    frag_color = vec4(a.rgb * ambient_radiance, 1.0);
}
