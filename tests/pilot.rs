//! `--estimator auto` (`hemi::pilot`): the pilot picks the estimator that needs
//! less work to the same error, its variance figure is the variance it claims
//! to be, and the choice is deterministic and renders exactly what a named
//! estimator renders.

mod common;

use common::prepared;
use hemi::cpu::kernel::{trace_path, Estimator, RayCounts};
use hemi::pilot::{
    choose_estimator_seeded, pilot_pixels, EstimatorChoice, PILOT_PIXELS, PILOT_SPP,
};
use hemi::render::{kernel_params, render, NoProgress, PreparedScene, RenderSettings};
use hemi::scene::{builtin, Scene};
use hemi::specialize::{SkipSet, Specialization};

fn settings() -> RenderSettings {
    RenderSettings {
        width: 64,
        height: 64,
        spp: 4,
        max_depth: 8,
        ..RenderSettings::default()
    }
}

/// The Cornell box with its light lifted 20 mm above the ceiling, still facing
/// down, and the sky on through the open front: every shadow ray to the light
/// is blocked by the ceiling, so NEE pays for shadow rays that never carry light.
fn cornell_with_a_hidden_light() -> Scene {
    let mut scene = builtin::cornell_box();
    let emissive: Vec<bool> = scene
        .materials
        .iter()
        .map(|m| m.emission != [0.0; 3])
        .collect();
    let mut lifted = vec![false; scene.positions.len()];
    for (t, idx) in scene.indices.iter().enumerate() {
        if emissive[scene.tri_material[t] as usize] {
            for &i in idx {
                lifted[i as usize] = true;
            }
        }
    }
    let ceiling = scene
        .positions
        .iter()
        .zip(&lifted)
        .filter(|(_, &l)| !l)
        .map(|(p, _)| p[1])
        .fold(f32::MIN, f32::max);
    for (p, _) in scene.positions.iter_mut().zip(&lifted).filter(|(_, &l)| l) {
        p[1] = ceiling + 0.02 * (ceiling.abs() + 1.0);
    }
    scene
}

#[test]
fn auto_picks_nee_for_the_cornell_box_small_light() {
    let ps = prepared(builtin::cornell_box());
    let (_, report) = render(&ps, &settings(), &mut NoProgress).unwrap();
    let pilot = report.estimator_pilot.expect("auto reports its pilot");
    println!("{}", pilot.text());
    assert_eq!(report.estimator, Estimator::Nee);
    assert_eq!(pilot.chosen, Estimator::Nee);
    let [nee, naive] = [&pilot.candidates[0], &pilot.candidates[1]];
    assert_eq!(
        (nee.estimator, naive.estimator),
        (Estimator::Nee, Estimator::Naive)
    );
    // Far from a tie: a 0.6% light is what NEE is for.
    assert!(naive.work > 1.5 * nee.work, "{pilot:?}");
    assert!(nee.rel_variance < naive.rel_variance);
    assert!(nee.rays_per_sample > naive.rays_per_sample);
    assert_eq!(pilot.pixels, PILOT_PIXELS.min(64 * 64));
    assert_eq!(pilot.spp, 2 * PILOT_SPP);
    assert!(report.seconds.pilot > 0.0);
}

#[test]
fn auto_picks_naive_when_every_shadow_ray_is_blocked() {
    let ps = prepared(cornell_with_a_hidden_light());
    let s = RenderSettings {
        sky: Some([1.0; 3]),
        ..settings()
    };
    let (_, report) = render(&ps, &s, &mut NoProgress).unwrap();
    let pilot = report.estimator_pilot.expect("auto reports its pilot");
    println!("{}", pilot.text());
    assert_eq!(ps.lights.len(), 2, "the light is still a light");
    let [nee, naive] = [&pilot.candidates[0], &pilot.candidates[1]];
    // Not vacuous: NEE does trace shadow rays here, and they buy nothing.
    assert!(
        nee.rays_per_sample > naive.rays_per_sample * 1.3,
        "{pilot:?}"
    );
    let ratio = nee.rel_variance / naive.rel_variance;
    assert!((0.8..1.25).contains(&ratio), "{pilot:?}");
    assert_eq!(report.estimator, Estimator::Naive, "{pilot:?}");
}

