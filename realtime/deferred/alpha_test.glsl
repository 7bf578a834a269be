// Prepended to gbuffer.frag and shadow_map.frag for alpha-tested materials (see realtime/deferred).
#define ALPHA_TEST
