//! The `hemi` command line: parses flags, calls the library, prints.

use anyhow::{anyhow, bail, Context, Result};
use clap::{Parser, Subcommand};
use hemi::lights::LightPick;
use hemi::limits::MemoryBudget;
use hemi::pilot::EstimatorChoice;
use hemi::render::{Accel, Backend, Cancel, Progress, RenderSettings, StopReason};
use hemi::sampling::Sampler;
use hemi::scene::{self, LoadOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "hemi",
    version = hemi::render::VERSION,
    about = "A headless, physically based path tracer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (the built-in Cornell box when none is given).
    Render(RenderArgs),
    /// The seed's part one: Riemann sums, Monte Carlo, stratification and
    /// importance sampling on Equations 3 and 5, against precise references.
    Integrate(hemi::integrate::cli::IntegrateArgs),
    /// Run time against error: a sweep of spp and seeds per configuration
    /// (backend × accel × estimator × light pick) against a converged reference,
    /// ray throughput and BVH build microbenchmarks, optionally beside Mitsuba 3.
    Bench(hemi::bench::cli::BenchArgs),
    /// Write the scene as a Mitsuba 3 scene (XML, PLY meshes, EXR textures).
    ExportMitsuba(hemi::bench::cli::ExportArgs),
    /// The numerical stress suite on every available backend (docs/stress.md).
    Stress(StressArgs),
    /// The speed-up of each scene-driven skip, general kernel vs specialised, side by side.
    BenchSkips(hemi::bench::cli::SkipBenchArgs),
    /// List the Vulkan devices and whether each supports ray query.
    Info {
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A .gltf/.glb file, or builtin:cornell | builtin:cornell-multilight | builtin:furnace.
    scene: Option<String>,
    /// Output image (.png, .exr, .hdr, .pfm); may be given several times.
    #[arg(short, long = "output", default_value = "hemi.png")]
    output: Vec<PathBuf>,
    /// Samples per pixel (with --time-limit: at most this many).
    #[arg(long)]
    spp: Option<u32>,
    /// Stop after this many seconds (progressive), reporting the samples done.
    #[arg(long, value_parser = parse_seconds)]
    time_limit: Option<f64>,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Longest path in segments: 1 = emitters seen directly, 2 = direct light, ...
    #[arg(long, default_value_t = 64)]
    max_depth: u32,
    /// naive, nee, mis (NEE and bounces combined by the power heuristic), or
    /// auto: a short pilot picks naive or nee, whichever needs less work to
    /// the same error for this scene (`--explain` shows its figures).
    #[arg(long, value_enum, default_value_t = EstimatorChoice::Auto)]
    estimator: EstimatorChoice,
    #[arg(long, value_enum, default_value_t = LightPick::Power)]
    light_pick: LightPick,
    /// Where the random numbers come from: Owen-scrambled Sobol (stratified) or independent.
    #[arg(long, value_enum, default_value_t = Sampler::Sobol)]
    sampler: Sampler,
    /// Uniform sky radiance R,G,B (default: 1,1,1 for scenes without emitters, none otherwise).
    #[arg(long, value_parser = hemi::cli_io::parse_rgb)]
    sky: Option<[f32; 3]>,
    /// cpu, vulkan, or auto (Vulkan where a device works, else the CPU, saying why).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// Vulkan device by index or (part of its) name, as `hemi info` lists them.
    #[arg(long)]
    device: Option<String>,
    /// Vulkan traversal: the software BVH, ray query, or ray query where supported.
    #[arg(long, value_enum, default_value_t = Accel::Auto)]
    accel: Accel,
    /// Worker threads for the CPU backend (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// PNG exposure in stops.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = parse_finite)]
    exposure: f32,
    /// glTF camera by index or name (default: the first).
    #[arg(long)]
    camera: Option<String>,
    /// Allow URIs that are absolute or leave the scene's folder.
    #[arg(long)]
    allow_external_uris: bool,
    /// Print a JSON report on stdout.
    #[arg(long)]
    json: bool,
    /// Which skips the scene-specialised kernel may use: `all` (those the
    /// scene allows), `none` (the general kernel), or a comma-separated list
    /// (nee, light-cdf, textures, vertex-colors, sky, hit-emission,
    /// shadow-cull, zero-throughput, last-bounce).
    #[arg(long, default_value = "all", value_parser = hemi::specialize::SkipSet::parse)]
    skips: hemi::specialize::SkipSet,
    /// Print the scene's features and which code paths were compiled in or
    /// skipped (on stderr; `--json` carries the same under `specialization`).
    #[arg(long)]
    explain: bool,
}

#[derive(clap::Args)]
struct StressArgs {
    /// Smaller images and fewer cases: what `make test` runs.
    #[arg(long)]
    quick: bool,
    /// Run only this check (repeatable): scale, leak, reintersect, energy, high-spp, models.
    #[arg(long = "check")]
    checks: Vec<String>,
    /// The glTF sample models folder.
    #[arg(long, default_value = "../shared/assets/gltf-samples")]
    assets: PathBuf,
    /// Worker threads for the CPU backend (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run only on this backend (repeatable): cpu, vulkan-bvh, vulkan-rayquery
    /// (default: every one this machine has).
    #[arg(long = "backend")]
    backends: Vec<String>,
    /// Print one JSON report on stdout instead of tables.
    #[arg(long)]
    json: bool,
}

fn cmd_stress(a: StressArgs) -> Result<()> {
    let opts = hemi::stress::StressOptions {
        quick: a.quick,
        assets: a.assets,
        threads: a.threads,
        only: a.checks,
        backends: a.backends,
    };
    let json = a.json;
    let report = hemi::stress::run(&opts, |c| {
        if !json {
            hemi::cli_io::out(&hemi::stress::format_check(c));
        }
    })
    .map_err(|e| anyhow!(e))?;
    if json {
        hemi::cli_io::out(&serde_json::to_string_pretty(&report)?);
    } else {
        let on: Vec<String> = report
            .backends
            .iter()
            .zip(&report.devices)
            .map(|(b, d)| format!("{b} ({d})"))
            .collect();
        hemi::cli_io::out(&format!(
            "hemi stress {}: {} in {:.1} s on {}",
            report.version,
            if report.passed {
                "all checks passed"
            } else {
                "FAILED"
            },
            report.seconds,
            on.join(", ")
        ));
        for m in &report.missing_backends {
            hemi::cli_io::out(&format!("not run: {m}"));
        }
    }
    if !report.passed {
        let failed: Vec<String> = report
            .checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| format!("{} ({})", c.check, c.backend))
            .collect();
        bail!("stress checks failed: {}", failed.join(", "));
    }
    Ok(())
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err("must be a positive number of seconds".into())
    }
}

