//! hemi against Mitsuba 3 on the exported scene: the converged images must
//! agree pixel by pixel. It takes minutes on 2 cores, so it runs only with
//! `HEMI_MITSUBA_TEST=1` (`make test-mitsuba`, which installs the Mitsuba venv
//! first). Otherwise, or without the venv, each test prints a SKIPPED line
//! with the reason on the terminal (written past the test harness's output
//! capture, so `make test` shows it) and passes.
//!
//! The statistic per pixel and channel is Welch's t: hemi's variance of the
//! mean from its per-pixel sum of squares (4096 or 16384 spp), Mitsuba's from
//! `PASSES` independent renders (seeds) of `PASS_SPP` spp each, degrees of
//! freedom by Welch–Satterthwaite (Mitsuba's side has only `PASSES − 1`,
//! so a normal z would reject far too often). The smallest two-sided p-value
//! must exceed the Šidák threshold for a family-wise α = 0.01 over all
//! pixels and channels. Block means (8×8 pixels) and the image mean get the
//! same test: they are far more sensitive to a small global mismatch (a
//! scale, a missing bounce) than single pixels. A negative control shows the
//! test can fail: hemi with `max_depth 2` (direct light only) against the
//! same Mitsuba images must be rejected.

mod common;

use hemi::bench::mitsuba::{self, ExportOptions, MitsubaPeer};
use hemi::pilot::EstimatorChoice;
use hemi::render::{render, NoProgress, PreparedScene, RenderSettings};
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::io::Write;

const SIZE: u32 = 64;
const PASSES: usize = 16;
const PASS_SPP: u32 = 256;
const ALPHA: f64 = 0.01;
const BLOCK: u32 = 8;

/// Written to the process's stderr (fd 2) directly, so the test harness does
/// not capture it and `cargo test` shows it, pass or fail.
fn say(msg: &str) {
    match std::fs::OpenOptions::new().append(true).open("/dev/stderr") {
        Ok(mut f) => {
            let _ = writeln!(f, "{msg}");
        }
        Err(_) => eprintln!("{msg}"),
    }
}

/// Per-pixel-channel means and variances of the mean.
struct Estimate {
    mean: Vec<f64>,
    var: Vec<f64>,
    /// Degrees of freedom of `var`.
    dof: f64,
}

impl Estimate {
    /// Means over `b × b` blocks (and the variances of those means).
    fn blocks(&self, w: u32, h: u32, b: u32) -> Estimate {
        let (bw, bh) = (w / b, h / b);
        let mut mean = vec![0.0; (bw * bh * 3) as usize];
        let mut var = vec![0.0; mean.len()];
        let k = (b * b) as f64;
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let i = ((y * w + x) * 3 + c) as usize;
                    let o = (((y / b) * bw + x / b) * 3 + c) as usize;
                    mean[o] += self.mean[i] / k;
                    var[o] += self.var[i] / (k * k);
                }
            }
        }
        Estimate {
            mean,
            var,
            dof: self.dof,
        }
    }

    fn whole(&self) -> Estimate {
        let n = self.mean.len() as f64;
        Estimate {
            mean: vec![self.mean.iter().sum::<f64>() / n],
            var: vec![self.var.iter().sum::<f64>() / (n * n)],
            dof: self.dof,
        }
    }
}

/// Smallest two-sided Welch p-value, its index, and the Šidák threshold.
fn welch_min_p(a: &Estimate, b: &Estimate) -> (f64, usize, f64) {
    let mut min_p: f64 = 1.0;
    let mut worst = 0;
    for i in 0..a.mean.len() {
        let v = a.var[i] + b.var[i];
        if v == 0.0 {
            assert_eq!(
                a.mean[i], b.mean[i],
                "zero variance, different means at {i}"
            );
            continue;
        }
        let t = (a.mean[i] - b.mean[i]) / v.sqrt();
        let dof = v * v / (a.var[i].powi(2) / a.dof + b.var[i].powi(2) / b.dof);
        let dist = StudentsT::new(0.0, 1.0, dof.max(1.0)).unwrap();
        let p = 2.0 * (1.0 - dist.cdf(t.abs()));
        if p < min_p {
            min_p = p;
            worst = i;
        }
    }
    let thr = 1.0 - (1.0 - ALPHA).powf(1.0 / a.mean.len() as f64);
    (min_p, worst, thr)
}

