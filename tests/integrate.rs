//! Tests of `hemi::integrate`: references, estimators, pdfs, statistics and the report.
//!
//! Every random check uses fixed seeds, so the outcomes are deterministic; the
//! thresholds are chosen so that a correct implementation would fail a check
//! with the stated small probability had the seed been drawn at random.

use hemi::integrate::estimators::{self as est, EstimatorError, Interval};
use hemi::integrate::functions::{self, Reference};
use hemi::integrate::pdf::{
    check_support, Pdf1, Pdf2, SeventyThirty, Tabulated1, Tabulated2, UniformPdf, UniformPdf2,
};
use hemi::integrate::report::{self, Config};
use hemi::integrate::stats::{normal_quantile, SampleStats};
use hemi::sampling::rng::SeqRng;
use hemi::sampling::Distribution1D;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

const D: Interval = functions::DOMAIN;

fn eq3_ref() -> f64 {
    functions::eq3_reference().value
}

fn eq5_ref() -> f64 {
    functions::eq5_reference().value
}

/// `runs` independent estimates, one stream each.
fn runs<E: FnMut(&mut SeqRng) -> f64>(runs: u32, seed: u32, mut e: E) -> SampleStats {
    let mut s = SampleStats::new();
    for r in 0..runs {
        let mut rng = SeqRng::new(r, seed);
        s.push(e(&mut rng));
    }
    s
}

/// Upper-tail p-value of Pearson's statistic for `observed` counts against `expected` probabilities.
fn chi_square_p(observed: &[u64], expected: &[f64]) -> f64 {
    let total: u64 = observed.iter().sum();
    let mut stat = 0.0;
    let mut dof = 0usize;
    for (&o, &p) in observed.iter().zip(expected) {
        if p > 0.0 {
            let e = p * total as f64;
            stat += (o as f64 - e).powi(2) / e;
            dof += 1;
        } else {
            assert_eq!(o, 0, "a cell of probability zero was sampled");
        }
    }
    1.0 - ChiSquared::new((dof - 1) as f64).unwrap().cdf(stat)
}

/// Least-squares slope of ln(y) against ln(x).
fn loglog_slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = pts.iter().map(|&(x, y)| (x.ln(), y.ln())).unzip();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

// ---------------------------------------------------------------- references

#[test]
fn references_reproduce_the_printed_values_with_small_error_bounds() {
    let r3 = functions::eq3_reference();
    let r5 = functions::eq5_reference();
    // At least 7 significant digits: bounds well below 1e-7 relative.
    assert!(r3.error_bound < 1e-10, "{r3:?}");
    assert!(r5.error_bound < 1e-10, "{r5:?}");
    // The document prints 3.12970 and 6.8685: agreement to the printed digits.
    assert!((r3.value - 3.12970).abs() < 5e-6, "{r3:?}");
    assert!((r5.value - 6.8685).abs() < 5e-5, "{r5:?}");
    // Equation 5 as printed (sin(x²/6)) does not give 6.8685.
    let p = functions::eq5_as_printed_reference();
    assert!((p.value - 6.8685).abs() > 1.0, "{p:?}");
}

/// Integrates `∏|h|` by Romberg on each kink-free piece: an independent method.
fn romberg_abs(factors: &[&dyn Fn(f64) -> f64]) -> (f64, f64) {
    let pts = functions::breakpoints(factors, D.lo, D.hi, functions::KINK_SCAN);
    let f = |x: f64| factors.iter().map(|h| h(x).abs()).product::<f64>();
    pts.windows(2).fold((0.0, 0.0), |(v, e), w| {
        let (rv, re) = functions::romberg(&f, w[0], w[1], 16);
        (v + rv, e + re)
    })
}

