//! `hemi bench`: run time against error.
//!
//! A *configuration* is backend × accel × estimator × light pick × sampler; the backends
//! are those the render API says this build has ([`Backend::available`]), so a
//! new backend joins the benchmark by becoming available. For each
//! configuration, independent renders at rising spp (1, 2, 4, …) with several
//! seeds are timed (load, build, render, readback) and compared with a
//! converged reference ([`metrics::error_metrics`]), after one discarded
//! warm-up render per configuration. The sweep is interleaved —
//! for each spp and seed every configuration (and the peer) runs once before
//! the next — so machine noise falls on all of them alike.
//!
//! Summaries per configuration: the time to reach a target relMSE
//! (interpolated in log-log), the least-squares slope of relMSE against time
//! in log-log (≈ −1 for plain Monte Carlo), and samples per second. Output:
//! `bench.csv`, `bench.json`, `bench.png` (log-log plot) and `reference.exr`
//! in the output folder, and a table ([`format_table`]).
//!
//! [`rays`] adds the ray throughput microbenchmarks; [`mitsuba`] the Mitsuba 3
//! export and the peer process behind `--peer mitsuba`.

pub mod cli;
pub mod metrics;
pub mod mitsuba;
pub mod rays;
pub mod skips;

use crate::accum::Accumulator;
use crate::lights::LightPick;
use crate::pilot::EstimatorChoice;
use crate::render::{render, Backend, NoProgress, PreparedScene, RenderSettings};
use crate::sampling::Sampler;
use crate::scene::LoadOptions;
use metrics::{error_metrics, fit_loglog, time_to_target, ErrorMetrics, LogLogFit, TimeToTarget};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How the Vulkan backend traverses (the CPU has one traversal, listed as `bvh`).
pub use crate::render::Accel;

/// One benchmarked configuration. `light_pick` is `None` for the naive
/// estimator, which picks no lights. `auto` is a configuration of its own: its
/// pilot ([`crate::pilot`]) runs in every render and is timed with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Config {
    pub backend: Backend,
    pub accel: Accel,
    pub estimator: EstimatorChoice,
    pub light_pick: Option<LightPick>,
    pub sampler: Sampler,
}

impl Config {
    /// `base` rendered as this configuration, at `spp` with `seed`.
    pub fn settings(&self, base: &RenderSettings, spp: u32, seed: u32) -> RenderSettings {
        RenderSettings {
            spp,
            seed,
            backend: self.backend,
            accel: self.accel,
            estimator: self.estimator,
            light_pick: self.light_pick.unwrap_or(LightPick::Power),
            sampler: self.sampler,
            ..base.clone()
        }
    }

    pub fn label(&self) -> String {
        let est = self.estimator.name();
        let mut s = format!("{}/{}/{est}", self.backend.name(), self.accel.name());
        if let Some(p) = self.light_pick {
            let _ = write!(s, "/{}", light_pick_name(p));
        }
        let _ = write!(s, "/{}", self.sampler.name());
        s
    }
}

pub fn light_pick_name(p: LightPick) -> &'static str {
    match p {
        LightPick::Uniform => "uniform",
        LightPick::Power => "power",
        LightPick::Contribution => "contribution",
    }
}

/// Every combination: NEE with each light pick, the naive estimator once,
/// each with every sampler.
pub fn configurations(
    backends: &[Backend],
    accels: &[Accel],
    estimators: &[EstimatorChoice],
    picks: &[LightPick],
    samplers: &[Sampler],
) -> Vec<Config> {
    let mut v = Vec::new();
    for &backend in backends {
        // Only Vulkan has a choice of traversal.
        let cpu_only = [Accel::Bvh];
        let accels = if backend == Backend::Vulkan {
            accels
        } else {
            &cpu_only[..]
        };
        for &accel in accels {
            for &estimator in estimators {
                let picks: Vec<Option<LightPick>> = match estimator {
                    EstimatorChoice::Naive => vec![None],
                    EstimatorChoice::Nee | EstimatorChoice::Mis | EstimatorChoice::Auto => {
                        picks.iter().copied().map(Some).collect()
                    }
                };
                for light_pick in picks {
                    v.extend(samplers.iter().map(|&sampler| Config {
                        backend,
                        accel,
                        estimator,
                        light_pick,
                        sampler,
                    }));
                }
            }
        }
    }
    v
}

