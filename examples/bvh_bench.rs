//! BVH micro-benchmark: build time and CPU traversal throughput.
//!
//! ```text
//! cargo run --release --example bvh_bench -- [triangles] [rays] [c_isect] [max_leaf] [bins]
//! ```
//!
//! Scenes: a random soup of small triangles in the unit cube, and a
//! tessellated sphere shell with the same triangle count (both from
//! `hemi::bench::rays`). Rays start at random points inside the cube with
//! uniformly random directions; occlusion rays go between two random points
//! (finite `t_max`), like shadow rays. Throughput is over all rayon threads,
//! except the single-thread lines, which compare the CPU's 8-wide walk with
//! the binary one.
//! `hemi bench` runs the same build benchmark and scene-derived ray sets.

use hemi::bench::rays::{build_bench, cube_rays, soup, sphere};
use hemi::bvh::BuildParams;
use hemi::geometry::Ray;
use rayon::prelude::*;
use std::time::Instant;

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
    let closest_rays = cube_rays(n_rays, false, 7);
    let shadow_rays = cube_rays(n_rays, true, 7);
    for (name, tris) in [("soup", soup(n)), ("sphere", sphere(n))] {
        let (b, bvh) = build_bench(name, &tris, &params, 3);
        println!(
            "{name}: {} tris, build {:.0} ms ({:.0} ms/Mtri), {} nodes, depth {}, SAH {:.2}, max leaf {}",
            tris.len(),
            b.ms,
            b.ms_per_mtri,
            b.nodes,
            b.max_depth,
            b.sah_cost,
            bvh.stats().max_leaf_size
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
        let one_thread = |name: &str, trace: &dyn Fn(&Ray) -> bool| {
            let rays = &closest_rays[..n_rays / 4];
            let t = Instant::now();
            let hits = rays.iter().filter(|r| trace(r)).count();
            let dt = t.elapsed().as_secs_f64();
            println!(
                "  closest hit, 1 thread{name}: {:.2} Mrays/s ({hits} hits)",
                rays.len() as f64 / dt / 1e6
            );
        };
        one_thread("", &|r| bvh.intersect(r).is_some());
        one_thread(", binary walk (the GPU's)", &|r| {
            bvh.intersect_binary(r).is_some()
        });
    }
}
