//! Stateless, counter-based sample values: every value is a pure function of
//! (pixel, sample, dimension, seed), so a render is the same whatever the thread
//! count or tile order, and the GLSL twin (`shaders/rng.glsl`, same names)
//! reproduces it bit for bit.
//!
//! Two samplers ([`Sampler`], `--sampler`):
//!
//! * `independent`: one `pcg4d` hash per value (Jarzynski and Olano, "Hash
//!   Functions for GPU Rendering", JCGT 2020). It is a bijection on `u32⁴`, so
//!   distinct (pixel, sample, dimension, seed) never alias to the same input
//!   state, unlike chains of 1D hashes. Plain Monte Carlo: error ∝ N^-½.
//! * `sobol` (the default): the seed's stratification, taken to every power of
//!   two at once. Dimensions go in pairs (`2k`, `2k+1`); each pair of a pixel
//!   is the first two dimensions of the Sobol sequence (van der Corput and the
//!   Pascal-matrix dimension: a (0,2)-sequence, so the first 2^m samples put one
//!   point in every elementary interval of area 2^-m, for every m), with
//!   hash-based Owen scrambling of each output and an Owen-scrambled sample
//!   index per pair so that pairs are not correlated with each other ("padded"
//!   sampling; Burley, "Practical Hash-based Owen Scrambling", JCGT 2020).
//!   Scrambling keeps every value uniform on `[0, 1)`, so estimates stay
//!   unbiased, and different pixels and seeds are independent randomisations.
//!   Stratified integrands converge faster than N^-½ where they are smooth
//!   (`BENCHMARKS.md` has the side-by-side errors).
//!
//! Stratification makes a pixel's samples negatively correlated, so their
//! sample variance over-estimates the variance of their mean: standard errors
//! computed as if the samples were independent are conservative under `sobol`.

/// Which sequence the path kernel's random dimensions come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// A fresh hash per value: plain Monte Carlo.
    Independent,
    /// Owen-scrambled Sobol (0,2)-sequences per pair of dimensions.
    #[default]
    Sobol,
}

impl Sampler {
    /// The value the GPU parameters carry (`SAMPLER_*` in GLSL).
    pub const fn gpu_id(self) -> u32 {
        match self {
            Sampler::Independent => 0,
            Sampler::Sobol => 1,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Sampler::Independent => "independent",
            Sampler::Sobol => "sobol",
        }
    }
}

/// `pcg4d`: four rounds of multiply-add mixing, bijective on `u32⁴`.
#[inline(always)]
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

/// The values of one path vertex, from [`Rng::vertex`], indexed by slot
/// (`Dim::LIGHT_U as usize`, …).
pub type VertexSamples = [f32; Dim::PER_BOUNCE as usize];

/// Dimensions per [`Rng::dims8`]: a vertex's six, padded to eight.
pub const LANES8: usize = 8;
const _: () = assert!(Dim::PER_BOUNCE as usize <= LANES8);

/// Top 24 bits of a hash to a float in `[0, 1)`: exactly representable, never 1.
#[inline(always)]
pub fn u32_to_unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The random number for one (pixel, sample, dimension) under `seed`.
#[inline(always)]
pub fn rand_f32(pixel: u32, sample: u32, dim: u32, seed: u32) -> f32 {
    u32_to_unit_f32(pcg4d([pixel, sample, dim, seed])[0])
}

