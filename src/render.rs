//! The backend-neutral render API the CLI and the tests call:
//! [`PreparedScene::new`] builds the BVH and light list once, and [`render`]
//! runs a backend over it into an [`Accumulator`], returning a [`RenderReport`]
//! (the `--json` output).
//!
//! ```no_run
//! use hemi::render::{render, PreparedScene, RenderSettings, NoProgress};
//! let scene = hemi::scene::load("builtin:cornell", &Default::default()).unwrap();
//! let prepared = PreparedScene::new(scene);
//! let settings = RenderSettings { spp: 16, ..RenderSettings::default() };
//! let (acc, report) = render(&prepared, &settings, &mut NoProgress).unwrap();
//! println!("{} spp, mean {:?}", acc.spp, acc.image_mean());
//! ```

use crate::accum::Accumulator;
use crate::bvh::{Bvh, BvhStats};
use crate::cpu::kernel::{Estimator, KernelParams, RayCounts};
use crate::lights::{LightList, LightPick};
use crate::pilot::{choose_estimator, EstimatorChoice, PilotReport};
use crate::sampling::Sampler;
use crate::scene::Scene;
use crate::specialize::{FeatureSet, SkipSet, Specialization, SpecializationReport};
use glam::Vec3;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The crate version and the commit it was built from.
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (", env!("HEMI_GIT_HASH"), ")");

/// A scene with everything the kernels derive from it, built once.
pub struct PreparedScene {
    pub scene: Scene,
    pub bvh: Bvh,
    pub lights: LightList,
    /// Unit geometric normal of each triangle's front face.
    pub tri_normal: Vec<Vec3>,
    /// Each triangle's rounding-error figures, for spawning rays off it.
    pub tri_errors: Vec<crate::geometry::TriErrors>,
    pub bvh_seconds: f64,
    /// The rest of [`PreparedScene::new`]: the per-triangle normals and
    /// error figures and the light list.
    pub prepare_seconds: f64,
    /// [`crate::specialize::closed_around_camera`], computed the first time a
    /// render with a sky asks (it walks every edge).
    closed: std::sync::OnceLock<bool>,
    /// Distinct for every `PreparedScene::new` in this process: a backend
    /// that keeps a scene on its device reuses it while the id is the same.
    pub id: u64,
}

impl PreparedScene {
    pub fn new(scene: Scene) -> PreparedScene {
        let start = Instant::now();
        let bvh = Bvh::build_indexed(&scene.positions, &scene.indices);
        let bvh_seconds = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let n = scene.triangle_count();
        let tri_normal = crate::bvh::par_map_range(n, |t| {
            let [a, b, c] = scene.triangle(t);
            crate::scene::triangle_normal(a, b, c)
        });
        let tri_errors = crate::bvh::par_map_range(n, |t| {
            let [a, b, c] = scene.triangle(t);
            crate::geometry::TriErrors::new(a, b, c)
        });
        let lights = LightList::build(&scene);
        let prepare_seconds = start.elapsed().as_secs_f64();
        static NEXT_ID: AtomicU64 = AtomicU64::new(0);
        PreparedScene {
            scene,
            bvh,
            lights,
            tri_normal,
            tri_errors,
            bvh_seconds,
            prepare_seconds,
            closed: std::sync::OnceLock::new(),
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// Whether the scene is closed around its camera, so no ray can reach a sky.
    pub fn is_closed(&self) -> bool {
        *self
            .closed
            .get_or_init(|| crate::specialize::closed_around_camera(self))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    Cpu,
    Vulkan,
    Auto,
}

/// How the Vulkan backend traverses the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Accel {
    /// The CPU-built binned-SAH BVH in storage buffers.
    Bvh,
    /// `VK_KHR_ray_query` over acceleration structures built on the device.
    Rayquery,
    /// Ray query where a hardware device has it, else the BVH (on lavapipe
    /// the BVH is faster, see BENCHMARKS.md).
    Auto,
}

impl Accel {
    pub fn name(self) -> &'static str {
        match self {
            Accel::Bvh => "bvh",
            Accel::Rayquery => "rayquery",
            Accel::Auto => "auto",
        }
    }
}

impl Backend {
    /// The concrete backends (not `Auto`) this build can render with, in the
    /// order `hemi bench` runs them. A backend joins the benchmark by being listed here.
    /// Vulkan is listed where a hardware device exists (the policy of
    /// `--backend auto`); lavapipe joins with `--backend cpu,vulkan`.
    pub fn available() -> Vec<Backend> {
        let mut v = vec![Backend::Cpu];
        if crate::vk::list_devices().is_ok_and(|d| {
            d.iter()
                .any(|d| d.device_type != ash::vk::PhysicalDeviceType::CPU)
        }) {
            v.push(Backend::Vulkan);
        }
        v
    }

    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Vulkan => "vulkan",
            Backend::Auto => "auto",
        }
    }
}

