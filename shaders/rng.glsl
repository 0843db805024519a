// Twin of src/sampling/rng.rs: pcg4d, the independent and the Owen-scrambled
// Sobol samplers of (pixel, sample, dimension, seed), bit for bit, same names.
// Dimension layout: DIM_* macros from sampling::Dim; samplers: SAMPLER_*.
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

uint laine_karras_permutation(uint x, uint seed) {
    x += seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

uint nested_uniform_scramble(uint x, uint seed) {
    return bitfieldReverse(laine_karras_permutation(bitfieldReverse(x), seed));
}

uint sobol1_reversed(uint i) {
    i ^= (i >> 1u) & 0x55555555u;
    i ^= (i >> 2u) & 0x33333333u;
    i ^= (i >> 4u) & 0x0f0f0f0fu;
    i ^= (i >> 8u) & 0x00ff00ffu;
    i ^= (i >> 16u) & 0x0000ffffu;
    return i;
}

#define SOBOL_TAG 0x736f626cu

uvec4 sobol_seeds(uint pixel, uint pair, uint seed) {
    return pcg4d(uvec4(pixel, pair, seed, SOBOL_TAG));
}

float scrambled_to_unit(uint reversed_digits, uint seed) {
    return u32_to_unit_f32(bitfieldReverse(laine_karras_permutation(reversed_digits, seed)));
}

float sobol_f32(uint pixel, uint sample_index, uint dim, uint seed) {
    uvec4 h = sobol_seeds(pixel, dim >> 1u, seed);
    uint i = nested_uniform_scramble(sample_index, h.x);
    if ((dim & 1u) == 0u) {
        return scrambled_to_unit(i, h.y);
    }
    return scrambled_to_unit(sobol1_reversed(i), h.z);
}

vec2 sobol2_f32(uint pixel, uint sample_index, uint dim, uint seed) {
    uvec4 h = sobol_seeds(pixel, dim >> 1u, seed);
    uint i = nested_uniform_scramble(sample_index, h.x);
    return vec2(scrambled_to_unit(i, h.y), scrambled_to_unit(sobol1_reversed(i), h.z));
}

uint dim_at(uint bounce, uint slot) {
    return DIM_FIRST_BOUNCE + bounce * DIM_PER_BOUNCE + slot;
}

struct Rng {
    uint pixel;
    uint sample_index;
    uint seed;
    uint sampler_kind;
};

float rng_get(Rng rng, uint dim) {
    if (rng.sampler_kind == SAMPLER_SOBOL) {
        return sobol_f32(rng.pixel, rng.sample_index, dim, rng.seed);
    }
    return rand_f32(rng.pixel, rng.sample_index, dim, rng.seed);
}

vec2 rng_get2(Rng rng, uint dim) {
    if (rng.sampler_kind == SAMPLER_SOBOL) {
        return sobol2_f32(rng.pixel, rng.sample_index, dim, rng.seed);
    }
    return vec2(rand_f32(rng.pixel, rng.sample_index, dim, rng.seed),
                rand_f32(rng.pixel, rng.sample_index, dim + 1u, rng.seed));
}

// The DIM_PER_BOUNCE values of path vertex `bounce`, indexed by slot (as
// Rng::vertex): one seed hash and one index shuffle per pair, where a
// value drawn alone costs both (the light pick and the roulette share a
// pair), and the pairs' hash chains side by side.
void rng_vertex(Rng rng, uint bounce, out float u[DIM_PER_BOUNCE]) {
    uint d0 = dim_at(bounce, 0u);
    for (uint k = 0u; k < DIM_PER_BOUNCE / 2u; k++) {
        vec2 pair = rng_get2(rng, d0 + 2u * k);
        u[2u * k] = pair.x;
        u[2u * k + 1u] = pair.y;
    }
}

#endif
