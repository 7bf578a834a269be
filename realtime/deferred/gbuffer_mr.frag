// The G-buffer pass of glTF's metallic-roughness materials (fxval.scene.model.MetallicRoughness), by the
// rules both renderers implement (the reference's BSDF plugin evaluates the same): each slot's texture is
// sampled at uv' = M (u, v, 1) (its KHR_texture_transform, `SLOT_uv`, two rows of M), and holds its
// factors already; a slot without a texture takes the material's own value.
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
in vec4 v_tangent;

uniform vec3 camera_position;
uniform vec3 camera_forward;
uniform float object_id;
#ifdef ALPHA_TEST
uniform float alpha_cutoff;    // the surface exists where the base colour's level 0 bilinear alpha >= this
#endif

// Every map: linear RGB texels (and alpha), mipmapped, trilinear and anisotropic (upload_texture).
uniform vec3 base_color;               // linear, without a map
uniform bool has_base_color_map;
uniform sampler2D base_color_map;      // rgb: base colour, a: alpha
uniform mat2x3 base_color_uv;
uniform float metallic;                // without a map
uniform float roughness;
uniform bool has_metallic_roughness_map;
uniform sampler2D metallic_roughness_map;  // g: roughness, b: metallic
uniform mat2x3 metallic_roughness_uv;
uniform bool has_normal_map;
uniform sampler2D normal_map;          // raw values in [0, 1]: c = 2 texel - 1
uniform mat2x3 normal_uv;
uniform float normal_scale;
uniform bool has_occlusion_map;
uniform sampler2D occlusion_map;       // r: the factor on the ambient term
uniform mat2x3 occlusion_uv;
uniform vec3 emissive;                 // W/(m^2 sr), without a map
uniform bool has_emissive_map;
uniform sampler2D emissive_map;
uniform mat2x3 emissive_uv;

layout(location = 0) out vec4 g_albedo;    // rgb: the albedo the ambient term sees (c_diff x occlusion), a: object id
layout(location = 1) out vec4 g_normal;    // xyz: world shading normal n' facing the viewer, of length the
                                           // normal map's footprint coherence (1 without a map), w: view depth
layout(location = 2) out vec4 g_position;  // xyz: world position, w: roughness (unclamped)
layout(location = 3) out vec4 g_specular;  // rgb: base colour, a: 1 + metallic (>= 1: metallic-roughness)
layout(location = 4) out vec4 g_emission;  // rgb: emitted radiance (a target only where some material emits)

// The rows of M applied to (u, v, 1): vec3 * mat2x3 is (dot(p, M[0]), dot(p, M[1])).
vec2 slot_uv(mat2x3 m, vec2 uv) {
    return vec3(uv, 1.0) * m;
}

void main() {
    vec2 base_uv = slot_uv(base_color_uv, v_uv);
#ifdef ALPHA_TEST
    // The alpha test: level 0, bilinear, exactly Mitsuba's bitmap lookup of the same texels and cutoff.
    if (textureLod(base_color_map, base_uv, 0.0).a < alpha_cutoff) discard;
#endif
    vec3 n = normalize(v_normal);
    vec3 shading_n = n;
    // Toksvig's measure: the length of the mip-filtered (unnormalised) tangent-space vector is 1 where the
    // texels under the lookup's footprint agree and shrinks as their directions spread. GL shades the
    // normalised mean, the reference the mean of each ray's shading, and the two differ where shading is
    // nonlinear in the normal; the interior mask reads it to leave such footprints out.
    float coherence = 1.0;
    if (has_normal_map) {
        vec3 t_i = v_tangent.xyz;
        float sign_w = v_tangent.w >= 0.0 ? 1.0 : -1.0;
        vec3 t = normalize(t_i - n * dot(n, t_i));
        vec3 b = sign_w * cross(n, t);
        vec3 c = 2.0 * texture(normal_map, slot_uv(normal_uv, v_uv)).rgb - 1.0;
        // Of the texels' own directions, before normal_scale tilts them; never 0, which would lose the direction.
        coherence = max(length(c), 1e-3);
        c.xy *= normal_scale;
        shading_n = normalize(t * c.x + b * c.y + n * c.z);
    }
    // Two-sided, decided on the interpolated normal (as the reference's BSDF does).
    if (dot(n, camera_position - v_position) < 0.0) shading_n = -shading_n;

    vec3 base = has_base_color_map ? texture(base_color_map, base_uv).rgb : base_color;
    float m = metallic, r = roughness;
    if (has_metallic_roughness_map) {
        vec3 mr = texture(metallic_roughness_map, slot_uv(metallic_roughness_uv, v_uv)).rgb;
        r = mr.g;
        m = mr.b;
    }
    float occlusion = has_occlusion_map ? texture(occlusion_map, slot_uv(occlusion_uv, v_uv)).r : 1.0;
    vec3 c_diff = base * (1.0 - m);

    g_albedo = vec4(c_diff * occlusion, object_id);
    g_normal = vec4(shading_n * coherence, dot(v_position - camera_position, camera_forward));
    g_position = vec4(v_position, r);
    g_specular = vec4(base, 1.0 + m);
    g_emission = vec4(has_emissive_map ? texture(emissive_map, slot_uv(emissive_uv, v_uv)).rgb : emissive, 1.0);
}
