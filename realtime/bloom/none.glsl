// No bloom: each pixel is the input's own, so the output is the unbloomed image exactly (doing nothing,
// the zero that every variant's skill is measured from).
vec3 bloom(ivec2 px) {
    return color_at(px);
}
