// The forward pass of BLEND metallic-roughness materials (fxval.scene.model.MetallicRoughness), after the
// opaque deferred lighting: each BLEND mesh is drawn with the depth test against the opaque depth and no
// depth write, its surface read exactly as gbuffer_mr.frag reads it (the slots, KHR_texture_transform, the
// normal map, the two-sided flip on the interpolated normal), and shaded with the pipeline's own
// metallic_roughness_radiance and the frame's shadow_visibility (the opaque scene's shadow map).
// Output: (alpha x L, alpha), alpha the base colour's alpha (coverage), composited "under" what the meshes
// nearer the camera left (the host draws them front to back, see DeferredRenderer._draw_blend).
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
in vec4 v_tangent;

uniform vec3 base_color;               // linear, without a map
uniform float base_alpha;              // the coverage without a map (a map's alpha holds it, multiplied)
uniform bool has_base_color_map;
uniform sampler2D base_color_map;      // rgb: base colour, a: alpha
uniform mat2x3 base_color_uv;
uniform float metallic;
uniform float roughness;
uniform bool has_metallic_roughness_map;
uniform sampler2D metallic_roughness_map;
uniform mat2x3 metallic_roughness_uv;
uniform bool has_normal_map;
uniform sampler2D normal_map;
uniform mat2x3 normal_uv;
uniform float normal_scale;
uniform bool has_occlusion_map;
uniform sampler2D occlusion_map;
uniform mat2x3 occlusion_uv;
uniform vec3 emissive;
uniform bool has_emissive_map;
uniform sampler2D emissive_map;
uniform mat2x3 emissive_uv;

uniform bool ambient_pass;       // true: ambient x c_diff x occlusion + emission; false: the light's term
uniform vec3 ambient_radiance;   // 0 where the frame has no ambient term

vec2 blend_slot_uv(mat2x3 m, vec2 uv) {
    return vec3(uv, 1.0) * m;
}

void main() {
    vec2 base_uv = blend_slot_uv(base_color_uv, v_uv);
    vec4 base4 = has_base_color_map ? texture(base_color_map, base_uv) : vec4(base_color, base_alpha);
    float alpha = base4.a;
    vec3 n = normalize(v_normal);
    vec3 shading_n = n;
    if (has_normal_map) {
        vec3 t_i = v_tangent.xyz;
        float sign_w = v_tangent.w >= 0.0 ? 1.0 : -1.0;
        vec3 t = normalize(t_i - n * dot(n, t_i));
        vec3 b = sign_w * cross(n, t);
        vec3 c = 2.0 * texture(normal_map, blend_slot_uv(normal_uv, v_uv)).rgb - 1.0;
        c.xy *= normal_scale;
        shading_n = normalize(t * c.x + b * c.y + n * c.z);
    }
    if (dot(n, camera_position - v_position) < 0.0) shading_n = -shading_n;  // two-sided

    vec3 base = base4.rgb;
    float m = metallic, r = roughness;
    if (has_metallic_roughness_map) {
        vec3 mr = texture(metallic_roughness_map, blend_slot_uv(metallic_roughness_uv, v_uv)).rgb;
        r = mr.g;
        m = mr.b;
    }
    float occlusion = has_occlusion_map ? texture(occlusion_map, blend_slot_uv(occlusion_uv, v_uv)).r : 1.0;
    vec3 radiance;
    if (ambient_pass) {
        vec3 emitted = has_emissive_map ? texture(emissive_map, blend_slot_uv(emissive_uv, v_uv)).rgb : emissive;
        radiance = base * (1.0 - m) * occlusion * ambient_radiance + emitted;
    } else {
        Surface s;
        s.position = v_position;
        s.normal = shading_n;
        s.view_dir = normalize(camera_position - v_position);
        s.albedo = base * (1.0 - m) * occlusion;
        s.specular = base;
        s.exponent = r;
        s.metallic_roughness = true;
        s.base_color = base;
        s.metallic = m;
        s.roughness = r;
        radiance = metallic_roughness_radiance(s, light);
        if (any(notEqual(radiance, vec3(0.0)))) radiance *= shadow_visibility(s, light);
    }
    // Never discarded: the alpha is the coverage the meshes behind are weighted by, lit or not.
    frag_color = vec4(alpha * radiance, alpha);
}
