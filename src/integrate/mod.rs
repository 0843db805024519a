//! Monte Carlo integration, after part one of the seed document
//! (`monte-carlo-integration.txt`): the estimators, pdfs and statistics the
//! renderer builds on, and the `hemi integrate` experiment that reproduces the
//! document's numbers.
//!
//! - [`functions`]: Equations 3 and 5 and their reference integrals (adaptive
//!   Gauss–Kronrod between the kinks of `|·|`, with an error bound).
//! - [`estimators`]: left/midpoint Riemann sums, uniform, stratified and
//!   importance-sampled Monte Carlo, in 1D ([`Interval`]) and 2D ([`Rect`]).
//! - [`pdf`]: the [`Pdf1`]/[`Pdf2`] traits (sample and evaluate), the seed's
//!   70/30 pdf, and tabulated piecewise-constant pdfs drawn through the CDF of
//!   [`crate::sampling::Distribution1D`]/[`Distribution2D`](crate::sampling::Distribution2D).
//! - [`stats`]: [`SampleStats`] (mean, unbiased variance, standard error,
//!   confidence interval).
//! - [`report`] and [`cli`]: the sweep, the table / JSON / plot, and the
//!   light-picking example.
//!
//! ```
//! use hemi::integrate::{estimators, functions, pdf::SeventyThirty, SampleStats};
//! use hemi::sampling::rng::SeqRng;
//!
//! let d = functions::DOMAIN;
//! let pdf = SeventyThirty(d);
//! let mut stats = SampleStats::new();
//! for run in 0..200 {
//!     let mut rng = SeqRng::new(run, 7);
//!     stats.push(estimators::mc_importance(functions::eq3, &pdf, 100, &mut rng));
//! }
//! let reference = functions::eq3_reference().value;
//! assert!(stats.z_score(reference).unwrap().abs() < 5.0);
//! ```
//!
//! From the command line: `hemi integrate [--json] [--plot FILE.png] [--runs N] [--seed S]`.
//! See `docs/integrate.md`.

pub mod cli;
pub mod estimators;
pub mod functions;
pub mod pdf;
pub mod report;
pub mod stats;

pub use estimators::{EstimatorError, Interval, Rect};
pub use pdf::{Pdf1, Pdf2, SeventyThirty, Tabulated1, Tabulated2, UniformPdf, UniformPdf2};
pub use stats::SampleStats;
