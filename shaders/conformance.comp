#version 460
// Conformance kernel (tests only): for each pixel, the random numbers of sample
// `sample_base` in dimensions 0..CONFORMANCE_RANDOMS, then the camera ray's
// first hit (triangle index as a float, exact below 2²⁴, or −1; t, b1, b2), for the host to compare with the CPU.
#include "kernel.glsl"

layout(local_size_x = WORKGROUP_X, local_size_y = WORKGROUP_Y, local_size_z = 1) in;

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= params.width || px.y >= params.height) {
        return;
    }
    uint pixel = px.y * params.width + px.x;
    uint o = pixel * CONFORMANCE_STRIDE;
    Rng rng = Rng(pixel, params.sample_base, params.seed, params.sampler_kind);
    // The vertices' dimensions through rng_vertex, the rest one by one:
    // the host compares every value with the CPU's Rng::get.
    uint d = 0u;
    for (uint bounce = 0u; dim_at(bounce + 1u, 0u) <= CONFORMANCE_RANDOMS; bounce++) {
        for (; d < dim_at(bounce, 0u); d++) {
            debug_out[o + d] = rng_get(rng, d);
        }
        float u[DIM_PER_BOUNCE];
        rng_vertex(rng, bounce, u);
        for (uint slot = 0u; slot < DIM_PER_BOUNCE; slot++, d++) {
            debug_out[o + d] = u[slot];
        }
    }
    for (; d < CONFORMANCE_RANDOMS; d++) {
        debug_out[o + d] = rng_get(rng, d);
    }
    Hit hit;
    Ray ray = camera_ray(px.x, px.y, rng);
    bool found = trace_closest(ray, hit);
    o += CONFORMANCE_RANDOMS;
    debug_out[o] = found ? float(hit.tri) : -1.0;
    debug_out[o + 1u] = found ? hit.t : 0.0;
    debug_out[o + 2u] = found ? hit.b1 : 0.0;
    debug_out[o + 3u] = found ? hit.b2 : 0.0;
}
