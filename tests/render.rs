//! Render tests with known answers and statistical comparisons, through the
//! library API. Thresholds:
//! * image means: |z| < 4 (two-sided p ≈ 6e-5 per comparison; about 20
//!   comparisons here, so a correct renderer fails one with probability ~1e-3);
//! * per-pixel z-tests against a high-spp reference: family-wise α = 0.01, Šidák-corrected over every
//!   pixel and channel tested.
//!
//! All renders use fixed seeds, so every outcome is reproducible.

mod common;
use common::{mean_z, pixel_z_min_p, prepared, render_acc};
use hemi::cpu::kernel::Estimator;
use hemi::lights::LightPick;
use hemi::render::RenderSettings;
use hemi::scene::builtin;

const Z_MAX: f64 = 4.0;

fn settings(w: u32, h: u32, spp: u32, seed: u32) -> RenderSettings {
    RenderSettings {
        width: w,
        height: h,
        spp,
        seed,
        ..RenderSettings::default()
    }
}

const CONFIGS: [(Estimator, LightPick); 7] = [
    (Estimator::Naive, LightPick::Power),
    (Estimator::Nee, LightPick::Uniform),
    (Estimator::Nee, LightPick::Power),
    (Estimator::Nee, LightPick::Contribution),
    (Estimator::Mis, LightPick::Uniform),
    (Estimator::Mis, LightPick::Power),
    (Estimator::Mis, LightPick::Contribution),
];

#[test]
fn furnace_matches_le_over_one_minus_albedo() {
    // Closed box, emission Le = 1 and albedo a everywhere: L = Le / (1 − a).
    for albedo in [0.5f32, 0.8] {
        let ps = prepared(builtin::furnace(albedo, 1.0));
        let expected = 1.0 / (1.0 - albedo as f64);
        for (estimator, light_pick) in CONFIGS {
            let s = RenderSettings {
                estimator: estimator.into(),
                light_pick,
                max_depth: 200,
                ..settings(24, 24, 64, 11)
            };
            let acc = render_acc(&ps, &s);
            let (mean, se) = acc.image_mean();
            let z = (mean - expected) / se;
            println!("furnace a={albedo} {estimator:?}/{light_pick:?}: mean {mean:.5} ± {se:.5} (expected {expected}), z = {z:.2}");
            assert!(
                se > 0.0 && se < 0.02 * expected,
                "standard error {se} is implausible"
            );
            assert!(
                z.abs() < Z_MAX,
                "furnace mean {mean} vs {expected}: z = {z}"
            );
        }
    }
}

#[test]
fn max_depth_counts_path_segments() {
    // In the furnace with albedo a, paths of at most d segments give
    // Le·(1 + a + … + a^(d−1)): depth 1 sees only emission, 2 adds direct light.
    let a = 0.5f64;
    let ps = prepared(builtin::furnace(a as f32, 1.0));
    for depth in [1u32, 2, 3, 5] {
        let expected: f64 = (0..depth).map(|k| a.powi(k as i32)).sum();
        for (estimator, light_pick) in [CONFIGS[0], CONFIGS[2], CONFIGS[6]] {
            let s = RenderSettings {
                estimator: estimator.into(),
                light_pick,
                max_depth: depth,
                ..settings(16, 16, 64, 5)
            };
            let acc = render_acc(&ps, &s);
            let (mean, se) = acc.image_mean();
            let z = if se > 0.0 {
                (mean - expected) / se
            } else {
                (mean - expected) / 1e-12
            };
            println!("depth {depth} {estimator:?}: {mean:.5} ± {se:.5}, expected {expected}");
            assert!(
                z.abs() < Z_MAX || (mean - expected).abs() < 1e-6,
                "depth {depth}: {mean} vs {expected}"
            );
        }
    }
}

#[test]
fn all_estimators_agree_on_the_multilight_box() {
    // Naive, and NEE and MIS with every light-pick strategy, are all unbiased:
    // their image means agree pairwise with a high-spp NEE reference.
    let ps = prepared(builtin::cornell_multilight());
    let reference = render_acc(
        &ps,
        &RenderSettings {
            light_pick: LightPick::Power,
            ..settings(24, 24, 512, 99)
        },
    );
    for (estimator, light_pick) in CONFIGS {
        let spp = if estimator == Estimator::Naive {
            512
        } else {
            128
        };
        let acc = render_acc(
            &ps,
            &RenderSettings {
                estimator: estimator.into(),
                light_pick,
                ..settings(24, 24, spp, 3)
            },
        );
        let z = mean_z(&acc, &reference);
        println!(
            "{estimator:?}/{light_pick:?}: mean {:.5} ± {:.5}, ref {:.5}, z = {z:.2}",
            acc.image_mean().0,
            acc.image_mean().1,
            reference.image_mean().0
        );
        assert!(
            z.abs() < Z_MAX,
            "{estimator:?}/{light_pick:?} disagrees with the reference: z = {z}"
        );
    }
}