#[test]
fn references_agree_with_an_independent_rule_within_their_bounds() {
    let h3 = |x: f64| functions::inner(x, functions::C_EQ3);
    let (v, e) = romberg_abs(&[&h3]);
    let r3 = functions::eq3_reference();
    assert!(
        (v - r3.value).abs() <= r3.error_bound + e + 1e-13,
        "romberg {v} ± {e} vs {r3:?}"
    );

    let cx = |x: f64| (2.3 * x).cos();
    let sy = |y: f64| (1.1 * y).sin();
    let (vx, ex) = romberg_abs(&[&h3, &cx]);
    let (vy, ey) = romberg_abs(&[&sy]);
    let r5 = functions::eq5_reference();
    let rom = functions::product(
        Reference {
            value: vx,
            error_bound: ex,
        },
        Reference {
            value: vy,
            error_bound: ey,
        },
    );
    assert!(
        (rom.value - r5.value).abs() <= r5.error_bound + rom.error_bound + 1e-13,
        "{rom:?} vs {r5:?}"
    );
}

#[test]
fn kink_search_finds_every_root_at_a_ten_times_finer_scan() {
    let h3 = |x: f64| functions::inner(x, functions::C_EQ3);
    let coarse = functions::sign_changes(&h3, D.lo, D.hi, functions::KINK_SCAN);
    let fine = functions::sign_changes(&h3, D.lo, D.hi, 10 * functions::KINK_SCAN);
    assert_eq!(coarse.len(), fine.len());
    assert_eq!(
        coarse.len(),
        3,
        "eq3 changes sign three times on the domain: {coarse:?}"
    );
    for (a, b) in coarse.iter().zip(&fine) {
        assert!((a - b).abs() < 1e-14 && h3(*a).abs() < 1e-14);
    }
}

#[test]
fn the_separable_eq5_reference_matches_a_direct_2d_rule() {
    // The 2D midpoint rule on 1500² cells: its error shrinks like h², from 0.043
    // at 20² to about 0.043·(20/1500)² ≈ 8e-6; 1e-4 leaves a wide margin yet
    // would catch a wrong separation (the printed reading differs by 2.3).
    let v = est::riemann_midpoint_2d(functions::eq5, functions::DOMAIN_2D, 1500);
    assert!((v - eq5_ref()).abs() < 1e-4, "{v} vs {}", eq5_ref());
}

// ------------------------------------------------------ Riemann sums

#[test]
fn midpoint_reading_reproduces_the_printed_riemann_errors() {
    let err = |n| (est::riemann_midpoint(functions::eq3, D, n) - eq3_ref()).abs();
    // "for n = 50, the error is ~2·10⁻³. At n = 100, the error is ~3·10⁻⁴";
    // "for n = 200, the average error of the Riemann sum is 0.0002".
    assert!((1.5e-3..2.5e-3).contains(&err(50)), "{}", err(50));
    assert!((2.5e-4..3.5e-4).contains(&err(100)), "{}", err(100));
    assert!((1.5e-4..2.5e-4).contains(&err(200)), "{}", err(200));
    // The left sum does not give the n = 100 number.
    let left100 = (est::riemann_left(functions::eq3, D, 100) - eq3_ref()).abs();
    assert!(left100 > 1e-3, "{left100}");
    // 2D at n = 400 (20×20): "the error of the Riemann sum is 0.043".
    let e2 = (est::riemann_midpoint_2d(functions::eq5, functions::DOMAIN_2D, 20) - eq5_ref()).abs();
    assert!((0.0425..0.0435).contains(&e2), "{e2}");
}

#[test]
fn riemann_sums_converge() {
    let mid = (est::riemann_midpoint(functions::eq3, D, 1 << 14) - eq3_ref()).abs();
    let left = (est::riemann_left(functions::eq3, D, 1 << 14) - eq3_ref()).abs();
    // Midpoint error is O(h²) (≈ 2e-4 at n = 200, so ≈ 4e-8 at 16384); left is O(h).
    assert!(mid < 1e-6, "{mid}");
    assert!(left < 1e-3, "{left}");
}

// ------------------------------------------------------ unbiasedness

/// |z| < 4: a two-sided normal tail of 6.3e-5 per check, for a mean of
/// 4000 runs (many more than needed for the central limit theorem to hold).
const Z_MAX: f64 = 4.0;
const RUNS: u32 = 4000;