#[derive(Clone, Debug)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Target samples per pixel (`u32::MAX` with a time limit means "as many as fit").
    pub spp: u32,
    pub time_limit: Option<Duration>,
    pub seed: u32,
    pub max_depth: u32,
    /// A named estimator, or `auto`: the pilot's choice ([`crate::pilot`]).
    pub estimator: EstimatorChoice,
    pub light_pick: LightPick,
    /// Where the kernel's random dimensions come from ([`Sampler::Sobol`] by default).
    pub sampler: Sampler,
    /// Sky radiance; `None` means "the default": white for scenes without emitters, none otherwise.
    pub sky: Option<[f32; 3]>,
    pub backend: Backend,
    /// Worker threads for the CPU backend; `None` uses every core.
    pub threads: Option<usize>,
    /// Vulkan device by index or name; `None` picks the best.
    pub device: Option<String>,
    /// Vulkan traversal.
    pub accel: Accel,
    /// Set from outside (a signal, a UI) to stop the render early.
    pub cancel: Cancel,
    /// The skips a render may use where the scene allows
    /// ([`SkipSet::NONE`]: the general kernel). See [`crate::specialize`].
    pub skips: SkipSet,
}

/// A backend-neutral request to stop a render early. Backends check it between
/// units of work (the CPU between tiles and passes; a GPU backend between
/// dispatches) and keep only whole passes, so the image they return holds the
/// same number of samples in every pixel. Clones share one flag.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Cancel {
        Cancel::default()
    }

    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    #[inline]
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// The shared flag itself, for signal handlers that set it directly.
    pub fn flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.0)
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            spp: 64,
            time_limit: None,
            seed: 0,
            max_depth: 64,
            estimator: EstimatorChoice::Auto,
            light_pick: LightPick::Power,
            sampler: Sampler::Sobol,
            sky: None,
            backend: Backend::Cpu,
            threads: None,
            device: None,
            accel: Accel::Auto,
            cancel: Cancel::default(),
            skips: SkipSet::ALL,
        }
    }
}

/// Why a render stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    SppReached,
    TimeLimit,
    Interrupted,
}

/// Progress reporting and cancellation, polled between passes.
pub trait Progress: Send {
    fn update(&mut self, spp: u32, target_spp: u32, elapsed: Duration);
    fn should_stop(&self) -> bool {
        false
    }
}

pub struct NoProgress;

impl Progress for NoProgress {
    fn update(&mut self, _: u32, _: u32, _: Duration) {}
}

