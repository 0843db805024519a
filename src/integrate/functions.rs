//! The seed's test integrands (Equations 3 and 5) and their reference
//! integrals, computed by adaptive Gauss–Kronrod quadrature on the pieces
//! between the kinks of `|·|`, with an a-posteriori error estimate.
//!
//! Equation 5 is printed with `sin(x²/6)`, but the printed volume 6.8685 (and
//! the printed 2D errors) come from `sin(3x²/5)`, the same term as Equation 3;
//! [`eq5`] uses the reading that reproduces the document's numbers and
//! [`eq5_as_printed`] keeps the printed formula (see `docs/integrate.md`).

use super::estimators::{Interval, Rect};

/// The domain of both equations, per axis: `[-2.5, 2.5]`.
pub const DOMAIN: Interval = Interval { lo: -2.5, hi: 2.5 };

/// The domain of Equation 5: `[-2.5, 2.5]²`.
pub const DOMAIN_2D: Rect = Rect {
    x: DOMAIN,
    y: DOMAIN,
};

/// The expression inside `|·|` shared by Equations 3 and 5, with the
/// coefficient `c` of the `sin(c·x²)` term.
#[inline]
pub fn inner(x: f64, c: f64) -> f64 {
    use std::f64::consts::PI;
    (0.5 * x + PI / 2.0).sin() * (x / 27.0).tan() + (c * x * x).sin() + 4.0 / (x + PI + 1.0) - 1.0
}

/// The `x²` coefficient of Equation 3 (and of Equation 5 as its numbers are computed).
pub const C_EQ3: f64 = 3.0 / 5.0;
/// The `x²` coefficient of Equation 5 as printed.
pub const C_EQ5_PRINTED: f64 = 1.0 / 6.0;

/// Equation 3: `|sin(x/2 + π/2)·tan(x/27) + sin(3/5·x²) + 4/(x + π + 1) − 1|`.
#[inline]
pub fn eq3(x: f64) -> f64 {
    inner(x, C_EQ3).abs()
}

/// The `x` factor of Equation 5 with coefficient `c`: `|inner(x, c)|·|cos(2.3x)|`.
#[inline]
fn eq5_x_factor(x: f64, c: f64) -> f64 {
    inner(x, c).abs() * (2.3 * x).cos().abs()
}

/// Equation 5 as the document evaluates it (`sin(3/5·x²)`, reproducing 6.8685):
/// `|inner(x)|·|sin(1.1y)·cos(2.3x)|`.
#[inline]
pub fn eq5(x: f64, y: f64) -> f64 {
    eq5_x_factor(x, C_EQ3) * (1.1 * y).sin().abs()
}

/// Equation 5 exactly as printed, with `sin(x²/6)`.
#[inline]
pub fn eq5_as_printed(x: f64, y: f64) -> f64 {
    eq5_x_factor(x, C_EQ5_PRINTED) * (1.1 * y).sin().abs()
}

/// A reference integral and a bound on its error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    pub value: f64,
    /// Sum over the quadrature panels of `|K15 − G7|` (the Kronrod error
    /// estimate, which for these smooth pieces exceeds the true K15 error by
    /// orders of magnitude) plus a worst-case floating-point summation term.
    pub error_bound: f64,
}

// Gauss–Kronrod 7/15 nodes and weights (QUADPACK qk15).
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
// Gauss 7-point weights for the nodes XGK[1], XGK[3], XGK[5], XGK[7].
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// One G7/K15 panel: `(K15, |K15 − G7|, Σ|w·f|)`.
fn gk15<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64) -> (f64, f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    let mut abs = (WGK[7] * fc).abs();
    for j in 0..7 {
        let f1 = f(c - h * XGK[j]);
        let f2 = f(c + h * XGK[j]);
        k += WGK[j] * (f1 + f2);
        abs += WGK[j] * (f1.abs() + f2.abs());
        if j % 2 == 1 {
            g += WG[j / 2] * (f1 + f2);
        }
    }
    (k * h, ((k - g) * h).abs(), abs * h.abs())
}

/// Adaptive Gauss–Kronrod on `[a, b]` for an integrand smooth on the interval:
/// panels are bisected until `|K15 − G7| ≤ tol · width / (b − a)`.
pub fn gauss_kronrod<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64, tol: f64) -> Reference {
    let total = (b - a).abs().max(f64::MIN_POSITIVE);
    let mut stack = vec![(a, b, 0u32)];
    let (mut value, mut err, mut evals, mut abs_sum) = (0.0f64, 0.0f64, 0usize, 0.0f64);
    while let Some((lo, hi, depth)) = stack.pop() {
        let (k, e, abs) = gk15(f, lo, hi);
        evals += 15;
        if e <= tol * (hi - lo).abs() / total || depth >= 40 {
            value += k;
            err += e;
            abs_sum += abs;
        } else {
            let mid = 0.5 * (lo + hi);
            stack.push((lo, mid, depth + 1));
            stack.push((mid, hi, depth + 1));
        }
    }
    // Worst-case rounding of the weighted sums: (evaluations) · ε · Σ|w f|.
    let rounding = evals as f64 * f64::EPSILON * abs_sum;
    Reference {
        value,
        error_bound: err + rounding,
    }
}

