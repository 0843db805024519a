//! `hemi bench` and `hemi export-mitsuba`: the command-line front ends of
//! [`super::run`] and [`super::mitsuba::export`].

use super::mitsuba::MitsubaSampler;
use super::{Accel, BenchOptions, PeerOptions, RayOptions, ReferenceSource};
use crate::lights::LightPick;
use crate::pilot::EstimatorChoice;
use crate::render::{Backend, RenderSettings};
use crate::sampling::Sampler;
use crate::scene::LoadOptions;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Peer {
    Mitsuba,
}

/// Arguments of `hemi bench`.
#[derive(clap::Args, Clone, Debug)]
pub struct BenchArgs {
    /// A .gltf/.glb file or builtin:NAME (default builtin:cornell).
    pub scene: Option<String>,
    /// A converged linear reference image (.exr or .pfm) of the benchmark's size.
    #[arg(long, value_name = "FILE.exr", conflicts_with = "reference_spp")]
    pub reference: Option<PathBuf>,
    /// Render the reference with hemi at this many spp (default 16 × the largest sweep spp).
    #[arg(long, value_name = "N")]
    pub reference_spp: Option<u32>,
    /// Folder for bench.csv, bench.json, bench.png and the reference images.
    #[arg(long, value_name = "DIR", default_value = "out/bench")]
    pub out: PathBuf,
    /// A reduced sweep (about a minute on 2 cores): 128x128, spp 1..32, 2 seeds.
    #[arg(long)]
    pub quick: bool,
    /// Also run a peer renderer on the exported scene and add its curve.
    #[arg(long, value_enum)]
    pub peer: Option<Peer>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Largest spp of the sweep (1, 2, 4, … up to it).
    #[arg(long, value_name = "N")]
    pub spp_max: Option<u32>,
    /// Seeds per spp.
    #[arg(long, value_name = "N")]
    pub seeds: Option<u32>,
    /// relMSE whose time-to-reach is tabulated (default: the median of the configurations' final relMSE).
    #[arg(long, value_name = "X")]
    pub target_rel_mse: Option<f64>,
    /// Backends to run (default: every one available in this build).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub backend: Vec<Backend>,
    /// Vulkan traversals to run, each a configuration of its own (the CPU has one).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "bvh")]
    pub accel: Vec<Accel>,
    /// Estimators to run; `auto` (the pilot's choice, timed in each render) is one of its own.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "naive,nee")]
    pub estimator: Vec<EstimatorChoice>,
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "uniform,power,contribution"
    )]
    pub light_pick: Vec<LightPick>,
    /// Samplers to run, each a configuration of its own.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "sobol")]
    pub sampler: Vec<Sampler>,
    #[arg(long, default_value_t = 64)]
    pub max_depth: u32,
    /// Uniform sky radiance R,G,B (default: white for scenes without emitters).
    #[arg(long, value_parser = crate::cli_io::parse_rgb)]
    pub sky: Option<[f32; 3]>,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub camera: Option<String>,
    #[arg(long)]
    pub allow_external_uris: bool,
    /// Skip the ray throughput and BVH build microbenchmarks.
    #[arg(long)]
    pub no_rays: bool,
    /// Rays of each kind for the throughput benchmark.
    #[arg(long, value_name = "N")]
    pub rays: Option<usize>,
    /// The Python with Mitsuba 3 (default .venv-mitsuba/bin/python).
    #[arg(long, value_name = "PATH")]
    pub mitsuba_python: Option<PathBuf>,
    #[arg(long, default_value = "llvm_ad_rgb")]
    pub mitsuba_variant: String,
    /// Mitsuba's sampler: `independent` to compare with hemi's `--sampler
    /// independent`, `ldsampler` with hemi's `sobol`.
    #[arg(long, value_enum, default_value_t = MitsubaSampler::Independent)]
    pub mitsuba_sampler: MitsubaSampler,
    /// Print bench.json on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

