//! The backends the stress checks run on. A backend joins the suite by
//! implementing [`StressBackend`] and being added to [`backends`]: every check
//! then runs on it and reports under its name.

use crate::accum::Accumulator;
use crate::bvh::Hit;
use crate::geometry::Ray;
use crate::render::{
    self, Backend, NoProgress, PreparedScene, RenderError, RenderReport, RenderSettings,
};
use rayon::prelude::*;

/// What a check needs from a backend: full renders, and batches of rays traced
/// against a prepared scene's geometry (for the leak and re-intersection
/// checks, which test the intersection routines directly).
pub trait StressBackend: Sync {
    fn name(&self) -> String;
    /// Renders `ps`; `settings.backend` is overridden with this backend's.
    fn render(
        &self,
        ps: &PreparedScene,
        settings: &RenderSettings,
    ) -> Result<(Accumulator, RenderReport), RenderError>;
    /// The closest hit of every ray (`0 < t < t_max`).
    fn closest(&self, ps: &PreparedScene, rays: &[Ray]) -> Vec<Option<Hit>>;
    /// Whether each ray hits anything (`0 < t < t_max`).
    fn occluded(&self, ps: &PreparedScene, rays: &[Ray]) -> Vec<bool>;
}

/// The CPU backend: [`crate::cpu`] renders, [`crate::bvh::Bvh`] traversal.
pub struct CpuBackend;

impl StressBackend for CpuBackend {
    fn name(&self) -> String {
        "cpu".into()
    }

    fn render(
        &self,
        ps: &PreparedScene,
        settings: &RenderSettings,
    ) -> Result<(Accumulator, RenderReport), RenderError> {
        let s = RenderSettings {
            backend: Backend::Cpu,
            ..settings.clone()
        };
        render::render(ps, &s, &mut NoProgress)
    }

    fn closest(&self, ps: &PreparedScene, rays: &[Ray]) -> Vec<Option<Hit>> {
        rays.par_iter().map(|r| ps.bvh.intersect(r)).collect()
    }

    fn occluded(&self, ps: &PreparedScene, rays: &[Ray]) -> Vec<bool> {
        rays.par_iter().map(|r| ps.bvh.occluded(r)).collect()
    }
}

/// Every backend available in this build and on this machine. Today that is
/// the CPU; a GPU backend adds itself here (after probing its device).
pub fn backends() -> Vec<Box<dyn StressBackend>> {
    vec![Box::new(CpuBackend)]
}