/// A base-2 Owen scramble of the bits of `x` read from the least significant
/// up: bit `k` of the result is bit `k` of `x` flipped by a pseudo-random
/// function of `seed` and bits `0..k` (addition carries and products with even
/// constants only move information upwards), so it is a bijection on `u32`.
/// Constants from Burley (2020), after Laine and Karras.
#[inline(always)]
pub fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Owen scrambling of `x` read as a binary fraction (most significant bit
/// first): each bit is flipped by a function of the bits above it.
#[inline(always)]
pub fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

/// The second Sobol dimension (generator: the Pascal matrix mod 2) of sample
/// index `i`, bit-reversed: bit `k` of the result is the digit of weight
/// 2^-(k+1). By Lucas's theorem that digit is the XOR of the index bits `b`
/// whose set bits include `k`'s (`k & b == k`): a superset sum over the five
/// bits of a bit position, five shift-and-mask steps.
#[inline(always)]
pub fn sobol1_reversed(mut i: u32) -> u32 {
    i ^= (i >> 1) & 0x5555_5555;
    i ^= (i >> 2) & 0x3333_3333;
    i ^= (i >> 4) & 0x0f0f_0f0f;
    i ^= (i >> 8) & 0x00ff_00ff;
    i ^= (i >> 16) & 0x0000_ffff;
    i
}

/// Tag in the hash input that keeps the Sobol scrambling seeds apart from
/// the independent sampler's values.
const SOBOL_TAG: u32 = 0x736f_626c;

/// The pair seeds for dimension pair `pair` of `pixel`: the index shuffle's,
/// then the two outputs' scrambles.
#[inline(always)]
fn sobol_seeds(pixel: u32, pair: u32, seed: u32) -> [u32; 4] {
    pcg4d([pixel, pair, seed, SOBOL_TAG])
}

/// Bit-reversed Sobol digits of the shuffled index, Owen-scrambled, to `[0, 1)`.
#[inline(always)]
fn scrambled_to_unit(reversed_digits: u32, seed: u32) -> f32 {
    u32_to_unit_f32(laine_karras_permutation(reversed_digits, seed).reverse_bits())
}

/// The `sobol` sampler's value for one (pixel, sample, dimension) under `seed`.
#[inline(always)]
pub fn sobol_f32(pixel: u32, sample: u32, dim: u32, seed: u32) -> f32 {
    sobol_f32_seeded(sobol_seeds(pixel, dim >> 1, seed), sample, dim)
}

/// [`sobol_f32`] with the pair's seeds `h` given (from a [`PixelSeeds`]).
#[inline(always)]
fn sobol_f32_seeded(h: [u32; 4], sample: u32, dim: u32) -> f32 {
    let i = nested_uniform_scramble(sample, h[0]);
    if dim & 1 == 0 {
        // van der Corput: the digits of weight 2^-(k+1) are the index's bit k.
        scrambled_to_unit(i, h[1])
    } else {
        scrambled_to_unit(sobol1_reversed(i), h[2])
    }
}

/// Both values of the pair `(dim, dim + 1)` (`dim` even) under the `sobol`
/// sampler, the same as two [`sobol_f32`] calls at the cost of one shuffle.
#[inline(always)]
pub fn sobol2_f32(pixel: u32, sample: u32, dim: u32, seed: u32) -> [f32; 2] {
    sobol2_f32_seeded(sobol_seeds(pixel, dim >> 1, seed), sample, dim)
}

/// [`sobol2_f32`] with the pair's seeds `h` given (from a [`PixelSeeds`]).
#[inline(always)]
fn sobol2_f32_seeded(h: [u32; 4], sample: u32, dim: u32) -> [f32; 2] {
    debug_assert!(dim & 1 == 0, "pairs start at even dimensions");
    let i = nested_uniform_scramble(sample, h[0]);
    [
        scrambled_to_unit(i, h[1]),
        scrambled_to_unit(sobol1_reversed(i), h[2]),
    ]
}

/// Where each random dimension of a path goes. Dimensions `0..2` jitter the
/// pixel; every bounce then uses [`Dim::PER_BOUNCE`] consecutive dimensions.
/// The 2D decisions (pixel, light point, bounce direction) start at even
/// dimensions, so under `sobol` each is one stratified pair; the light pick
/// and the roulette share the third pair of a vertex.
pub struct Dim;

impl Dim {
    pub const PIXEL_X: u32 = 0;
    pub const PIXEL_Y: u32 = 1;
    pub const FIRST_BOUNCE: u32 = 2;
    pub const PER_BOUNCE: u32 = 6;
    pub const LIGHT_U: u32 = 0;
    pub const LIGHT_V: u32 = 1;
    pub const BSDF_U: u32 = 2;
    pub const BSDF_V: u32 = 3;
    pub const LIGHT_PICK: u32 = 4;
    pub const ROULETTE: u32 = 5;

    /// The dimension of `slot` at path vertex `bounce` (0 for the first hit).
    #[inline]
    pub const fn at(bounce: u32, slot: u32) -> u32 {
        Self::FIRST_BOUNCE + bounce * Self::PER_BOUNCE + slot
    }
}

/// Pairs whose Sobol seeds a [`PixelSeeds`] holds: the pixel jitter and the
/// pairs of the first `CACHED_VERTICES` (5) vertices.
pub const CACHED_PAIRS: usize = (Dim::at(CACHED_VERTICES, 0) / 2) as usize;
/// Path vertices whose pairs a [`PixelSeeds`] holds.
const CACHED_VERTICES: u32 = 5;

/// The `sobol` sampler's per-pair seeds of one pixel, which depend on the
/// pixel, the pair and the seed but not on the sample index: a CPU tile
/// computes them once per pixel and pass instead of once per sample and pair
/// (the `pcg4d` behind them was 7–9 % of a Cornell box sample). Values are
/// unchanged: [`Rng::get`] and [`Rng::get2`] return the same bits with or
/// without them (`tests/sampling.rs`), so the GPU twin needs no copy.
#[derive(Clone, Debug)]
pub struct PixelSeeds {
    pixel: u32,
    seed: u32,
    seeds: [[u32; 4]; CACHED_PAIRS],
}

impl PixelSeeds {
    pub fn new(pixel: u32, seed: u32) -> PixelSeeds {
        PixelSeeds {
            pixel,
            seed,
            seeds: std::array::from_fn(|pair| sobol_seeds(pixel, pair as u32, seed)),
        }
    }
}

/// The sample values of one path: fixed pixel, sample, seed and sampler.
#[derive(Clone, Copy, Debug)]
pub struct Rng<'a> {
    pub pixel: u32,
    pub sample: u32,
    pub seed: u32,
    pub sampler: Sampler,
    /// This pixel's pair seeds, when the caller computed them
    /// ([`Rng::with_pixel_seeds`], which takes the pixel and seed from them);
    /// later pairs, and every pair without it, are computed as needed.
    cache: Option<&'a PixelSeeds>,
}