#[derive(Clone, Debug)]
pub enum ReferenceSource {
    /// A converged linear image of the right size (`.exr` or `.pfm`).
    File(PathBuf),
    /// Render one with hemi's CPU backend (NEE, power light pick) at this many spp.
    Spp(u32),
}

#[derive(Clone, Debug)]
pub struct RayOptions {
    /// Rays of each kind on the scene.
    pub rays: usize,
    /// Triangles of the synthetic sphere for the build benchmark (0: none).
    pub synthetic_triangles: usize,
    pub repeats: usize,
}

#[derive(Clone, Debug)]
pub struct PeerOptions {
    /// The Python with Mitsuba (default: see [`mitsuba::locate`]).
    pub python: Option<PathBuf>,
    pub variant: String,
    pub sampler: mitsuba::MitsubaSampler,
    /// The peer's own reference, rendered at this many spp.
    pub reference_spp: u32,
}

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub scene: String,
    pub load: LoadOptions,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub sky: Option<[f32; 3]>,
    pub reference: ReferenceSource,
    pub spp: Vec<u32>,
    pub seeds: Vec<u32>,
    pub configs: Vec<Config>,
    pub threads: Option<usize>,
    /// `None`: the median of the configurations' final relMSE (those above it
    /// get a time extrapolated along their fitted line, marked as such).
    pub target_rel_mse: Option<f64>,
    pub rays: Option<RayOptions>,
    pub peer: Option<PeerOptions>,
    pub out: PathBuf,
}

/// One timed render and its errors.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    pub config: String,
    pub backend: String,
    pub accel: String,
    pub estimator: String,
    pub light_pick: String,
    pub sampler: String,
    pub seed: u32,
    pub spp: u32,
    /// Loading the scene (measured once per benchmark and repeated in every row).
    pub load_s: f64,
    /// Acceleration structure build and the per-triangle tables
    /// (`seconds.prepare`), plus a GPU's set-up (context, upload, shader
    /// compile, pipeline): paid once per run. Mitsuba's build is inside its load.
    pub build_s: f64,
    pub render_s: f64,
    pub readback_s: f64,
    /// JIT compilation (Mitsuba only; excluded from `render_s`).
    pub jit_s: f64,
    /// `load + build + render + readback + jit`: a fresh process's time to this image.
    pub total_s: f64,
    pub samples_per_s: f64,
    #[serde(flatten)]
    pub errors: ErrorMetrics,
}

pub const CSV_COLUMNS: [&str; 22] = [
    "config",
    "backend",
    "accel",
    "estimator",
    "light_pick",
    "sampler",
    "seed",
    "spp",
    "width",
    "height",
    "load_s",
    "build_s",
    "render_s",
    "readback_s",
    "jit_s",
    "total_s",
    "samples_per_s",
    "rmse",
    "rel_mse",
    "mae",
    "mean_error",
    "mean_error_se",
];

/// One configuration's curve (means over seeds) and what is read off it.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub config: String,
    /// `(spp, mean render + readback seconds, mean relMSE)` per spp.
    pub curve: Vec<(u32, f64, f64)>,
    /// relMSE against render + readback seconds.
    pub slope: Option<LogLogFit>,
    pub time_to_target: TimeToTarget,
    /// The same plus the one-off setup (load, build; JIT for Mitsuba), mean over runs.
    pub time_to_target_with_setup: TimeToTarget,
    pub samples_per_s: f64,
    /// Means over seeds at the highest spp.
    pub final_rel_mse: f64,
    pub final_mean_error: f64,
    pub final_mean_error_se: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    pub source: String,
    pub spp: Option<u32>,
    pub seconds: f64,
    /// Expected relMSE of the reference itself against the truth (its own
    /// per-pixel variance of the mean over `ref² + 0.01`): the floor under every curve.
    pub noise_rel_mse: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct PeerReport {
    pub name: String,
    pub sampler: String,
    pub info: mitsuba::PeerInfo,
    pub export: mitsuba::ExportSummary,
    pub reference_spp: u32,
    pub reference_seconds: f64,
    /// The peer's reference against hemi's: a quick check that they converge to the same image.
    pub reference_vs_hemi: ErrorMetrics,
}

