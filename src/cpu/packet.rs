//! The CPU renderer's tile loop: eight samples of one pixel side by side,
//! one per lane, vertex by vertex.
//!
//! Each lane runs the one-path kernel's own code ([`super::kernel`]'s
//! `Path::start`, `at_hit` and `leave`, the halves of `trace_path`) and the
//! pixel's sums take the eight results in sample order, so every sample is
//! the same bits as `trace_path`'s (`tests/render.rs`) and the image the same
//! as one path at a time. What the lanes share is the sampler: the samples of
//! one pixel have the same pair seeds, so a vertex's values for all eight
//! come from one call ([`vertex_lanes`]) whose hash rounds run across the
//! samples in 256-bit vectors, where one path's three pairs filled three
//! lanes of a 128-bit vector. The lanes step together: each vertex's values
//! are drawn for all eight while any path goes on (a finished path's lane
//! idles until the last ends), and before the rays, which do not need them,
//! so that their multiply chains overlap the tests. `BENCHMARKS.md` ("Since
//! 7dde3f6") has the gain and the variants that lost.

use super::kernel::{
    at_hit, camera_ray_jittered, leave, trace_path_rng, KernelParams, Path, PathFlags, RayCounts,
};
use super::render::TileResult;
use crate::render::PreparedScene;
use crate::sampling::rng::{pixel_and_first_vertex_lanes, vertex_lanes, PixelSeeds, LANES8};
use crate::sampling::{Rng, Sampler};
use glam::Vec3;

/// Paths side by side.
pub(super) const LANES: usize = LANES8;

/// The fewest samples a lane group runs (see the tail of [`render_tile`]).
const MIN_LIVE: usize = 4;

/// Slot `l` of every row of `rows`: one lane's values.
#[inline(always)]
fn lane<const K: usize>(rows: &[[f32; LANES]; K], l: usize) -> [f32; K] {
    std::array::from_fn(|k| rows[k][l])
}

/// One tile's sums over `samples`, eight samples of a pixel at a time.
#[allow(clippy::needless_range_loop)] // lane loops
pub(super) fn render_tile<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    (x0, y0, tile): (u32, u32, u32),
    samples: std::ops::Range<u32>,
) -> TileResult {
    let w = tile.min(params.width - x0);
    let h = tile.min(params.height - y0);
    let mut result = TileResult::new(x0, y0, w, h);
    let flags = PathFlags::new::<S>(ps, params);
    let mut paths = [None::<Path>; LANES];
    for dy in 0..h {
        for dx in 0..w {
            let i = (dy * w + dx) as usize;
            let (x, y) = (x0 + dx, y0 + dy);
            let pixel = y * params.width + x;
            let cache =
                (params.sampler == Sampler::Sobol).then(|| PixelSeeds::new(pixel, params.seed));
            let rng_of = |s: u32| match &cache {
                Some(seeds) => Rng::with_pixel_seeds(seeds, s),
                None => Rng::new(pixel, s, params.seed, params.sampler),
            };
            // The lane draws read the pixel and seeds, not the sample index.
            let rng = rng_of(samples.start);
            // Groups of eight, then a last one of at least `MIN_LIVE`.
            let groups = match samples.len() % LANES {
                r if r >= MIN_LIVE => samples.len().div_ceil(LANES),
                _ => samples.len() / LANES,
            };
            let grouped = (samples.start + (groups * LANES) as u32).min(samples.end);
            for s0 in (samples.start..grouped).step_by(LANES) {
                let live = ((grouped - s0) as usize).min(LANES);
                // Lanes past `live` draw values nobody reads.
                let sample: [u32; LANES] = std::array::from_fn(|l| s0 + l as u32);
                let (jitter, u0) = pixel_and_first_vertex_lanes(&rng, &sample);
                for l in 0..live {
                    let ray = camera_ray_jittered(ps, params, x, y, lane(&jitter, l));
                    paths[l] = Some(Path::start(ray, lane(&u0, l), &mut result.rays));
                }
                let mut done = [[0f32; 3]; LANES];
                let mut going = live;
                let mut bounce = 0;
                while going > 0 {
                    // Drawn before the rays (see the module's comment).
                    let u_next = vertex_lanes(&rng, &sample, bounce + 1);
                    for l in 0..live {
                        let Some(path) = &mut paths[l] else {
                            continue;
                        };
                        let hit = ps.bvh.intersect(&path.ray);
                        let v = at_hit::<S>(ps, params, &flags, path, hit, &mut result.rays);
                        let on = v.is_some_and(|v| {
                            let u = lane(&u_next, l);
                            leave::<S>(ps, params, &flags, path, &v, u, &mut result.rays)
                        });
                        if !on {
                            done[l] = path.radiance.to_array();
                            paths[l] = None;
                            going -= 1;
                        }
                    }
                    bounce += 1;
                }
                for l in 0..live {
                    result.add(i, done[l].into());
                }
            }
            // Fewer samples than `MIN_LIVE` run one at a time: a group draws
            // every vertex's values for all eight lanes, and with one sample
            // in it (a render's first pass) ran 1.6× slower so.
            for s in grouped..samples.end {
                let v = one_path::<S>(ps, params, (x, y), &rng_of(s), &mut result.rays);
                result.add(i, v);
            }
        }
    }
    result
}

/// [`trace_path_rng`] kept out of line: inlined beside the lane loop, it
/// grew the tile loop past the compiler's inlining budget for the path
/// code the lanes share, and the whole loop ran slower.
#[inline(never)]
fn one_path<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    (x, y): (u32, u32),
    rng: &Rng,
    counts: &mut RayCounts,
) -> Vec3 {
    trace_path_rng::<S>(ps, params, x, y, rng, counts)
}
