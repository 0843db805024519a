//! Probability densities that can be both sampled and evaluated, for
//! [`mc_importance`](super::estimators::mc_importance).
//!
//! - [`UniformPdf`] / [`UniformPdf2`]: the constant density.
//! - [`SeventyThirty`]: the seed's pdf, 1.4 on the first half of the unit
//!   interval and 0.6 on the second, mapped onto the domain.
//! - [`Tabulated1`] / [`Tabulated2`]: piecewise-constant densities from a
//!   function sampled on a grid, drawn through the CDF of
//!   [`Distribution1D`] / [`Distribution2D`] (binary search), the same type the
//!   renderer's light picker uses.

use super::estimators::{Interval, Rect};
use crate::sampling::rng::SeqRng;
use crate::sampling::{Distribution1D, Distribution2D};

/// A density on an interval that can be sampled and evaluated.
pub trait Pdf1: Sync {
    fn domain(&self) -> Interval;
    /// Draws `x ~ p` and returns `(x, p(x))`.
    fn sample(&self, rng: &mut SeqRng) -> (f64, f64);
    /// `p(x)`, zero outside the domain.
    fn density(&self, x: f64) -> f64;
}

/// A density on a rectangle that can be sampled and evaluated.
pub trait Pdf2: Sync {
    fn domain(&self) -> Rect;
    /// Draws `(x, y) ~ p` and returns it with `p(x, y)`.
    fn sample(&self, rng: &mut SeqRng) -> ([f64; 2], f64);
    /// `p(x, y)`, zero outside the domain.
    fn density(&self, p: [f64; 2]) -> f64;
}

/// The uniform density `1 / (b − a)`.
#[derive(Clone, Copy, Debug)]
pub struct UniformPdf(pub Interval);

impl Pdf1 for UniformPdf {
    fn domain(&self) -> Interval {
        self.0
    }
    fn sample(&self, rng: &mut SeqRng) -> (f64, f64) {
        (self.0.at(rng.next_f64()), 1.0 / self.0.width())
    }
    fn density(&self, x: f64) -> f64 {
        if self.0.contains(x) {
            1.0 / self.0.width()
        } else {
            0.0
        }
    }
}

/// The uniform density `1 / area`.
#[derive(Clone, Copy, Debug)]
pub struct UniformPdf2(pub Rect);

impl Pdf2 for UniformPdf2 {
    fn domain(&self) -> Rect {
        self.0
    }
    fn sample(&self, rng: &mut SeqRng) -> ([f64; 2], f64) {
        let x = self.0.x.at(rng.next_f64());
        let y = self.0.y.at(rng.next_f64());
        ([x, y], 1.0 / self.0.area())
    }
    fn density(&self, p: [f64; 2]) -> f64 {
        if self.0.x.contains(p[0]) && self.0.y.contains(p[1]) {
            1.0 / self.0.area()
        } else {
            0.0
        }
    }
}

/// The seed's 70/30 pdf: on the unit variable `t = (x − a)/(b − a)` it is 1.4
/// for `t < ½` and 0.6 otherwise; on `x` that is `1.4/(b − a)` and `0.6/(b − a)`.
#[derive(Clone, Copy, Debug)]
pub struct SeventyThirty(pub Interval);

impl SeventyThirty {
    /// The density of the unit variable, as printed: 1.4 below ½, 0.6 above.
    pub fn unit_density(t: f64) -> f64 {
        if !(0.0..=1.0).contains(&t) {
            0.0
        } else if t < 0.5 {
            1.4
        } else {
            0.6
        }
    }
}

impl Pdf1 for SeventyThirty {
    fn domain(&self) -> Interval {
        self.0
    }
    /// The seed's `SamplePdf()`: `Rand() < 0.7 ? Rand(0.5) : Rand(0.5) + 0.5`.
    fn sample(&self, rng: &mut SeqRng) -> (f64, f64) {
        let t = if rng.next_f64() < 0.7 {
            0.5 * rng.next_f64()
        } else {
            0.5 * rng.next_f64() + 0.5
        };
        let x = self.0.at(t);
        (x, Self::unit_density(t) / self.0.width())
    }
    fn density(&self, x: f64) -> f64 {
        Self::unit_density((x - self.0.lo) / self.0.width()) / self.0.width()
    }
}

/// Weights for a tabulated pdf: `|f|` at the cell midpoints, each raised to at
/// least `floor · mean`, so that the pdf is positive wherever `f` might be
/// nonzero (a zero midpoint value does not mean `f` is zero across the cell).
fn floored(mut w: Vec<f64>, floor: f64) -> Vec<f32> {
    let mean = w.iter().sum::<f64>() / w.len().max(1) as f64;
    for v in w.iter_mut() {
        *v = v.max(floor * mean);
    }
    w.into_iter().map(|v| v as f32).collect()
}

/// A piecewise-constant density on `n` equal bins of an interval, sampled by
/// picking a bin through the CDF of a [`Distribution1D`] (binary search) and
/// a uniform position inside it.
#[derive(Clone, Debug)]
pub struct Tabulated1 {
    pub domain: Interval,
    pub dist: Distribution1D,
}

impl Tabulated1 {
    /// From bin weights; `None` if they are empty, negative or all zero.
    pub fn from_weights(domain: Interval, weights: &[f32]) -> Option<Tabulated1> {
        Some(Tabulated1 {
            domain,
            dist: Distribution1D::new(weights)?,
        })
    }