impl BenchArgs {
    pub fn options(&self) -> anyhow::Result<BenchOptions> {
        let q = self.quick;
        let width = self.width.unwrap_or(if q { 128 } else { 256 });
        let height = self.height.unwrap_or(if q { 128 } else { 256 });
        let spp_max = self.spp_max.unwrap_or(if q { 32 } else { 256 }).max(1);
        let seeds = self.seeds.unwrap_or(if q { 2 } else { 3 }).max(1);
        let mut spp = vec![];
        let mut n = 1u32;
        while n < spp_max {
            spp.push(n);
            n = n.saturating_mul(2);
        }
        spp.push(spp_max);
        let reference_spp = self.reference_spp.unwrap_or(spp_max.saturating_mul(16));
        let reference = match &self.reference {
            Some(p) => ReferenceSource::File(p.clone()),
            None => ReferenceSource::Spp(reference_spp),
        };
        let backends = if self.backend.is_empty() {
            Backend::available()
        } else {
            self.backend.clone()
        };
        for b in &backends {
            anyhow::ensure!(
                *b != Backend::Auto,
                "--backend auto is not a configuration; name the backends"
            );
            // Named explicitly, Vulkan runs on any device, lavapipe included
            // (the default list keeps to hardware ones).
            let usable = match b {
                Backend::Vulkan => crate::vk::list_devices().is_ok_and(|d| !d.is_empty()),
                _ => true,
            };
            anyhow::ensure!(
                usable,
                "the {} backend has no device on this machine (see `hemi info`)",
                b.name()
            );
        }
        let settings = RenderSettings {
            width,
            height,
            max_depth: self.max_depth,
            sky: self.sky,
            ..RenderSettings::default()
        };
        settings.validate()?;
        Ok(BenchOptions {
            scene: self
                .scene
                .clone()
                .unwrap_or_else(|| "builtin:cornell".into()),
            load: LoadOptions {
                camera: self.camera.clone(),
                allow_external_uris: self.allow_external_uris,
                memory_budget: crate::limits::MemoryBudget::system().ok().flatten(),
            },
            width,
            height,
            max_depth: self.max_depth,
            sky: self.sky,
            reference,
            spp,
            seeds: (1..=seeds).collect(),
            configs: super::configurations(
                &backends,
                &self.accel,
                &self.estimator,
                &self.light_pick,
                &self.sampler,
            ),
            threads: self.threads,
            target_rel_mse: self.target_rel_mse,
            rays: (!self.no_rays).then(|| RayOptions {
                rays: self.rays.unwrap_or(if q { 200_000 } else { 1_000_000 }),
                synthetic_triangles: if q { 200_000 } else { 1_000_000 },
                repeats: if q { 2 } else { 3 },
            }),
            peer: self.peer.map(|Peer::Mitsuba| PeerOptions {
                python: self.mitsuba_python.clone(),
                variant: self.mitsuba_variant.clone(),
                sampler: self.mitsuba_sampler,
                reference_spp,
            }),
            out: self.out.clone(),
        })
    }
}

/// Runs the benchmark, writes its files and prints the table (or the JSON).
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let opts = args.options()?;
    let rep = super::run(&opts, &mut |line| eprintln!("hemi bench: {line}"))?;
    super::write_outputs(&rep, &opts.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", super::format_table(&rep));
        println!(
            "wrote {}/bench.csv, bench.json, bench.png",
            opts.out.display()
        );
    }
    Ok(())
}

/// Arguments of `hemi export-mitsuba`.
#[derive(clap::Args, Clone, Debug)]
pub struct ExportArgs {
    /// A .gltf/.glb file or builtin:NAME.
    pub scene: String,
    /// Output folder (scene.xml, meshes/, textures/).
    pub dir: PathBuf,
    #[arg(long, default_value_t = 512)]
    pub width: u32,
    #[arg(long, default_value_t = 512)]
    pub height: u32,
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    #[arg(long, default_value_t = 64)]
    pub max_depth: u32,
    #[arg(long, value_parser = crate::cli_io::parse_rgb)]
    pub sky: Option<[f32; 3]>,
    #[arg(long)]
    pub camera: Option<String>,
    #[arg(long)]
    pub allow_external_uris: bool,
    /// Mitsuba's sampler plugin (`ldsampler` is the closest to hemi's `sobol`).
    #[arg(long, value_enum, default_value_t = MitsubaSampler::Independent)]
    pub sampler: MitsubaSampler,
}

