//! Estimators of `∫ f` over an interval or a rectangle: Riemann sums (left and
//! midpoint), uniform Monte Carlo, stratified Monte Carlo and importance sampling.
//!
//! Every stochastic estimator draws from a caller-owned [`SeqRng`], so a run is
//! reproducible from its stream and seed.

use super::pdf::{Pdf1, Pdf2};
use crate::sampling::rng::SeqRng;

/// A closed interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub const fn new(lo: f64, hi: f64) -> Interval {
        Interval { lo, hi }
    }

    #[inline]
    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    /// The point a fraction `t ∈ [0, 1]` of the way from `lo` to `hi`.
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        self.lo + t * self.width()
    }

    pub fn contains(&self, x: f64) -> bool {
        (self.lo..=self.hi).contains(&x)
    }
}

/// The rectangle `x × y`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Rect {
    pub x: Interval,
    pub y: Interval,
}

impl Rect {
    #[inline]
    pub fn area(&self) -> f64 {
        self.x.width() * self.y.width()
    }
}

/// Why a stratified estimator cannot run with the given counts.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EstimatorError {
    #[error("the sample count must be positive")]
    NoSamples,
    #[error("{n} samples cannot be split evenly over {strata} strata")]
    NotMultiple { n: usize, strata: usize },
    #[error("{strata} strata do not form a square √S×√S grid")]
    NotSquare { strata: usize },
}

/// Left Riemann sum with `n` subintervals: `Σ f(lo + i·Δx)·Δx`.
pub fn riemann_left<F: Fn(f64) -> f64>(f: F, d: Interval, n: usize) -> f64 {
    let dx = d.width() / n as f64;
    (0..n).map(|i| f(d.lo + i as f64 * dx)).sum::<f64>() * dx
}

/// Midpoint Riemann sum with `n` subintervals: `Σ f(lo + (i + ½)·Δx)·Δx`.
pub fn riemann_midpoint<F: Fn(f64) -> f64>(f: F, d: Interval, n: usize) -> f64 {
    let dx = d.width() / n as f64;
    (0..n).map(|i| f(d.lo + (i as f64 + 0.5) * dx)).sum::<f64>() * dx
}

fn riemann_2d<F: Fn(f64, f64) -> f64>(f: F, r: Rect, m: usize, offset: f64) -> f64 {
    let (dx, dy) = (r.x.width() / m as f64, r.y.width() / m as f64);
    let mut sum = 0.0;
    for j in 0..m {
        let y = r.y.lo + (j as f64 + offset) * dy;
        for i in 0..m {
            sum += f(r.x.lo + (i as f64 + offset) * dx, y);
        }
    }
    sum * dx * dy
}

/// Left (lower-left corner) Riemann sum on an `m × m` grid (`n = m²` samples).
pub fn riemann_left_2d<F: Fn(f64, f64) -> f64>(f: F, r: Rect, m: usize) -> f64 {
    riemann_2d(f, r, m, 0.0)
}

/// Midpoint Riemann sum on an `m × m` grid (`n = m²` samples).
pub fn riemann_midpoint_2d<F: Fn(f64, f64) -> f64>(f: F, r: Rect, m: usize) -> f64 {
    riemann_2d(f, r, m, 0.5)
}

/// Uniform Monte Carlo: `(b − a)/n · Σ f(X_i)`, `X_i ~ U[a, b)`.
pub fn mc_uniform<F: Fn(f64) -> f64>(f: F, d: Interval, n: usize, rng: &mut SeqRng) -> f64 {
    let sum: f64 = (0..n).map(|_| f(d.at(rng.next_f64()))).sum();
    sum * d.width() / n as f64
}

/// Uniform Monte Carlo on a rectangle: `area/n · Σ f(X_i, Y_i)`.
pub fn mc_uniform_2d<F: Fn(f64, f64) -> f64>(f: F, r: Rect, n: usize, rng: &mut SeqRng) -> f64 {
    let sum: f64 = (0..n)
        .map(|_| {
            let x = r.x.at(rng.next_f64());
            let y = r.y.at(rng.next_f64());
            f(x, y)
        })
        .sum();
    sum * r.area() / n as f64
}