fn assert_unbiased(name: &str, s: SampleStats, reference: f64) {
    let z = s.z_score(reference).unwrap();
    assert!(
        z.abs() < Z_MAX,
        "{name}: mean {} ± {} vs {reference}, z = {z}",
        s.mean(),
        s.std_error().unwrap()
    );
}

#[test]
fn every_1d_estimator_is_unbiased() {
    let r = eq3_ref();
    let f = functions::eq3;
    let tab = Tabulated1::from_function(D, 32, 0.01, f).unwrap();
    assert_unbiased(
        "mc_uniform",
        runs(RUNS, 11, |g| est::mc_uniform(f, D, 16, g)),
        r,
    );
    assert_unbiased(
        "stratified S=8",
        runs(RUNS, 12, |g| est::mc_stratified(f, D, 16, 8, g).unwrap()),
        r,
    );
    assert_unbiased(
        "stratified S=n",
        runs(RUNS, 13, |g| est::mc_stratified(f, D, 16, 16, g).unwrap()),
        r,
    );
    assert_unbiased(
        "importance uniform",
        runs(RUNS, 14, |g| est::mc_importance(f, &UniformPdf(D), 16, g)),
        r,
    );
    assert_unbiased(
        "importance 70/30",
        runs(RUNS, 15, |g| {
            est::mc_importance(f, &SeventyThirty(D), 16, g)
        }),
        r,
    );
    assert_unbiased(
        "importance tabulated",
        runs(RUNS, 16, |g| est::mc_importance(f, &tab, 16, g)),
        r,
    );
}

#[test]
fn every_2d_estimator_is_unbiased() {
    let r = eq5_ref();
    let (f, d) = (functions::eq5, functions::DOMAIN_2D);
    let tab = Tabulated2::from_function(d, 16, 16, 0.01, f).unwrap();
    assert_unbiased(
        "mc_uniform_2d",
        runs(RUNS, 21, |g| est::mc_uniform_2d(f, d, 64, g)),
        r,
    );
    assert_unbiased(
        "stratified 4x4",
        runs(RUNS, 22, |g| {
            est::mc_stratified_2d(f, d, 64, 16, g).unwrap()
        }),
        r,
    );
    assert_unbiased(
        "stratified 8x8",
        runs(RUNS, 23, |g| {
            est::mc_stratified_2d(f, d, 64, 64, g).unwrap()
        }),
        r,
    );
    assert_unbiased(
        "importance uniform 2d",
        runs(RUNS, 24, |g| {
            est::mc_importance_2d(f, &UniformPdf2(d), 64, g)
        }),
        r,
    );
    assert_unbiased(
        "importance tabulated 2d",
        runs(RUNS, 25, |g| est::mc_importance_2d(f, &tab, 64, g)),
        r,
    );
}

#[test]
fn stratified_estimators_reject_bad_counts() {
    let mut g = SeqRng::new(0, 0);
    assert_eq!(
        est::mc_stratified(functions::eq3, D, 10, 4, &mut g),
        Err(EstimatorError::NotMultiple { n: 10, strata: 4 })
    );
    assert_eq!(
        est::mc_stratified_2d(functions::eq5, functions::DOMAIN_2D, 16, 8, &mut g),
        Err(EstimatorError::NotSquare { strata: 8 })
    );
    assert_eq!(
        est::mc_stratified(functions::eq3, D, 0, 1, &mut g),
        Err(EstimatorError::NoSamples)
    );
}

// ------------------------------------------------------ convergence rates

/// Mean |error| over 2000 runs at n = 16·2^k, k = 0..6.
fn error_curve<E: Fn(usize, &mut SeqRng) -> f64>(seed: u32, e: E) -> Vec<(f64, f64)> {
    let r = eq3_ref();
    (0..7)
        .map(|k| {
            let n = 16usize << k;
            let s = runs(2000, seed + k as u32, |g| (e(n, g) - r).abs());
            (n as f64, s.mean())
        })
        .collect()
}

