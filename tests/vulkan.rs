//! The Vulkan backend against its CPU twin.
//!
//! * Every shader variant compiles (no device needed), and every struct of
//!   `gpu_abi` has the same member offsets and array stride in the compiled
//!   SPIR-V as in Rust.
//! * Conformance on the same seeds: bit-identical random numbers, the same
//!   first-hit triangle for ≥ 99.9 % of camera rays, the same per-sample
//!   radiance (to float tolerance) for ≥ 99 % of samples.
//! * Images: GPU and CPU renders agree by the per-pixel z-test on the Cornell
//!   box, the furnace, and two sample models.
//!
//! Every device test runs with `VK_LAYER_KHRONOS_validation` and fails on any
//! warning or error it reports, including leaks at device destruction. Where
//! there is no Vulkan device a test prints why it skipped; with `CI` set it
//! fails instead, because CI's machine has lavapipe.

mod common;

use common::{hemi_with, pixel_z_min_p, prepared, stderr};
use hemi::accum::Accumulator;
use hemi::cpu::kernel::{trace_path, Estimator, KernelParams, RayCounts};
use hemi::gpu_abi::{self, CONFORMANCE_RANDOMS, CONFORMANCE_STRIDE};
use hemi::lights::LightPick;
use hemi::render::{NoProgress, PreparedScene, RenderSettings};
use hemi::scene::{self, builtin, LoadOptions};
use hemi::specialize::Specialization;
use hemi::vk::shaders::{compile, compile_unoptimized, Variant};
use hemi::vk::{Context, ContextOptions, ValidationLog, VulkanRenderer};
use std::collections::HashMap;
use std::sync::Arc;

const SAMPLES: &str = "../shared/assets/gltf-samples";

/// A validated context, or `None` (with the reason printed) where there is no
/// device, or no ray query when `ray_query` asks for it.
fn context(test: &str, ray_query: bool) -> Option<Arc<Context>> {
    let skip = |msg: String| {
        if std::env::var_os("CI").is_some() {
            panic!("{msg} (CI must have lavapipe with ray query)");
        }
        eprintln!("{msg}");
    };
    match Context::new(&ContextOptions {
        device: None,
        validation: true,
        ray_query,
    }) {
        Ok(c) if ray_query && c.accel.is_none() => {
            skip(format!("{test}: SKIPPED, {} has no ray query", c.info.name));
            None
        }
        Ok(c) => Some(c),
        Err(e) => {
            skip(format!("{test}: SKIPPED, no usable Vulkan device: {e}"));
            None
        }
    }
}

/// Runs `f` with a validated context and asserts the layer stayed silent,
/// including at device destruction (where it reports leaked objects).
fn with_device(test: &str, f: impl FnOnce(&Arc<Context>)) {
    with_device_rq(test, false, f)
}

fn with_device_rq(test: &str, ray_query: bool, f: impl FnOnce(&Arc<Context>)) {
    let Some(ctx) = context(test, ray_query) else {
        return;
    };
    let log: Arc<ValidationLog> = ctx.validation_log();
    println!("{test}: on {} ({})", ctx.info.name, ctx.info.driver);
    f(&ctx);
    drop(ctx);
    let messages = log.messages();
    assert!(
        messages.is_empty(),
        "{test}: validation reported {} message(s):\n{}",
        messages.len(),
        messages.join("\n")
    );
}

/// The kernel parameters a render of `ps` with `s` uses, specialised as it would be.
fn kernel_params(ps: &PreparedScene, s: &RenderSettings) -> KernelParams {
    let mut kp = hemi::render::kernel_params(ps, s);
    kp.spec = Specialization::for_scene(ps, &kp, s.skips);
    kp
}

fn gpu_render(ctx: &Arc<Context>, ps: &PreparedScene, s: &RenderSettings) -> Accumulator {
    gpu_render_with(ctx, ps, s, false)
}

fn gpu_render_with(
    ctx: &Arc<Context>,
    ps: &PreparedScene,
    s: &RenderSettings,
    ray_query: bool,
) -> Accumulator {
    let mut r = VulkanRenderer::new(ctx, ps, ray_query).expect("upload");
    let mut acc = Accumulator::new(s.width, s.height);
    let (stats, _) = r
        .render(ps, &kernel_params(ps, s), &mut acc, s, &mut NoProgress)
        .expect("render");
    assert_eq!(stats.nonfinite_samples, 0);
    acc
}

fn load(path: &str) -> PreparedScene {
    prepared(scene::load(&format!("{SAMPLES}/{path}"), &LoadOptions::default()).expect(path))
}