#[test]
fn mis_caps_every_sample_where_nee_alone_has_a_heavy_tail() {
    // The power heuristic caps a light sample: (ρ/π)·Le·cosθ·w/p_light =
    // (ρ/π)·Le·cosθ·p_light/(p_light² + p_bounce²) ≤ ρ·Le/2 (at p_light =
    // p_bounce = cosθ/π), and an emitter hit by a bounce adds ρ·Le·w ≤ ρ·Le.
    // With β ≤ 1 (albedo ≤ 1; roulette rescales the largest channel to 1) a
    // path of D segments is at most Le_max·(1 + 1.5·(D − 1)) in every channel.
    // NEE alone has no cap: a light point d away weighs 1/d². The multi-light
    // box's double-sided panel (the only light left on here) hangs 1.2 mm in
    // front of the back wall and lights it through the gap; these pixels see
    // the wall around the panel's edges.
    let mut scene = builtin::cornell_multilight();
    for m in &mut scene.materials {
        if m.name != "panel" {
            m.emission = [0.0; 3];
        }
    }
    let ps = prepared(scene);
    assert_eq!(ps.lights.len(), 2, "the panel's two triangles");
    let le_max = ps
        .scene
        .materials
        .iter()
        .flat_map(|m| m.emission)
        .fold(0f32, f32::max);
    let depth = 2u32;
    let bound = le_max * (1.0 + 1.5 * (depth - 1) as f32);
    for estimator in [Estimator::Mis, Estimator::Nee] {
        let s = RenderSettings {
            estimator: estimator.into(),
            max_depth: depth,
            ..settings(64, 64, 1024, 7)
        };
        let mut kp = hemi::render::kernel_params(&ps, &s);
        kp.spec = hemi::specialize::Specialization::for_scene(&ps, &kp, s.skips);
        let mut counts = hemi::cpu::kernel::RayCounts::default();
        let mut largest = 0f32;
        for sample in 0..s.spp {
            for y in 12..28 {
                for x in 36..56 {
                    let v = hemi::cpu::kernel::trace_path(&ps, &kp, x, y, sample, &mut counts);
                    largest = largest.max(v.max_element());
                }
            }
        }
        println!("{estimator:?}: largest sample {largest:.1} (cap {bound})");
        if estimator == Estimator::Mis {
            assert!(
                largest <= bound * (1.0 + 1e-4),
                "MIS sample {largest} > {bound}"
            );
        } else {
            // The control: the test can tell the two apart.
            assert!(largest > 10.0 * bound, "NEE's largest sample {largest}");
        }
    }
}

#[test]
fn cornell_low_spp_agrees_with_high_spp_per_pixel() {
    let ps = prepared(builtin::cornell_box());
    let low = render_acc(&ps, &settings(24, 24, 256, 1));
    let high = render_acc(&ps, &settings(24, 24, 2048, 2));
    let (min_p, threshold, worst) = pixel_z_min_p(&low, &high, 0.01);
    println!("cornell per-pixel z: min p = {min_p:.2e}, Šidák threshold = {threshold:.2e}, worst pixel {worst}");
    assert!(
        min_p > threshold,
        "pixel {worst} differs: p = {min_p} < {threshold}"
    );
}

#[test]
fn per_pixel_test_detects_a_biased_render() {
    // The comparison must be able to fail: a render with one bounce less is darker.
    let ps = prepared(builtin::cornell_box());
    let full = render_acc(&ps, &settings(32, 32, 256, 1));
    let truncated = render_acc(
        &ps,
        &RenderSettings {
            max_depth: 2,
            ..settings(32, 32, 256, 2)
        },
    );
    let (min_p, threshold, _) = pixel_z_min_p(&full, &truncated, 0.01);
    assert!(
        min_p < threshold,
        "direct-only render passed as equal to full GI (min p = {min_p})"
    );
}

