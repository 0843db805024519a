//! BVH micro-benchmark: build time and CPU traversal throughput.
//!
//! ```text
//! cargo run --release --example bvh_bench -- [triangles] [rays] [c_isect] [max_leaf] [bins]
//! ```
//!
//! Scenes: a random soup of small triangles in the unit cube, and a
//! tessellated sphere shell with the same triangle count (a closed mesh, more
//! like real geometry). Rays start at random points inside the cube with
//! uniformly random directions; occlusion rays go between two random points
//! (finite `t_max`), like shadow rays. Throughput is over all rayon threads.

use glam::Vec3;
use hemi::bvh::{BuildParams, Bvh};
use hemi::geometry::Ray;
use hemi::sampling::rng::SeqRng;
use rayon::prelude::*;
use std::time::Instant;

fn v3(r: &mut SeqRng) -> Vec3 {
    Vec3::new(r.next_f32(), r.next_f32(), r.next_f32())
}

fn soup(n: usize) -> Vec<[Vec3; 3]> {
    let mut r = SeqRng::new(1, 1);
    // Edge length ~ (1/n)^(1/3)·2, so the soup has a few overlaps per cell.
    let size = 2.0 * (1.0 / n as f32).cbrt();
    (0..n)
        .map(|_| {
            let c = v3(&mut r);
            let mut o = || (v3(&mut r) - 0.5) * size;
            [c + o(), c + o(), c + o()]
        })
        .collect()
}

/// UV sphere of radius 0.45 centred in the unit cube, about `n` triangles.
fn sphere(n: usize) -> Vec<[Vec3; 3]> {
    let rings = ((n as f32 / 2.0).sqrt() as usize).max(2);
    let segs = rings;
    let p = |i: usize, j: usize| {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        let ph = std::f32::consts::TAU * j as f32 / segs as f32;
        Vec3::splat(0.5) + 0.45 * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
    };
    let mut tris = Vec::with_capacity(2 * rings * segs);
    for i in 0..rings {
        for j in 0..segs {
            let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    tris
}

fn rays(n: usize, occlusion: bool) -> Vec<Ray> {
    let mut r = SeqRng::new(2, 7);
    (0..n)
        .map(|_| {
            let o = v3(&mut r);
            if occlusion {
                let target = v3(&mut r);
                Ray {
                    origin: o,
                    dir: target - o,
                    t_max: 1.0,
                }
            } else {
                let d = (v3(&mut r) * 2.0 - 1.0).normalize_or(Vec3::X);
                Ray {
                    origin: o,
                    dir: d,
                    t_max: f32::INFINITY,
                }
            }
        })
        .collect()
}

fn arg<T: std::str::FromStr>(i: usize, default: T) -> T {
    std::env::args()
        .nth(i)
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let n: usize = arg(1, 1_000_000);
    let n_rays: usize = arg(2, 2_000_000);
    let defaults = BuildParams::default();
    let params = BuildParams {
        c_isect: arg(3, defaults.c_isect),
        max_leaf: arg(4, defaults.max_leaf),
        bins: arg(5, defaults.bins),
        ..defaults
    };
    println!(
        "threads {}  params {params:?}",
        rayon::current_num_threads()
    );
    let closest_rays = rays(n_rays, false);
    let shadow_rays = rays(n_rays, true);
    for (name, tris) in [("soup", soup(n)), ("sphere", sphere(n))] {
        let mut best_ms = f64::INFINITY;
        let mut bvh = None;
        for _ in 0..3 {
            let t = Instant::now();
            let b = Bvh::build_with(&tris, &params);
            best_ms = best_ms.min(t.elapsed().as_secs_f64() * 1e3);
            bvh = Some(b);
        }
        let bvh = bvh.unwrap();
        let s = bvh.stats();
        println!(
            "{name}: {} tris, build {best_ms:.0} ms ({:.0} ms/Mtri), {} nodes, depth {}, SAH {:.2}, max leaf {}",
            tris.len(),
            best_ms / (tris.len() as f64 / 1e6),
            s.nodes,
            s.max_depth,
            s.sah_cost,
            s.max_leaf_size
        );
        let t = Instant::now();
        let hits = closest_rays
            .par_iter()
            .filter(|r| bvh.intersect(r).is_some())
            .count();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "  closest hit: {:.2} Mrays/s ({hits} hits)",
            n_rays as f64 / dt / 1e6
        );
        let t = Instant::now();
        let occ = shadow_rays.par_iter().filter(|r| bvh.occluded(r)).count();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "  occlusion:   {:.2} Mrays/s ({occ} occluded)",
            n_rays as f64 / dt / 1e6
        );
        let t = Instant::now();
        let hits1 = closest_rays[..n_rays / 4]
            .iter()
            .filter(|r| bvh.intersect(r).is_some())
            .count();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "  closest hit, 1 thread: {:.2} Mrays/s ({hits1} hits)",
            (n_rays / 4) as f64 / dt / 1e6
        );
    }
}