#[test]
fn every_shader_variant_compiles() {
    for &entry_file in Variant::ENTRY_FILES {
        for float64 in [false, true] {
            for ray_query in [false, true] {
                let v = Variant {
                    entry_file,
                    float64,
                    ray_query,
                };
                let words = compile(&v).unwrap_or_else(|e| panic!("{v:?}: {e}"));
                assert_eq!(words[0], 0x0723_0203, "{v:?}: not SPIR-V");
            }
        }
    }
}

/// The instructions of a SPIR-V module after its header: (opcode, words).
fn spirv_instructions(words: &[u32]) -> impl Iterator<Item = (u32, &[u32])> {
    let mut i = 5;
    std::iter::from_fn(move || {
        let first = *words.get(i)?;
        let count = ((first >> 16) as usize).max(1);
        let ins = &words[i..(i + count).min(words.len())];
        i += count;
        Some((first & 0xffff, ins))
    })
}

/// A nul-terminated SPIR-V literal string.
fn spirv_string(ws: &[u32]) -> String {
    let bytes: Vec<u8> = ws.iter().flat_map(|w| w.to_le_bytes()).collect();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// The struct layouts glslang chose, read from the SPIR-V decorations:
/// struct name → (member name → offset), and struct name → array stride.
fn spirv_layouts(words: &[u32]) -> (HashMap<String, HashMap<String, u32>>, HashMap<String, u32>) {
    const OP_NAME: u32 = 5;
    const OP_MEMBER_NAME: u32 = 6;
    const OP_TYPE_ARRAY: u32 = 28;
    const OP_TYPE_RUNTIME_ARRAY: u32 = 29;
    const OP_DECORATE: u32 = 71;
    const OP_MEMBER_DECORATE: u32 = 72;
    const DEC_ARRAY_STRIDE: u32 = 6;
    const DEC_OFFSET: u32 = 35;
    let mut names = HashMap::new();
    let mut member_names: HashMap<(u32, u32), String> = HashMap::new();
    let mut offsets: Vec<(u32, u32, u32)> = Vec::new();
    let mut strides: HashMap<u32, u32> = HashMap::new();
    let mut array_elem: HashMap<u32, u32> = HashMap::new();
    for (op, ins) in spirv_instructions(words) {
        match op {
            OP_NAME => {
                names.insert(ins[1], spirv_string(&ins[2..]));
            }
            OP_MEMBER_NAME => {
                member_names.insert((ins[1], ins[2]), spirv_string(&ins[3..]));
            }
            OP_TYPE_ARRAY | OP_TYPE_RUNTIME_ARRAY => {
                array_elem.insert(ins[1], ins[2]);
            }
            OP_DECORATE if ins[2] == DEC_ARRAY_STRIDE => {
                strides.insert(ins[1], ins[3]);
            }
            OP_MEMBER_DECORATE if ins[3] == DEC_OFFSET => offsets.push((ins[1], ins[2], ins[4])),
            _ => {}
        }
    }
    let mut layouts: HashMap<String, HashMap<String, u32>> = HashMap::new();
    for (ty, member, off) in offsets {
        let (Some(n), Some(m)) = (names.get(&ty), member_names.get(&(ty, member))) else {
            continue;
        };
        layouts.entry(n.clone()).or_default().insert(m.clone(), off);
    }
    let mut stride_by_name = HashMap::new();
    for (arr, stride) in strides {
        if let Some(n) = array_elem.get(&arr).and_then(|e| names.get(e)) {
            stride_by_name.insert(n.clone(), stride);
        }
    }
    (layouts, stride_by_name)
}

/// `SpecId` decorations: target id → constant id, and the targets' names.
fn spirv_spec_ids(words: &[u32]) -> (HashMap<u32, u32>, HashMap<u32, String>) {
    const OP_NAME: u32 = 5;
    const OP_DECORATE: u32 = 71;
    const DEC_SPEC_ID: u32 = 1;
    let (mut ids, mut names) = (HashMap::new(), HashMap::new());
    for (op, ins) in spirv_instructions(words) {
        match op {
            OP_NAME => {
                names.insert(ins[1], spirv_string(&ins[2..]));
            }
            OP_DECORATE if ins[2] == DEC_SPEC_ID => {
                ids.insert(ins[1], ins[3]);
            }
            _ => {}
        }
    }
    (ids, names)
}

/// Every skip of `hemi::specialize` is a specialisation constant with its own
/// id in the path tracer, by name before optimisation, and still there after
/// it (an optimiser that folded a constant to its default would make the host's
/// specialisation silently do nothing).
#[test]
fn skip_constants_are_in_the_compiled_spirv() {
    use hemi::specialize::Skip;
    for ray_query in [false, true] {
        let v = Variant {
            entry_file: Variant::PATHTRACE,
            float64: false,
            ray_query,
        };
        let (ids, names) = spirv_spec_ids(&compile_unoptimized(&v).expect("compile"));
        let by_name: HashMap<&str, u32> = ids
            .iter()
            .filter_map(|(target, id)| names.get(target).map(|n| (n.as_str(), *id)))
            .collect();
        for k in Skip::ALL {
            assert_eq!(
                by_name.get(k.glsl_name().as_str()).copied(),
                Some(k as u32),
                "{v:?}: {} (have {by_name:?})",
                k.glsl_name()
            );
        }
        let (ids, _) = spirv_spec_ids(&compile(&v).expect("compile"));
        let mut got: Vec<u32> = ids.values().copied().collect();
        got.sort_unstable();
        let want: Vec<u32> = Skip::ALL.iter().map(|&k| k as u32).collect();
        assert_eq!(
            got, want,
            "{v:?}: specialisation constants after optimisation"
        );
    }
}

#[test]
fn gpu_struct_layouts_match_the_compiled_spirv() {
    // Every kernel's structs (the ray-batch kernel has its own), by name.
    let (mut layouts, mut strides) = (HashMap::new(), HashMap::new());
    for &entry_file in Variant::ENTRY_FILES {
        let words = compile_unoptimized(&Variant {
            entry_file,
            float64: false,
            ray_query: false,
        })
        .expect("compile");
        let (l, s) = spirv_layouts(&words);
        layouts.extend(l);
        strides.extend(s);
    }
    for l in gpu_abi::LAYOUTS {
        let got = layouts.get(l.glsl_name).unwrap_or_else(|| {
            panic!(
                "struct {} not found in the SPIR-V (have {:?})",
                l.glsl_name,
                layouts.keys()
            )
        });
        for (member, offset) in l.members {
            assert_eq!(
                got.get(*member).copied(),
                Some(*offset as u32),
                "{}.{member}: GLSL offset {:?}, Rust {offset}",
                l.glsl_name,
                got.get(*member)
            );
        }
        // Buffer element structs also need the Rust size as their array stride.
        if let Some(&stride) = strides.get(l.glsl_name) {
            assert_eq!(stride as usize, l.size, "{} array stride", l.glsl_name);
        } else if l.glsl_name == "TexRef" {
            // Only ever nested in Material, twice in a row: the gap between the
            // two is its size as GLSL sees it.
            let m = &layouts["Material"];
            assert_eq!(
                (m["emissive_tex"] - m["base_tex"]) as usize,
                l.size,
                "TexRef size"
            );
        } else {
            assert_eq!(
                l.glsl_name, "Params",
                "{} is never an array element",
                l.glsl_name
            );
        }
        println!(
            "{}: {} members, size {} match",
            l.glsl_name,
            l.members.len(),
            l.size
        );
    }
}

/// Random numbers, first hits: the conformance kernel against the CPU on `ps`.
fn check_conformance(ctx: &Arc<Context>, name: &str, ps: &PreparedScene, s: &RenderSettings) {
    check_conformance_with(ctx, name, ps, s, false)
}

fn check_conformance_with(
    ctx: &Arc<Context>,
    name: &str,
    ps: &PreparedScene,
    s: &RenderSettings,
    ray_query: bool,
) {
    let mut r = VulkanRenderer::new(ctx, ps, ray_query).expect("upload");
    let kp = kernel_params(ps, s);
    let params = r.gpu_params(ps, &kp);
    let sample = 3;
    let out = r
        .conformance(&params, sample)
        .expect("conformance dispatch");
    let (mut rand_mismatch, mut tri_mismatch, mut t_mismatch, mut rays, mut ties) = (0, 0, 0, 0, 0);
    for y in 0..s.height {
        for x in 0..s.width {
            let pixel = y * s.width + x;
            let o = (pixel * CONFORMANCE_STRIDE) as usize;
            for d in 0..CONFORMANCE_RANDOMS {
                let cpu = hemi::sampling::Rng::new(pixel, sample, s.seed, s.sampler).get(d);
                if out[o + d as usize].to_bits() != cpu.to_bits() {
                    rand_mismatch += 1;
                }
            }
            let rng = hemi::sampling::Rng::new(pixel, sample, s.seed, s.sampler);
            let ray = hemi::cpu::kernel::camera_ray(ps, &kp, x, y, &rng);
            let cpu = ps.bvh.intersect(&ray);
            let h = &out[o + CONFORMANCE_RANDOMS as usize..];
            let gpu_tri = if h[0] < 0.0 { None } else { Some(h[0] as u32) };
            rays += 1;
            // t to 1e-5 relative (≈ 80 ulps), and the hit point the
            // barycentrics give to 1e-5 of the distance travelled: the same
            // point computed another way. (Barycentrics themselves are no
            // measure: on a millimetre triangle seen from a metre, rounding
            // in the edge functions moves them by 1e-3.)
            let same_t = |c: &hemi::bvh::traverse::Hit| (h[1] - c.t).abs() <= 1e-5 * c.t.max(1.0);
            let point = |tri: u32, b1: f32, b2: f32| {
                let [p0, p1, p2] = ps.scene.triangle(tri as usize);
                p0 * (1.0 - b1 - b2) + p1 * b1 + p2 * b2
            };
            match cpu {
                Some(c) if gpu_tri == Some(c.tri) => {
                    let d = (point(c.tri, h[2], h[3]) - point(c.tri, c.b1, c.b2)).length();
                    if !same_t(&c) || d > 1e-5 * (c.t + ray.origin.length()) {
                        t_mismatch += 1;
                    }
                }
                // Another triangle at the same distance: a ray through a shared
                // edge or vertex, where either answer is right.
                Some(c) if gpu_tri.is_some() && same_t(&c) => ties += 1,
                _ if gpu_tri == cpu.map(|c| c.tri) => {}
                _ => tri_mismatch += 1,
            }
        }
    }
    let frac = tri_mismatch as f64 / rays as f64;
    println!(
        "{name}: {rays} camera rays, {tri_mismatch} different first hits ({:.4} %), {ties} ties on shared edges, {t_mismatch} t or barycentrics beyond tolerance, {rand_mismatch} random numbers differ",
        100.0 * frac
    );
    assert_eq!(
        rand_mismatch, 0,
        "{name}: the GPU's random numbers differ from the CPU's"
    );
    assert!(
        frac <= 0.001,
        "{name}: {tri_mismatch}/{rays} first hits differ"
    );
    assert_eq!(
        t_mismatch, 0,
        "{name}: hit distances or barycentrics differ"
    );
    if !ray_query {
        // The same traversal code on the same nodes: ties cannot arise.
        assert_eq!(ties, 0, "{name}: the software BVH disagrees on edges");
    }
    assert!(
        (ties as f64) < 0.01 * rays as f64,
        "{name}: {ties} ties is implausibly many"
    );
}

fn settings(width: u32, height: u32, spp: u32, seed: u32) -> RenderSettings {
    RenderSettings {
        width,
        height,
        spp,
        seed,
        ..RenderSettings::default()
    }
}

#[test]
fn random_numbers_and_first_hits_match_the_cpu() {
    with_device("conformance", |ctx| {
        let cornell = prepared(builtin::cornell_box());
        check_conformance(ctx, "cornell", &cornell, &settings(128, 128, 1, 7));
        // Both samplers' values, bit for bit (the default above is `sobol`).
        let independent = RenderSettings {
            sampler: hemi::sampling::Sampler::Independent,
            ..settings(128, 128, 1, 7)
        };
        check_conformance(ctx, "cornell (independent)", &cornell, &independent);
        let toy = load("ToyCar/glTF/ToyCar.gltf");
        check_conformance(ctx, "ToyCar", &toy, &settings(128, 128, 1, 7));
    });
}

#[test]
fn per_sample_radiance_matches_the_cpu() {
    with_device("per-sample radiance", |ctx| {
        for (name, ps, s) in [
            (
                "cornell",
                prepared(builtin::cornell_box()),
                settings(64, 64, 1, 5),
            ),
            (
                "cornell-multilight contribution",
                prepared(builtin::cornell_multilight()),
                RenderSettings {
                    light_pick: LightPick::Contribution,
                    ..settings(64, 64, 1, 5)
                },
            ),
            (
                "furnace naive",
                prepared(builtin::furnace(0.8, 1.0)),
                RenderSettings {
                    estimator: Estimator::Naive.into(),
                    ..settings(32, 32, 1, 5)
                },
            ),
            (
                "cornell-multilight mis contribution",
                prepared(builtin::cornell_multilight()),
                RenderSettings {
                    estimator: Estimator::Mis.into(),
                    light_pick: LightPick::Contribution,
                    ..settings(64, 64, 1, 5)
                },
            ),
            (
                // 60 lights: the clustered pick, and its pmf for lights hit by bounces.
                "EmissiveStrengthTest mis contribution",
                load("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb"),
                RenderSettings {
                    estimator: Estimator::Mis.into(),
                    light_pick: LightPick::Contribution,
                    ..settings(48, 32, 1, 5)
                },
            ),
        ] {
            let mut r = VulkanRenderer::new(ctx, &ps, false).expect("upload");
            let kp = kernel_params(&ps, &s);
            let params = r.gpu_params(&ps, &kp);
            let (mut total, mut close) = (0u64, 0u64);
            let mut worst = 0f32;
            let (mut cpu_rays, mut gpu_rays) = (RayCounts::default(), RayCounts::default());
            for sample in 0..4 {
                let b = r.batch(&params, kp.spec, sample, 1).expect("dispatch");
                gpu_rays.add(&b.rays);
                for y in 0..s.height {
                    for x in 0..s.width {
                        let cpu = trace_path(&ps, &kp, x, y, sample, &mut cpu_rays);
                        let g = &b.moments[(y * s.width + x) as usize];
                        let diff = (0..3)
                            .map(|c| (g[c] - cpu[c]).abs() / cpu[c].abs().max(1e-3))
                            .fold(0f32, f32::max);
                        total += 1;
                        // Float tolerance: the kernels differ only in rounding
                        // (GLSL's sin/cos/sqrt/division, FMA contraction), which
                        // stays far below 1e-3 relative along a path that takes
                        // the same branches.
                        if diff <= 1e-3 {
                            close += 1;
                        } else {
                            worst = worst.max(diff);
                        }
                    }
                }
            }
            let frac = close as f64 / total as f64;
            println!(
                "{name}: {close}/{total} samples agree to 1e-3 relative ({:.3} %); the rest diverge (largest relative difference {worst:.3}); rays CPU {cpu_rays:?}, GPU {gpu_rays:?}",
                100.0 * frac
            );
            if close == total {
                // Every path took the same branches: the same rays, the same self-hits.
                assert_eq!(
                    (
                        gpu_rays.camera,
                        gpu_rays.bounce,
                        gpu_rays.shadow,
                        gpu_rays.self_hits
                    ),
                    (
                        cpu_rays.camera,
                        cpu_rays.bounce,
                        cpu_rays.shadow,
                        cpu_rays.self_hits
                    ),
                    "{name}: ray counts differ"
                );
            }
            // The rest take another branch: a bounce ray that grazes an edge
            // hits the neighbour, or a roulette draw lands within rounding of
            // its threshold, after which the paths are independent.
            assert!(
                frac >= 0.99,
                "{name}: only {:.3} % of samples agree",
                100.0 * frac
            );
        }
    });
}

/// The per-pixel z-test of two independent renders (different seeds) of the same estimator.
fn assert_images_agree(name: &str, gpu: &Accumulator, cpu: &Accumulator) {
    let (p, threshold, worst) = pixel_z_min_p(gpu, cpu, 1e-3);
    let (gm, gse) = gpu.image_mean();
    let (cm, cse) = cpu.image_mean();
    println!("{name}: GPU mean {gm:.5} ± {gse:.5}, CPU {cm:.5} ± {cse:.5}; min p {p:.3e} (Šidák threshold {threshold:.3e}, pixel {worst})");
    assert!(p > threshold, "{name}: pixel {worst} differs (p = {p:.3e})");
    let z = (gm - cm) / (gse * gse + cse * cse).sqrt();
    assert!(
        z.abs() < 4.0,
        "{name}: image means differ by {z:.2} standard errors"
    );
}

#[test]
fn gpu_images_agree_with_cpu_images() {
    with_device("images", |ctx| {
        let cases: Vec<(&str, PreparedScene, RenderSettings)> = vec![
            (
                "cornell",
                prepared(builtin::cornell_box()),
                settings(48, 48, 256, 1),
            ),
            (
                "furnace",
                prepared(builtin::furnace(0.8, 1.0)),
                RenderSettings {
                    max_depth: 200,
                    ..settings(24, 24, 128, 1)
                },
            ),
            (
                "EmissiveStrengthTest",
                load("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb"),
                settings(48, 32, 128, 1),
            ),
            (
                "cornell-multilight mis",
                prepared(builtin::cornell_multilight()),
                RenderSettings {
                    estimator: Estimator::Mis.into(),
                    ..settings(48, 48, 128, 1)
                },
            ),
            (
                "TextureSettingsTest",
                load("TextureSettingsTest/glTF-Binary/TextureSettingsTest.glb"),
                RenderSettings {
                    sky: Some([1.0; 3]),
                    ..settings(48, 48, 64, 1)
                },
            ),
        ];
        for (name, ps, s) in cases {
            let gpu = gpu_render(ctx, &ps, &s);
            // The CPU reference gets 4× the samples and another seed: independent.
            let cpu_settings = RenderSettings {
                spp: 4 * s.spp,
                seed: 1000 + s.seed,
                ..s.clone()
            };
            let cpu = common::render_acc(&ps, &cpu_settings);
            assert_images_agree(name, &gpu, &cpu);
        }
        // The furnace has an analytic answer: Le / (1 − albedo) = 5.
        let ps = prepared(builtin::furnace(0.8, 1.0));
        let acc = gpu_render(
            ctx,
            &ps,
            &RenderSettings {
                max_depth: 400,
                ..settings(16, 16, 256, 2)
            },
        );
        let (mean, se) = acc.image_mean();
        println!("furnace on the GPU: {mean:.5} ± {se:.5} (expected 5)");
        assert!(
            ((mean - 5.0) / se).abs() < 4.0,
            "furnace mean {mean} ± {se}, expected 5"
        );
    });
}

#[test]
fn ray_query_hits_match_the_software_bvh() {
    with_device_rq("ray query conformance", true, |ctx| {
        let cornell = prepared(builtin::cornell_box());
        check_conformance_with(
            ctx,
            "cornell (ray query)",
            &cornell,
            &settings(128, 128, 1, 7),
            true,
        );
        let suzanne = load("Suzanne/glTF/Suzanne.gltf");
        check_conformance_with(
            ctx,
            "Suzanne (ray query)",
            &suzanne,
            &settings(96, 96, 1, 7),
            true,
        );
    });
}

#[test]
fn ray_query_images_agree_with_cpu_images() {
    with_device_rq("ray query images", true, |ctx| {
        let cases: Vec<(&str, PreparedScene, RenderSettings)> = vec![
            (
                "cornell",
                prepared(builtin::cornell_box()),
                settings(48, 48, 256, 1),
            ),
            (
                "EmissiveStrengthTest",
                load("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb"),
                settings(48, 32, 128, 1),
            ),
            (
                "Suzanne",
                load("Suzanne/glTF/Suzanne.gltf"),
                RenderSettings {
                    sky: Some([1.0; 3]),
                    ..settings(40, 40, 64, 1)
                },
            ),
        ];
        for (name, ps, s) in cases {
            let gpu = gpu_render_with(ctx, &ps, &s, true);
            let cpu_settings = RenderSettings {
                spp: 4 * s.spp,
                seed: 1000 + s.seed,
                ..s.clone()
            };
            let cpu = common::render_acc(&ps, &cpu_settings);
            assert_images_agree(&format!("{name} (ray query)"), &gpu, &cpu);
        }
        // And against the software-BVH path directly, another seed.
        let ps = prepared(builtin::cornell_box());
        let rq = gpu_render_with(ctx, &ps, &settings(48, 48, 128, 3), true);
        let bvh = gpu_render_with(ctx, &ps, &settings(48, 48, 512, 4), false);
        assert_images_agree("cornell, ray query vs software BVH", &rq, &bvh);
    });
}

#[test]
fn images_taller_than_one_buffer_render_in_bands_with_the_same_result() {
    with_device("bands", |ctx| {
        let ps = prepared(builtin::cornell_box());
        let s = settings(40, 30, 3, 4);
        let kp = kernel_params(&ps, &s);
        let mut r = VulkanRenderer::new(ctx, &ps, false).expect("upload");
        let params = r.gpu_params(&ps, &kp);
        let whole = r.batch(&params, kp.spec, 0, 3).expect("one band");
        // 7 rows of 40 pixels × 32 bytes per band: 5 bands, the last one short.
        r.band_bytes = Some(7 * 40 * 32);
        let banded = r.batch(&params, kp.spec, 0, 3).expect("bands");
        assert_eq!(whole.rays, banded.rays);
        assert!(whole.moments == banded.moments, "banded moments differ");
        println!(
            "bands: 30 rows in bands of 7 give the same {} pixel sums",
            banded.moments.len()
        );
    });
}

/// The GPU's moments do not depend on how a render's samples are split into
/// dispatches: each dispatch continues the previous one's per-pixel state in
/// sample order, so one dispatch of 64 samples, 64 of one, and an uneven
/// split give the same bits, and so does a whole render at two different
/// dispatch-size limits. A pixel whose samples are all equal reports no
/// variance (the kernel keeps Welford moments; f32 sums of x and x² had
/// cancelled to a variance of rounding noise that changed with the dispatch
/// size and made a z-test against the CPU call a lit pixel biased).
#[test]
fn gpu_moments_are_the_same_bits_however_the_samples_are_dispatched() {
    with_device("moments", |ctx| {
        let ps = load("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb");
        let s = RenderSettings {
            estimator: Estimator::Nee.into(),
            ..settings(48, 32, 64, 1)
        };
        let kp = kernel_params(&ps, &s);
        let mut r = VulkanRenderer::new(ctx, &ps, false).expect("upload");
        let params = r.gpu_params(&ps, &kp);
        let whole = r
            .batch(&params, kp.spec, 0, s.spp)
            .expect("one dispatch")
            .moments;
        let chained = |r: &mut VulkanRenderer, sizes: &[u32]| {
            let (mut state, mut base) = (None::<Vec<[f32; 8]>>, 0);
            for &n in sizes {
                let b = r
                    .batch_from(&params, kp.spec, base, n, state.as_deref())
                    .expect("a dispatch");
                state = Some(b.moments);
                base += n;
            }
            assert_eq!(base, s.spp);
            state.expect("some dispatches")
        };
        let ones = chained(&mut r, &[1; 64]);
        let uneven = chained(&mut r, &[1, 2, 5, 56]);
        assert!(
            whole == ones,
            "64 dispatches of one sample differ from one of 64"
        );
        assert!(
            whole == uneven,
            "dispatches of 1, 2, 5, 56 samples differ from one of 64"
        );
        // Whole renders: dispatches of at most 1 and at most 256 samples.
        let render_with = |max_batch: u32| {
            let mut r = VulkanRenderer::new(ctx, &ps, false).expect("upload");
            r.max_batch = max_batch;
            let mut acc = Accumulator::new(s.width, s.height);
            let (stats, _) = r
                .render(&ps, &kp, &mut acc, &s, &mut NoProgress)
                .expect("render");
            (acc, stats.dispatches)
        };
        let ((a, da), (b, db)) = (render_with(1), render_with(256));
        assert_eq!(da, 64);
        assert!(db < da, "{db} dispatches at most 256 samples each");
        assert!(a == b, "renders in {da} and {db} dispatches differ");
        // The CPU, in f64, says which pixels are constant.
        let cpu = common::render_acc(&ps, &s);
        let mut constant = 0;
        for i in 0..a.sum.len() {
            for c in 0..3 {
                let m = a.sum[i][c] / 64.0;
                if cpu.sample_variance(i, c) <= 1e-12 * m * m {
                    constant += 1;
                    let v = a.sample_variance(i, c);
                    assert!(
                        v <= 1e-12 * m * m,
                        "pixel {i}, channel {c}: constant on the CPU, variance {v:e} on the GPU"
                    );
                }
            }
        }
        println!("moments: the same bits in 1, 4 and 64 dispatches and in renders of {da} and {db}; {constant} constant pixel channels have no variance");
        assert!(constant > 100, "only {constant} constant pixel channels");
    });
}

/// Rays from points spread through `ps`'s bounds in every direction, half of
/// them ending at a finite `t_max`: a deterministic population that hits
/// near and far triangles, edges, and nothing.
fn scattered_rays(ps: &PreparedScene, n: usize) -> Vec<hemi::geometry::Ray> {
    let b = ps.scene.bounds();
    let mut rng = hemi::stress::reintersect::SplitMix(11);
    (0..n)
        .map(|i| {
            let f = glam::Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32);
            let origin = b.min + f * b.diagonal();
            let dir = rng.unit().as_vec3();
            let t_max = if i % 2 == 0 {
                f32::INFINITY
            } else {
                (0.3 * b.diagonal().length() as f64 * rng.f64()) as f32
            };
            hemi::geometry::Ray { origin, dir, t_max }
        })
        .collect()
}

