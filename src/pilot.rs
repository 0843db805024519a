//! `--estimator auto`: a short pilot render picks the estimator per scene.
//!
//! Next-event estimation is the seed's algorithm and usually the efficient one
//! (a small light that bounces rarely find), but not always: under a sky,
//! which NEE does not sample, with emitters that are mostly hidden (ToyCar's
//! 88,837 emissive triangles, 96 % of whose shadow rays are blocked), its
//! shadow rays cost time and buy little, and the naive estimator reaches the
//! same error sooner (BENCHMARKS.md). Both are unbiased, so the choice changes
//! only how fast the image converges.
//!
//! What the pilot measures, for each candidate with the specialisation a
//! render with it would use ([`Specialization::choose`]):
//! * `rel_variance`: the variance of a [`PILOT_SPP`]-sample pixel estimate,
//!   relative as in the bench's relMSE (`/(m² + 0.01)`, `m` the median of the
//!   pixel's pilot estimates, see `figures`), averaged over up to
//!   [`PILOT_PIXELS`] pixels on a regular grid over the image, whatever the
//!   render's spp (a choice that changed with spp would mix estimators along
//!   one convergence curve). Each pixel is rendered twice with two pilot
//!   seeds; for two independent estimates `A`, `B` of one mean, `(A − B)²/2`
//!   is an unbiased estimate of the variance of either. Independent seeds are
//!   independent scrambles of the Sobol sampler, so the estimate includes what
//!   stratification buys.
//! * `rays_per_sample`: camera, bounce and shadow rays per sample.
//!
//! The candidate with the smaller `rel_variance × rays_per_sample`, the work
//! to reach a given error, is chosen — the naive one only when its saving is
//! at least [`NAIVE_EVIDENCE_Z`] standard errors above zero over the pixels
//! (NEE, the seed's estimator, otherwise: EmissiveStrengthTest at 48×32 is
//! firefly-dominated, and its bare comparison flipped between 748 and 1014
//! pilot pixels).
//!
//! Rays, not seconds, are the cost because they are deterministic: the
//! choice, and so the image, depends only on the scene and the settings,
//! never on the machine's load or the thread count. Traversal is most of a
//! sample's time, so the two mostly agree (`seconds_per_sample` is reported
//! beside them), though rays flatter NEE: on ToyCar NEE traces 1.24× the rays
//! of the naive estimator per sample and takes 1.6–1.7× the time, because its
//! shadow rays cross the car and its light pick searches a CDF of 88,837
//! lights. The first candidate's `seconds_per_sample` also pays for cold
//! caches.
//!
//! The pilot has a fixed seed of its own ([`PILOT_SEED`]), not the render's:
//! the choice is the same for every `--seed`, so it is not random with
//! respect to the samples the image averages. It runs on the CPU kernel for
//! every backend (its figures are properties of the estimator, not of the
//! device) and costs up to 2 × 8,192 samples, whatever the render's length:
//! for a tiny render (64×64 at 1 spp) it is most of the time, and
//! `--estimator nee` skips it.

use crate::cpu::kernel::{path_kernel, Estimator, KernelParams, RayCounts};
use crate::render::PreparedScene;
use crate::sampling::rng::pcg4d;
use crate::specialize::{FeatureSet, SkipSet, Specialization};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Most pixels the pilot renders (a regular grid over the image).
pub const PILOT_PIXELS: u32 = 1024;
/// The evidence the naive estimator needs: its per-pixel saving in work at
/// least this many standard errors above zero (one-sided, p ≈ 0.001).
pub const NAIVE_EVIDENCE_Z: f64 = 3.0;
/// Samples per pixel and pilot seed.
pub const PILOT_SPP: u32 = 4;
/// Mixed into the pilot seed to make the two seeds of its estimates.
const PILOT_TAG: u32 = 0x9e37_79b9;
/// The pilot's seed: fixed, not the render's `--seed`, so that renders of one
/// scene with one set of settings choose the same estimator whatever their
/// seeds, and `--seed` changes only the noise. (Two renders compared with a
/// per-pixel test, as the stress suite's as-loaded vs rescaled models are,
/// must not run different estimators; ToyCar without a sky is a near tie,
/// NEE 1.28× ahead, and flipped with the seed.)
pub const PILOT_SEED: u32 = 0x5eed_0001;

/// What `--estimator` asks for: one estimator, or the pilot's choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorChoice {
    /// The pilot picks naive or NEE for this scene.
    Auto,
    Naive,
    Nee,
    /// NEE and bounces combined by the power heuristic (never the pilot's choice).
    Mis,
}

