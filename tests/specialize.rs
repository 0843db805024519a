//! Scene-driven specialisation (`hemi::specialize`): no skip may change the answer.
//!
//! For each skip, on a scene where it applies (the test first checks that the
//! analysis does choose it there, so no case passes vacuously): the general
//! kernel (`--skips none`) and the kernel with only that skip render with
//! different seeds and must agree by the pooled per-pixel z-test (Šidák,
//! α = 1e-3 per family) on every backend: the CPU, Vulkan with the software
//! BVH, and Vulkan ray query (lavapipe here; with `CI` set a missing device
//! fails). On the CPU, where both kernels are compiled from one source by one
//! compiler, the same seed must also give the same bytes. The per-sample skips
//! must also show in the ray counts (fewer shadow or bounce rays), so a skip
//! that never fires cannot pass. Finally, every skip at once against none.

mod common;

use common::{pixel_z_min_p, prepared};
use hemi::accum::Accumulator;
use hemi::bench::skips;
use hemi::cpu::kernel::Estimator;
use hemi::render::{
    kernel_params, render, Accel, Backend, NoProgress, PreparedScene, RenderReport, RenderSettings,
};
use hemi::scene::{builtin, LoadOptions, Scene};
use hemi::specialize::{applies, FeatureSet, Skip, SkipSet};

/// A case of `hemi::bench::skips` at the tests' size.
fn case(skip: Skip) -> (Scene, RenderSettings) {
    let (scene, s) = skips::case(skip);
    (scene, with_test_size(s))
}

fn with_test_size(s: RenderSettings) -> RenderSettings {
    RenderSettings {
        width: 32,
        height: 32,
        spp: 64,
        ..s
    }
}

fn settings() -> RenderSettings {
    with_test_size(RenderSettings {
        max_depth: 8,
        ..RenderSettings::default()
    })
}

/// The backends to check on, each with its settings; `None` where it is not
/// available (printed; a failure under CI, whose machine has lavapipe with ray query).
fn backends() -> Vec<(&'static str, Backend, Accel)> {
    vec![
        ("cpu", Backend::Cpu, Accel::Bvh),
        ("vulkan-bvh", Backend::Vulkan, Accel::Bvh),
        ("vulkan-rayquery", Backend::Vulkan, Accel::Rayquery),
    ]
}

/// Renders, or `None` with the reason printed when the backend has no device.
fn try_render(
    name: &str,
    ps: &PreparedScene,
    s: &RenderSettings,
) -> Option<(Accumulator, RenderReport)> {
    match render(ps, s, &mut NoProgress) {
        Ok((acc, report)) => {
            let validation: Vec<_> = report
                .warnings
                .iter()
                .filter(|w| w.starts_with("validation:"))
                .collect();
            assert!(validation.is_empty(), "{name}: {validation:?}");
            Some((acc, report))
        }
        Err(e) if s.backend == Backend::Vulkan && e.allows_cpu_fallback() => {
            let msg = format!("{name}: SKIPPED, {e}");
            assert!(
                std::env::var_os("CI").is_none(),
                "{msg} (CI must have lavapipe with ray query)"
            );
            eprintln!("{msg}");
            None
        }
        Err(e) => panic!("{name}: {e}"),
    }
}

fn used(report: &RenderReport, skip: Skip) -> bool {
    report
        .specialization
        .skips
        .iter()
        .any(|k| k.skip == skip.name() && k.used)
}

/// General (seed 1) against `skips` (seed 2) on every backend.
fn check(label: &str, scene: Scene, base: RenderSettings, skips: SkipSet, expect: &[Skip]) {
    // Validation on for every Vulkan render (its messages become report warnings).
    std::env::set_var("HEMI_VALIDATION", "1");
    let ps = prepared(scene);
    for (backend_name, backend, accel) in backends() {
        let name = format!("{label} on {backend_name}");
        let s = |skips: SkipSet, seed: u32| RenderSettings {
            backend,
            accel,
            skips,
            seed,
            ..base.clone()
        };
        let Some((general, gr)) = try_render(&name, &ps, &s(SkipSet::NONE, 1)) else {
            continue;
        };
        let (special, sr) = try_render(&name, &ps, &s(skips, 2)).expect("the device worked once");
        // The same seed as the general render, for the ray counts (and on the CPU, the bytes).
        let (same, same_r) = try_render(&name, &ps, &s(skips, 1)).expect("the device worked once");
        assert!(
            gr.specialization.skips.iter().all(|k| !k.used),
            "{name}: --skips none used {:?}",
            gr.specialization.skips
        );
        for &k in expect {
            assert!(used(&sr, k), "{name}: {} was not used", k.name());
        }
        let (min_p, threshold, worst) = pixel_z_min_p(&special, &general, 1e-3);
        println!(
            "{name} ({}, {}): min p {min_p:.2e} (threshold {threshold:.2e}), means {:.5} / {:.5}; same seed: rays {} / {} (shadow {} / {}, bounce {} / {})",
            sr.backend,
            sr.device,
            sr.image_mean,
            gr.image_mean,
            same_r.rays.total,
            gr.rays.total,
            same_r.rays.shadow,
            gr.rays.shadow,
            same_r.rays.bounce,
            gr.rays.bounce
        );
        assert!(
            min_p >= threshold,
            "{name}: specialised and general renders differ at pixel {worst} (p = {min_p:.2e} < {threshold:.2e})"
        );
        assert_eq!(same_r.rays.camera, gr.rays.camera);
        for &k in expect {
            match k {
                Skip::ShadowCull => assert!(
                    same_r.rays.shadow < gr.rays.shadow,
                    "{name}: no shadow ray was culled"
                ),
                Skip::ZeroThroughput | Skip::LastBounce => assert!(
                    same_r.rays.bounce < gr.rays.bounce,
                    "{name}: no bounce ray was saved"
                ),
                _ => {}
            }
        }
        if backend == Backend::Cpu {
            // Same seed: the skips remove only work whose result is exactly zero.
            assert_eq!(same.sum, general.sum, "{name}: same seed, different sums");
        }
    }
}

