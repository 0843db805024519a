//! Stateless, counter-based random numbers: every value is a pure function of
//! (pixel, sample, dimension, seed), so a render is the same whatever the thread
//! count or tile order, and the GLSL twin (`shaders/rng.glsl`, same names)
//! reproduces it bit for bit.
//!
//! The hash is `pcg4d` (Jarzynski and Olano, "Hash Functions for GPU Rendering",
//! JCGT 2020). It is a bijection on `u32⁴`, so distinct (pixel, sample, dimension,
//! seed) never alias to the same input state, unlike chains of 1D hashes.

/// `pcg4d`: four rounds of multiply-add mixing, bijective on `u32⁴`.
#[inline]
pub fn pcg4d(mut v: [u32; 4]) -> [u32; 4] {
    for x in v.iter_mut() {
        *x = x.wrapping_mul(1664525).wrapping_add(1013904223);
    }
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
    for x in v.iter_mut() {
        *x ^= *x >> 16;
    }
    v[0] = v[0].wrapping_add(v[1].wrapping_mul(v[3]));
    v[1] = v[1].wrapping_add(v[2].wrapping_mul(v[0]));
    v[2] = v[2].wrapping_add(v[0].wrapping_mul(v[1]));
    v[3] = v[3].wrapping_add(v[1].wrapping_mul(v[2]));
    v
}

/// Top 24 bits of a hash to a float in `[0, 1)`: exactly representable, never 1.
#[inline]
pub fn u32_to_unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The random number for one (pixel, sample, dimension) under `seed`.
#[inline]
pub fn rand_f32(pixel: u32, sample: u32, dim: u32, seed: u32) -> f32 {
    u32_to_unit_f32(pcg4d([pixel, sample, dim, seed])[0])
}

/// Where each random dimension of a path goes. Dimensions `0..2` jitter the
/// pixel; every bounce then uses [`Dim::PER_BOUNCE`] consecutive dimensions.
pub struct Dim;

impl Dim {
    pub const PIXEL_X: u32 = 0;
    pub const PIXEL_Y: u32 = 1;
    pub const FIRST_BOUNCE: u32 = 2;
    pub const PER_BOUNCE: u32 = 6;
    pub const LIGHT_PICK: u32 = 0;
    pub const LIGHT_U: u32 = 1;
    pub const LIGHT_V: u32 = 2;
    pub const BSDF_U: u32 = 3;
    pub const BSDF_V: u32 = 4;
    pub const ROULETTE: u32 = 5;

    /// The dimension of `slot` at path vertex `bounce` (0 for the first hit).
    #[inline]
    pub const fn at(bounce: u32, slot: u32) -> u32 {
        Self::FIRST_BOUNCE + bounce * Self::PER_BOUNCE + slot
    }
}

/// A convenience view over [`rand_f32`] for one path: fixed pixel, sample and seed.
#[derive(Clone, Copy, Debug)]
pub struct Rng {
    pub pixel: u32,
    pub sample: u32,
    pub seed: u32,
}

impl Rng {
    #[inline]
    pub fn new(pixel: u32, sample: u32, seed: u32) -> Rng {
        Rng {
            pixel,
            sample,
            seed,
        }
    }

    #[inline]
    pub fn get(&self, dim: u32) -> f32 {
        rand_f32(self.pixel, self.sample, dim, self.seed)
    }
}

/// A sequential generator for tools and tests (not the renderer): one stream
/// per `stream`, drawing consecutive dimensions of the same hash.
#[derive(Clone, Debug)]
pub struct SeqRng {
    stream: u32,
    seed: u32,
    counter: u64,
}

impl SeqRng {
    pub fn new(stream: u32, seed: u32) -> SeqRng {
        SeqRng {
            stream,
            seed,
            counter: 0,
        }
    }

    /// Uniform in `[0, 1)` with 24 bits.
    pub fn next_f32(&mut self) -> f32 {
        let c = self.counter;
        self.counter += 1;
        u32_to_unit_f32(pcg4d([self.stream, c as u32, (c >> 32) as u32, self.seed])[0])
    }

    /// Uniform in `[0, 1)` with 53 bits (two hash outputs), for f64 estimators.
    pub fn next_f64(&mut self) -> f64 {
        let c = self.counter;
        self.counter += 1;
        let h = pcg4d([self.stream, c as u32, (c >> 32) as u32, self.seed]);
        let bits = ((h[0] as u64) << 21) ^ ((h[1] as u64) >> 11);
        (bits & ((1u64 << 53) - 1)) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
}
