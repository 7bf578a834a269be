// The seed paper's depth of field (its section 2.2) as literally as it reads. Every choice the paper leaves
// open is listed, with the sentence it interprets, in the declarations of realtime/dof/__init__.py.
//   blur extent:  abs(FocusPoint - depth_cp) * blur_scale pixels of square half-size ("looking at nearby
//                 pixels quadratically"), depths in depth-buffer units (non-linear), as the paper has them;
//   each nearer neighbour np: mix(colorBuffer_cp, colorBuffer_np, abs(FocusPoint - depth_np));
//   running_mix = 0: the pixel is the mean over the square of those mixes (a tap that is not nearer is not
//                 mixed: it gives colorBuffer_cp), the formula's own reading;
//   running_mix = 1: each nearer neighbour mixed into the running result instead (the former reading);
//   linear_depth = 1: the paper's proposed fix ("calculating more on the depth"): linearised depth, scaled
//                 to agree with the depth buffer's units at the focus plane, so the tuning is the same there.
uniform float blur_scale;  // pixels of square half-size per unit of depth difference
uniform int max_radius;    // pixels
uniform float mix_scale;   // the mix weight is mix_scale * abs(FocusPoint - depth_np), clamped to [0, 1]
uniform int running_mix;   // 0: mean of mix(cp, np, w) over the square; 1: running mix
uniform int linear_depth;  // 0: depth-buffer values; 1: linear view depth in the buffer's units at the focus

float seed_depth(float z) {
    if (linear_depth == 0) return depth_buffer_value(z);
    // The slope of the depth-buffer value at the focus distance, so both agree to first order there; the
    // background (no surface) is at the far plane, as a cleared depth buffer says.
    float slope = far_plane * near_plane / ((far_plane - near_plane) * focus_distance * focus_distance);
    return slope * min(z, far_plane);
}

vec3 depth_of_field(ivec2 px) {
    float focus_point = seed_depth(focus_distance);
    float depth_cp = seed_depth(depth_at(px));
    int extent = min(int(abs(focus_point - depth_cp) * blur_scale), max_radius);
    vec3 color_cp = color_at(px), running = color_cp, mean = vec3(0.0);
    for (int y = -extent; y <= extent; ++y)
        for (int x = -extent; x <= extent; ++x) {
            ivec2 np = px + ivec2(x, y);
            float depth_np = seed_depth(depth_at(np));
            bool nearer = depth_np < depth_cp;
            float w = clamp(mix_scale * abs(focus_point - depth_np), 0.0, 1.0);
            vec3 color_np = color_at(np);
            if (nearer) running = mix(running, color_np, w);
            mean += nearer ? mix(color_cp, color_np, w) : color_cp;
        }
    return running_mix == 1 ? running : mean / float((2 * extent + 1) * (2 * extent + 1));
}