#[test]
fn same_seed_same_bytes_for_any_thread_count() {
    let ps = prepared(builtin::cornell_multilight());
    let run = |threads: usize, seed: u32| {
        let s = RenderSettings {
            threads: Some(threads),
            light_pick: LightPick::Contribution,
            ..settings(40, 24, 6, seed)
        };
        render_acc(&ps, &s)
    };
    let one = run(1, 7);
    let two = run(2, 7);
    let bits = |a: &hemi::accum::Accumulator| -> Vec<u64> {
        a.sum
            .iter()
            .chain(&a.sum_sq)
            .flatten()
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&one), bits(&two), "1 and 2 threads differ");
    let dir = tempfile::tempdir().unwrap();
    let (pa, pb) = (dir.path().join("a.pfm"), dir.path().join("b.pfm"));
    hemi::image_io::write_image(&pa, 40, 24, &one.mean(), 0.0).unwrap();
    hemi::image_io::write_image(&pb, 40, 24, &two.mean(), 0.0).unwrap();
    assert_eq!(std::fs::read(&pa).unwrap(), std::fs::read(&pb).unwrap());
    let other = run(2, 8);
    assert_ne!(
        bits(&one),
        bits(&other),
        "a different seed gave the same image"
    );
}

#[test]
fn time_limit_stops_progressive_rendering() {
    let ps = prepared(builtin::cornell_box());
    let s = RenderSettings {
        spp: u32::MAX,
        time_limit: Some(std::time::Duration::from_millis(700)),
        ..settings(64, 64, 1, 0)
    };
    let start = std::time::Instant::now();
    let (acc, report) = hemi::render::render(&ps, &s, &mut hemi::render::NoProgress).unwrap();
    let took = start.elapsed().as_secs_f64();
    println!("time limit 0.7 s: {} spp in {took:.2} s", acc.spp);
    assert!(acc.spp >= 1);
    assert_eq!(report.spp, acc.spp);
    assert_eq!(report.stop_reason, hemi::render::StopReason::TimeLimit);
    // A pass is sized to end by the budget; allow one pass of slack on a loaded machine.
    assert!(took < 2.5, "rendered {took} s against a 0.7 s budget");
}

/// A floor under a ceiling panel of 8×8 quads whose emissive texture is black
/// except its right half and one bright texel on the left.
fn textured_emitter_scene() -> hemi::scene::Scene {
    use hemi::scene::{Camera, Material, Scene, Texture, TextureRef, WrapMode};
    let mut s = Scene {
        source: "test:textured-emitter".into(),
        ..Scene::default()
    };
    let mut texels = vec![[0.0f32, 0.0, 0.0, 1.0]; 16 * 16];
    for y in 0..16 {
        for x in 8..16 {
            texels[y * 16 + x] = [4.0, 3.0, 2.0, 1.0];
        }
    }
    texels[5 * 16 + 2] = [40.0, 40.0, 40.0, 1.0];
    s.textures.push(Texture {
        width: 16,
        height: 16,
        texels: texels.into(),
        wrap_s: WrapMode::ClampToEdge,
        wrap_t: WrapMode::ClampToEdge,
        nearest: true,
        name: "half".into(),
    });
    s.materials.push(Material {
        base_color: [0.7, 0.7, 0.7, 1.0],
        ..Material::default()
    });
    s.materials.push(Material {
        base_color: [0.0, 0.0, 0.0, 1.0],
        emission: [1.0; 3],
        emissive_texture: Some(TextureRef::new(0)),
        ..Material::default()
    });
    let mut vert = |p: [f32; 3], uv: [f32; 2]| {
        s.positions.push(p);
        s.uv0.push(uv);
        s.uv1.push([0.0; 2]);
        s.colors.push([1.0; 4]);
        (s.positions.len() - 1) as u32
    };
    // Floor (front face up).
    let f = [
        [-2.0, 0.0, -2.0],
        [2.0, 0.0, -2.0],
        [2.0, 0.0, 2.0],
        [-2.0, 0.0, 2.0],
    ]
    .map(|p| vert(p, [0.0; 2]));
    let mut tris = vec![([f[0], f[2], f[1]], 0u32), ([f[0], f[3], f[2]], 0)];
    // Panel at y = 1 facing down, uv = (x, z) mapped to [0, 1].
    let n = 8;
    for i in 0..n {
        for j in 0..n {
            let mut c = |di: usize, dj: usize| {
                let (u, v) = ((i + di) as f32 / n as f32, (j + dj) as f32 / n as f32);
                vert([u - 0.5, 1.0, v - 0.5], [u, v])
            };
            let (a, b, cc, d) = (c(0, 0), c(1, 0), c(1, 1), c(0, 1));
            tris.push(([a, b, cc], 1));
            tris.push(([a, cc, d], 1));
        }
    }
    for (t, m) in tris {
        s.indices.push(t);
        s.tri_material.push(m);
    }
    s.camera = Camera::look_at(
        glam::Vec3::new(0.0, 0.6, 2.5),
        glam::Vec3::new(0.0, 0.2, 0.0),
        glam::Vec3::Y,
        60f32.to_radians(),
    );
    s.validate().unwrap();
    s
}

