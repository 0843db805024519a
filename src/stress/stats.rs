//! The statistics that decide whether two renders agree (the library twin of
//! `tests/common`'s helpers, which `tests/stress.rs` checks this against).

use crate::accum::Accumulator;
use crate::integrate::stats::normal_quantile;

/// The two-sided critical `|z|` for family-wise significance `alpha` over `m`
/// tests, Šidák-corrected: each test gets `1 − (1 − alpha)^(1/m)`. Exact for
/// independent tests and conservative for positively correlated normal ones
/// (Šidák's inequality), such as several renders compared with one reference.
pub fn sidak_critical_z(alpha: f64, m: usize) -> f64 {
    let per_test = -(((1.0 - alpha).ln()) / m.max(1) as f64).exp_m1();
    -normal_quantile(per_test / 2.0)
}

/// The largest per-pixel, per-channel `|z|` of `test` against `reference`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelZ {
    pub max_abs_z: f64,
    /// Pixel-channel pairs tested (those with non-zero pooled variance).
    pub tests: usize,
    pub worst_pixel: usize,
    /// A pixel with zero variance in both renders whose means differ: the
    /// renders cannot be the same distribution (`max_abs_z` is then ∞).
    pub exact_mismatch: bool,
}

/// Per-pixel, per-channel z-tests of `test` against `reference`, independent
/// renders of the same scene. The per-sample variance is pooled over both, as
/// in `tests/common::pixel_z_min_p` (whose comment says why: a low-spp render's
/// own variance estimate is correlated with its mean).
pub fn pixel_z(test: &Accumulator, reference: &Accumulator) -> PixelZ {
    assert_eq!(test.sum.len(), reference.sum.len(), "image sizes differ");
    let (nt, nr) = (test.spp as f64, reference.spp as f64);
    let mut out = PixelZ {
        max_abs_z: 0.0,
        tests: 0,
        worst_pixel: 0,
        exact_mismatch: false,
    };
    for i in 0..test.sum.len() {
        for c in 0..3 {
            let (mt, mr) = (test.sum[i][c] / nt, reference.sum[i][c] / nr);
            let var = ((nt - 1.0) * test.sample_variance(i, c)
                + (nr - 1.0) * reference.sample_variance(i, c))
                / (nt + nr - 2.0);
            if !(var > 0.0) {
                if (mt - mr).abs() > 1e-6 * mr.abs().max(1e-30) {
                    out.exact_mismatch = true;
                    out.max_abs_z = f64::INFINITY;
                    out.worst_pixel = i;
                }
                continue;
            }
            out.tests += 1;
            let z = ((mt - mr) / (var * (1.0 / nt + 1.0 / nr)).sqrt()).abs();
            if !(z <= out.max_abs_z) {
                out.max_abs_z = z;
                out.worst_pixel = i;
            }
        }
    }
    out
}

/// z-score of the difference of two independent renders' image means.
pub fn mean_z(a: &Accumulator, b: &Accumulator) -> f64 {
    let (ma, sa) = a.image_mean();
    let (mb, sb) = b.image_mean();
    (ma - mb) / (sa * sa + sb * sb).sqrt()
}

/// z-score of a render's image mean against a known value.
pub fn mean_z_against(a: &Accumulator, expected: f64) -> f64 {
    let (m, s) = a.image_mean();
    (m - expected) / s
}
