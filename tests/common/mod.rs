//! Helpers shared by the integration tests: rendering through the library API
//! and the statistical tests that decide whether two renders agree.
#![allow(dead_code)]

pub mod gltf;

use hemi::accum::Accumulator;
use hemi::render::{render, NoProgress, PreparedScene, RenderSettings};
use hemi::scene::Scene;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

pub fn render_acc(ps: &PreparedScene, settings: &RenderSettings) -> Accumulator {
    render(ps, settings, &mut NoProgress).expect("render").0
}

pub fn prepared(scene: Scene) -> PreparedScene {
    PreparedScene::new(scene)
}

/// Upper-tail p-value of a chi-square statistic with `df` degrees of freedom.
pub fn chi2_p(stat: f64, df: usize) -> f64 {
    1.0 - ChiSquared::new(df as f64).unwrap().cdf(stat)
}

/// Pearson's chi-square test of observed counts against expected probabilities.
/// Cells with expected count below 5 are pooled into one, as is standard.
/// Returns (statistic, degrees of freedom, p-value).
pub fn chi2_test(observed: &[u64], expected_prob: &[f64]) -> (f64, usize, f64) {
    let n: u64 = observed.iter().sum();
    let (mut stat, mut cells) = (0.0, 0usize);
    let (mut pool_o, mut pool_e) = (0.0, 0.0);
    for (&o, &p) in observed.iter().zip(expected_prob) {
        let e = p * n as f64;
        if e < 5.0 {
            pool_o += o as f64;
            pool_e += e;
            if e == 0.0 && o > 0 {
                // An outcome with probability zero happened: fail outright.
                return (f64::INFINITY, 1, 0.0);
            }
            continue;
        }
        stat += (o as f64 - e).powi(2) / e;
        cells += 1;
    }
    if pool_e >= 5.0 {
        stat += (pool_o - pool_e).powi(2) / pool_e;
        cells += 1;
    }
    let df = cells.saturating_sub(1).max(1);
    (stat, df, chi2_p(stat, df))
}

/// The relative difference allowed between the means of two renders of a
/// pixel whose every sample is the same value: the renderers compute each
/// sample in f32 (the CPU and GPU kernels differ by an ulp or two through
/// FMA contraction and GLSL's built-ins), and a bias would be far larger.
pub const DETERMINISTIC_PIXEL_TOLERANCE: f64 = 1e-5;

/// Per-pixel, per-channel z-tests of a render against a reference of the same
/// estimator with many more samples. Under the null hypothesis both have the same
/// per-sample variance, so it is estimated from both samples pooled: a low-spp
/// render's own variance estimate is correlated with its mean (path-tracing
/// samples are strongly right-skewed: a dark pixel that drew no rare bright path
/// also reports a tiny variance), which makes Welch's t far too heavy-tailed,
/// while the pooled estimate is dominated by the many reference samples and
/// still grows when the low-spp render did draw a rare bright path.
/// Returns the smallest two-sided p-value, the Šidák-corrected threshold for
/// family-wise significance `alpha` over every test made, and the worst pixel.
/// Pixels whose samples are all equal (a lit wall seen directly, the black
/// background) are not tested for noise but for equal means, to
/// [`DETERMINISTIC_PIXEL_TOLERANCE`]: their variance is rounding, and a z-score
/// over it would call an f32 ulp a bias.
pub fn pixel_z_min_p(test: &Accumulator, reference: &Accumulator, alpha: f64) -> (f64, f64, usize) {
    let (nt, nr) = (test.spp as f64, reference.spp as f64);
    let normal = Normal::new(0.0, 1.0).unwrap();
    let mut min_p: f64 = 1.0;
    let (mut tests, mut worst) = (0usize, 0usize);
    for i in 0..test.sum.len() {
        for c in 0..3 {
            let (mt, mr) = (test.sum[i][c] / nt, reference.sum[i][c] / nr);
            let var = ((nt - 1.0) * test.sample_variance(i, c)
                + (nr - 1.0) * reference.sample_variance(i, c))
                / (nt + nr - 2.0);
            let scale = mt.abs().max(mr.abs());
            // Below 1e-6 relative, the spread is summation rounding (the f64
            // sum of squares cancels to ~1e-8 relative at a few thousand spp).
            if var.sqrt() <= 1e-6 * scale {
                if (mt - mr).abs() > DETERMINISTIC_PIXEL_TOLERANCE * scale {
                    return (0.0, alpha, i);
                }
                continue;
            }
            tests += 1;
            let z = (mt - mr) / (var * (1.0 / nt + 1.0 / nr)).sqrt();
            let p = 2.0 * (1.0 - normal.cdf(z.abs()));
            if p < min_p {
                min_p = p;
                worst = i;
            }
        }
    }
    let threshold = 1.0 - (1.0 - alpha).powf(1.0 / tests.max(1) as f64);
    (min_p, threshold, worst)
}

/// z-score of the difference between two image means.
pub fn mean_z(a: &Accumulator, b: &Accumulator) -> f64 {
    let (ma, sa) = a.image_mean();
    let (mb, sb) = b.image_mean();
    (ma - mb) / (sa * sa + sb * sb).sqrt()
}

/// The names in `dir`, sorted: to check that a failed command left nothing behind.
pub fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Runs the `hemi` binary with `env` added. `RUST_BACKTRACE=1`, so that a
/// panic, should there be one, prints a backtrace the checks reject.
pub fn hemi_with(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_hemi"));
    c.args(args).env("RUST_BACKTRACE", "1");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run hemi")
}

pub fn hemi(args: &[&str]) -> std::process::Output {
    hemi_with(args, &[])
}

pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