/// The ray-batch kernel (`shaders/raycast.comp`) against `Bvh::intersect` and
/// `Bvh::occluded` on the same rays, for one traversal.
fn check_ray_batches(ctx: &Arc<Context>, name: &str, ps: &PreparedScene, ray_query: bool) {
    let rays = scattered_rays(ps, 20_000);
    let mut r = VulkanRenderer::new(ctx, ps, ray_query).expect("upload");
    let gpu = r.closest(&rays).expect("closest");
    let gpu_occluded = r.occluded(&rays).expect("occluded");
    // Chunked into several dispatches: the same answers.
    r.max_cast_rays = Some(3001);
    let chunked = r.closest(&rays).expect("chunked closest");
    assert!(gpu == chunked, "{name}: chunked dispatches differ");
    assert_eq!(r.closest(&[]).expect("no rays"), vec![]);
    let (mut hits, mut differ, mut ties, mut occ_differ) = (0, 0, 0, 0);
    for (i, ray) in rays.iter().enumerate() {
        let cpu = ps.bvh.intersect(ray);
        hits += cpu.is_some() as usize;
        match (cpu, gpu[i]) {
            (None, None) => {}
            (Some(c), Some(g)) if c.tri == g.tri => {
                // The same triangle: t to 1e-5 relative (≈ 80 ulps), and
                // bit-identical on the software BVH (the same code and nodes).
                let t_ok = (g.t - c.t).abs() <= 1e-5 * c.t.max(1.0);
                if !t_ok || (!ray_query && (g.t, g.b1, g.b2) != (c.t, c.b1, c.b2)) {
                    differ += 1;
                }
            }
            // Another triangle at the same distance: a shared edge or vertex.
            (Some(c), Some(g)) if (g.t - c.t).abs() <= 1e-5 * c.t.max(1.0) => ties += 1,
            _ => differ += 1,
        }
        if gpu_occluded[i] != ps.bvh.occluded(ray) {
            occ_differ += 1;
        }
    }
    println!(
        "{name}: {} rays, {hits} hit on the CPU; {differ} closest hits differ, {ties} ties on shared edges, {occ_differ} occlusion answers differ",
        rays.len()
    );
    assert!(
        hits > rays.len() / 4,
        "{name}: too few rays hit to test anything"
    );
    if ray_query {
        assert!(
            differ + occ_differ <= rays.len() / 1000,
            "{name}: too many differ"
        );
        assert!(
            ties <= rays.len() / 100,
            "{name}: {ties} ties is implausibly many"
        );
    } else {
        assert_eq!(
            (differ, ties, occ_differ),
            (0, 0, 0),
            "{name}: the BVH kernel differs"
        );
    }
}