#[test]
fn no_pilot_where_there_is_nothing_to_choose() {
    // No emitters: the sky lights the scene and NEE has nothing to sample.
    let ps = prepared(builtin::furnace_cube(0.5, 0.0));
    let (_, report) = render(
        &ps,
        &RenderSettings {
            sky: Some([1.0; 3]),
            ..settings()
        },
        &mut NoProgress,
    )
    .unwrap();
    let pilot = report.estimator_pilot.expect("auto says why");
    assert_eq!(report.estimator, Estimator::Naive);
    assert_eq!((pilot.pixels, pilot.candidates.len()), (0, 0));
    // A named estimator has no pilot at all.
    let ps = prepared(builtin::cornell_box());
    for (choice, e) in [
        (EstimatorChoice::Naive, Estimator::Naive),
        (EstimatorChoice::Nee, Estimator::Nee),
    ] {
        let s = RenderSettings {
            estimator: choice,
            ..settings()
        };
        let (_, report) = render(&ps, &s, &mut NoProgress).unwrap();
        assert_eq!(report.estimator, e);
        assert!(report.estimator_pilot.is_none());
        assert_eq!(report.seconds.pilot, 0.0);
    }
}

#[test]
fn the_choice_and_the_image_do_not_depend_on_the_thread_count() {
    for scene in [builtin::cornell_box(), cornell_with_a_hidden_light()] {
        let ps = prepared(scene);
        let run = |threads| {
            let s = RenderSettings {
                threads: Some(threads),
                sky: Some([0.5; 3]),
                ..settings()
            };
            render(&ps, &s, &mut NoProgress).unwrap()
        };
        let (a, ra) = run(1);
        let (b, rb) = run(2);
        let (pa, pb) = (ra.estimator_pilot.unwrap(), rb.estimator_pilot.unwrap());
        assert_eq!(pa.chosen, pb.chosen);
        for (x, y) in pa.candidates.iter().zip(&pb.candidates) {
            assert_eq!(x.rel_variance.to_bits(), y.rel_variance.to_bits());
            assert_eq!(x.rays_per_sample.to_bits(), y.rays_per_sample.to_bits());
        }
        assert_eq!(a.sum, b.sum);
    }
}

#[test]
fn the_choice_does_not_depend_on_the_render_seed() {
    // ToyCar-like near ties flipped with the seed when the pilot took its
    // seeds from the render's; now the pilot's figures are the same bits.
    let ps = prepared(cornell_with_a_hidden_light());
    let figures = |seed| {
        let s = RenderSettings {
            seed,
            sky: Some([1.0; 3]),
            ..settings()
        };
        let p = render(&ps, &s, &mut NoProgress)
            .unwrap()
            .1
            .estimator_pilot
            .unwrap();
        (
            p.chosen,
            p.candidates
                .iter()
                .map(|c| c.work.to_bits())
                .collect::<Vec<_>>(),
        )
    };
    let first = figures(0);
    for seed in [1, 7, 0xdead_beef] {
        assert_eq!(figures(seed), first, "seed {seed}");
    }
}

#[test]
fn auto_renders_the_same_bytes_as_the_estimator_it_chose() {
    for scene in [builtin::cornell_box(), cornell_with_a_hidden_light()] {
        let ps = prepared(scene);
        let s = RenderSettings {
            sky: Some([0.5; 3]),
            ..settings()
        };
        let (auto, report) = render(&ps, &s, &mut NoProgress).unwrap();
        let named = RenderSettings {
            estimator: report.estimator.into(),
            ..s
        };
        let (direct, _) = render(&ps, &named, &mut NoProgress).unwrap();
        assert_eq!(auto.sum, direct.sum);
        assert_eq!(auto.sum_sq, direct.sum_sq);
    }
}

