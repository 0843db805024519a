//! The CPU renderer's tile loop: eight samples of one pixel side by side,
//! one per lane, vertex by vertex; the samples left over, fewer than eight
//! per pixel (all of a render's first pass, and of every pass of a large
//! image or a slow scene, since passes aim at half a second), one sample of
//! eight pixels side by side.
//!
//! Each lane runs the one-path kernel's own code ([`super::kernel`]'s
//! `Path::start`, `at_hit` and `leave`, the halves of `trace_path`) and the
//! pixel's sums take the eight results in sample order, so every sample is
//! the same bits as `trace_path`'s (`tests/render.rs`) and the image the same
//! as one path at a time. What the lanes share is the sampler: a vertex's
//! values for all eight come from one call ([`vertex_lanes`]) whose hash
//! rounds run across the lanes in 256-bit vectors, where one path's three
//! pairs filled three lanes of a 128-bit vector; the samples of one pixel
//! also share their pair seeds, which eight pixels hash lane by lane. The
//! lanes step together: each vertex's values are drawn for all eight while
//! more than two paths go on (a finished path's lane idles; the lane loop
//! walks only the lanes still going, and the last two paths finish one at a
//! time, each drawing only its own values), and
//! before the rays, which do not need them, so that their multiply chains
//! overlap the tests. `BENCHMARKS.md` ("Since 7dde3f6", "Since 8f04b4f",
//! "Since fbe3372") has the gains and the variants that lost. For kernels
//! without textures, vertex colours or MIS, the lanes' arithmetic runs in
//! structure-of-arrays form instead ([`super::soa`], "Since 02c5c6e").

use super::kernel::{
    at_hit, camera_ray_jittered, finish_path, leave, trace_path_rng, KernelParams, Path, PathFlags,
    RayCounts,
};
use super::render::TileResult;
use crate::render::PreparedScene;
use crate::sampling::rng::{
    pixel_and_first_vertex_lanes, vertex_lanes, LaneKeys, PixelSeeds, LANES8,
};
use crate::sampling::{Rng, Sampler};
use glam::Vec3;

/// Paths side by side.
pub(super) const LANES: usize = LANES8;

/// A group's last paths, this many or fewer, finish one at a time: 38 % of
/// a Cornell render's eight-lane draws served one or two paths, and one
/// path's draw costs about a third of eight (`BENCHMARKS.md`, "Since
/// fbe3372": +2.2–2.7 % with 2 or 3, +0.5–1.6 % with 1, +0.1–0.9 % with 4).
pub(super) const TAIL: usize = 2;

/// The fewest paths a lane group runs (a tile's last few pixels run one at a time).
const MIN_LIVE: usize = 4;

/// Slot `l` of every row of `rows`: one lane's values.
#[inline(always)]
fn lane<const K: usize>(rows: &[[f32; LANES]; K], l: usize) -> [f32; K] {
    std::array::from_fn(|k| rows[k][l])
}

/// One tile's sums over `samples`: eight samples of a pixel at a time, then
/// the samples left, fewer than eight per pixel (all of a render's first
/// pass, and of every pass of a large or slow render), one sample of eight
/// pixels at a time. So every group but a tile's last is full.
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
    let xy_of = |i: u32| (x0 + i % w, y0 + i / w);
    let pixel_of = |(x, y): (u32, u32)| y * params.width + x;
    let grouped = samples.start + (samples.len() / LANES * LANES) as u32;
    // No pixel seeds to hash where no pixel has a group.
    let per_pixel = if grouped > samples.start { w * h } else { 0 };
    for i in 0..per_pixel {
        let (x, y) = xy_of(i);
        let pixel = pixel_of((x, y));
        let cache = (params.sampler == Sampler::Sobol).then(|| PixelSeeds::new(pixel, params.seed));
        let rng = match &cache {
            Some(seeds) => Rng::with_pixel_seeds(seeds, samples.start),
            None => Rng::new(pixel, samples.start, params.seed, params.sampler),
        };
        for s0 in (samples.start..grouped).step_by(LANES) {
            // The lane draws read `rng`'s pixel and seeds, not its sample index.
            let keys = LaneKeys::one_pixel(&rng, std::array::from_fn(|l| s0 + l as u32));
            let xy = [(x, y); LANES];
            let done = lanes::<S>(ps, params, &flags, &keys, &xy, LANES, &mut result);
            for l in 0..LANES {
                result.add(i as usize, done[l].into());
            }
        }
    }
    // Each sample in turn, so that a pixel's sums take its samples in order.
    for s in grouped..samples.end {
        for i0 in (0..w * h).step_by(LANES) {
            let live = ((w * h - i0) as usize).min(LANES);
            let xy: [(u32, u32); LANES] = std::array::from_fn(|l| xy_of(i0 + l as u32));
            // A tile's last few pixels run one at a time: a group draws
            // every vertex's values for all eight lanes, and with one path
            // in it ran 1.6× slower so.
            if live < MIN_LIVE {
                for l in 0..live {
                    let rng = Rng::new(pixel_of(xy[l]), s, params.seed, params.sampler);
                    let v = one_path::<S>(ps, params, xy[l], &rng, &mut result.rays);
                    result.add(i0 as usize + l, v);
                }
                continue;
            }
            // Lanes past `live` draw values, for pixels past the tile, that
            // nobody reads.
            let keys = LaneKeys::pixels(xy.map(pixel_of), s, params.seed, params.sampler);
            let done = lanes::<S>(ps, params, &flags, &keys, &xy, live, &mut result);
            for l in 0..live {
                result.add(i0 as usize + l, done[l].into());
            }
        }
    }
    result
}

