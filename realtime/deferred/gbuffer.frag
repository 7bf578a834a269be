in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;

uniform vec3 camera_position;
uniform vec3 camera_forward;
uniform vec3 albedo;
uniform bool has_albedo_map;
uniform sampler2D albedo_map;  // linear RGB texels and alpha; mipmapped, trilinear and anisotropic
#ifdef ALPHA_TEST
uniform float alpha_cutoff;    // the surface exists where level 0's bilinear alpha >= this
#endif
uniform vec3 specular;
uniform float exponent;
uniform float object_id;

layout(location = 0) out vec4 g_albedo;    // rgb: diffuse albedo, a: object id (0 = nothing)
layout(location = 1) out vec4 g_normal;    // xyz: world shading normal facing the camera, w: view depth
layout(location = 2) out vec4 g_position;  // xyz: world position, w: Blinn-Phong exponent
layout(location = 3) out vec4 g_specular;  // rgb: specular colour, a: 0 (Blinn-Phong; gbuffer_mr.frag's is >= 1)

void main() {
#ifdef ALPHA_TEST
    // The alpha test: level 0, bilinear, exactly Mitsuba's bitmap lookup of the same texels and cutoff.
    if (textureLod(albedo_map, v_uv, 0.0).a < alpha_cutoff) discard;
#endif
    vec3 n = normalize(v_normal);
    // Two-sided materials, decided on the shading normal exactly as Mitsuba's BSDF does.
    if (dot(n, camera_position - v_position) < 0.0) n = -n;
    vec3 a = has_albedo_map ? texture(albedo_map, v_uv).rgb : albedo;
    g_albedo = vec4(a, object_id);
    g_normal = vec4(n, dot(v_position - camera_position, camera_forward));
    g_position = vec4(v_position, exponent);
    g_specular = vec4(specular, 0.0);
}