const _: () = assert!(
    Dim::PIXEL_X.is_multiple_of(2)
        && Dim::PIXEL_Y == Dim::PIXEL_X + 1
        && Dim::FIRST_BOUNCE.is_multiple_of(2)
        && Dim::PER_BOUNCE.is_multiple_of(2)
        && Dim::LIGHT_U.is_multiple_of(2)
        && Dim::LIGHT_V == Dim::LIGHT_U + 1
        && Dim::BSDF_U.is_multiple_of(2)
        && Dim::BSDF_V == Dim::BSDF_U + 1,
    "every 2D decision is one aligned pair of dimensions"
);

impl<'a> Rng<'a> {
    #[inline]
    pub fn new(pixel: u32, sample: u32, seed: u32, sampler: Sampler) -> Rng<'a> {
        Rng {
            pixel,
            sample,
            seed,
            sampler,
            cache: None,
        }
    }

    /// The `sobol` sampler's values for `sample` of the pixel and seed that
    /// `seeds` were made for, reading the cached pairs from them.
    #[inline]
    pub fn with_pixel_seeds(seeds: &'a PixelSeeds, sample: u32) -> Rng<'a> {
        Rng {
            cache: Some(seeds),
            ..Rng::new(seeds.pixel, sample, seeds.seed, Sampler::Sobol)
        }
    }

    /// The Sobol seeds of dimension pair `pair`.
    #[inline(always)]
    fn pair_seeds(&self, pair: u32) -> [u32; 4] {
        match self.cache {
            Some(c) if (pair as usize) < CACHED_PAIRS => c.seeds[pair as usize],
            _ => sobol_seeds(self.pixel, pair, self.seed),
        }
    }

    /// The value of dimension `dim`.
    #[inline(always)]
    pub fn get(&self, dim: u32) -> f32 {
        match self.sampler {
            Sampler::Independent => rand_f32(self.pixel, self.sample, dim, self.seed),
            Sampler::Sobol => sobol_f32_seeded(self.pair_seeds(dim >> 1), self.sample, dim),
        }
    }

    /// The [`Dim::PER_BOUNCE`] values of path vertex `bounce`, in slot order
    /// (`[Dim::LIGHT_U]` is dimension `Dim::at(bounce, Dim::LIGHT_U)`, and so
    /// on): the same bits as one [`Rng::get`] per slot.
    #[inline(always)]
    pub fn vertex(&self, bounce: u32) -> VertexSamples {
        // Three pairs; the fourth lane pair repeats the third rather than
        // hash seeds for a pair nobody reads (past the cached ones at vertex 4).
        let v = self.dims8(Dim::at(bounce, 0), 3);
        std::array::from_fn(|l| v[l])
    }

    /// The pixel jitter (`[PIXEL_X, PIXEL_Y]`) and the values of the first
    /// vertex, from one [`Rng::dims8`].
    #[inline(always)]
    pub fn pixel_and_first_vertex(&self) -> ([f32; 2], VertexSamples) {
        const _: () = assert!(Dim::PIXEL_X == 0 && Dim::at(0, 0) == 2);
        let v = self.dims8(Dim::PIXEL_X, 4);
        ([v[0], v[1]], std::array::from_fn(|l| v[2 + l]))
    }

    /// The values of the eight dimensions `d0..d0 + 8` (`d0` even), the same
    /// bits as one [`Rng::get`] each, of which the first `2 · pairs` are
    /// needed (`1 ≤ pairs ≤ 4`; the others are unspecified). The path kernel
    /// draws a vertex's values in one call, so that the hash rounds of its
    /// pairs (or dimensions) run side by side in vector lanes instead of one
    /// dependent multiply chain after another; drawn where each was used, the
    /// sampler was ~18 % of a Cornell-box sample.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane loops, written for the vectoriser
    pub fn dims8(&self, d0: u32, pairs: usize) -> [f32; LANES8] {
        debug_assert!(d0.is_multiple_of(2), "pairs start at even dimensions");
        debug_assert!((1..=LANES8 / 2).contains(&pairs));
        let mut out = [0.0f32; LANES8];
        match self.sampler {
            Sampler::Independent => {
                // One pcg4d per dimension: independent iterations, vectorised.
                for l in 0..LANES8 {
                    out[l] = rand_f32(self.pixel, self.sample, d0 + l as u32, self.seed);
                }
            }
            Sampler::Sobol => {
                const PAIRS: usize = LANES8 / 2;
                // A loop, not `array::from_fn`, which the compiler may leave
                // out of line (5 % of a Cornell sample when it did).
                let mut h = [[0u32; 4]; PAIRS];
                for k in 0..PAIRS {
                    h[k] = self.pair_seeds(d0 / 2 + k.min(pairs - 1) as u32);
                }
                // One pair per iteration: independent, vectorised.
                for k in 0..PAIRS {
                    let [x, y] = sobol2_f32_seeded(h[k], self.sample, d0 + 2 * k as u32);
                    (out[2 * k], out[2 * k + 1]) = (x, y);
                }
            }
        }
        out
    }

    /// The values of dimensions `dim` and `dim + 1` (`dim` even): one
    /// stratified 2D point under `sobol`. Equal to two [`Rng::get`] calls.
    #[inline(always)]
    pub fn get2(&self, dim: u32) -> [f32; 2] {
        match self.sampler {
            Sampler::Independent => [
                rand_f32(self.pixel, self.sample, dim, self.seed),
                rand_f32(self.pixel, self.sample, dim + 1, self.seed),
            ],
            Sampler::Sobol => sobol2_f32_seeded(self.pair_seeds(dim >> 1), self.sample, dim),
        }
    }
}