#[test]
fn uniform_mc_error_falls_as_inverse_square_root_of_n() {
    let pts = error_curve(100, |n, g| est::mc_uniform(functions::eq3, D, n, g));
    let slope = loglog_slope(&pts);
    // Each mean |error| over 2000 runs has a relative standard error of
    // √(π/2 − 1)/√2000 ≈ 1.7 %, i.e. 0.017 in ln; over 7 points spaced ln 2
    // apart, Σ(x − x̄)² = 28·(ln 2)² ≈ 13.5, so the slope's standard error is
    // ≈ 0.017/√13.5 ≈ 0.005. ±0.05 is ten of them.
    assert!((slope + 0.5).abs() < 0.05, "slope {slope}, points {pts:?}");
}

#[test]
fn stratified_mc_error_falls_faster_on_a_smooth_1d_function() {
    let uni = error_curve(200, |n, g| est::mc_uniform(functions::eq3, D, n, g));
    let strat = error_curve(300, |n, g| {
        est::mc_stratified(functions::eq3, D, n, n, g).unwrap()
    });
    let slope = loglog_slope(&strat);
    // One sample per stratum on a Lipschitz function: the variance per stratum
    // is O(h²), so the error falls as n^-1.5. Requiring < −1.2 is far beyond
    // the noise (slope s.e. ≈ 0.005, as above) and far from uniform's −0.5.
    assert!(slope < -1.2, "stratified slope {slope}, {strat:?}");
    for (u, s) in uni.iter().zip(&strat) {
        assert!(s.1 < u.1, "stratified {s:?} not better than uniform {u:?}");
    }
}

// ------------------------------------------------------ importance sampling

/// Variance of the single-sample estimator f(X)/p(X) over 100 000 draws.
fn one_sample_variance<P: Pdf1>(pdf: &P, seed: u32) -> f64 {
    let mut g = SeqRng::new(0, seed);
    let mut s = SampleStats::new();
    for _ in 0..100_000 {
        s.push(est::mc_importance(functions::eq3, pdf, 1, &mut g));
    }
    s.variance().unwrap()
}

#[test]
fn a_pdf_close_to_f_beats_the_uniform_pdf() {
    let tab = Tabulated1::from_function(D, 32, 0.01, functions::eq3).unwrap();
    let v_uni = one_sample_variance(&UniformPdf(D), 31);
    let v_tab = one_sample_variance(&tab, 32);
    // With 100 000 draws each variance is known to within a few percent
    // (relative s.e. ≈ √(κ − 1)/√N, below 2 % for these bounded ratios), so a
    // required factor of 4 cannot come from noise; a pdf ∝ |f| on 32 bins
    // leaves only the within-bin variation of f.
    assert!(v_tab * 4.0 < v_uni, "tabulated {v_tab} vs uniform {v_uni}");

    // The same in 2D, compared through mean |error| over 2000 runs at n = 64
    // (each mean known to ≈ 1.7 %; a factor of 2 is required).
    let (f, d) = (functions::eq5, functions::DOMAIN_2D);
    let tab2 = Tabulated2::from_function(d, 16, 16, 0.01, f).unwrap();
    let r5 = eq5_ref();
    let e_uni = runs(2000, 33, |g| {
        (est::mc_importance_2d(f, &UniformPdf2(d), 64, g) - r5).abs()
    })
    .mean();
    let e_tab = runs(2000, 34, |g| {
        (est::mc_importance_2d(f, &tab2, 64, g) - r5).abs()
    })
    .mean();
    assert!(e_tab * 2.0 < e_uni, "tabulated {e_tab} vs uniform {e_uni}");
}

