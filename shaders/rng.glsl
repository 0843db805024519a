// Twin of src/sampling/rng.rs: pcg4d and the (pixel, sample, dimension, seed)
// random numbers, bit for bit. Dimension layout: DIM_* macros from sampling::Dim.
#ifndef HEMI_RNG_GLSL
#define HEMI_RNG_GLSL

uvec4 pcg4d(uvec4 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v ^= v >> 16u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
}

// Top 24 bits to [0, 1): exact in f32, never 1.
float u32_to_unit_f32(uint x) {
    return float(x >> 8u) * (1.0 / 16777216.0);
}

float rand_f32(uint pixel, uint sample_index, uint dim, uint seed) {
    return u32_to_unit_f32(pcg4d(uvec4(pixel, sample_index, dim, seed)).x);
}

uint dim_at(uint bounce, uint slot) {
    return DIM_FIRST_BOUNCE + bounce * DIM_PER_BOUNCE + slot;
}

struct Rng {
    uint pixel;
    uint sample_index;
    uint seed;
};

float rng_get(Rng rng, uint dim) {
    return rand_f32(rng.pixel, rng.sample_index, dim, rng.seed);
}

#endif
