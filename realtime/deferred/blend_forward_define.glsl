// Prepended to lighting.frag for the forward pass of BLEND materials (blend_forward.frag): its main() is
// the forward pass's, not the lighting pass's (see realtime/deferred).
#define BLEND_FORWARD