#[derive(Clone, Debug, Serialize)]
pub struct Seconds {
    pub load: f64,
    pub bvh_build: f64,
    /// What the kernels read besides the BVH, made with it: each
    /// triangle's normal and rounding-error figures, and the light list.
    pub prepare: f64,
    /// The `--estimator auto` pilot (0 for a named estimator); not in `render`.
    pub pilot: f64,
    pub render: f64,
    /// Copying the image from the device to host memory (0 for the CPU, whose
    /// accumulator is host memory).
    pub readback: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct RayReport {
    pub total: u64,
    pub camera: u64,
    pub bounce: u64,
    pub shadow: u64,
    pub per_second: f64,
}

/// The `--json` report of one render.
#[derive(Clone, Debug, Serialize)]
pub struct RenderReport {
    /// `CARGO_PKG_VERSION (commit)` of the binary that rendered.
    pub version: &'static str,
    pub scene: String,
    pub backend: &'static str,
    pub device: String,
    /// Driver name and version (Vulkan only).
    pub driver: String,
    /// CPU worker threads (0 for Vulkan).
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub stop_reason: StopReason,
    pub seed: u32,
    pub max_depth: u32,
    /// The estimator that rendered (`auto` resolved).
    pub estimator: Estimator,
    /// What `--estimator` asked for.
    pub estimator_setting: EstimatorChoice,
    /// How `--estimator auto` chose (`null` for a named estimator).
    pub estimator_pilot: Option<PilotReport>,
    pub light_pick: LightPick,
    pub sampler: Sampler,
    pub sky: Option<[f32; 3]>,
    pub seconds: Seconds,
    pub rays: RayReport,
    pub samples_per_second: f64,
    pub triangles: usize,
    pub lights: usize,
    /// The binary tree the backend walked or collapsed: the one built
    /// (leaves of up to 8 triangles, which the CPU tests as one group) for
    /// the CPU and for ray query, the full one (`Bvh::binary`) for the GPU's
    /// software BVH.
    pub bvh: BvhStats,
    /// Samples whose radiance was NaN or infinite (dropped from the image).
    pub nonfinite_samples: u64,
    /// Spawned rays that hit their own triangle, or shadow rays blocked by
    /// their own or the light's triangle (see `RayCounts::self_hits`).
    pub self_hits: u64,
    /// Rays that escaped the scene's enclosure through a closed face
    /// (`Enclosure::is_leak`); `null` when the scene declares no enclosure
    /// (glTF files).
    pub light_leaks: Option<u64>,
    pub image_mean: f64,
    /// Vulkan only: where the set-up and render time went.
    pub gpu: Option<GpuReport>,
    /// The features found and the skips used (`--explain`).
    pub specialization: SpecializationReport,
    pub warnings: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}")]
    Settings(String),
    /// The render would not fit in host memory (checked before allocating).
    #[error(transparent)]
    Memory(#[from] crate::limits::MemoryError),
    /// A GPU backend failed at run time: device lost, out of device memory, a
    /// pipeline or shader that would not build. `cpu_fallback` says whether the
    /// same settings can be rendered on the CPU instead; with `--backend auto`
    /// the caller does so and says why (see [`RenderError::allows_cpu_fallback`]).
    #[error("{backend} backend: {reason}")]
    Device {
        backend: &'static str,
        reason: String,
        cpu_fallback: bool,
    },
}

impl RenderError {
    /// Whether `--backend auto` may retry this render on the CPU.
    pub fn allows_cpu_fallback(&self) -> bool {
        matches!(
            self,
            RenderError::Device {
                cpu_fallback: true,
                ..
            }
        )
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), RenderError> {
        // Pixel indices are u32 in the kernels (and 32-bit invocation ids on a
        // GPU): 2^28 pixels (16384²) leaves them a factor 16 of headroom, and its
        // sample buffers alone (96 bytes a pixel, see `limits`) are 24 GiB, all
        // the memory of the machines this project targets. 2^15 per side allows
        // panoramas of up to 32768 × 8192 within that count.
        const MAX_SIDE: u32 = 1 << 15;
        const MAX_PIXELS: u64 = 1 << 28;
        if self.width == 0 || self.height == 0 {
            return Err(RenderError::Settings(
                "image width and height must be at least 1".into(),
            ));
        }
        if self.width > MAX_SIDE
            || self.height > MAX_SIDE
            || self.width as u64 * self.height as u64 > MAX_PIXELS
        {
            return Err(RenderError::Settings(format!(
                "image size {}x{} is too large: its sample buffers would need {} ({} bytes per pixel); the limit is {MAX_SIDE} pixels per side and {MAX_PIXELS} pixels in all",
                self.width,
                self.height,
                crate::limits::human(crate::limits::image_bytes(self.width, self.height)),
                crate::limits::BYTES_PER_PIXEL,
            )));
        }
        if self.spp == 0 {
            return Err(RenderError::Settings("--spp must be at least 1".into()));
        }
        if self.threads == Some(0) {
            return Err(RenderError::Settings(
                "--threads must be at least 1 (leave it out to use every core)".into(),
            ));
        }
        if self.max_depth == 0 {
            return Err(RenderError::Settings(
                "--max-depth must be at least 1".into(),
            ));
        }
        if let Some(s) = self.sky {
            if s.iter().any(|c| !c.is_finite() || *c < 0.0) {
                return Err(RenderError::Settings(
                    "--sky needs three finite, non-negative values".into(),
                ));
            }
        }
        Ok(())
    }