fn hemi_estimate(
    ps: &PreparedScene,
    sky: Option<[f32; 3]>,
    max_depth: u32,
    spp: u32,
    estimator: EstimatorChoice,
) -> Estimate {
    let s = RenderSettings {
        width: SIZE,
        height: SIZE,
        spp,
        seed: 11,
        max_depth,
        sky,
        estimator,
        ..RenderSettings::default()
    };
    let (acc, _) = render(ps, &s, &mut NoProgress).unwrap();
    let mut mean = Vec::new();
    let mut var = Vec::new();
    for i in 0..acc.sum.len() {
        for c in 0..3 {
            mean.push(acc.sum[i][c] / acc.spp as f64);
            var.push(acc.variance_of_mean(i, c));
        }
    }
    Estimate {
        mean,
        var,
        dof: acc.spp as f64 - 1.0,
    }
}

/// `spec` (`builtin:NAME` or a path under the sample models) under `sky`
/// (`None`: hemi's default rule), hemi at `hemi_spp` with `estimator`.
fn compare(spec: &str, sky: Option<[f32; 3]>, hemi_spp: u32, estimator: EstimatorChoice) {
    if std::env::var("HEMI_MITSUBA_TEST").as_deref() != Ok("1") {
        say(&format!(
            "SKIPPED: hemi vs Mitsuba 3 on {spec}: takes minutes; run `make test-mitsuba` (or set HEMI_MITSUBA_TEST=1)"
        ));
        return;
    }
    let Ok((python, script)) = mitsuba::locate(None) else {
        say(&format!(
            "SKIPPED: hemi vs Mitsuba 3 on {spec}: no .venv-mitsuba (run `bash scripts/setup-mitsuba.sh` or `make test-mitsuba`)"
        ));
        return;
    };
    let path = match spec.strip_prefix("builtin:") {
        Some(_) => spec.to_string(),
        None => common::gltf::sample(spec).display().to_string(),
    };
    let scene = hemi::scene::load(&path, &Default::default()).unwrap();
    let ps = PreparedScene::new(scene);
    let dir = tempfile::tempdir().unwrap();
    let settings = RenderSettings {
        sky,
        ..RenderSettings::default()
    };
    let export = mitsuba::export(
        &ps.scene,
        dir.path(),
        &ExportOptions {
            width: SIZE,
            height: SIZE,
            spp: PASS_SPP,
            max_depth: settings.max_depth,
            sky: settings.effective_sky(&ps.scene),
            sampler: Default::default(),
        },
    )
    .unwrap();
    let mut peer = MitsubaPeer::start(&python, &script, &export.xml, "llvm_ad_rgb", 0).unwrap();
    let n = (SIZE * SIZE * 3) as usize;
    let (mut sum, mut sum_sq) = (vec![0.0f64; n], vec![0.0f64; n]);
    for k in 0..PASSES {
        let (w, h, px, _) = peer.render(PASS_SPP, 100 + k as u32).unwrap();
        assert_eq!((w, h), (SIZE, SIZE));
        for (i, p) in px.iter().enumerate() {
            for c in 0..3 {
                let v = p[c] as f64;
                sum[i * 3 + c] += v;
                sum_sq[i * 3 + c] += v * v;
            }
        }
    }
    drop(peer);
    let k = PASSES as f64;
    let mitsuba = Estimate {
        mean: sum.iter().map(|s| s / k).collect(),
        var: sum
            .iter()
            .zip(&sum_sq)
            .map(|(s, q)| ((q - s * s / k) / (k - 1.0)).max(0.0) / k)
            .collect(),
        dof: k - 1.0,
    };
    let hemi = hemi_estimate(&ps, sky, settings.max_depth, hemi_spp, estimator);

    let (p_px, worst, thr_px) = welch_min_p(&hemi, &mitsuba);
    let (hb, mb) = (
        hemi.blocks(SIZE, SIZE, BLOCK),
        mitsuba.blocks(SIZE, SIZE, BLOCK),
    );
    let (p_blk, worst_blk, thr_blk) = welch_min_p(&hb, &mb);
    let (hw, mw) = (hemi.whole(), mitsuba.whole());
    let (p_mean, _, _) = welch_min_p(&hw, &mw);
    say(&format!(
        "hemi vs Mitsuba 3 on {spec} ({SIZE}x{SIZE}, hemi {} {hemi_spp} spp, Mitsuba {PASSES}x{PASS_SPP} spp): \
         image mean {:.5} ± {:.5} vs {:.5} ± {:.5} (p = {p_mean:.3}); \
         min pixel p = {p_px:.2e} (threshold {thr_px:.2e}, pixel {}); \
         min {BLOCK}x{BLOCK}-block p = {p_blk:.2e} (threshold {thr_blk:.2e})",
        estimator.name(),
        hw.mean[0],
        hw.var[0].sqrt(),
        mw.mean[0],
        mw.var[0].sqrt(),
        worst / 3
    ));
    // Entry `i` (pixel or block `i / 3`, channel `i % 3`) of both estimates.
    let both = |i: usize, h: &Estimate, m: &Estimate| {
        format!(
            "{} channel {}: hemi {} ± {}, Mitsuba {} ± {}",
            i / 3,
            i % 3,
            h.mean[i],
            h.var[i].sqrt(),
            m.mean[i],
            m.var[i].sqrt()
        )
    };
    assert!(
        p_px > thr_px,
        "{spec}: pixel {} differs (p = {p_px:e})",
        both(worst, &hemi, &mitsuba)
    );
    assert!(
        p_blk > thr_blk,
        "{spec}: block {} differs (p = {p_blk:e})",
        both(worst_blk, &hb, &mb)
    );
    assert!(
        p_mean > ALPHA,
        "{spec}: image means differ (p = {p_mean:e})"
    );

    // Negative control: direct light only must be told apart.
    let direct = hemi_estimate(&ps, sky, 2, 256, estimator);
    let (p_dir, _, thr) = welch_min_p(
        &direct.blocks(SIZE, SIZE, BLOCK),
        &mitsuba.blocks(SIZE, SIZE, BLOCK),
    );
    say(&format!(
        "  negative control (hemi max_depth 2 vs Mitsuba 64): min block p = {p_dir:.2e} (must be < {thr:.2e})"
    ));
    assert!(
        p_dir < thr,
        "{spec}: the test cannot tell direct light from full transport"
    );
}

#[test]
fn cornell_box_agrees_with_mitsuba() {
    compare("builtin:cornell", None, 4096, EstimatorChoice::Auto);
}

/// A textured model under a sky, 0.1 units across: before the export scaled
/// the scene up (`mitsuba::export_scale`), Mitsuba's absolute ray offsets
/// leaked light through its creases and its image mean came out 0.2 % high.
#[test]
fn toycar_under_a_sky_agrees_with_mitsuba() {
    compare(
        "ToyCar/glTF/ToyCar.gltf",
        Some([1.0; 3]),
        4096,
        EstimatorChoice::Auto,
    );
}

/// hemi with MIS here: the double-sided panel hangs 1.2 mm in front of the
/// back wall and lights it through the gap, where NEE alone has a heavy
/// `1/d²` tail. Its sample variance then understates the spread of its pixel
/// and block means, so a z-test against it fails at random (4 runs of 6 at
/// 16,384 spp; BENCHMARKS.md); with MIS the bounces take those paths over and
/// the variance is finite and well estimated, as it is on Mitsuba's side.
#[test]
fn cornell_multilight_agrees_with_mitsuba() {
    compare(
        "builtin:cornell-multilight",
        None,
        4096,
        EstimatorChoice::Mis,
    );
}