#[derive(Clone, Debug, Serialize)]
pub struct RaysReport {
    pub builds: Vec<rays::BuildBench>,
    pub backends: Vec<rays::RayBench>,
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub version: &'static str,
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub sky: Option<[f32; 3]>,
    pub triangles: usize,
    pub lights: usize,
    pub threads: usize,
    pub cpu: String,
    pub target_rel_mse: f64,
    pub reference: ReferenceInfo,
    pub peer: Option<PeerReport>,
    pub runs: Vec<Run>,
    pub summaries: Vec<Summary>,
    pub rays: Option<RaysReport>,
    pub warnings: Vec<String>,
}

/// Expected relMSE contribution of a reference's own noise.
pub fn reference_noise_rel_mse(acc: &Accumulator) -> f64 {
    let n = acc.sum.len().max(1) as f64 * 3.0;
    let mut s = 0.0;
    for i in 0..acc.sum.len() {
        let m = acc.pixel_mean(i);
        for c in 0..3 {
            let r = m[c] as f64;
            s += acc.variance_of_mean(i, c) / (r * r + metrics::REL_MSE_EPSILON);
        }
    }
    s / n
}

/// The median (the upper middle value for an even count, so that with two
/// configurations both reach it); 0 for none.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn summarize(config: &str, runs: &[Run], spp: &[u32], target: f64) -> Summary {
    let mine: Vec<&Run> = runs.iter().filter(|r| r.config == config).collect();
    let mut curve = Vec::new();
    let mut setup_sum = 0.0;
    for &n in spp {
        let at: Vec<&&Run> = mine.iter().filter(|r| r.spp == n).collect();
        if at.is_empty() {
            continue;
        }
        let k = at.len() as f64;
        let t = at.iter().map(|r| r.render_s + r.readback_s).sum::<f64>() / k;
        let setup = at
            .iter()
            .map(|r| r.load_s + r.build_s + r.jit_s)
            .sum::<f64>()
            / k;
        let e = at.iter().map(|r| r.errors.rel_mse).sum::<f64>() / k;
        curve.push((n, t, e));
        setup_sum += setup;
    }
    let pts: Vec<(f64, f64)> = curve.iter().map(|&(_, t, e)| (t, e)).collect();
    let max_spp = curve.last().map(|c| c.0).unwrap_or(0);
    let last: Vec<&&Run> = mine.iter().filter(|r| r.spp == max_spp).collect();
    let k = last.len().max(1) as f64;
    let setup = setup_sum / curve.len().max(1) as f64;
    let ttt = time_to_target(&pts, target);
    let samples: f64 = mine.iter().map(|r| r.samples_per_s).sum::<f64>() / mine.len().max(1) as f64;
    Summary {
        config: config.into(),
        slope: fit_loglog(&pts),
        time_to_target: ttt,
        time_to_target_with_setup: ttt.plus(setup),
        samples_per_s: samples,
        final_rel_mse: last.iter().map(|r| r.errors.rel_mse).sum::<f64>() / k,
        final_mean_error: last.iter().map(|r| r.errors.mean_error).sum::<f64>() / k,
        // Independent seeds: the standard error of the mean of k means.
        final_mean_error_se: (last
            .iter()
            .map(|r| r.errors.mean_error_se.powi(2))
            .sum::<f64>())
        .sqrt()
            / k,
        curve,
    }
}