    /// The sky actually used for `scene`.
    pub fn effective_sky(&self, scene: &Scene) -> Option<[f32; 3]> {
        match self.sky {
            Some(s) => Some(s),
            None if !scene.has_emitters() => Some([1.0; 3]),
            None => None,
        }
    }
}

/// The kernel parameters of a render of `ps` with `settings`, before
/// specialisation ([`Specialization::GENERAL`]; [`render`] then chooses).
/// `--estimator auto` is resolved by the pilot ([`crate::pilot`]), on the
/// global rayon pool.
pub fn kernel_params(ps: &PreparedScene, settings: &RenderSettings) -> KernelParams {
    let base = kernel_params_with(ps, settings, Estimator::Nee);
    let (estimator, _) = choose_estimator(ps, &base, settings.estimator, settings.skips);
    KernelParams { estimator, ..base }
}

/// [`kernel_params`] with the estimator given.
fn kernel_params_with(
    ps: &PreparedScene,
    settings: &RenderSettings,
    estimator: Estimator,
) -> KernelParams {
    KernelParams {
        width: settings.width,
        height: settings.height,
        seed: settings.seed,
        max_depth: settings.max_depth,
        estimator,
        light_pick: settings.light_pick,
        sky: settings.effective_sky(&ps.scene).map(Vec3::from),
        sampler: settings.sampler,
        spec: Specialization::GENERAL,
    }
}

/// What the backend-specific part of a render hands back.
struct BackendRun {
    backend: &'static str,
    device: String,
    driver: String,
    threads: usize,
    rays: RayCounts,
    nonfinite_samples: u64,
    seconds: f64,
    reason: StopReason,
    gpu: Option<GpuReport>,
    /// What the backend built, uploaded or left out for this scene.
    notes: Vec<String>,
}

/// Vulkan specifics of a `--json` report.
#[derive(Clone, Debug, Serialize)]
pub struct GpuReport {
    /// `bvh` or `rayquery`: the traversal that ran.
    pub accel: Accel,
    pub acceleration_structures: Option<crate::vk::renderer::AccelReport>,
    pub seconds: crate::vk::renderer::GpuSeconds,
    pub dispatches: u32,
    pub float64: bool,
}

/// Renders `ps` with `settings` on the backend it names. `Backend::Auto` uses
/// a Vulkan device when one works and otherwise the CPU, with a warning
/// saying why; a software Vulkan device (lavapipe) counts only when named
/// with `--device`, because it runs on the same cores as the CPU backend and
/// slower (BENCHMARKS.md).
pub fn render(
    ps: &PreparedScene,
    settings: &RenderSettings,
    progress: &mut dyn Progress,
) -> Result<(Accumulator, RenderReport), RenderError> {
    settings.validate()?;
    let mut warnings = ps.scene.warnings.clone();
    let chosen = choose(ps, settings)?;
    let params = &chosen.params;
    let mut acc = Accumulator::new(settings.width, settings.height);
    let run = match settings.backend {
        Backend::Cpu => render_cpu(ps, settings, params, &mut acc, progress)?,
        Backend::Vulkan => render_vulkan(ps, settings, params, &mut acc, progress, &mut warnings)
            .map_err(vulkan_error)?,
        Backend::Auto if settings.device.is_none() && only_cpu_vulkan_devices() => {
            warnings.push(
                "--backend auto: using the CPU: the only Vulkan devices are CPU implementations (lavapipe), slower than the native CPU path here (BENCHMARKS.md); --backend vulkan or --device uses them anyway".into(),
            );
            render_cpu(ps, settings, params, &mut acc, progress)?
        }
        Backend::Auto => {
            match render_vulkan(ps, settings, params, &mut acc, progress, &mut warnings) {
                Ok(run) => run,
                Err(e) => {
                    warnings.push(format!(
                        "--backend auto: using the CPU because Vulkan failed: {e}"
                    ));
                    acc = Accumulator::new(settings.width, settings.height);
                    render_cpu(ps, settings, params, &mut acc, progress)?
                }
            }
        }
    };
    Ok(report(ps, settings, chosen, acc, run, warnings))
}

/// [`render`] on the Vulkan backend with a renderer already made for `ps`
/// (its scene uploaded, its kernels compiled): for callers that render many
/// scenes on one device, such as the stress backends, which would otherwise
/// pay for a context and a shader compile per render. The renderer fixes the
/// device and the traversal (`settings.backend`, `device` and `accel` are not
/// read); validation messages stay in its context's log.
pub fn render_with(
    ps: &PreparedScene,
    settings: &RenderSettings,
    progress: &mut dyn Progress,
    renderer: &mut crate::vk::VulkanRenderer,
) -> Result<(Accumulator, RenderReport), RenderError> {
    settings.validate()?;
    if renderer.scene_id != ps.id {
        return Err(RenderError::Settings(format!(
            "the Vulkan renderer was made for another scene than {}",
            ps.scene.source
        )));
    }
    let chosen = choose(ps, settings)?;
    let mut acc = Accumulator::new(settings.width, settings.height);
    let run = vulkan_run(ps, settings, &chosen.params, &mut acc, progress, renderer)
        .map_err(vulkan_error)?;
    let warnings = ps.scene.warnings.clone();
    Ok(report(ps, settings, chosen, acc, run, warnings))
}

/// What [`render`] chooses for a scene before it renders: the kernel
/// parameters with the estimator and the specialisation, and the reports of
/// both choices.
struct Chosen {
    params: KernelParams,
    specialization: SpecializationReport,
    pilot: Option<PilotReport>,
}

/// The choices of a render of `ps` with `settings`. The estimator pilot runs
/// on `settings.threads` workers.
fn choose(ps: &PreparedScene, settings: &RenderSettings) -> Result<Chosen, RenderError> {
    let base = kernel_params_with(ps, settings, Estimator::Nee);
    let (estimator, pilot) = match settings.estimator {
        EstimatorChoice::Auto => worker_pool(settings.threads)?
            .install(|| choose_estimator(ps, &base, settings.estimator, settings.skips)),
        named => choose_estimator(ps, &base, named, settings.skips),
    };
    let mut params = KernelParams { estimator, ..base };
    let features = FeatureSet::analyse(ps, &params);
    params.spec = Specialization::choose(&features, &params, settings.skips);
    let specialization = SpecializationReport::new(&features, &params, settings.skips, params.spec);
    Ok(Chosen {
        params,
        specialization,
        pilot,
    })
}

/// A rayon pool of `threads` workers (every core for `None`).
fn worker_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, RenderError> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t);
    }
    b.build()
        .map_err(|e| RenderError::Settings(format!("cannot start worker threads: {e}")))
}