/// The paths whose values one lane draw computes: lane `l` is sample
/// `samples[l]` of pixel `pixels[l]`, all under one seed and sampler. Either
/// eight samples of one pixel ([`LaneKeys::one_pixel`]), which share their
/// pair seeds, or one sample of eight pixels ([`LaneKeys::pixels`]), whose
/// seeds are hashed lane by lane.
#[derive(Clone, Copy, Debug)]
pub struct LaneKeys<'a> {
    pub pixels: [u32; LANES8],
    pub samples: [u32; LANES8],
    seed: u32,
    sampler: Sampler,
    /// The one pixel's `Rng` (and its seed cache), when the lanes share it.
    shared: Option<&'a Rng<'a>>,
}

impl<'a> LaneKeys<'a> {
    /// Samples `samples` of `rng`'s pixel (`rng`'s own sample index is not used).
    #[inline(always)]
    pub fn one_pixel(rng: &'a Rng<'a>, samples: [u32; LANES8]) -> LaneKeys<'a> {
        LaneKeys {
            pixels: [rng.pixel; LANES8],
            samples,
            seed: rng.seed,
            sampler: rng.sampler,
            shared: Some(rng),
        }
    }

    /// Sample `sample` of each of `pixels`.
    #[inline(always)]
    pub fn pixels(pixels: [u32; LANES8], sample: u32, seed: u32, sampler: Sampler) -> Self {
        LaneKeys {
            pixels,
            samples: [sample; LANES8],
            seed,
            sampler,
            shared: None,
        }
    }

    /// Lane `l`'s own generator: the same values as the lane's in
    /// [`vertex_lanes`], one path's worth at a time.
    #[inline(always)]
    pub fn rng(&self, l: usize) -> Rng<'a> {
        Rng {
            cache: self.shared.and_then(|r| r.cache),
            ..Rng::new(self.pixels[l], self.samples[l], self.seed, self.sampler)
        }
    }

    /// The Sobol seeds of dimension pair `pair`, `h[word][lane]`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane loops, written for the vectoriser
    fn pair_seeds(&self, pair: u32) -> [[u32; LANES8]; 4] {
        let mut h = [[0u32; LANES8]; 4];
        match self.shared {
            Some(rng) => {
                let one = rng.pair_seeds(pair);
                for word in 0..4 {
                    h[word] = [one[word]; LANES8];
                }
            }
            None => {
                for l in 0..LANES8 {
                    let one = sobol_seeds(self.pixels[l], pair, self.seed);
                    for word in 0..4 {
                        h[word][l] = one[word];
                    }
                }
            }
        }
        h
    }
}