/// The pilot's figure for each estimator, averaged over eight render seeds,
/// against the spread of many independent `PILOT_SPP`-sample estimates of
/// every pilot pixel (32 seeds, the unbiased sample variance, weighted by
/// NEE's 32-seed mean): a pilot that reused one seed twice would report zero,
/// one that averaged the wrong count would be off by that factor, one whose
/// weights divided fireflies by their own square would report a tenth
/// (measured: a per-pixel mean as `m` gave 0.10 for naive). The pilot's median
/// `m` is below the mean for right-skewed estimates, so its weights run high:
/// measured ratios 1.22 (NEE) and 0.98 (naive) on a 1024-pixel pilot, 1.37
/// and about 1 on this test's 256 pixels; the seeds are fixed, so the figures
/// are too.
#[test]
fn the_pilot_variance_is_the_variance_of_a_pilot_spp_estimate() {
    let ps: PreparedScene = prepared(builtin::cornell_box());
    let s = RenderSettings {
        spp: 1,
        ..settings()
    };
    const PILOTS: u32 = 8;
    let mut pilot_mean = [0.0f64; 2];
    let base = kernel_params(
        &ps,
        &RenderSettings {
            estimator: EstimatorChoice::Nee,
            ..s.clone()
        },
    );
    for seed in 0..PILOTS {
        let (_, pilot) =
            choose_estimator_seeded(&ps, &base, EstimatorChoice::Auto, SkipSet::ALL, seed);
        let pilot = pilot.unwrap();
        for (m, c) in pilot_mean.iter_mut().zip(&pilot.candidates) {
            *m += c.rel_variance / PILOTS as f64;
        }
    }
    // Per pixel and estimator, SEEDS independent PILOT_SPP-sample estimates.
    const SEEDS: u32 = 32;
    let pixels = pilot_pixels(s.width, s.height, PILOT_PIXELS);
    let estimates = |estimator: Estimator| -> Vec<Vec<glam::DVec3>> {
        let mut p = kernel_params(
            &ps,
            &RenderSettings {
                estimator: estimator.into(),
                ..s.clone()
            },
        );
        p.spec = Specialization::for_scene(&ps, &p, SkipSet::ALL);
        pixels
            .iter()
            .map(|&(x, y)| {
                (0..SEEDS)
                    .map(|k| {
                        let q = hemi::cpu::kernel::KernelParams {
                            seed: 1000 + k,
                            ..p
                        };
                        let mut c = RayCounts::default();
                        (0..PILOT_SPP).fold(glam::DVec3::ZERO, |acc, i| {
                            acc + trace_path(&ps, &q, x, y, i, &mut c).as_dvec3()
                        }) / PILOT_SPP as f64
                    })
                    .collect()
            })
            .collect()
    };
    let (nee, naive) = (estimates(Estimator::Nee), estimates(Estimator::Naive));
    // The relative weight from NEE's 128-sample mean: NEE has no fireflies
    // from hitting the light, and both estimators have the same mean.
    let weight: Vec<glam::DVec3> = nee
        .iter()
        .map(|e| {
            let m = e.iter().sum::<glam::DVec3>() / SEEDS as f64;
            1.0 / (m * m + 0.01)
        })
        .collect();
    for (k, (estimator, est)) in [(Estimator::Nee, &nee), (Estimator::Naive, &naive)]
        .into_iter()
        .enumerate()
    {
        let spread = est
            .iter()
            .zip(&weight)
            .map(|(e, w)| {
                let m = e.iter().sum::<glam::DVec3>() / SEEDS as f64;
                let var =
                    e.iter().map(|x| (*x - m) * (*x - m)).sum::<glam::DVec3>() / (SEEDS - 1) as f64;
                (var * *w).element_sum() / 3.0
            })
            .sum::<f64>()
            / pixels.len() as f64;
        let ratio = pilot_mean[k] / spread;
        println!(
            "{estimator:?}: pilot {:.4e} (mean of {PILOTS}), spread over {SEEDS} seeds {spread:.4e}, ratio {ratio:.3}",
            pilot_mean[k]
        );
        assert!((0.75..1.5).contains(&ratio), "{estimator:?}: ratio {ratio}");
    }
}