/// Runs the whole benchmark; `log` receives one line per step (progress).
pub fn run(opts: &BenchOptions, log: &mut dyn FnMut(&str)) -> anyhow::Result<BenchReport> {
    anyhow::ensure!(
        !opts.spp.is_empty() && !opts.seeds.is_empty(),
        "no spp or seeds to run"
    );
    anyhow::ensure!(
        !opts.configs.is_empty() || opts.peer.is_some(),
        "no configuration to run"
    );
    std::fs::create_dir_all(&opts.out)
        .map_err(|e| anyhow::anyhow!("{}: {e}", opts.out.display()))?;
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = opts.threads {
            b = b.num_threads(t.max(1));
        }
        b.build()?
    };
    let threads = pool.current_num_threads();
    let t0 = Instant::now();
    let scene = crate::scene::load(&opts.scene, &opts.load)
        .map_err(|e| anyhow::anyhow!("{}: {e}", opts.scene))?;
    let load_s = t0.elapsed().as_secs_f64();
    let mut warnings = scene.warnings.clone();
    let ps = pool.install(|| PreparedScene::new(scene));
    log(&format!(
        "{}: {} triangles, {} lights, loaded in {load_s:.2} s, BVH in {:.3} s",
        opts.scene,
        ps.scene.triangle_count(),
        ps.lights.len(),
        ps.bvh_seconds
    ));
    let base = RenderSettings {
        width: opts.width,
        height: opts.height,
        max_depth: opts.max_depth,
        sky: opts.sky,
        threads: Some(threads),
        ..RenderSettings::default()
    };
    base.validate()?;
    let sky = base.effective_sky(&ps.scene);

    // The reference.
    let t = Instant::now();
    let (reference, ref_info) = match &opts.reference {
        ReferenceSource::File(path) => {
            let (w, h, px) = crate::image_io::read_linear(path)?;
            anyhow::ensure!(
                (w, h) == (opts.width, opts.height),
                "{}: the reference is {w}x{h}, the benchmark {}x{}",
                path.display(),
                opts.width,
                opts.height
            );
            let info = ReferenceInfo {
                source: path.display().to_string(),
                spp: None,
                seconds: 0.0,
                noise_rel_mse: None,
            };
            (px, info)
        }
        ReferenceSource::Spp(n) => {
            // Independent samples, so that the per-pixel variance estimates
            // the reference's own noise without the stratified sampler's bias.
            log(&format!(
                "reference: hemi cpu/bvh/nee/power/independent, {n} spp"
            ));
            let s = RenderSettings {
                spp: *n,
                seed: 0x7e7e_7e7e,
                sampler: Sampler::Independent,
                estimator: EstimatorChoice::Nee,
                light_pick: LightPick::Power,
                ..base.clone()
            };
            let (acc, _) = render(&ps, &s, &mut NoProgress)?;
            let info = ReferenceInfo {
                source: "hemi cpu/bvh/nee/power/independent".into(),
                spp: Some(*n),
                seconds: t.elapsed().as_secs_f64(),
                noise_rel_mse: Some(reference_noise_rel_mse(&acc)),
            };
            let px = acc.mean();
            crate::image_io::write_image(
                &opts.out.join("reference.exr"),
                opts.width,
                opts.height,
                &px,
                0.0,
            )?;
            (px, info)
        }
    };

    // The peer: export, start, and its own reference.
    let mut peer = None;
    let mut peer_reference = Vec::new();
    let mut peer_report = None;
    if let Some(p) = &opts.peer {
        let dir = opts.out.join("mitsuba");
        let export = mitsuba::export(
            &ps.scene,
            &dir,
            &mitsuba::ExportOptions {
                width: opts.width,
                height: opts.height,
                spp: 16,
                max_depth: opts.max_depth,
                sky,
                sampler: p.sampler,
            },
        )?;
        warnings.extend(
            export
                .warnings
                .iter()
                .map(|w| format!("mitsuba export: {w}")),
        );
        let (python, script) = mitsuba::locate(p.python.as_deref())?;
        let mut m =
            mitsuba::MitsubaPeer::start(&python, &script, &export.xml, &p.variant, threads)?;
        log(&format!(
            "peer: Mitsuba {} ({}, {} threads), scene loaded in {:.2} s; its reference at {} spp",
            m.info.mitsuba, m.info.variant, m.info.threads, m.info.load, p.reference_spp
        ));
        let t = Instant::now();
        let (w, h, px, _) = m.render(p.reference_spp, 0x7e7e)?;
        anyhow::ensure!(
            (w, h) == (opts.width, opts.height),
            "Mitsuba rendered {w}x{h}"
        );
        let reference_seconds = t.elapsed().as_secs_f64();
        crate::image_io::write_image(&opts.out.join("reference-mitsuba.exr"), w, h, &px, 0.0)?;
        peer_report = Some(PeerReport {
            name: format!("mitsuba/{}/{}", m.info.variant, p.sampler.name()),
            sampler: p.sampler.name().into(),
            info: m.info.clone(),
            export,
            reference_spp: p.reference_spp,
            reference_seconds,
            reference_vs_hemi: error_metrics(&px, &reference),
        });
        peer_reference = px;
        peer = Some(m);
    }

    // One warm-up render per configuration, discarded: what a process pays
    // once (a driver's shader compile into its disk cache, first-touch page
    // faults, thread start-up) is not a cost of the first sweep point. Seen
    // before this: lavapipe's first ToyCar render took 9.4 s, the next 0.2 s.
    for c in &opts.configs {
        render(&ps, &c.settings(&base, 1, u32::MAX), &mut NoProgress)?;
    }

    // The interleaved sweep.
    let mut runs = Vec::new();
    let total = opts.spp.len() * opts.seeds.len() * (opts.configs.len() + peer.is_some() as usize);
    let pixels = opts.width as f64 * opts.height as f64;
    for &spp in &opts.spp {
        for &seed in &opts.seeds {
            for c in &opts.configs {
                let s = c.settings(&base, spp, seed);
                let t = Instant::now();
                let (acc, report) = render(&ps, &s, &mut NoProgress)?;
                // A GPU's set-up (context, upload, acceleration structures,
                // shader compile, pipeline) is paid once per run, like the
                // BVH build: it goes with the build, not the render.
                let gpu_setup = report.gpu.as_ref().map_or(0.0, |g| {
                    let t = &g.seconds;
                    t.context + t.upload + t.bvh_upload + t.shader_compile + t.pipeline
                });
                let render_s = t.elapsed().as_secs_f64() - report.seconds.readback - gpu_setup;
                let t = Instant::now();
                let img = acc.mean();
                let readback_s = report.seconds.readback + t.elapsed().as_secs_f64();
                let errors = error_metrics(&img, &reference);
                let build_s = report.seconds.bvh_build + report.seconds.prepare + gpu_setup;
                runs.push(Run {
                    config: c.label(),
                    backend: c.backend.name().into(),
                    accel: c.accel.name().into(),
                    estimator: c.estimator.name().into(),
                    light_pick: c.light_pick.map(light_pick_name).unwrap_or("-").into(),
                    sampler: c.sampler.name().into(),
                    seed,
                    spp,
                    load_s,
                    build_s,
                    render_s,
                    readback_s,
                    jit_s: 0.0,
                    total_s: load_s + build_s + render_s + readback_s,
                    samples_per_s: spp as f64 * pixels / render_s.max(1e-9),
                    errors,
                });
                let r = runs.last().expect("just pushed");
                log(&format!(
                    "[{}/{total}] {} spp {spp} seed {seed}: {:.3} s, relMSE {:.3e}",
                    runs.len(),
                    r.config,
                    r.render_s,
                    r.errors.rel_mse
                ));
            }
            if let (Some(m), Some(pr)) = (peer.as_mut(), peer_report.as_ref()) {
                let (_, _, img, t) = m.render(spp, seed)?;
                let errors = error_metrics(&img, &peer_reference);
                runs.push(Run {
                    config: pr.name.clone(),
                    backend: pr.name.clone(),
                    accel: "mitsuba".into(),
                    estimator: "path (MIS)".into(),
                    light_pick: "mitsuba".into(),
                    sampler: pr.sampler.clone(),
                    seed,
                    spp,
                    load_s: pr.info.load,
                    build_s: 0.0,
                    render_s: t.render,
                    readback_s: t.readback,
                    jit_s: t.jit,
                    total_s: pr.info.load + t.wall + t.readback,
                    samples_per_s: spp as f64 * pixels / t.render.max(1e-9),
                    errors,
                });
                log(&format!(
                    "[{}/{total}] {} spp {spp} seed {seed}: {:.3} s (+{:.3} s JIT), relMSE {:.3e}",
                    runs.len(),
                    pr.name,
                    t.render,
                    t.jit,
                    errors.rel_mse
                ));
            }
        }
    }
    drop(peer);

    let mut labels: Vec<String> = opts.configs.iter().map(Config::label).collect();
    if let Some(pr) = &peer_report {
        labels.push(pr.name.clone());
    }
    let max_spp = *opts.spp.iter().max().expect("non-empty");
    let target = opts.target_rel_mse.unwrap_or_else(|| {
        let mut finals: Vec<f64> = labels
            .iter()
            .map(|l| {
                let at: Vec<f64> = runs
                    .iter()
                    .filter(|r| &r.config == l && r.spp == max_spp)
                    .map(|r| r.errors.rel_mse)
                    .collect();
                at.iter().sum::<f64>() / at.len().max(1) as f64
            })
            .collect();
        median(&mut finals)
    });
    let summaries = labels
        .iter()
        .map(|l| summarize(l, &runs, &opts.spp, target))
        .collect();

    let rays_report = opts.rays.as_ref().map(|ro| {
        log("ray throughput and BVH build benchmarks");
        pool.install(|| {
            let tris: Vec<[glam::Vec3; 3]> = (0..ps.scene.triangle_count())
                .map(|t| ps.scene.triangle(t))
                .collect();
            let params = crate::bvh::BuildParams::default();
            let mut builds = vec![rays::build_bench(&opts.scene, &tris, &params, ro.repeats).0];
            if ro.synthetic_triangles > 0 {
                let sphere = rays::sphere(ro.synthetic_triangles);
                builds.push(rays::build_bench("synthetic sphere", &sphere, &params, ro.repeats).0);
            }
            // Every traversal the sweep ran, under the stress suite's names
            // (`auto` may be either, so it measures both).
            let mut names: Vec<String> = Vec::new();
            for c in &opts.configs {
                let these: &[&str] = match (c.backend, c.accel) {
                    (Backend::Cpu, _) => &["cpu"],
                    (_, Accel::Bvh) => &["vulkan-bvh"],
                    (_, Accel::Rayquery) => &["vulkan-rayquery"],
                    (_, Accel::Auto) => &["vulkan-bvh", "vulkan-rayquery"],
                };
                for name in these {
                    if !names.iter().any(|n| n == name) {
                        names.push(name.to_string());
                    }
                }
            }
            let found = crate::stress::backend::backends_with(
                &crate::vk::ContextOptions::from_env(base.device.clone()),
                &names,
            )
            .map_err(|e| anyhow::anyhow!("ray benchmark: {e}"))?;
            let backends = found
                .available
                .iter()
                .map(|b| rays::ray_bench(b.as_ref(), &ps, opts.width, opts.height, ro.rays))
                .collect::<Result<Vec<_>, _>>()?;
            anyhow::Ok((RaysReport { builds, backends }, found.missing))
        })
    });
    let rays_report = match rays_report.transpose()? {
        Some((report, missing)) => {
            for m in &missing {
                log(&format!("ray benchmark: {m}"));
            }
            Some(report)
        }
        None => None,
    };

    Ok(BenchReport {
        version: crate::render::VERSION,
        scene: opts.scene.clone(),
        width: opts.width,
        height: opts.height,
        max_depth: opts.max_depth,
        sky,
        triangles: ps.scene.triangle_count(),
        lights: ps.lights.len(),
        threads,
        cpu: crate::render::cpu_name(),
        target_rel_mse: target,
        reference: ref_info,
        peer: peer_report,
        runs,
        summaries,
        rays: rays_report,
        warnings,
    })
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The runs as CSV, one row per run, columns [`CSV_COLUMNS`].
pub fn to_csv(rep: &BenchReport) -> String {
    let mut s = CSV_COLUMNS.join(",");
    s.push('\n');
    for r in &rep.runs {
        let e = &r.errors;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.1},{:e},{:e},{:e},{:e},{:e}",
            csv_field(&r.config),
            csv_field(&r.backend),
            csv_field(&r.accel),
            csv_field(&r.estimator),
            csv_field(&r.light_pick),
            csv_field(&r.sampler),
            r.seed,
            r.spp,
            rep.width,
            rep.height,
            r.load_s,
            r.build_s,
            r.render_s,
            r.readback_s,
            r.jit_s,
            r.total_s,
            r.samples_per_s,
            e.rmse,
            e.rel_mse,
            e.mae,
            e.mean_error,
            e.mean_error_se
        );
    }
    s
}

