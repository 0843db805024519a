//! Progressive CPU rendering: passes of a few samples per pixel over 16×16
//! tiles with rayon, until the sample count or the time budget is reached, or
//! the render is cancelled. A cancel is seen between tiles; the pass it cuts
//! short is dropped whole, so every pixel keeps the same sample count.
//!
//! Each tile runs eight samples of a pixel side by side, and what samples
//! are left one sample of eight pixels side by side ([`super::packet`]).
//! Every pixel's samples are summed in sample order and every random number
//! depends only on (pixel, sample, dimension, seed), so the image is the same
//! bytes for any thread count and any pass schedule.

use super::kernel::{by_mask, KernelParams, RayCounts};
use super::packet::render_tile;
use crate::accum::Accumulator;
use crate::render::{Cancel, PreparedScene, Progress, StopReason};
use glam::Vec3;
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Tile side for images with enough tiles to keep every thread busy; smaller
/// images (a stress test's 8×8 at 65,536 spp) get tiles halved until there are
/// at least [`TILES_PER_THREAD`] per thread. Tiling never changes a pixel's sums.
const TILE: u32 = 16;
const TILES_PER_THREAD: u32 = 4;

/// What a CPU render did.
#[derive(Clone, Debug, Default)]
pub struct CpuRenderStats {
    pub rays: RayCounts,
    /// Samples whose radiance was NaN or infinite (dropped from the sums).
    pub nonfinite_samples: u64,
    pub seconds: f64,
}

pub(super) struct TileResult {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    sum: Vec<[f64; 3]>,
    sum_sq: Vec<[f64; 3]>,
    pub(super) rays: RayCounts,
    nonfinite: u64,
}

impl TileResult {
    pub(super) fn new(x0: u32, y0: u32, w: u32, h: u32) -> TileResult {
        let n = (w * h) as usize;
        TileResult {
            x0,
            y0,
            w,
            h,
            sum: vec![[0f64; 3]; n],
            sum_sq: vec![[0f64; 3]; n],
            rays: RayCounts::default(),
            nonfinite: 0,
        }
    }

    /// Adds one sample's radiance `l` to tile pixel `i` (a NaN or infinite
    /// one is counted instead).
    #[inline]
    pub(super) fn add(&mut self, i: usize, l: Vec3) {
        if !l.is_finite() {
            self.nonfinite += 1;
            return;
        }
        for c in 0..3 {
            let v = l[c] as f64;
            self.sum[i][c] += v;
            self.sum_sq[i][c] += v * v;
        }
    }
}

type TileFn =
    fn(&PreparedScene, &KernelParams, (u32, u32, u32), std::ops::Range<u32>) -> TileResult;

/// The tile loop monomorphised with each compiled-skip mask, so the chosen
/// kernel is fixed outside the per-sample loop.
static TILE_KERNELS: [TileFn; 64] = by_mask!(render_tile);
/// Renders into `acc` until `target_spp` samples per pixel are accumulated or
/// `time_limit` passes (checked between passes), or `progress` asks to stop
/// (between passes), or `cancel` is set (between tiles; the unfinished pass
/// is discarded).
pub fn render(
    ps: &PreparedScene,
    params: &KernelParams,
    acc: &mut Accumulator,
    target_spp: u32,
    time_limit: Option<Duration>,
    cancel: &Cancel,
    progress: &mut dyn Progress,
) -> (CpuRenderStats, StopReason) {
    let start = Instant::now();
    let count = |t: u32| params.width.div_ceil(t) * params.height.div_ceil(t);
    let mut tile = TILE;
    while tile > 1 && count(tile) < TILES_PER_THREAD * rayon::current_num_threads() as u32 {
        tile /= 2;
    }
    let tiles: Vec<(u32, u32, u32)> = (0..params.height.div_ceil(tile))
        .flat_map(|ty| (0..params.width.div_ceil(tile)).map(move |tx| (tx * tile, ty * tile, tile)))
        .collect();
    let mut stats = CpuRenderStats::default();
    let mut pass_spp = 1u32;
    let render_tile = TILE_KERNELS[params.spec.compiled_mask() as usize];
    let reason = loop {
        if acc.spp >= target_spp {
            break StopReason::SppReached;
        }
        let elapsed = start.elapsed();
        if let Some(limit) = time_limit {
            if elapsed >= limit {
                break StopReason::TimeLimit;
            }
        }
        if progress.should_stop() || cancel.is_cancelled() {
            break StopReason::Interrupted;
        }
        let s0 = acc.spp;
        let s1 = s0.saturating_add(pass_spp).min(target_spp);
        let pass_start = Instant::now();
        let results: Option<Vec<TileResult>> = tiles
            .par_iter()
            .map(|&t| (!cancel.is_cancelled()).then(|| render_tile(ps, params, t, s0..s1)))
            .collect();
        let Some(results) = results else {
            // Some tiles of this pass were skipped: keep none of it.
            break StopReason::Interrupted;
        };
        for r in results {
            for dy in 0..r.h {
                for dx in 0..r.w {
                    let src = (dy * r.w + dx) as usize;
                    let dst = ((r.y0 + dy) * params.width + r.x0 + dx) as usize;
                    acc.add(dst, r.sum[src], r.sum_sq[src]);
                }
            }
            stats.rays.add(&r.rays);
            stats.nonfinite_samples += r.nonfinite;
        }
        acc.spp = s1;
        progress.update(acc.spp, target_spp, start.elapsed());
        // Aim for passes of about half a second, and never run far past the budget.
        let per_spp = pass_start.elapsed().as_secs_f64() / (s1 - s0) as f64;
        let mut next = (0.5 / per_spp.max(1e-9)).clamp(1.0, 4096.0);
        // Passes that end on a multiple of eight samples run whole lane
        // groups (`packet`) after the first pass's one sample.
        let lanes = super::packet::LANES as u32;
        if next >= lanes as f64 {
            let end = s1.saturating_add(next as u32) / lanes * lanes;
            next = (end.max(s1.saturating_add(1)) - s1) as f64;
        }
        if let Some(limit) = time_limit {
            let left = limit.saturating_sub(start.elapsed()).as_secs_f64();
            next = next.min((left / per_spp.max(1e-9)).max(1.0));
        }
        pass_spp = next as u32;
    };
    stats.seconds = start.elapsed().as_secs_f64();
    (stats, reason)
}
