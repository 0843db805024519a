//! Piecewise-constant distributions sampled through their CDF by binary search.
//!
//! [`Distribution1D`] is both the discrete distribution the light picker uses
//! (pick index `i` with probability `pmf(i)`) and the continuous piecewise-constant
//! pdf on `[0, 1)` that `integrate` uses (bin `i` covers `[i/n, (i+1)/n)`).
//! [`Distribution2D`] is the marginal-conditional product on `[0, 1)²`.
//!
//! Sums are formed in f64 and stored in f32, the precision the GPU twin reads.
//! A bin of zero weight is never returned: the search takes the last CDF entry
//! `≤ u`, which skips empty bins because their CDF entries repeat.

#[derive(Clone, Debug, PartialEq)]
pub struct Distribution1D {
    /// The non-negative weights as given.
    pub func: Vec<f32>,
    /// `cdf[0] = 0`, `cdf[n] = 1`, non-decreasing; length `n + 1`.
    pub cdf: Vec<f32>,
    /// Sum of the weights (the integral of `func` over `[0, n)` in bin units).
    pub total: f64,
    /// `func[i] / total` in f64, rounded to f32: [`pmf`](Self::pmf), kept
    /// because an f64 division per light pick was 2 % of a Cornell-box sample.
    pmfs: Vec<f32>,
}

impl Distribution1D {
    /// Builds the distribution; `None` when there are no bins, a weight is negative
    /// or not finite, or all weights are zero (nothing can be sampled).
    pub fn new(weights: &[f32]) -> Option<Distribution1D> {
        if weights.is_empty() || weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
            return None;
        }
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        if total <= 0.0 || !total.is_finite() {
            return None;
        }
        let mut cdf = Vec::with_capacity(weights.len() + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for &w in weights {
            acc += w as f64;
            cdf.push((acc / total) as f32);
        }
        // Pin the end (and everything rounding past it) to exactly one.
        let n = weights.len();
        cdf[n] = 1.0;
        for c in cdf.iter_mut() {
            *c = c.min(1.0);
        }
        Some(Distribution1D {
            func: weights.to_vec(),
            cdf,
            total,
            pmfs: weights.iter().map(|&w| (w as f64 / total) as f32).collect(),
        })
    }

    pub fn len(&self) -> usize {
        self.func.len()
    }

    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// The index of the last CDF entry `≤ u` among `0..n`: the bin `u` falls into.
    #[inline]
    pub fn find(&self, u: f32) -> usize {
        // partition_point gives the first index with cdf > u; the bin is one before it.
        let n = self.func.len();
        let i = self.cdf[..n].partition_point(|&c| c <= u);
        i.saturating_sub(1)
    }

    /// Probability of picking index `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmfs[i]
    }

    /// Picks an index with probability [`pmf`](Self::pmf); returns it, its
    /// probability, and `u` rescaled to `[0, 1)` within the bin for reuse.
    #[inline]
    pub fn sample_discrete(&self, u: f32) -> (usize, f32, f32) {
        let i = self.find(u);
        let (lo, hi) = (self.cdf[i], self.cdf[i + 1]);
        let remapped = if hi > lo {
            ((u - lo) / (hi - lo)).clamp(0.0, 1.0 - f32::EPSILON / 2.0)
        } else {
            0.0
        };
        (i, self.pmf(i), remapped)
    }

    /// Samples `x ∈ [0, 1)` from the piecewise-constant pdf; returns `x`, `pdf(x)` and the bin.
    pub fn sample_continuous(&self, u: f32) -> (f32, f32, usize) {
        let (i, _, du) = self.sample_discrete(u);
        let n = self.func.len() as f32;
        let x = ((i as f32 + du) / n).min(1.0 - f32::EPSILON / 2.0);
        (x, self.pdf_bin(i), i)
    }

    /// Density on `[0, 1)` inside bin `i`: `func[i] · n / total`.
    #[inline]
    pub fn pdf_bin(&self, i: usize) -> f32 {
        (self.func[i] as f64 * self.func.len() as f64 / self.total) as f32
    }

    /// Density at `x ∈ [0, 1)`.
    pub fn pdf(&self, x: f32) -> f32 {
        if !(0.0..1.0).contains(&x) {
            return 0.0;
        }
        let i = ((x * self.func.len() as f32) as usize).min(self.func.len() - 1);
        self.pdf_bin(i)
    }
}

/// A piecewise-constant density on `[0, 1)²` from an `nu × nv` grid of weights
/// (row-major, `v` rows of `u` columns), sampled as marginal `p(v)` then conditional `p(u | v)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Distribution2D {
    pub conditional: Vec<Option<Distribution1D>>,
    pub marginal: Distribution1D,
    pub nu: usize,
    pub nv: usize,
}

impl Distribution2D {
    pub fn new(weights: &[f32], nu: usize, nv: usize) -> Option<Distribution2D> {
        if nu == 0 || nv == 0 || weights.len() != nu * nv {
            return None;
        }
        let conditional: Vec<_> = weights.chunks(nu).map(Distribution1D::new).collect();
        let row_sums: Vec<f32> = weights
            .chunks(nu)
            .map(|r| r.iter().map(|&w| w as f64).sum::<f64>() as f32)
            .collect();
        let marginal = Distribution1D::new(&row_sums)?;
        Some(Distribution2D {
            conditional,
            marginal,
            nu,
            nv,
        })
    }

    /// Samples `(u, v) ∈ [0, 1)²`; returns the point and its joint density.
    pub fn sample(&self, u0: f32, u1: f32) -> ([f32; 2], f32) {
        let (v, pdf_v, row) = self.marginal.sample_continuous(u1);
        // A row of zero weight has zero marginal probability, so it is never chosen.
        let cond = self.conditional[row]
            .as_ref()
            .expect("marginal never picks an empty row");
        let (u, pdf_u, _) = cond.sample_continuous(u0);
        ([u, v], pdf_u * pdf_v)
    }

    pub fn pdf(&self, p: [f32; 2]) -> f32 {
        let [u, v] = p;
        if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
            return 0.0;
        }
        let row = ((v * self.nv as f32) as usize).min(self.nv - 1);
        match &self.conditional[row] {
            Some(c) => c.pdf(u) * self.marginal.pdf(v),
            None => 0.0,
        }
    }
}