#[test]
fn a_pdf_that_is_zero_where_f_is_not_is_rejected_and_shown_biased() {
    // Zero on [−2.5, 0), where eq3 is far from zero.
    let half = Tabulated1::from_weights(D, &[0.0, 1.0]).unwrap();
    let err = check_support(functions::eq3, &half, 1000).unwrap_err();
    assert!(err.x < 0.0 && err.fx > 0.0, "{err:?}");
    // Every valid pdf here passes the same check.
    check_support(functions::eq3, &SeventyThirty(D), 1000).unwrap();
    check_support(
        functions::eq3,
        &Tabulated1::from_function(D, 32, 0.01, functions::eq3).unwrap(),
        1000,
    )
    .unwrap();

    // The estimator converges to ∫ over the support only.
    let s = runs(RUNS, 41, |g| {
        est::mc_importance(functions::eq3, &half, 64, g)
    });
    let h = |x: f64| functions::inner(x, functions::C_EQ3);
    let right_half = functions::integrate_abs_product(&[&h], 0.0, D.hi).value;
    assert_unbiased("support-only integral", s, right_half);
    // And is off the full integral by far more than noise (|z| > 100).
    let z = s.z_score(eq3_ref()).unwrap();
    assert!(z < -100.0, "z = {z}");
}

// ------------------------------------------------------ sampling: chi-square

/// p > 1e-4: a correct sampler fails a fixed-seed check with probability 1e-4.
const P_MIN: f64 = 1e-4;