impl From<Estimator> for EstimatorChoice {
    fn from(e: Estimator) -> EstimatorChoice {
        match e {
            Estimator::Naive => EstimatorChoice::Naive,
            Estimator::Nee => EstimatorChoice::Nee,
            Estimator::Mis => EstimatorChoice::Mis,
        }
    }
}

impl EstimatorChoice {
    pub const fn name(self) -> &'static str {
        match self {
            EstimatorChoice::Auto => "auto",
            EstimatorChoice::Naive => "naive",
            EstimatorChoice::Nee => "nee",
            EstimatorChoice::Mis => "mis",
        }
    }
}

/// One candidate's pilot figures.
#[derive(Clone, Debug, Serialize)]
pub struct PilotCandidate {
    pub estimator: Estimator,
    /// Mean relative variance of a [`PILOT_SPP`]-sample pixel estimate.
    pub rel_variance: f64,
    pub rays_per_sample: f64,
    /// `rel_variance × rays_per_sample`: the work to a given error (lower is better).
    pub work: f64,
    /// Measured, for comparison only (the choice does not use it).
    pub seconds_per_sample: f64,
}

/// How `--estimator auto` chose.
#[derive(Clone, Debug, Serialize)]
pub struct PilotReport {
    pub chosen: Estimator,
    pub reason: String,
    /// Standard errors by which the naive estimator's saving exceeds zero
    /// (0 where no pilot ran); it is chosen above [`NAIVE_EVIDENCE_Z`].
    pub evidence_z: f64,
    /// Pixels rendered per candidate (0 when no pilot was needed).
    pub pixels: u32,
    /// Samples per pixel per candidate (two seeds × [`PILOT_SPP`]).
    pub spp: u32,
    pub candidates: Vec<PilotCandidate>,
    pub seconds: f64,
}

impl PilotReport {
    /// The `--explain` lines.
    pub fn text(&self) -> String {
        let mut s = format!("estimator: auto -> {:?} ({})\n", self.chosen, self.reason);
        for c in &self.candidates {
            s += &format!(
                "  {:<6} rel. variance {:.3e} x {:.2} rays/sample = work {:.3e}  ({:.2} us/sample)\n",
                format!("{:?}", c.estimator),
                c.rel_variance,
                c.rays_per_sample,
                c.work,
                c.seconds_per_sample * 1e6
            );
        }
        if self.pixels > 0 {
            s += &format!(
                "  pilot: {} pixels x {} spp per candidate, {:.1} ms\n",
                self.pixels,
                self.spp,
                self.seconds * 1e3
            );
        }
        s
    }
}

/// The pilot grid: the centres of `nx × ny ≤ max_pixels` equal cells with
/// the image's aspect ratio (every pixel of an image that small).
pub fn pilot_pixels(width: u32, height: u32, max_pixels: u32) -> Vec<(u32, u32)> {
    let p = max_pixels.max(1) as u64;
    let (w, h) = (width as u64, height as u64);
    let (nx, ny) = if w * h <= p {
        (w, h)
    } else {
        let nx = ((p as f64 * w as f64 / h as f64).sqrt().round() as u64).clamp(1, w.min(p));
        (nx, (p / nx).clamp(1, h))
    };
    // Cell centres: distinct, because there are no more cells than pixels per axis.
    let centre = |i: u64, n: u64, len: u64| ((2 * i + 1) * len / (2 * n)) as u32;
    (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (centre(i, nx, w), centre(j, ny, h))))
        .collect()
}

/// The two seeds of a pilot with `seed`.
fn pilot_seeds(seed: u32) -> [u32; 2] {
    let h = pcg4d([seed, PILOT_TAG, 0, 0]);
    [h[0], h[1]]
}

/// One candidate's pilot render: per pixel the two seeds' means, and the rays.
struct CandidateRun {
    estimator: Estimator,
    means: Vec<[DVec3; 2]>,
    rays: u64,
    seconds: f64,
}