/// Stratified Monte Carlo: the interval is cut into `strata` equal strata and
/// each receives `n / strata` uniform samples; `n` must be a multiple of `strata`.
pub fn mc_stratified<F: Fn(f64) -> f64>(
    f: F,
    d: Interval,
    n: usize,
    strata: usize,
    rng: &mut SeqRng,
) -> Result<f64, EstimatorError> {
    if n == 0 || strata == 0 {
        return Err(EstimatorError::NoSamples);
    }
    if !n.is_multiple_of(strata) {
        return Err(EstimatorError::NotMultiple { n, strata });
    }
    let per = n / strata;
    let mut sum = 0.0;
    for s in 0..strata {
        for _ in 0..per {
            sum += f(d.at((s as f64 + rng.next_f64()) / strata as f64));
        }
    }
    // Each stratum has weight width/strata and mean (Σ f)/per.
    Ok(sum * d.width() / n as f64)
}

/// Stratified Monte Carlo on a rectangle with a `√S × √S` grid of strata,
/// `n / S` uniform samples in each; `S` must be a square and divide `n`.
pub fn mc_stratified_2d<F: Fn(f64, f64) -> f64>(
    f: F,
    r: Rect,
    n: usize,
    strata: usize,
    rng: &mut SeqRng,
) -> Result<f64, EstimatorError> {
    if n == 0 || strata == 0 {
        return Err(EstimatorError::NoSamples);
    }
    let k = (strata as f64).sqrt().round() as usize;
    if k * k != strata {
        return Err(EstimatorError::NotSquare { strata });
    }
    if !n.is_multiple_of(strata) {
        return Err(EstimatorError::NotMultiple { n, strata });
    }
    let per = n / strata;
    let mut sum = 0.0;
    for j in 0..k {
        for i in 0..k {
            for _ in 0..per {
                let x = r.x.at((i as f64 + rng.next_f64()) / k as f64);
                let y = r.y.at((j as f64 + rng.next_f64()) / k as f64);
                sum += f(x, y);
            }
        }
    }
    Ok(sum * r.area() / n as f64)
}

/// Importance sampling: `1/n · Σ f(X_i) / p(X_i)`, `X_i ~ p`.
///
/// `p` is the density on the domain itself. (The seed's Equation 6 writes
/// `(b − a)/n · Σ f/p`, which is this estimator when `p` is the density of the
/// unit variable `t = (x − a)/(b − a)`, e.g. its 1.4/0.6 pdf on `[0, 1]`.)
/// If `p` is zero where `f` is not, the estimator is biased: it integrates `f`
/// over the support of `p` only (see [`super::pdf::check_support`]).
pub fn mc_importance<F: Fn(f64) -> f64, P: Pdf1 + ?Sized>(
    f: F,
    pdf: &P,
    n: usize,
    rng: &mut SeqRng,
) -> f64 {
    let sum: f64 = (0..n)
        .map(|_| {
            let (x, p) = pdf.sample(rng);
            if p > 0.0 {
                f(x) / p
            } else {
                0.0
            }
        })
        .sum();
    sum / n as f64
}

/// Importance sampling on a rectangle: `1/n · Σ f(X_i) / p(X_i)`, `X_i ~ p`.
pub fn mc_importance_2d<F: Fn(f64, f64) -> f64, P: Pdf2 + ?Sized>(
    f: F,
    pdf: &P,
    n: usize,
    rng: &mut SeqRng,
) -> f64 {
    let sum: f64 = (0..n)
        .map(|_| {
            let ([x, y], p) = pdf.sample(rng);
            if p > 0.0 {
                f(x, y) / p
            } else {
                0.0
            }
        })
        .sum();
    sum / n as f64
}