#[test]
fn tabulated_1d_sampler_passes_chi_square_on_bins_and_inside_bins() {
    let tab = Tabulated1::from_function(D, 32, 0.01, functions::eq3).unwrap();
    // 128 cells, four per bin: tests the bin choice (CDF search) and the
    // uniform position within the bin.
    let cells = 128;
    let mut counts = vec![0u64; cells];
    let mut g = SeqRng::new(0, 51);
    for _ in 0..400_000 {
        let (x, p) = tab.sample(&mut g);
        assert!(D.contains(x));
        assert_eq!(p, tab.density(x));
        let c = (((x - D.lo) / D.width() * cells as f64) as usize).min(cells - 1);
        counts[c] += 1;
    }
    let w = D.width() / cells as f64;
    let expected: Vec<f64> = (0..cells)
        .map(|c| tab.density(D.at((c as f64 + 0.5) / cells as f64)) * w)
        .collect();
    assert!((expected.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    let p = chi_square_p(&counts, &expected);
    assert!(p > P_MIN, "p = {p}");
}

#[test]
fn tabulated_2d_sampler_passes_chi_square() {
    let d = functions::DOMAIN_2D;
    let tab = Tabulated2::from_function(d, 16, 16, 0.01, functions::eq5).unwrap();
    let mut counts = vec![0u64; 256];
    let mut g = SeqRng::new(0, 52);
    for _ in 0..500_000 {
        let ([x, y], p) = tab.sample(&mut g);
        assert_eq!(p, tab.density([x, y]));
        let i = (((x - d.x.lo) / d.x.width() * 16.0) as usize).min(15);
        let j = (((y - d.y.lo) / d.y.width() * 16.0) as usize).min(15);
        counts[j * 16 + i] += 1;
    }
    let area = d.area() / 256.0;
    let expected: Vec<f64> = (0..256)
        .map(|k| tab.cell_density(k % 16, k / 16) * area)
        .collect();
    assert!((expected.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    let p = chi_square_p(&counts, &expected);
    assert!(p > P_MIN, "p = {p}");
}

#[test]
fn seventy_thirty_pdf_integrates_to_one_and_passes_chi_square() {
    let pdf = SeventyThirty(D);
    let mut counts = vec![0u64; 10];
    let mut g = SeqRng::new(0, 53);
    for _ in 0..200_000 {
        let (x, p) = pdf.sample(&mut g);
        assert_eq!(p, pdf.density(x));
        counts[(((x - D.lo) / D.width() * 10.0) as usize).min(9)] += 1;
    }
    let expected: Vec<f64> = (0..10).map(|c| if c < 5 { 0.14 } else { 0.06 }).collect();
    let p = chi_square_p(&counts, &expected);
    assert!(p > P_MIN, "p = {p}");
    // ∫p = 1.4·½ + 0.6·½ = 1, evaluated by the midpoint rule on the density.
    let integral = est::riemann_midpoint(|x| pdf.density(x), D, 1000);
    assert!((integral - 1.0).abs() < 1e-12);
}

#[test]
fn light_picking_reproduces_the_seed_example() {
    let l = report::lights_example(1_000_000, 7);
    assert!((l.sum - 8.39).abs() < 1e-12);
    // The printed CDF: ≈ 0.1 %, ≈ 60 %, ≈ 93 %, 100 %.
    assert!((l.cdf[0] - 0.001).abs() < 0.0005 && (l.cdf[1] - 0.60).abs() < 0.005);
    assert!((l.cdf[2] - 0.93).abs() < 0.005 && (l.cdf[3] - 1.0).abs() < 1e-12);
    // Sampled frequencies: chi-square on the counts against the pdf.
    let counts: Vec<u64> = l
        .frequencies
        .iter()
        .map(|f| (f * l.picks as f64).round() as u64)
        .collect();
    let p = chi_square_p(&counts, &l.pdf);
    assert!(p > P_MIN, "p = {p}, {l:?}");
    let p_report = 1.0 - ChiSquared::new(3.0).unwrap().cdf(l.chi_square);
    assert!((p - p_report).abs() < 1e-9);
    // The loop as printed stops at index 0 unless r < cdf[0], then runs past the end.
    assert!(l.literal_loop_frequencies[0] > 0.998);
    assert!((l.literal_loop_frequencies[4] - l.cdf[0]).abs() < 2e-4);
    assert!(l.literal_loop_frequencies[1..4].iter().all(|&f| f == 0.0));
}

#[test]
fn distribution_find_is_the_bin_r_falls_in() {
    // With the seed's inclusive CDF c[i] = Σ_{j≤i} p_j, the right pick is the
    // first i with c[i] > r; Distribution1D stores the exclusive CDF and takes
    // the last entry ≤ r, the same index. Zero-weight bins are never picked,
    // even at r exactly on a CDF value (where "first c[i] ≥ r" would pick an empty bin at r = 0).
    let weights = [0.0f32, 1.0, 0.0, 2.0, 0.0, 0.01, 5.02, 0.0];
    let dist = Distribution1D::new(&weights).unwrap();
    let inclusive: Vec<f32> = dist.cdf[1..].to_vec();
    let reference = |r: f32| inclusive.iter().position(|&c| c > r).unwrap();
    let mut rs: Vec<f32> = (0..10_000).map(|k| k as f32 / 10_000.0).collect();
    rs.extend(dist.cdf.iter().copied().filter(|&c| c < 1.0));
    rs.push(1.0 - f32::EPSILON / 2.0);
    for r in rs {
        let i = dist.find(r);
        assert_eq!(i, reference(r), "r = {r}");
        assert!(weights[i] > 0.0, "r = {r} picked empty bin {i}");
    }
}

// ------------------------------------------------------ statistics

#[test]
fn sample_stats_mean_variance_and_interval() {
    let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
    let s = SampleStats::from_slice(&xs);
    assert_eq!(s.count(), 8);
    assert!((s.mean() - 5.0).abs() < 1e-15);
    assert!((s.variance().unwrap() - 32.0 / 7.0).abs() < 1e-14);
    assert!((s.std_error().unwrap() - (32.0f64 / 7.0 / 8.0).sqrt()).abs() < 1e-14);
    let (lo, hi) = s.confidence_interval(0.95).unwrap();
    let z = Normal::new(0.0, 1.0).unwrap().inverse_cdf(0.975);
    assert!((hi - lo - 2.0 * z * s.std_error().unwrap()).abs() < 1e-8);
    assert!(SampleStats::from_slice(&[1.0]).variance().is_none());
    // Merging two halves equals one pass.
    let mut a = SampleStats::from_slice(&xs[..3]);
    a.merge(&SampleStats::from_slice(&xs[3..]));
    assert!(
        (a.mean() - s.mean()).abs() < 1e-14
            && (a.variance().unwrap() - s.variance().unwrap()).abs() < 1e-13
    );
    for p in [1e-6, 0.01, 0.3, 0.5, 0.9, 0.975, 0.999_99] {
        let want = Normal::new(0.0, 1.0).unwrap().inverse_cdf(p);
        assert!(
            (normal_quantile(p) - want).abs() < 1e-8 * want.abs().max(1.0),
            "p = {p}"
        );
    }
}

#[test]
fn confidence_interval_covers_the_reference_at_its_level() {
    // 2000 independent 95 % intervals of mc_uniform at n = 64: coverage is
    // Binomial(2000, 0.95), s.d. 0.49 %; 0.95 ± 0.02 is four of them.
    let r = eq3_ref();
    let mut covered = 0;
    for k in 0..2000u32 {
        let mut g = SeqRng::new(k, 61);
        let mut s = SampleStats::new();
        for _ in 0..64 {
            s.push(functions::eq3(D.at(g.next_f64())) * D.width());
        }
        let (lo, hi) = s.confidence_interval(0.95).unwrap();
        covered += (lo <= r && r <= hi) as u32;
    }
    let c = covered as f64 / 2000.0;
    assert!((c - 0.95).abs() < 0.02, "coverage {c}");
}

#[test]
fn standard_deviation_is_not_the_mean_absolute_deviation() {
    // The document: "σ = E[|X − E(X)|]". For a fair die σ = √(35/12) ≈ 1.708
    // (its printed 1.71) but E|X − 3.5| = 1.5.
    let die = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let sigma = (die.iter().map(|x: &f64| (x - 3.5).powi(2)).sum::<f64>() / 6.0).sqrt();
    let mad = die.iter().map(|x: &f64| (x - 3.5).abs()).sum::<f64>() / 6.0;
    assert!((sigma - 1.7078).abs() < 1e-4 && (mad - 1.5).abs() < 1e-12);
}

// ------------------------------------------------------ report

#[test]
fn report_json_has_the_documented_shape_and_the_plot_is_written() {
    let cfg = Config {
        runs: 16,
        seed: 3,
        light_picks: 10_000,
    };
    let rep = report::build(&cfg);
    let v: serde_json::Value = serde_json::to_value(&rep).unwrap();
    for f in ["eq3", "eq5"] {
        assert!(v["functions"][f]["reference"].as_f64().unwrap() > 3.0);
    }
    let rows = v["rows"].as_array().unwrap();
    let methods = [
        "riemann_midpoint",
        "riemann_left",
        "mc_uniform",
        "mc_stratified",
        "mc_importance",
    ];
    for m in methods {
        for f in ["eq3", "eq5"] {
            assert!(
                rows.iter().any(|r| r["method"] == m && r["function"] == f),
                "{m} {f}"
            );
        }
    }
    for r in rows {
        assert!(methods.contains(&r["method"].as_str().unwrap()));
        assert_eq!(
            r.get("strata").is_some(),
            r["method"] == "mc_stratified",
            "{r}"
        );
        assert_eq!(
            r.get("pdf").is_some(),
            r["method"] == "mc_importance",
            "{r}"
        );
        assert!(r["n"].as_u64().unwrap() > 0 && r["runs"].as_u64().unwrap() > 0);
        assert!(r["mean_abs_error"].as_f64().unwrap().is_finite());
    }
    // The document's sample counts are all present.
    for (f, m, n, s) in [
        ("eq3", "mc_stratified", 200, 8),
        ("eq3", "mc_stratified", 200, 20),
        ("eq3", "mc_stratified", 200, 200),
    ] {
        assert!(rows
            .iter()
            .any(|r| r["function"] == f && r["method"] == m && r["n"] == n && r["strata"] == s));
    }
    assert!(rows
        .iter()
        .any(|r| r["function"] == "eq5" && r["n"] == 400 && r["method"] == "riemann_midpoint"));

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("errors.png");
    report::write_plot(&rep, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
    let table = report::format_table(&rep);
    assert!(table.contains("mc_stratified S=200") && table.contains("Importance sampling lights"));
}