#[test]
fn textured_emitters_weight_lights_by_their_texels_without_bias() {
    let scene = textured_emitter_scene();
    let ps = prepared(scene);
    let lights = &ps.lights;
    assert_eq!(lights.len(), 128, "every panel triangle is a light");
    let pmf: Vec<f32> = (0..lights.len())
        .map(|i| lights.power_dist.as_ref().unwrap().pmf(i))
        .collect();
    // Panel triangles of the black left half (u < 0.5) without the bright texel
    // are weighted at the floor, far below the bright half, but never zero.
    let (mut dark, mut bright) = (Vec::new(), Vec::new());
    for (i, l) in lights.lights.iter().enumerate() {
        if l.centroid.x < -0.01 {
            dark.push(pmf[i])
        } else if l.centroid.x > 0.01 {
            bright.push(pmf[i])
        }
    }
    let min_bright = bright.iter().cloned().fold(f32::INFINITY, f32::min);
    let dark_floor = dark.iter().cloned().fold(f32::INFINITY, f32::min);
    println!("pmf: dark min {dark_floor:.2e}, bright min {min_bright:.2e}");
    assert!(
        dark_floor > 0.0,
        "a light that can emit got probability zero"
    );
    assert!(
        dark_floor < 0.01 * min_bright,
        "black texels were not down-weighted"
    );
    // And the estimate is unbiased: NEE with power picking agrees with the naive estimator.
    let nee = render_acc(&ps, &settings(24, 24, 256, 21));
    let naive = render_acc(
        &ps,
        &RenderSettings {
            estimator: Estimator::Naive.into(),
            ..settings(24, 24, 1024, 22)
        },
    );
    let z = mean_z(&nee, &naive);
    println!(
        "textured emitter: NEE {:?} vs naive {:?}: z = {z:.2}",
        nee.image_mean(),
        naive.image_mean()
    );
    assert!(
        z.abs() < Z_MAX,
        "NEE with texel-weighted lights is biased: z = {z}"
    );
}

#[test]
fn sobol_sampler_is_unbiased_and_beats_independent_samples_at_equal_spp() {
    use hemi::sampling::Sampler;
    let ps = prepared(builtin::cornell_box());
    let with = |sampler: Sampler, spp: u32, seed: u32| {
        render_acc(
            &ps,
            &RenderSettings {
                sampler,
                ..settings(24, 24, spp, seed)
            },
        )
    };
    // Unbiased: the stratified render against an independent reference,
    // per pixel (the sobol side's variance is over-estimated, see
    // `hemi::sampling::rng`, which makes this test conservative, not blind:
    // a wrong mean still shows at 1024 spp).
    let reference = with(Sampler::Independent, 4096, 99);
    let sobol = with(Sampler::Sobol, 1024, 1);
    let (min_p, threshold, worst) = pixel_z_min_p(&sobol, &reference, 0.01);
    println!("sobol vs independent per-pixel z: min p = {min_p:.2e}, threshold {threshold:.2e}");
    assert!(min_p > threshold, "pixel {worst} differs: p = {min_p}");
    assert!(mean_z(&sobol, &reference).abs() < Z_MAX);
    // Better: at 64 spp its squared error against the reference is lower,
    // averaged over seeds (the reference's own noise is in both and small).
    let mse = |acc: &hemi::accum::Accumulator| {
        let (a, r) = (acc.mean(), reference.mean());
        let sq = |(x, y): (&[f32; 3], &[f32; 3])| {
            (0..3).map(|c| ((x[c] - y[c]) as f64).powi(2)).sum::<f64>()
        };
        a.iter().zip(&r).map(sq).sum::<f64>() / (3 * a.len()) as f64
    };
    let seeds = 1..=6u32;
    let ind: f64 = seeds
        .clone()
        .map(|s| mse(&with(Sampler::Independent, 64, s)))
        .sum();
    let sob: f64 = seeds.map(|s| mse(&with(Sampler::Sobol, 64, 100 + s))).sum();
    println!(
        "64 spp MSE: independent {ind:.3e}, sobol {sob:.3e}, ratio {:.2}",
        ind / sob
    );
    assert!(
        ind > 1.25 * sob,
        "sobol MSE {sob:.3e} not below independent {ind:.3e} / 1.25"
    );
}

