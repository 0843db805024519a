//! Sampling routines shared by the path tracer and by [`crate::integrate`]:
//! the counter-based RNG, warps from the unit square (cosine hemisphere,
//! uniform triangle) with their pdfs, and discrete/piecewise-constant
//! distributions sampled through their CDF.
//!
//! Every routine here has a chi-square test in `tests/sampling.rs`.

pub mod distribution;
pub mod rng;
pub mod warp;

pub use distribution::{Distribution1D, Distribution2D};
pub use rng::{rand_f32, sobol_f32, Dim, Rng, Sampler, VertexSamples};
pub use warp::{
    cosine_hemisphere, cosine_hemisphere_pdf, frame_from_normal, power_heuristic, uniform_triangle,
};