/// Romberg integration (Richardson-extrapolated composite trapezoid) on a
/// piece where the integrand is smooth; an independent check of
/// [`gauss_kronrod`]. Returns the value and the last extrapolation difference.
pub fn romberg<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64, levels: usize) -> (f64, f64) {
    let mut prev: Vec<f64> = vec![0.5 * (b - a) * (f(a) + f(b))];
    let mut diff = f64::INFINITY;
    for level in 1..levels {
        let m = 1usize << (level - 1);
        let h = (b - a) / (2 * m) as f64;
        let mid: f64 = (0..m).map(|i| f(a + (2 * i + 1) as f64 * h)).sum();
        let mut row = vec![0.5 * prev[0] + h * mid];
        for j in 1..=level {
            let p = 4f64.powi(j as i32);
            let r = row[j - 1] + (row[j - 1] - prev[j - 1]) / (p - 1.0);
            row.push(r);
        }
        diff = (row[level] - prev[level - 1]).abs();
        prev = row;
    }
    (prev[prev.len() - 1], diff)
}

/// Roots of `h` on `(a, b)`: sign changes on a grid of `scan` cells, each
/// bisected to adjacent floating-point numbers. Roots of even multiplicity
/// (no sign change) are not kinks of `|h|` and are not needed.
pub fn sign_changes<F: Fn(f64) -> f64>(h: &F, a: f64, b: f64, scan: usize) -> Vec<f64> {
    let mut roots = Vec::new();
    let step = (b - a) / scan as f64;
    let mut x0 = a;
    let mut h0 = h(a);
    for i in 1..=scan {
        let x1 = if i == scan { b } else { a + i as f64 * step };
        let h1 = h(x1);
        if h0 == 0.0 && x0 > a {
            roots.push(x0);
        } else if h0 * h1 < 0.0 {
            let (mut lo, mut hi, hlo) = (x0, x1, h0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if mid <= lo || mid >= hi {
                    break;
                }
                let hm = h(mid);
                if (hm < 0.0) == (hlo < 0.0) && hm != 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            roots.push(0.5 * (lo + hi));
        }
        x0 = x1;
        h0 = h1;
    }
    roots
}

/// The scan resolution used for the references' kink search.
pub const KINK_SCAN: usize = 20_000;

/// Splits `[a, b]` at every root of every factor.
pub fn breakpoints(factors: &[&dyn Fn(f64) -> f64], a: f64, b: f64, scan: usize) -> Vec<f64> {
    let mut pts = vec![a, b];
    for h in factors {
        pts.extend(sign_changes(h, a, b, scan));
    }
    pts.sort_by(f64::total_cmp);
    pts.dedup();
    pts
}

/// `∫_a^b ∏|h_k(x)| dx`, integrating piece by piece between the kinks.
pub fn integrate_abs_product(factors: &[&dyn Fn(f64) -> f64], a: f64, b: f64) -> Reference {
    let pts = breakpoints(factors, a, b, KINK_SCAN);
    let f = |x: f64| factors.iter().map(|h| h(x).abs()).product::<f64>();
    let mut r = Reference {
        value: 0.0,
        error_bound: 0.0,
    };
    for w in pts.windows(2) {
        let p = gauss_kronrod(&f, w[0], w[1], 1e-14);
        r.value += p.value;
        r.error_bound += p.error_bound;
    }
    r
}

/// Product of two references with the propagated bound
/// `|X|·εY + |Y|·εX + εX·εY` (plus one rounding of the product).
pub fn product(x: Reference, y: Reference) -> Reference {
    let value = x.value * y.value;
    Reference {
        value,
        error_bound: x.value.abs() * y.error_bound
            + y.value.abs() * x.error_bound
            + x.error_bound * y.error_bound
            + f64::EPSILON * value.abs(),
    }
}

/// `∫ eq3` over [`DOMAIN`] (the document prints 3.12970).
pub fn eq3_reference() -> Reference {
    let h = |x: f64| inner(x, C_EQ3);
    integrate_abs_product(&[&h], DOMAIN.lo, DOMAIN.hi)
}

fn eq5_reference_with(c: f64) -> Reference {
    // Equation 5 separates: |inner(x)|·|cos(2.3x)| · |sin(1.1y)|.
    let h = move |x: f64| inner(x, c);
    let cx = |x: f64| (2.3 * x).cos();
    let sy = |y: f64| (1.1 * y).sin();
    let x = integrate_abs_product(&[&h, &cx], DOMAIN.lo, DOMAIN.hi);
    let y = integrate_abs_product(&[&sy], DOMAIN.lo, DOMAIN.hi);
    product(x, y)
}

/// `∫∫ eq5` over [`DOMAIN_2D`] (the document prints 6.8685).
pub fn eq5_reference() -> Reference {
    eq5_reference_with(C_EQ3)
}

/// `∫∫ eq5_as_printed` over [`DOMAIN_2D`] (≈ 4.5229, not the printed 6.8685).
pub fn eq5_as_printed_reference() -> Reference {
    eq5_reference_with(C_EQ5_PRINTED)
}