fn check_skip(skip: Skip) {
    let (scene, s) = case(skip);
    // The analysis must choose the skip here, or the comparison proves nothing.
    let ps = prepared(scene.clone());
    let kp = kernel_params(&ps, &s);
    let f = FeatureSet::analyse(&ps, &kp);
    assert!(
        applies(skip, &f, &kp).is_ok(),
        "{}: does not apply to its test scene: {:?}",
        skip.name(),
        applies(skip, &f, &kp)
    );
    check(skip.name(), scene, s, SkipSet::NONE.with(skip), &[skip]);
}

#[test]
fn skip_nee_keeps_the_answer() {
    check_skip(Skip::Nee);
}

#[test]
fn skip_light_cdf_keeps_the_answer() {
    check_skip(Skip::LightCdf);
}

#[test]
fn skip_textures_keeps_the_answer() {
    check_skip(Skip::Textures);
}

#[test]
fn skip_vertex_colors_keeps_the_answer() {
    check_skip(Skip::VertexColors);
}

#[test]
fn skip_sky_keeps_the_answer() {
    check_skip(Skip::Sky);
}

#[test]
fn skip_hit_emission_keeps_the_answer() {
    check_skip(Skip::HitEmission);
}

#[test]
fn skip_shadow_cull_keeps_the_answer() {
    check_skip(Skip::ShadowCull);
}

#[test]
fn skip_zero_throughput_keeps_the_answer() {
    check_skip(Skip::ZeroThroughput);
}

#[test]
fn skip_last_bounce_keeps_the_answer() {
    check_skip(Skip::LastBounce);
}

#[test]
fn every_skip_at_once_keeps_the_answer() {
    let (scene, s) = case(Skip::Nee);
    check(
        "all, no emitters",
        scene,
        s,
        SkipSet::ALL,
        &[Skip::Nee, Skip::HitEmission],
    );
    let (scene, s) = case(Skip::LightCdf);
    check(
        "all, one light",
        scene,
        s,
        SkipSet::ALL,
        &[Skip::LightCdf, Skip::ShadowCull, Skip::LastBounce],
    );
    let (scene, s) = case(Skip::LightCdf);
    check(
        "all, one light, MIS",
        scene,
        RenderSettings {
            estimator: Estimator::Mis.into(),
            ..s
        },
        SkipSet::ALL,
        &[Skip::LightCdf, Skip::ShadowCull],
    );
}

/// The analysis itself: what it finds on scenes whose answer is known.
#[test]
fn analysis_finds_what_scenes_use() {
    let s = settings();
    let analyse = |scene: Scene, s: &RenderSettings| {
        let ps = prepared(scene);
        let kp = kernel_params(&ps, s);
        let f = FeatureSet::analyse(&ps, &kp);
        (f, kp)
    };
    // The Cornell box: open at the front, so a sky would be seen.
    let mut sky = s.clone();
    sky.sky = Some([1.0; 3]);
    let (f, kp) = analyse(builtin::cornell_box(), &sky);
    assert_eq!(f.closed, Some(false));
    assert!(f.emitters_in_view && f.lights == 2);
    assert!(applies(Skip::Sky, &f, &kp).is_err());
    assert!(applies(Skip::LastBounce, &f, &kp).is_err());
    assert!(applies(Skip::LightCdf, &f, &kp).is_err());
    assert!(applies(Skip::HitEmission, &f, &kp).is_err());
    // The furnace is closed around its camera.
    let (f, _) = analyse(builtin::furnace(0.5, 1.0), &sky);
    assert_eq!(f.closed, Some(true));
    // Naive estimation counts emitters wherever paths hit them.
    let naive = RenderSettings {
        estimator: Estimator::Naive.into(),
        ..s.clone()
    };
    let (f, kp) = analyse(case(Skip::HitEmission).0, &naive);
    assert!(!f.emitters_in_view);
    assert!(applies(Skip::HitEmission, &f, &kp).is_err());
    assert!(applies(Skip::Nee, &f, &kp).is_ok());
    // MIS traces shadow rays and also counts emitters that bounces hit, up to
    // the last segment: the hit-emission and last-bounce skips would bias it.
    let mis = RenderSettings {
        estimator: Estimator::Mis.into(),
        ..s.clone()
    };
    for skip in [Skip::HitEmission, Skip::LastBounce] {
        let (f, kp) = analyse(case(skip).0, &mis);
        assert!(applies(skip, &f, &kp).is_err(), "{} under MIS", skip.name());
        assert!(applies(Skip::Nee, &f, &kp).is_err());
        assert!(applies(Skip::ShadowCull, &f, &kp).is_ok());
    }
    // Sample models: textures and varying vertex colours are found.
    let load = |rel: &str| {
        let path = common::gltf::sample(rel);
        hemi::scene::load(path.to_str().unwrap(), &LoadOptions::default()).unwrap()
    };
    let (f, kp) = analyse(load("BoxTextured/glTF/BoxTextured.gltf"), &s);
    assert!(f.base_color_textures && f.uv_sets == [0]);
    assert!(applies(Skip::Textures, &f, &kp).is_err());
    let (f, kp) = analyse(load("VertexColorTest/glTF-Binary/VertexColorTest.glb"), &s);
    assert!(f.vertex_colors);
    assert!(applies(Skip::VertexColors, &f, &kp).is_err());
}