/// relMSE against seconds and against spp, log-log, one line per configuration.
pub fn write_plot(rep: &BenchReport, path: &Path) -> anyhow::Result<()> {
    use crate::plot::{loglog_panel, Axes, Series};
    use plotters::prelude::*;
    crate::plot::register_font()?;
    let root = BitMapBackend::new(path, (1600, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let panels = root.split_evenly((1, 2));
    let by_time: Vec<Series> = rep
        .summaries
        .iter()
        .map(|s| Series {
            label: s.config.clone(),
            points: s.curve.iter().map(|&(_, t, e)| (t, e)).collect(),
            markers: true,
        })
        .collect();
    let by_spp: Vec<Series> = rep
        .summaries
        .iter()
        .map(|s| Series {
            label: s.config.clone(),
            points: s.curve.iter().map(|&(n, _, e)| (n as f64, e)).collect(),
            markers: true,
        })
        .collect();
    let title = format!(
        "{} {}x{}: relMSE against time",
        rep.scene, rep.width, rep.height
    );
    let axes = Axes {
        title: &title,
        x_desc: "seconds (render + readback, mean over seeds)",
        y_desc: "relative MSE",
        x_fmt: &|v| format!("{v:.2}"),
        legend: SeriesLabelPosition::LowerLeft,
    };
    loglog_panel(&panels[0], &axes, &by_time)?;
    let axes = Axes {
        title: "relMSE against samples per pixel",
        x_desc: "samples per pixel",
        y_desc: "relative MSE",
        x_fmt: &|v| format!("{v:.0}"),
        legend: SeriesLabelPosition::LowerLeft,
    };
    loglog_panel(&panels[1], &axes, &by_spp)?;
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// Writes `bench.csv`, `bench.json` and `bench.png` into `dir`.
pub fn write_outputs(rep: &BenchReport, dir: &Path) -> anyhow::Result<()> {
    let csv = to_csv(rep);
    crate::image_io::write_atomic(&dir.join("bench.csv"), |w| w.write_all(csv.as_bytes()))?;
    let json = serde_json::to_string_pretty(rep)?;
    crate::image_io::write_atomic(&dir.join("bench.json"), |w| w.write_all(json.as_bytes()))?;
    write_plot(rep, &dir.join("bench.png"))
}

/// The printed table.
pub fn format_table(rep: &BenchReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "hemi bench: {} at {}x{}, max depth {}, {} threads ({}), {} triangles, {} lights",
        rep.scene,
        rep.width,
        rep.height,
        rep.max_depth,
        rep.threads,
        rep.cpu,
        rep.triangles,
        rep.lights
    );
    let r = &rep.reference;
    let _ = writeln!(
        s,
        "reference: {}{} ({:.1} s){}",
        r.source,
        r.spp.map(|n| format!(", {n} spp")).unwrap_or_default(),
        r.seconds,
        r.noise_rel_mse
            .map(|f| format!(", its own noise adds ~{f:.2e} to every relMSE"))
            .unwrap_or_default()
    );
    if let Some(p) = &rep.peer {
        let _ = writeln!(
            s,
            "peer: {} (Mitsuba {}, Dr.Jit {}), own reference {} spp ({:.1} s); \
             load {:.2} s; its reference vs hemi's: relMSE {:.2e}, mean error {:+.2e} ± {:.1e}",
            p.name,
            p.info.mitsuba,
            p.info.drjit,
            p.reference_spp,
            p.reference_seconds,
            p.info.load,
            p.reference_vs_hemi.rel_mse,
            p.reference_vs_hemi.mean_error,
            p.reference_vs_hemi.mean_error_se
        );
    }
    let _ = writeln!(
        s,
        "\ntime to relMSE {:.2e} (render + readback; 'setup' adds load + build, and JIT for Mitsuba):",
        rep.target_rel_mse
    );
    let peer_t = rep
        .peer
        .as_ref()
        .and_then(|p| rep.summaries.iter().find(|x| x.config == p.name))
        .and_then(|x| x.time_to_target.seconds());
    let _ = writeln!(
        s,
        "{:<28} {:>14} {:>18} {:>7} {:>12} {:>11} {:>22}{}",
        "config",
        "s to target",
        "s incl. setup",
        "slope",
        "M samples/s",
        "final relMSE",
        "final mean err ± se",
        if peer_t.is_some() { "   ÷ peer" } else { "" }
    );
    for x in &rep.summaries {
        let ratio = match (peer_t, x.time_to_target.seconds()) {
            (Some(p), Some(t)) if p > 0.0 => format!("   {:.2}", t / p),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "{:<28} {:>14} {:>18} {:>7} {:>12.3} {:>11.2e} {:>+11.2e} ± {:>8.1e}{ratio}",
            x.config,
            x.time_to_target.display(),
            x.time_to_target_with_setup.display(),
            x.slope
                .map(|f| format!("{:.2}", f.slope))
                .unwrap_or("-".into()),
            x.samples_per_s / 1e6,
            x.final_rel_mse,
            x.final_mean_error,
            x.final_mean_error_se
        );
    }
    if let Some(rays) = &rep.rays {
        let _ = writeln!(s, "\nBVH build (best of repeats):");
        for b in &rays.builds {
            let _ = writeln!(
                s,
                "  {:<40} {:>9} triangles {:>9.1} ms {:>8.0} ms/Mtri  SAH {:.1}  \
                 (the GPU's full tree: +{:.1} ms, SAH {:.1})",
                b.input, b.triangles, b.ms, b.ms_per_mtri, b.sah_cost, b.refine_ms, b.full_sah_cost
            );
        }
        for rb in &rays.backends {
            let on = if rb.threads > 0 {
                format!("{} threads", rb.threads)
            } else {
                rb.device.clone()
            };
            let _ = writeln!(s, "ray throughput ({}, {on}):", rb.backend);
            for k in [&rb.camera, &rb.bounce, &rb.shadow] {
                let _ = writeln!(
                    s,
                    "  {:<8} {:>9} rays {:>8.2} M rays/s  ({:.0}% {})",
                    k.kind,
                    k.rays,
                    k.rays_per_second / 1e6,
                    100.0 * k.hit_fraction,
                    if k.kind == "shadow" {
                        "occluded"
                    } else {
                        "hit"
                    }
                );
            }
        }
    }
    for w in &rep.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_takes_the_upper_middle_and_configurations_skip_light_picks_for_naive() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0]), 4.0);
        assert_eq!(median(&mut []), 0.0);
        let c = configurations(
            &[Backend::Cpu],
            &[Accel::Bvh],
            &[EstimatorChoice::Naive, EstimatorChoice::Nee],
            &[LightPick::Uniform, LightPick::Power],
            &[Sampler::Sobol, Sampler::Independent],
        );
        let labels: Vec<String> = c.iter().map(Config::label).collect();
        assert_eq!(
            labels,
            [
                "cpu/bvh/naive/sobol",
                "cpu/bvh/naive/independent",
                "cpu/bvh/nee/uniform/sobol",
                "cpu/bvh/nee/uniform/independent",
                "cpu/bvh/nee/power/sobol",
                "cpu/bvh/nee/power/independent"
            ]
        );
    }
}