/// [`run_lanes`], or its structure-of-arrays form ([`super::soa`]) where that applies.
#[inline(always)]
fn lanes<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    flags: &PathFlags,
    keys: &LaneKeys,
    xy: &[(u32, u32); LANES],
    live: usize,
    result: &mut TileResult,
) -> [[f32; 3]; LANES] {
    if super::soa::applies::<S>(flags) {
        super::soa::run_lanes::<S>(ps, params, flags, keys, xy, live, &mut result.rays)
    } else {
        run_lanes::<S>(ps, params, flags, keys, xy, live, result)
    }
}

/// The radiance of the first `live` paths of `keys` (lane `l` through pixel
/// `xy[l]`), stepped side by side vertex by vertex. One copy out of line for
/// both kinds of group: inlined, each got its own copy of the path code.
#[inline(never)]
#[allow(clippy::needless_range_loop)] // lane loops
fn run_lanes<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    flags: &PathFlags,
    keys: &LaneKeys,
    xy: &[(u32, u32); LANES],
    live: usize,
    result: &mut TileResult,
) -> [[f32; 3]; LANES] {
    let mut paths = [None::<Path>; LANES];
    let (jitter, u0) = pixel_and_first_vertex_lanes(keys);
    for l in 0..live {
        let (x, y) = xy[l];
        let ray = camera_ray_jittered(ps, params, x, y, lane(&jitter, l));
        paths[l] = Some(Path::start(ray, lane(&u0, l), &mut result.rays));
    }
    let mut done = [[0f32; 3]; LANES];
    // The lanes still going, ascending: compacted after every vertex without
    // a branch, so that the lane loop does not test (and mispredict) the
    // lanes whose paths have ended.
    let mut going: [u8; LANES] = std::array::from_fn(|l| l as u8);
    let mut n_going = live;
    let mut bounce = 0;
    while n_going > 0 {
        if n_going <= TAIL {
            // The last paths run on one at a time, each drawing only its
            // own values: an eight-lane draw costs about three of one path's.
            for &l in &going[..n_going] {
                let l = usize::from(l);
                let Some(path) = &mut paths[l] else {
                    unreachable!("lane {l} is going")
                };
                finish_path::<S>(ps, params, flags, path, &keys.rng(l), &mut result.rays);
                done[l] = path.radiance.to_array();
            }
            break;
        }
        // Drawn before the rays (see the module's comment).
        let u_next = vertex_lanes(keys, bounce + 1);
        let mut kept = 0;
        for i in 0..n_going {
            let l = usize::from(going[i]);
            let Some(path) = &mut paths[l] else {
                unreachable!("lane {l} is going")
            };
            let hit = ps.bvh.intersect(&path.ray);
            let v = at_hit::<S>(ps, params, flags, path, hit, &mut result.rays);
            let on = v.is_some_and(|v| {
                let u = lane(&u_next, l);
                leave::<S>(ps, params, flags, path, &v, u, &mut result.rays)
            });
            // The sum so far; the last vertex's stays.
            done[l] = path.radiance.to_array();
            going[kept] = l as u8;
            kept += usize::from(on);
        }
        n_going = kept;
        bounce += 1;
    }
    done
}

/// [`trace_path_rng`] kept out of line, as the lane loop is: measured when
/// the lane loop still sat in the tile loop, inlining it beside that grew
/// the tile loop past the compiler's inlining budget for the path code the
/// lanes share, and the whole loop ran slower.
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