/// Renders the pilot pixels with `p` (its estimator and specialisation fixed).
fn run_candidate(
    ps: &PreparedScene,
    p: &KernelParams,
    pixels: &[(u32, u32)],
    pilot_seed: u32,
) -> CandidateRun {
    let kernel = path_kernel(p.spec);
    let seeds = pilot_seeds(pilot_seed);
    let start = Instant::now();
    let per_pixel: Vec<([DVec3; 2], u64)> = pixels
        .par_iter()
        .map(|&(x, y)| {
            let mut counts = RayCounts::default();
            let means = seeds.map(|seed| {
                let p_seed = KernelParams { seed, ..*p };
                let (mut sum, mut n) = (Vec3::ZERO, 0u32);
                for sample in 0..PILOT_SPP {
                    let l = kernel(ps, &p_seed, x, y, sample, &mut counts);
                    // Non-finite samples are dropped, as the accumulator does.
                    if l.is_finite() {
                        sum += l;
                        n += 1;
                    }
                }
                sum.as_dvec3() / n.max(1) as f64
            });
            (means, counts.total())
        })
        .collect();
    CandidateRun {
        estimator: p.estimator,
        rays: per_pixel.iter().map(|r| r.1).sum(),
        means: per_pixel.into_iter().map(|r| r.0).collect(),
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// The candidates' figures. Each pixel's relative weight `1/(m² + 0.01)`
/// takes `m` as the median of the pixel's pilot estimates (both seeds of every
/// candidate, all unbiased for the same value), per channel, and both
/// candidates share it. Not their mean: a naive estimate that hits a small
/// light is a firefly, and with the mean the firefly divides its own square
/// away (on the Cornell box the naive estimator's variance came out at a
/// tenth of its spread over 32 seeds; the mean capped at twice the median, at
/// half). The median of right-skewed estimates sits below their mean, so its
/// weights run high instead: NEE's figure there is 1.2–1.4× its spread, the
/// naive one's 1.0× — an error towards the estimator with fireflies being
/// seen as noisy, which is what they are.
fn figures(runs: &[CandidateRun]) -> (Vec<PilotCandidate>, Vec<Vec<f64>>) {
    let pixels = runs[0].means.len();
    let weight: Vec<DVec3> = (0..pixels)
        .map(|i| {
            let estimates: Vec<DVec3> = runs.iter().flat_map(|r| r.means[i]).collect();
            let m = DVec3::from_array(std::array::from_fn(|c| {
                median(estimates.iter().map(|e| e[c]).collect())
            }));
            DVec3::ONE / (m * m + DVec3::splat(0.01))
        })
        .collect();
    let samples = (pixels as u64 * 2 * PILOT_SPP as u64).max(1) as f64;
    // Per pixel, per candidate: the relative variance of its estimate.
    let per_pixel: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| {
            r.means
                .iter()
                .zip(&weight)
                .map(|([a, b], w)| {
                    // For two independent estimates of one mean, E[(A − B)²/2] = Var.
                    let d = *a - *b;
                    (d * d * 0.5 * *w).element_sum() / 3.0
                })
                .collect()
        })
        .collect();
    let candidates = runs
        .iter()
        .zip(&per_pixel)
        .map(|(r, v)| {
            // Summed in pixel order: the same figures for any thread count.
            let rel_variance = v.iter().sum::<f64>() / pixels.max(1) as f64;
            let rays_per_sample = r.rays as f64 / samples;
            PilotCandidate {
                estimator: r.estimator,
                rel_variance,
                rays_per_sample,
                work: rel_variance * rays_per_sample,
                seconds_per_sample: r.seconds / samples,
            }
        })
        .collect();
    (candidates, per_pixel)
}

/// How many standard errors the naive estimator's saving in work is above
/// zero: the per-pixel differences `work_NEE − work_naive` (each pixel's
/// relative variance × the candidate's rays per sample), their mean over
/// their standard error. Both candidates render the same pixels with the same
/// seeds, so much of the two variances' noise is shared and cancels here.
fn naive_evidence(candidates: &[PilotCandidate], per_pixel: &[Vec<f64>]) -> f64 {
    let (nee, naive) = (&candidates[0], &candidates[1]);
    let d: Vec<f64> = per_pixel[0]
        .iter()
        .zip(&per_pixel[1])
        .map(|(v_nee, v_naive)| v_nee * nee.rays_per_sample - v_naive * naive.rays_per_sample)
        .collect();
    let n = d.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    let se = (var / n).sqrt();
    if se > 0.0 {
        mean / se
    } else if mean > 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// The median of `v` (the mean of the two middle values for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => 0.0,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Resolves `choice` for a render of `ps` with `base` (whose `estimator` and
/// `spec` are ignored): a named estimator as it is, `Auto` by the pilot (see
/// the module docs). `allowed` is the render's `--skips`. Runs on the current
/// rayon pool.
pub fn choose_estimator(
    ps: &PreparedScene,
    base: &KernelParams,
    choice: EstimatorChoice,
    allowed: SkipSet,
) -> (Estimator, Option<PilotReport>) {
    choose_estimator_seeded(ps, base, choice, allowed, PILOT_SEED)
}

/// [`choose_estimator`] with another pilot seed than [`PILOT_SEED`]: for
/// studying the pilot's own noise (`tests/pilot.rs` averages over seeds).
pub fn choose_estimator_seeded(
    ps: &PreparedScene,
    base: &KernelParams,
    choice: EstimatorChoice,
    allowed: SkipSet,
    pilot_seed: u32,
) -> (Estimator, Option<PilotReport>) {
    let trivial = |chosen: Estimator, reason: &str| {
        let report = PilotReport {
            chosen,
            reason: reason.into(),
            evidence_z: 0.0,
            pixels: 0,
            spp: 0,
            candidates: Vec::new(),
            seconds: 0.0,
        };
        (chosen, Some(report))
    };
    match choice {
        EstimatorChoice::Naive => return (Estimator::Naive, None),
        EstimatorChoice::Nee => return (Estimator::Nee, None),
        EstimatorChoice::Mis => return (Estimator::Mis, None),
        EstimatorChoice::Auto if ps.lights.is_empty() => {
            return trivial(Estimator::Naive, "no emitters: NEE has no light to sample");
        }
        EstimatorChoice::Auto if base.max_depth <= 1 => {
            return trivial(
                Estimator::Naive,
                "--max-depth 1: only emitters seen directly, no vertex to light",
            );
        }
        EstimatorChoice::Auto => {}
    }
    let start = Instant::now();
    let features = FeatureSet::analyse(ps, base);
    let pixels = pilot_pixels(base.width, base.height, PILOT_PIXELS);
    let runs: Vec<CandidateRun> = [Estimator::Nee, Estimator::Naive]
        .into_iter()
        .map(|estimator| {
            let mut p = KernelParams {
                estimator,
                spec: Specialization::GENERAL,
                ..*base
            };
            p.spec = Specialization::choose(&features, &p, allowed);
            run_candidate(ps, &p, &pixels, pilot_seed)
        })
        .collect();
    let (candidates, per_pixel) = figures(&runs);
    let evidence_z = naive_evidence(&candidates, &per_pixel);
    let (nee, naive) = (&candidates[0], &candidates[1]);
    // NEE is the seed's estimator and the default; the pilot leaves it only
    // on evidence, so that a noisy pilot (fireflies in a few pixels) does not
    // flip the choice with the image size.
    let (chosen, reason) = if evidence_z > NAIVE_EVIDENCE_Z {
        (
            Estimator::Naive,
            format!(
                "the naive estimator needs {:.2}x less work than NEE to the same error (z = {evidence_z:.1})",
                nee.work / naive.work.max(f64::MIN_POSITIVE)
            ),
        )
    } else if naive.work < nee.work {
        (
            Estimator::Nee,
            format!(
                "the naive estimator looks {:.2}x cheaper, but within the pilot's noise (z = {evidence_z:.1} < {NAIVE_EVIDENCE_Z}): NEE",
                nee.work / naive.work.max(f64::MIN_POSITIVE)
            ),
        )
    } else if nee.work > 0.0 {
        (
            Estimator::Nee,
            format!(
                "NEE needs {:.2}x less work than the naive estimator to the same error",
                naive.work / nee.work
            ),
        )
    } else {
        (Estimator::Nee, "no difference seen: NEE".into())
    };
    let report = PilotReport {
        chosen,
        reason,
        evidence_z,
        pixels: pixels.len() as u32,
        spp: 2 * PILOT_SPP,
        candidates,
        seconds: start.elapsed().as_secs_f64(),
    };
    (chosen, Some(report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pilot_grid_is_in_bounds_distinct_bounded_and_spread() {
        for (w, h) in [
            (1, 1),
            (7, 3),
            (32, 32),
            (33, 31),
            (64, 64),
            (256, 256),
            (1920, 1080),
            (4000, 7),
        ] {
            let px = pilot_pixels(w, h, PILOT_PIXELS);
            assert!(
                !px.is_empty() && px.len() <= PILOT_PIXELS as usize,
                "{w}x{h}"
            );
            assert!(px.iter().all(|&(x, y)| x < w && y < h), "{w}x{h}");
            let mut sorted = px.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), px.len(), "{w}x{h}: repeated pixels");
            if w * h <= PILOT_PIXELS {
                assert_eq!(px.len() as u32, w * h, "{w}x{h}: every pixel");
            } else if w >= 16 && h >= 16 {
                // At least a quarter of the budget, reaching into every quadrant.
                assert!(px.len() as u32 >= PILOT_PIXELS / 4, "{w}x{h}: {}", px.len());
                for (qx, qy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    assert!(
                        px.iter()
                            .any(|&(x, y)| (2 * x >= w) == (qx == 1) && (2 * y >= h) == (qy == 1)),
                        "{w}x{h}: quadrant {qx},{qy} empty"
                    );
                }
            }
        }
    }

    #[test]
    fn the_two_pilot_seeds_differ_from_each_other_and_the_pilot_seed() {
        for seed in [PILOT_SEED, 0, 1, 2, 0x7e7e_7e7e, u32::MAX] {
            let [a, b] = pilot_seeds(seed);
            assert!(a != b && a != seed && b != seed, "{seed}");
        }
    }
}