fn vulkan_error(e: crate::vk::VkError) -> RenderError {
    RenderError::Device {
        backend: "Vulkan",
        reason: e.to_string(),
        cpu_fallback: true,
    }
}

/// The `--json` report of a finished render.
fn report(
    ps: &PreparedScene,
    settings: &RenderSettings,
    chosen: Chosen,
    acc: Accumulator,
    run: BackendRun,
    warnings: Vec<String>,
) -> (Accumulator, RenderReport) {
    let Chosen {
        params,
        mut specialization,
        pilot,
    } = chosen;
    specialization.notes = run.notes.clone();
    let rays = run.rays;
    let seconds = run.seconds.max(1e-9);
    let report = RenderReport {
        version: VERSION,
        scene: ps.scene.source.clone(),
        backend: run.backend,
        device: run.device,
        driver: run.driver,
        threads: run.threads,
        width: settings.width,
        height: settings.height,
        spp: acc.spp,
        stop_reason: run.reason,
        seed: settings.seed,
        max_depth: settings.max_depth,
        estimator: params.estimator,
        estimator_setting: settings.estimator,
        light_pick: settings.light_pick,
        sampler: settings.sampler,
        sky: settings.effective_sky(&ps.scene),
        seconds: Seconds {
            load: 0.0,
            bvh_build: ps.bvh_seconds,
            prepare: ps.prepare_seconds,
            pilot: pilot.as_ref().map_or(0.0, |p| p.seconds),
            render: run.seconds,
            readback: run.gpu.as_ref().map_or(0.0, |g| g.seconds.readback),
        },
        rays: RayReport {
            total: rays.total(),
            camera: rays.camera,
            bounce: rays.bounce,
            shadow: rays.shadow,
            per_second: rays.total() as f64 / seconds,
        },
        samples_per_second: acc.spp as f64 * settings.width as f64 * settings.height as f64
            / seconds,
        triangles: ps.scene.triangle_count(),
        lights: ps.lights.len(),
        // The tree this backend walked: the software BVH on a GPU walks the
        // full binary tree, refined from the build's during the upload.
        bvh: match &run.gpu {
            Some(g) if g.accel == Accel::Bvh => ps.bvh.binary().stats(),
            _ => ps.bvh.stats(),
        },
        nonfinite_samples: run.nonfinite_samples,
        self_hits: rays.self_hits,
        // Leaks are counted by the CPU kernel only (they need the enclosure).
        light_leaks: ps
            .scene
            .enclosure
            .as_ref()
            .filter(|_| run.backend == "cpu")
            .map(|_| rays.leaks),
        image_mean: acc.image_mean().0,
        gpu: run.gpu,
        estimator_pilot: pilot,
        specialization,
        warnings,
    };
    (acc, report)
}