#[test]
fn ray_batches_match_the_cpu_traversal() {
    with_device("ray batches", |ctx| {
        check_ray_batches(ctx, "cornell", &prepared(builtin::cornell_box()), false);
        check_ray_batches(ctx, "Suzanne", &load("Suzanne/glTF/Suzanne.gltf"), false);
    });
    with_device_rq("ray batches (ray query)", true, |ctx| {
        check_ray_batches(
            ctx,
            "cornell (ray query)",
            &prepared(builtin::cornell_box()),
            true,
        );
        check_ray_batches(
            ctx,
            "Suzanne (ray query)",
            &load("Suzanne/glTF/Suzanne.gltf"),
            true,
        );
    });
}

/// A driver may make a pipeline's machine code at its first dispatch rather
/// than at its creation: lavapipe does, 5 s for the path kernel on this
/// machine when its shader cache is cold. The renderer pays that in its
/// set-up (`gpu.seconds.pipeline`), with one empty dispatch, so a time limit
/// holds. Before, the first dispatch of 1 spp took it all: with a 0.5-s
/// budget a cold render ran 5 s and stopped at 1 spp. Mesa's cache is turned
/// off for the run, so every run is a cold one.
#[test]
fn a_time_limit_holds_when_the_driver_compiles_at_the_first_dispatch() {
    let test = "a_time_limit_holds_when_the_driver_compiles_at_the_first_dispatch";
    if context(test, false).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cold.pfm");
    let limit = 0.5;
    let o = hemi_with(
        &[
            "render",
            "--backend",
            "vulkan",
            "--accel",
            "bvh",
            "--width",
            "64",
            "--height",
            "64",
            "--spp",
            "1000000",
            "--time-limit",
            &limit.to_string(),
            "--json",
            "-o",
            out.to_str().unwrap(),
        ],
        &[("MESA_SHADER_CACHE_DISABLE", "true")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let render = j["seconds"]["render"].as_f64().unwrap();
    let pipeline = j["gpu"]["seconds"]["pipeline"].as_f64().unwrap();
    println!(
        "{test}: render {render:.3} s, {} spp; pipeline {pipeline:.3} s",
        j["spp"]
    );
    assert_eq!(j["stop_reason"], "time_limit");
    // Dispatches aim at 0.05 s; one second of slack covers a loaded machine
    // and stays well under the cold compile the render used to include.
    assert!(
        render < limit + 1.0,
        "rendered {render} s against a {limit}-s budget (pipeline {pipeline} s)"
    );
}