fn parse_finite(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("must be a finite number".into()),
        Err(_) => Err(format!("'{s}' is not a number")),
    }
}

/// Progress on stderr: a bar on a terminal; otherwise (logs, pipes) one line
/// after the first pass and then at most one every [`LOG_EVERY`].
struct Bar {
    bar: Option<indicatif::ProgressBar>,
    log: bool,
    last_log: Option<Duration>,
}

/// A line every 10 s shows a log reader that a long render is alive without
/// filling the log (a day-long render writes under 9000 lines).
const LOG_EVERY: Duration = Duration::from_secs(10);

impl Progress for Bar {
    fn update(&mut self, spp: u32, target: u32, elapsed: Duration) {
        if let Some(b) = &self.bar {
            if target != u32::MAX {
                b.set_length(target as u64);
            }
            b.set_position(spp as u64);
        } else if self.log && self.last_log.is_none_or(|t| elapsed >= t + LOG_EVERY) {
            self.last_log = Some(elapsed);
            let of = if target == u32::MAX {
                String::new()
            } else {
                format!(" of {target}")
            };
            eprintln!("hemi: {spp}{of} spp after {:.1} s", elapsed.as_secs_f64());
        }
    }
}

fn cmd_render(a: RenderArgs) -> Result<ExitCode> {
    // First, so that a signal at any later point is a request to stop, not a kill.
    let cancel = Cancel::new();
    let interrupts =
        hemi::signals::install(&cancel).context("cannot install the signal handlers")?;
    let spec = a.scene.clone().unwrap_or_else(|| "builtin:cornell".into());
    // Output problems are found before any work is done.
    for o in &a.output {
        hemi::image_io::check_output(o)?;
    }
    let settings = RenderSettings {
        width: a.width,
        height: a.height,
        spp: match (a.spp, a.time_limit) {
            (Some(s), _) => s,
            (None, Some(_)) => u32::MAX,
            (None, None) => 64,
        },
        time_limit: a.time_limit.map(Duration::from_secs_f64),
        seed: a.seed,
        max_depth: a.max_depth,
        estimator: a.estimator,
        light_pick: a.light_pick,
        sampler: a.sampler,
        sky: a.sky,
        backend: a.backend,
        threads: a.threads,
        device: a.device.clone(),
        accel: a.accel,
        cancel: cancel.clone(),
        skips: a.skips,
    };
    settings.validate()?;
    // The sample buffers are checked before the scene is read, and what is
    // left of the budget bounds the scene.
    let budget = MemoryBudget::system().map_err(|e| anyhow!(e))?;
    let image_bytes = hemi::limits::image_bytes(a.width, a.height);
    if let Some(b) = budget {
        b.check(
            || {
                format!(
                    "a {}x{} render ({} bytes per pixel)",
                    a.width,
                    a.height,
                    hemi::limits::BYTES_PER_PIXEL
                )
            },
            image_bytes,
        )?;
    }
    let t0 = Instant::now();
    let opts = LoadOptions {
        camera: a.camera.clone(),
        allow_external_uris: a.allow_external_uris,
        memory_budget: budget.map(|b| b.less(image_bytes)),
    };
    let scene = scene::load(&spec, &opts).map_err(|e| anyhow!("{spec}: {e}"))?;
    let load_seconds = t0.elapsed().as_secs_f64();
    for w in &scene.warnings {
        eprintln!("hemi: warning: {spec}: {w}");
    }
    let prepared = hemi::render::PreparedScene::new(scene);
    let terminal = std::io::stderr().is_terminal();
    let bar = if terminal && !a.json {
        let b = indicatif::ProgressBar::new(settings.spp.min(1 << 20) as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} spp")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let mut progress = Bar {
        bar,
        log: !terminal,
        last_log: None,
    };
    let (acc, mut report) = hemi::render::render(&prepared, &settings, &mut progress)?;
    // The scene's own warnings were printed above; these are the render's (e.g. a fallback).
    for w in report.warnings.iter().skip(prepared.scene.warnings.len()) {
        eprintln!("hemi: {w}");
    }
    if let Some(b) = &progress.bar {
        b.finish_and_clear();
    }
    if a.explain {
        if let Some(p) = &report.estimator_pilot {
            eprint!("{}", p.text());
        }
        eprint!("{}", report.specialization.text());
    }
    report.seconds.load = load_seconds;
    let outs: Vec<String> = a.output.iter().map(|o| o.display().to_string()).collect();
    let interrupted = report.stop_reason == StopReason::Interrupted;
    if interrupted && acc.spp == 0 {
        if a.json {
            hemi::cli_io::out(&serde_json::to_string_pretty(&report)?);
        }
        eprintln!(
            "hemi: interrupted by {} before the first pass finished; nothing written",
            interrupts.name()
        );
        return Ok(ExitCode::from(interrupts.exit_status()));
    }
    let pixels = acc.mean();
    for o in &a.output {
        hemi::image_io::write_image(o, a.width, a.height, &pixels, a.exposure)?;
    }
    if a.json {
        hemi::cli_io::out(&serde_json::to_string_pretty(&report)?);
    } else if !interrupted {
        eprintln!(
            "hemi: {} spp in {:.2} s ({:.1} M rays/s, {} triangles, {} lights) -> {}",
            report.spp,
            report.seconds.render,
            report.rays.per_second / 1e6,
            report.triangles,
            report.lights,
            outs.join(", ")
        );
    }
    if report.nonfinite_samples > 0 {
        eprintln!(
            "hemi: warning: {} samples were NaN or infinite and were dropped",
            report.nonfinite_samples
        );
    }
    if interrupted {
        let target = if settings.spp == u32::MAX {
            String::new()
        } else {
            format!(" of {}", settings.spp)
        };
        eprintln!(
            "hemi: interrupted by {}: wrote {} spp{target} after {:.2} s -> {}",
            interrupts.name(),
            acc.spp,
            report.seconds.render,
            outs.join(", ")
        );
        return Ok(ExitCode::from(interrupts.exit_status()));
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_info(json: bool) -> Result<ExitCode> {
    match hemi::vk::list_devices() {
        Ok(devs) => {
            if json {
                hemi::cli_io::out(&serde_json::to_string_pretty(&devs)?);
                return Ok(ExitCode::SUCCESS);
            }
            if devs.is_empty() {
                hemi::cli_io::out("Vulkan loader found, but no devices");
            }
            for d in devs {
                hemi::cli_io::out(&format!(
                    "[{}] {} ({}, Vulkan {}, driver {})\n    ray query: {}, acceleration structures: {}, largest storage buffer: {} MiB",
                    d.index,
                    d.name,
                    d.kind,
                    d.api_version,
                    d.driver,
                    if d.ray_query { "yes" } else { "no" },
                    if d.acceleration_structure { "yes" } else { "no" },
                    d.max_storage_buffer_range >> 20
                ));
                if let Some(l) = &d.acceleration_structure_limits {
                    hemi::cli_io::out(&format!(
                        "    acceleration structure limits: {} primitives, {} geometries, {} instances per structure; scratch alignment {} bytes",
                        l.max_primitive_count, l.max_geometry_count, l.max_instance_count, l.min_scratch_offset_alignment
                    ));
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(hemi::vk::VkError::NoLoader(msg)) => {
            if json {
                hemi::cli_io::out("[]");
            }
            eprintln!(
                "hemi: no Vulkan loader was found ({msg}); only the CPU backend is available"
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => bail!(e),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) => cmd_render(a),
        Command::Integrate(a) => hemi::integrate::cli::run(&a).map(|()| ExitCode::SUCCESS),
        Command::Bench(a) => hemi::bench::cli::run(&a).map(|()| ExitCode::SUCCESS),
        Command::ExportMitsuba(a) => hemi::bench::cli::export(&a).map(|()| ExitCode::SUCCESS),
        Command::Stress(a) => cmd_stress(a).map(|()| ExitCode::SUCCESS),
        Command::BenchSkips(a) => hemi::bench::cli::run_skips(&a).map(|()| ExitCode::SUCCESS),
        Command::Info { json } => cmd_info(json),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("hemi: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