/// Dimensions `d0..d0 + 2·pairs` (`d0` even) of the eight paths of `keys`
/// at once: `out[k][l]` is dimension `d0 + k` of lane `l`, the same bits as
/// one [`Rng::get`] each. Each pair's scrambles run across the eight lanes
/// in one 256-bit vector, where one path's pairs fill three or four lanes of
/// a 128-bit one; eight samples of one pixel also share the pair seeds.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane loops, written for the vectoriser
fn dims_lanes<const PAIRS: usize>(keys: &LaneKeys, d0: u32) -> [[[f32; LANES8]; 2]; PAIRS] {
    debug_assert!(d0.is_multiple_of(2), "pairs start at even dimensions");
    let mut out = [[[0.0f32; LANES8]; 2]; PAIRS];
    let (pixels, samples) = (&keys.pixels, &keys.samples);
    match keys.sampler {
        Sampler::Independent => {
            for k in 0..PAIRS {
                for j in 0..2 {
                    let dim = d0 + (2 * k + j) as u32;
                    for l in 0..LANES8 {
                        out[k][j][l] = rand_f32(pixels[l], samples[l], dim, keys.seed);
                    }
                }
            }
        }
        Sampler::Sobol => {
            for k in 0..PAIRS {
                let h = keys.pair_seeds(d0 / 2 + k as u32);
                for l in 0..LANES8 {
                    let hl = [h[0][l], h[1][l], h[2][l], h[3][l]];
                    let [a, b] = sobol2_f32_seeded(hl, samples[l], d0 + 2 * k as u32);
                    (out[k][0][l], out[k][1][l]) = (a, b);
                }
            }
        }
    }
    out
}

/// [`Rng::vertex`] of the eight paths of `keys` (see [`dims_lanes`]):
/// `out[slot][l]` is slot `slot` of vertex `bounce` of lane `l`.
#[inline(always)]
pub fn vertex_lanes(keys: &LaneKeys, bounce: u32) -> [[f32; LANES8]; 6] {
    const _: () = assert!(Dim::PER_BOUNCE == 6);
    let [a, b, c] = dims_lanes::<3>(keys, Dim::at(bounce, 0));
    [a[0], a[1], b[0], b[1], c[0], c[1]]
}

/// [`Rng::pixel_and_first_vertex`] of the eight paths of `keys` (see
/// [`dims_lanes`]): the jitters `[x, y]`, then the first vertex's slots.
#[inline(always)]
pub fn pixel_and_first_vertex_lanes(keys: &LaneKeys) -> ([[f32; LANES8]; 2], [[f32; LANES8]; 6]) {
    const _: () = assert!(Dim::PIXEL_X == 0 && Dim::at(0, 0) == 2);
    let [j, a, b, c] = dims_lanes::<4>(keys, Dim::PIXEL_X);
    (j, [a[0], a[1], b[0], b[1], c[0], c[1]])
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
