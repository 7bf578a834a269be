// The seed paper's depth of field, as written: the blur extent is abs(FocusPoint - depth) in depth-buffer
// units (non-linear), the neighbourhood is a square, and every neighbour with a smaller depth is mixed in
// with mix(color_cp, color_np, abs(FocusPoint - depth_np)). Kept non-linear on purpose: the paper's
// discussion names the drawback (the in-focus range grows with distance).
uniform float blur_scale;  // pixels of square half-size per unit of depth-buffer difference (tuned by eye)
uniform int max_radius;    // pixels

vec3 depth_of_field(ivec2 px) {
    float focus_point = depth_buffer_value(focus_distance);
    float depth_cp = depth_buffer_value(depth_at(px));
    int extent = min(int(abs(focus_point - depth_cp) * blur_scale), max_radius);
    vec3 color = color_at(px);
    for (int y = -extent; y <= extent; ++y)
        for (int x = -extent; x <= extent; ++x) {
            ivec2 np = px + ivec2(x, y);
            float depth_np = depth_buffer_value(depth_at(np));
            if (depth_np < depth_cp)
                color = mix(color, color_at(np), clamp(abs(focus_point - depth_np), 0.0, 1.0));
        }
    return color;
}
