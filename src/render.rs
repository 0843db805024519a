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
use crate::cpu::kernel::{Estimator, KernelParams};
use crate::lights::{LightList, LightPick};
use crate::scene::Scene;
use glam::Vec3;
use serde::Serialize;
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
}

impl PreparedScene {
    pub fn new(scene: Scene) -> PreparedScene {
        let start = Instant::now();
        let tris: Vec<[Vec3; 3]> = (0..scene.triangle_count())
            .map(|t| scene.triangle(t))
            .collect();
        let bvh = Bvh::build(&tris);
        let bvh_seconds = start.elapsed().as_secs_f64();
        let tri_normal = tris
            .iter()
            .map(|[a, b, c]| crate::scene::triangle_normal(*a, *b, *c))
            .collect();
        let tri_errors = tris
            .iter()
            .map(|[a, b, c]| crate::geometry::TriErrors::new(*a, *b, *c))
            .collect();
        let lights = LightList::build(&scene);
        PreparedScene {
            scene,
            bvh,
            lights,
            tri_normal,
            tri_errors,
            bvh_seconds,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    Cpu,
    Vulkan,
    Auto,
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
    pub estimator: Estimator,
    pub light_pick: LightPick,
    /// Sky radiance; `None` means "the default": white for scenes without emitters, none otherwise.
    pub sky: Option<[f32; 3]>,
    pub backend: Backend,
    /// Worker threads for the CPU backend; `None` uses every core.
    pub threads: Option<usize>,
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
            estimator: Estimator::Nee,
            light_pick: LightPick::Power,
            sky: None,
            backend: Backend::Cpu,
            threads: None,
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
    pub render: f64,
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
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub stop_reason: StopReason,
    pub seed: u32,
    pub max_depth: u32,
    pub estimator: Estimator,
    pub light_pick: LightPick,
    pub sky: Option<[f32; 3]>,
    pub seconds: Seconds,
    pub rays: RayReport,
    pub samples_per_second: f64,
    pub triangles: usize,
    pub lights: usize,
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
    pub warnings: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}")]
    Settings(String),
    #[error("the Vulkan backend is not available in this build yet; use --backend cpu (or auto)")]
    VulkanUnavailable,
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), RenderError> {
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
                "image size {}x{} is too large (at most {MAX_SIDE} per side and {MAX_PIXELS} pixels; the accumulator needs 48 bytes per pixel)",
                self.width, self.height
            )));
        }
        if self.spp == 0 {
            return Err(RenderError::Settings("--spp must be at least 1".into()));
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

/// Renders `ps` with `settings`; the CPU backend is the only one in this build.
pub fn render(
    ps: &PreparedScene,
    settings: &RenderSettings,
    progress: &mut dyn Progress,
) -> Result<(Accumulator, RenderReport), RenderError> {
    settings.validate()?;
    let mut warnings = ps.scene.warnings.clone();
    match settings.backend {
        Backend::Cpu => {}
        Backend::Auto => warnings.push(
            "--backend auto: using the CPU (the Vulkan backend is not in this build yet)".into(),
        ),
        Backend::Vulkan => return Err(RenderError::VulkanUnavailable),
    }
    let sky = settings.effective_sky(&ps.scene);
    let params = KernelParams {
        width: settings.width,
        height: settings.height,
        seed: settings.seed,
        max_depth: settings.max_depth,
        estimator: settings.estimator,
        light_pick: settings.light_pick,
        sky: sky.map(Vec3::from),
    };
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = settings.threads {
            b = b.num_threads(t.max(1));
        }
        b.build()
            .map_err(|e| RenderError::Settings(format!("cannot start worker threads: {e}")))?
    };
    let threads = pool.current_num_threads();
    let mut acc = Accumulator::new(settings.width, settings.height);
    let (stats, reason) = pool.install(|| {
        crate::cpu::render::render(
            ps,
            &params,
            &mut acc,
            settings.spp,
            settings.time_limit,
            progress,
        )
    });
    let rays = stats.rays;
    let report = RenderReport {
        version: VERSION,
        scene: ps.scene.source.clone(),
        backend: "cpu",
        device: cpu_name(),
        threads,
        width: settings.width,
        height: settings.height,
        spp: acc.spp,
        stop_reason: reason,
        seed: settings.seed,
        max_depth: settings.max_depth,
        estimator: settings.estimator,
        light_pick: settings.light_pick,
        sky,
        seconds: Seconds {
            load: 0.0,
            bvh_build: ps.bvh_seconds,
            render: stats.seconds,
        },
        rays: RayReport {
            total: rays.total(),
            camera: rays.camera,
            bounce: rays.bounce,
            shadow: rays.shadow,
            per_second: rays.total() as f64 / stats.seconds.max(1e-9),
        },
        samples_per_second: acc.spp as f64 * settings.width as f64 * settings.height as f64
            / stats.seconds.max(1e-9),
        triangles: ps.scene.triangle_count(),
        lights: ps.lights.len(),
        bvh: ps.bvh.stats(),
        nonfinite_samples: stats.nonfinite_samples,
        self_hits: rays.self_hits,
        light_leaks: ps.scene.enclosure.map(|_| rays.leaks),
        image_mean: acc.image_mean().0,
        warnings,
    };
    Ok((acc, report))
}

fn cpu_name() -> String {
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
