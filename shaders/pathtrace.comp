#version 460
// Entry point of the GPU path tracer (twin of src/cpu/render.rs's per-pixel
// loop): one invocation per pixel takes `sample_count` samples starting at
// `sample_base`, continuing the running mean and sum of squared deviations
// (Welford) that the host left in `accum` for it (zeros before the first
// sample), so any split of a render into dispatches gives the same bits; the
// host turns the moments into sums in its f64 accumulator. f32 sums of x and
// x² would cancel catastrophically in the variance: a constant pixel came out
// with a variance of rounding noise that depended on the dispatch size.
#include "kernel.glsl"

layout(local_size_x = WORKGROUP_X, local_size_y = WORKGROUP_Y, local_size_z = 1) in;

void main() {
    // Global pixel (the random numbers depend on it), and its slot in this band.
    uvec2 px = uvec2(gl_GlobalInvocationID.x, gl_GlobalInvocationID.y + params.row_offset);
    if (px.x >= params.width || px.y >= params.height || gl_GlobalInvocationID.y >= params.band_rows) {
        return;
    }
    RayCounts counts = RayCounts(0u, 0u, 0u, 0u);
    uint slot = gl_GlobalInvocationID.y * params.width + px.x;
    vec4 a = accum[2u * slot];
    vec4 b = accum[2u * slot + 1u];
    vec3 mean = a.xyz;
    float nonfinite = a.w;
    vec3 m2 = b.xyz;
    uint finite = uint(b.w);
    for (uint s = 0u; s < params.sample_count; s++) {
        vec3 l = trace_path(px.x, px.y, params.sample_base + s, counts);
        if (any(isinf(l)) || any(isnan(l))) {
            nonfinite += 1.0;
            continue;
        }
        finite++;
        vec3 d = l - mean;
        mean += d / float(finite);
        m2 += d * (l - mean);
    }
    accum[2u * slot] = vec4(mean, nonfinite);
    accum[2u * slot + 1u] = vec4(m2, float(finite));
    atomicAdd(ray_counts[0], counts.camera);
    atomicAdd(ray_counts[1], counts.bounce);
    atomicAdd(ray_counts[2], counts.shadow);
    atomicAdd(ray_counts[3], counts.self_hits);
}