    /// From `|f|` at the midpoints of `bins` cells, floored at `floor · mean`
    /// (use `floor > 0` to keep the support the whole domain).
    pub fn from_function<F: Fn(f64) -> f64>(
        domain: Interval,
        bins: usize,
        floor: f64,
        f: F,
    ) -> Option<Tabulated1> {
        let w: Vec<f64> = (0..bins)
            .map(|i| f(domain.at((i as f64 + 0.5) / bins as f64)).abs())
            .collect();
        Self::from_weights(domain, &floored(w, floor))
    }

    fn bin_width(&self) -> f64 {
        self.domain.width() / self.dist.len() as f64
    }

    /// The density inside bin `i`, from the weights in f64.
    pub fn bin_density(&self, i: usize) -> f64 {
        self.dist.func[i] as f64 / self.dist.total / self.bin_width()
    }
}

impl Pdf1 for Tabulated1 {
    fn domain(&self) -> Interval {
        self.domain
    }
    fn sample(&self, rng: &mut SeqRng) -> (f64, f64) {
        let (i, _, _) = self.dist.sample_discrete(rng.next_f32());
        // A fresh f64 for the position in the bin keeps x at full precision.
        let x = self.domain.lo + (i as f64 + rng.next_f64()) * self.bin_width();
        (x, self.bin_density(i))
    }
    fn density(&self, x: f64) -> f64 {
        if !self.domain.contains(x) {
            return 0.0;
        }
        let n = self.dist.len();
        let i = (((x - self.domain.lo) / self.bin_width()) as usize).min(n - 1);
        self.bin_density(i)
    }
}

/// A piecewise-constant density on an `nu × nv` grid of a rectangle, sampled
/// as the marginal over rows (`y`) then the conditional over columns (`x`),
/// both through the CDFs of a [`Distribution2D`].
#[derive(Clone, Debug)]
pub struct Tabulated2 {
    pub domain: Rect,
    pub dist: Distribution2D,
}

impl Tabulated2 {
    /// From row-major weights (`nv` rows of `nu` columns; row `j` is `y` cell `j`).
    pub fn from_weights(domain: Rect, nu: usize, nv: usize, weights: &[f32]) -> Option<Tabulated2> {
        Some(Tabulated2 {
            domain,
            dist: Distribution2D::new(weights, nu, nv)?,
        })
    }

    /// From `|f|` at the cell midpoints, floored at `floor · mean`.
    pub fn from_function<F: Fn(f64, f64) -> f64>(
        domain: Rect,
        nu: usize,
        nv: usize,
        floor: f64,
        f: F,
    ) -> Option<Tabulated2> {
        let mut w = Vec::with_capacity(nu * nv);
        for j in 0..nv {
            let y = domain.y.at((j as f64 + 0.5) / nv as f64);
            for i in 0..nu {
                w.push(f(domain.x.at((i as f64 + 0.5) / nu as f64), y).abs());
            }
        }
        Self::from_weights(domain, nu, nv, &floored(w, floor))
    }

    fn cell_area(&self) -> f64 {
        self.domain.area() / (self.dist.nu * self.dist.nv) as f64
    }

    /// The density inside cell `(i, j)`: `p(row j) · p(column i | row j) / area`.
    pub fn cell_density(&self, i: usize, j: usize) -> f64 {
        let m = &self.dist.marginal;
        match &self.dist.conditional[j] {
            Some(c) => {
                (m.func[j] as f64 / m.total) * (c.func[i] as f64 / c.total) / self.cell_area()
            }
            None => 0.0,
        }
    }
}

impl Pdf2 for Tabulated2 {
    fn domain(&self) -> Rect {
        self.domain
    }
    fn sample(&self, rng: &mut SeqRng) -> ([f64; 2], f64) {
        let (j, _, _) = self.dist.marginal.sample_discrete(rng.next_f32());
        let cond = self.dist.conditional[j]
            .as_ref()
            .expect("the marginal never picks an empty row");
        let (i, _, _) = cond.sample_discrete(rng.next_f32());
        let (nu, nv) = (self.dist.nu as f64, self.dist.nv as f64);
        let x = self.domain.x.at((i as f64 + rng.next_f64()) / nu);
        let y = self.domain.y.at((j as f64 + rng.next_f64()) / nv);
        ([x, y], self.cell_density(i, j))
    }
    fn density(&self, p: [f64; 2]) -> f64 {
        let [x, y] = p;
        if !self.domain.x.contains(x) || !self.domain.y.contains(y) {
            return 0.0;
        }
        let (nu, nv) = (self.dist.nu, self.dist.nv);
        let i = (((x - self.domain.x.lo) / self.domain.x.width() * nu as f64) as usize).min(nu - 1);
        let j = (((y - self.domain.y.lo) / self.domain.y.width() * nv as f64) as usize).min(nv - 1);
        self.cell_density(i, j)
    }
}

/// A point where `f ≠ 0` but the pdf is zero: importance sampling with this
/// pdf never sees that part of `f` and is biased.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("pdf is zero at x = {x} where f = {fx}: the estimate would be biased")]
pub struct SupportError {
    pub x: f64,
    pub fx: f64,
}

/// Rejects a pdf that is zero where `f` is not, probing the midpoints of
/// `probes` equal cells of the domain.
pub fn check_support<F: Fn(f64) -> f64, P: Pdf1 + ?Sized>(
    f: F,
    pdf: &P,
    probes: usize,
) -> Result<(), SupportError> {
    let d = pdf.domain();
    for k in 0..probes {
        let x = d.at((k as f64 + 0.5) / probes as f64);
        let fx = f(x);
        if fx != 0.0 && pdf.density(x) <= 0.0 {
            return Err(SupportError { x, fx });
        }
    }
    Ok(())
}