/// Whether every Vulkan device is a software one (and there is at least one).
fn only_cpu_vulkan_devices() -> bool {
    crate::vk::list_devices().is_ok_and(|d| {
        !d.is_empty()
            && d.iter()
                .all(|d| d.device_type == ash::vk::PhysicalDeviceType::CPU)
    })
}

fn render_cpu(
    ps: &PreparedScene,
    settings: &RenderSettings,
    params: &KernelParams,
    acc: &mut Accumulator,
    progress: &mut dyn Progress,
) -> Result<BackendRun, RenderError> {
    let pool = worker_pool(settings.threads)?;
    let (stats, reason) = pool.install(|| {
        crate::cpu::render::render(
            ps,
            params,
            acc,
            settings.spp,
            settings.time_limit,
            &settings.cancel,
            progress,
        )
    });
    Ok(BackendRun {
        backend: "cpu",
        device: cpu_name(),
        driver: String::new(),
        threads: pool.current_num_threads(),
        rays: stats.rays,
        nonfinite_samples: stats.nonfinite_samples,
        seconds: stats.seconds,
        reason,
        gpu: None,
        notes: vec![format!(
            "CPU: tile loop monomorphised for compiled-skip mask {:#08b} (of {:#08b}); no Vulkan device, no acceleration structure",
            params.spec.compiled_mask(),
            crate::specialize::Skip::COMPILED
        )],
    })
}

fn render_vulkan(
    ps: &PreparedScene,
    settings: &RenderSettings,
    params: &KernelParams,
    acc: &mut Accumulator,
    progress: &mut dyn Progress,
    warnings: &mut Vec<String>,
) -> Result<BackendRun, crate::vk::VkError> {
    use crate::vk::{Context, ContextOptions, VulkanRenderer};
    let t = Instant::now();
    let ctx = Context::new(&ContextOptions {
        ray_query: settings.accel != Accel::Bvh,
        ..ContextOptions::from_env(settings.device.clone())
    })?;
    let context_seconds = t.elapsed().as_secs_f64();
    let ray_query = match settings.accel {
        Accel::Bvh => false,
        Accel::Rayquery => true,
        // Measured (BENCHMARKS.md): on lavapipe the software BVH is faster
        // than ray query on a real model, so auto keeps ray query for
        // hardware devices, where it is the fixed-function path.
        Accel::Auto => {
            ctx.accel.is_some() && ctx.info.device_type != ash::vk::PhysicalDeviceType::CPU
        }
    };
    let mut r = VulkanRenderer::new(&ctx, ps, ray_query)?;
    r.times.context = context_seconds;
    let run = vulkan_run(ps, settings, params, acc, progress, &mut r)?;
    // Dropped here so that the validation layer's report at device destruction
    // (leaks) is in the log too.
    let log = ctx.validation_log();
    drop(r);
    drop(ctx);
    warnings.extend(
        log.messages()
            .into_iter()
            .map(|m| format!("validation: {m}")),
    );
    Ok(run)
}

/// The render itself on a made renderer, shared by [`render`] and [`render_with`].
fn vulkan_run(
    ps: &PreparedScene,
    settings: &RenderSettings,
    params: &KernelParams,
    acc: &mut Accumulator,
    progress: &mut dyn Progress,
    r: &mut crate::vk::VulkanRenderer,
) -> Result<BackendRun, crate::vk::VkError> {
    let accel_report = r.accel_report();
    let (stats, reason) = r.render(ps, params, acc, settings, progress)?;
    let ctx = r.context();
    Ok(BackendRun {
        backend: "vulkan",
        device: ctx.info.name.clone(),
        driver: ctx.info.driver.clone(),
        threads: 0,
        rays: stats.rays,
        nonfinite_samples: stats.nonfinite_samples,
        seconds: stats.seconds,
        reason,
        gpu: Some(GpuReport {
            accel: if accel_report.is_some() {
                Accel::Rayquery
            } else {
                Accel::Bvh
            },
            acceleration_structures: accel_report,
            seconds: r.times.clone(),
            dispatches: stats.dispatches,
            float64: ctx.float64,
        }),
        notes: r.notes(),
    })
}

pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}