/// The CPU renderer runs a pixel's samples eight at a time, side by side,
/// and the samples a pass leaves after those groups one sample of eight
/// pixels at a time, each group's last two paths finishing alone
/// (`cpu::packet`); each lane must still compute exactly the one-path
/// kernel's sample. Its per-pixel sums must equal those of `trace_path` over
/// the same pixels and samples: the per-sample values are the same f32 bits,
/// so only the f64 sums' grouping over passes may differ (~1e-16 relative),
/// while one value off by one f32 ulp in one lane moves a sum by ≥ ~4e-9.
/// A render's first pass has one sample and its second the rest: 13 and
/// 11 spp leave four and two samples after a pixel's group of eight, which
/// run across pixels, and 3 spp makes a second pass of two samples. All
/// three sizes leave partial tiles: 23×13 tiles of 3×4 and 4×1 pixels,
/// whose last groups across pixels have 4 lanes, and 21×21 a corner tile
/// of 5×5, whose last pixel runs one path at a time (and sees the box,
/// which the corners of 23×13 do not). The
/// scenes cover NEE with the light CDF, the uniform and the contribution
/// pick, MIS, both samplers, textures with a sky, and a depth limit; the
/// untextured scenes without MIS run the structure-of-arrays lane loop
/// (`cpu::soa`), the others `cpu::packet`'s.
#[test]
fn eight_lane_tiles_equal_the_one_path_kernel() {
    use hemi::render::Backend;
    use hemi::sampling::Sampler;
    let textured = common::gltf::sample("BoxTextured/glTF/BoxTextured.gltf");
    let load = |p: &std::path::Path| {
        hemi::scene::gltf::load(p, &Default::default()).expect("BoxTextured loads")
    };
    let cases: Vec<(&str, hemi::scene::Scene, RenderSettings)> = vec![
        (
            "cornell, sobol",
            builtin::cornell_box(),
            settings(21, 21, 13, 3),
        ),
        (
            "cornell, sobol, 3 spp",
            builtin::cornell_box(),
            settings(23, 13, 3, 7),
        ),
        (
            "cornell, independent, depth 3",
            builtin::cornell_box(),
            RenderSettings {
                sampler: Sampler::Independent,
                max_depth: 3,
                ..settings(20, 12, 11, 4)
            },
        ),
        (
            "multi-light, MIS, contribution pick",
            builtin::cornell_multilight(),
            RenderSettings {
                estimator: Estimator::Mis.into(),
                light_pick: LightPick::Contribution,
                ..settings(23, 13, 13, 5)
            },
        ),
        (
            "multi-light, NEE, uniform pick",
            builtin::cornell_multilight(),
            RenderSettings {
                estimator: Estimator::Nee.into(),
                light_pick: LightPick::Uniform,
                ..settings(23, 13, 13, 8)
            },
        ),
        (
            "furnace, NEE, contribution pick",
            builtin::furnace(0.5, 1.0),
            RenderSettings {
                estimator: Estimator::Nee.into(),
                light_pick: LightPick::Contribution,
                ..settings(21, 21, 11, 9)
            },
        ),
        (
            "textured box under a sky",
            load(&textured),
            RenderSettings {
                sky: Some([1.0, 0.9, 0.8]),
                ..settings(23, 13, 13, 6)
            },
        ),
    ];
    for (name, scene, s) in cases {
        let s = RenderSettings {
            backend: Backend::Cpu,
            threads: Some(2),
            ..s
        };
        let ps = prepared(scene);
        let acc = render_acc(&ps, &s);
        assert_eq!(acc.spp, s.spp);
        let mut kp = hemi::render::kernel_params(&ps, &s);
        kp.spec = hemi::specialize::Specialization::for_scene(&ps, &kp, s.skips);
        let mut counts = hemi::cpu::kernel::RayCounts::default();
        let mut worst = 0f64;
        for y in 0..s.height {
            for x in 0..s.width {
                let mut sum = glam::DVec3::ZERO;
                for sample in 0..s.spp {
                    let v = hemi::cpu::kernel::trace_path(&ps, &kp, x, y, sample, &mut counts);
                    sum += v.as_dvec3();
                }
                let got = glam::DVec3::from(acc.sum[(y * s.width + x) as usize]);
                let diff = (got - sum).abs().max_element() / (sum.abs().max_element() + 1e-3);
                worst = worst.max(diff);
            }
        }
        println!("{name}: largest relative difference {worst:.2e}");
        assert!(counts.total() > 0);
        assert!(
            worst < 1e-12,
            "{name}: the tiles differ from trace_path by {worst:e}"
        );
    }
}
