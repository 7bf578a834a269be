// One spotlight's contribution, accumulated additively into the HDR target.
// The shading variant provides spot_radiance(); the shadows variant provides shadow_visibility().

uniform sampler2D g_albedo_tex;
uniform sampler2D g_normal_tex;
uniform sampler2D g_position_tex;
uniform sampler2D g_specular_tex;
uniform vec3 camera_position;

struct SpotLight {
    vec3 position;
    vec3 direction;      // unit axis of the cone
    vec3 intensity;      // radiant intensity, W/sr
    float cutoff;        // radians
    float beam_width;    // radians
    float cos_cutoff;
    float cos_beam_width;
};
uniform SpotLight light;

uniform sampler2DShadow shadow_map;
uniform mat4 light_view_proj;
uniform vec2 shadow_texel;  // 1 / shadow map size
uniform float shadow_texel_size;  // world size of one shadow-map texel at unit depth along the light's axis

struct Surface {
    vec3 position;
    vec3 normal;    // unit, facing the viewer
    vec3 view_dir;  // unit, surface to eye
    vec3 albedo;
    vec3 specular;
    float exponent;
    // The material model the G-buffer holds (g_specular.a >= 1: metallic-roughness, whose BRDF the pipeline
    // owns, metallic_roughness.glsl; else Blinn-Phong, the variant's spot_radiance). For a metallic-roughness
    // surface albedo is c_diff x occlusion (what the ambient term sees), specular the base colour and
    // exponent the roughness.
    bool metallic_roughness;
    vec3 base_color;
    float metallic;
    float roughness;
};

// Mitsuba's spot falloff (the light model both sides share, so the frame owns it and every shading variant
// uses it): full intensity inside the beam width, linear in angle down to zero at the cutoff.
float spot_falloff(SpotLight L, vec3 to_surface_unit) {
    float cos_theta = dot(to_surface_unit, L.direction);
    if (cos_theta <= L.cos_cutoff) return 0.0;
    if (cos_theta >= L.cos_beam_width) return 1.0;
    return (L.cutoff - acos(cos_theta)) / (L.cutoff - L.beam_width);
}

// The irradiance L gives s (intensity x falloff / d^2 x cos, W/m^2) and l, the unit direction to the light;
// exactly 0 where the light is behind the surface or outside its cone.
vec3 spot_irradiance(Surface s, SpotLight L, out vec3 l) {
    vec3 to_light = L.position - s.position;
    float dist2 = dot(to_light, to_light);
    l = to_light * inversesqrt(dist2);
    float n_dot_l = dot(s.normal, l);
    if (n_dot_l <= 0.0) return vec3(0.0);
    return L.intensity * spot_falloff(L, -l) / dist2 * n_dot_l;
}

// The world size of one shadow-map texel where the shadow map sees the surface: shadow variants give
// their offsets in texels, so a bias means the same at every scene scale.
float shadow_texel_world(Surface s, SpotLight L) {
    return shadow_texel_size * max(dot(s.position - L.position, L.direction), 0.0);
}

// Where a shadows variant looks the surface up in the shadow map (uv, and depth in [0, 1]): moved off the
// surface by normal_offset along the normal and depth_bias towards the light, both in shadow-map texels at
// the surface (a bias in metres would depend on the scene's scale).
vec3 shadow_map_coord(Surface s, SpotLight L, float normal_offset, float depth_bias) {
    float texel = shadow_texel_world(s, L);
    vec3 p = s.position + (s.normal * normal_offset + normalize(L.position - s.position) * depth_bias) * texel;
    vec4 clip = light_view_proj * vec4(p, 1.0);
    return (clip.xyz / clip.w) * 0.5 + 0.5;
}

vec3 spot_radiance(Surface s, SpotLight L);
vec3 metallic_roughness_radiance(Surface s, SpotLight L);
float shadow_visibility(Surface s, SpotLight L);

out vec4 frag_color;

#ifndef BLEND_FORWARD  // the lighting pass; the forward pass of BLEND materials has its own (blend_forward.frag)
void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 a = texelFetch(g_albedo_tex, px, 0);
    if (a.w < 0.5) discard;  // no surface
    vec4 n = texelFetch(g_normal_tex, px, 0);
    vec4 p = texelFetch(g_position_tex, px, 0);
    Surface s;
    s.position = p.xyz;
    s.normal = normalize(n.xyz);
    s.view_dir = normalize(camera_position - p.xyz);
    s.albedo = a.rgb;
    vec4 sp = texelFetch(g_specular_tex, px, 0);
    s.specular = sp.rgb;
    s.exponent = p.w;
    s.metallic_roughness = sp.a >= 1.0;
    s.base_color = sp.rgb;
    s.metallic = max(sp.a - 1.0, 0.0);
    s.roughness = p.w;
    vec3 radiance = s.metallic_roughness ? metallic_roughness_radiance(s, light) : spot_radiance(s, light);
    if (all(equal(radiance, vec3(0.0)))) discard;
    frag_color = vec4(radiance * shadow_visibility(s, light), 1.0);
}
#endif
