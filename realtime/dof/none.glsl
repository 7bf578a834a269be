// No depth of field: each pixel is the sharp input's own, so the output is the pinhole image exactly (doing
// nothing, the zero that every variant's skill is measured from).
vec3 depth_of_field(ivec2 px) {
    return color_at(px);
}