pub fn export(a: &ExportArgs) -> anyhow::Result<()> {
    let settings = RenderSettings {
        width: a.width,
        height: a.height,
        spp: a.spp,
        max_depth: a.max_depth,
        sky: a.sky,
        ..RenderSettings::default()
    };
    settings.validate()?;
    let opts = LoadOptions {
        camera: a.camera.clone(),
        allow_external_uris: a.allow_external_uris,
        memory_budget: crate::limits::MemoryBudget::system().ok().flatten(),
    };
    let scene =
        crate::scene::load(&a.scene, &opts).map_err(|e| anyhow::anyhow!("{}: {e}", a.scene))?;
    let sky = settings.effective_sky(&scene);
    let summary = super::mitsuba::export(
        &scene,
        &a.dir,
        &super::mitsuba::ExportOptions {
            width: a.width,
            height: a.height,
            spp: a.spp,
            max_depth: a.max_depth,
            sky,
            sampler: a.sampler,
        },
    )?;
    for w in &summary.warnings {
        eprintln!("hemi: warning: {}: {w}", a.scene);
    }
    eprintln!(
        "hemi: wrote {} ({} meshes, {} emitters, {} textures, {} triangles, coordinates × {})",
        summary.xml.display(),
        summary.meshes,
        summary.emitters,
        summary.textures,
        summary.triangles,
        summary.scale
    );
    Ok(())
}

/// Arguments of `hemi bench-skips`.
#[derive(clap::Args, Clone, Debug)]
pub struct SkipBenchArgs {
    #[arg(long, default_value_t = 128)]
    pub width: u32,
    #[arg(long, default_value_t = 128)]
    pub height: u32,
    #[arg(long, default_value_t = 32)]
    pub spp: u32,
    /// Interleaved rounds; each row reports the median.
    #[arg(long, default_value_t = 3)]
    pub rounds: u32,
    /// Backends to run (a Vulkan one with each --accel).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "cpu")]
    pub backend: Vec<Backend>,
    #[arg(long, value_enum, value_delimiter = ',', default_value = "bvh")]
    pub accel: Vec<Accel>,
    /// Vulkan device by index or name.
    #[arg(long)]
    pub device: Option<String>,
    /// Also time the scene analysis on these model files (with and without a sky).
    #[arg(long = "analyse", value_name = "FILE")]
    pub analyse: Vec<String>,
    /// Print the rows as JSON instead of Markdown.
    #[arg(long)]
    pub json: bool,
}

pub fn run_skips(a: &SkipBenchArgs) -> anyhow::Result<()> {
    let mut backends = Vec::new();
    for &b in &a.backend {
        match b {
            Backend::Vulkan => backends.extend(a.accel.iter().map(|&x| (b, x))),
            Backend::Auto => anyhow::bail!("--backend auto: name the backends to measure"),
            Backend::Cpu => backends.push((b, Accel::Bvh)),
        }
    }
    let o = super::skips::SkipBenchOptions {
        width: a.width,
        height: a.height,
        spp: a.spp,
        rounds: a.rounds,
        backends,
        device: a.device.clone(),
    };
    RenderSettings {
        width: o.width,
        height: o.height,
        spp: o.spp,
        ..RenderSettings::default()
    }
    .validate()?;
    // The models load first, so a bad path fails before the measurements.
    let mut scenes = vec![
        crate::scene::builtin::cornell_box(),
        crate::scene::builtin::furnace(0.5, 1.0),
    ];
    for f in &a.analyse {
        scenes.push(
            crate::scene::load(f, &LoadOptions::default())
                .map_err(|e| anyhow::anyhow!("{f}: {e}"))?,
        );
    }
    let rows = super::skips::run(&o, |r| {
        eprintln!(
            "hemi bench-skips: {} on {}: {:.2}× alone, {:.2}× with all",
            r.skip, r.backend, r.speedup_this, r.speedup_all
        )
    })?;
    let analysis = super::skips::analysis_cost(scenes);
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({ "skips": rows, "analysis": analysis })
            )?
        );
    } else {
        print!("{}", super::skips::markdown(&rows, &analysis, &o));
    }
    Ok(())
}
