//! Where the boxed groups of eight triangles ([`hemi::bvh::flat`]) stop
//! paying against the 8-wide walk: single-thread ns per ray for both, over
//! growing scenes.
//!
//! ```text
//! cargo run --release --example flat_bench -- [rays] [repeats]
//! ```
//!
//! Scenes: the built-in Cornell box (32 triangles) and its multi-light
//! variant (40) with their own camera, bounce and shadow rays
//! (`hemi::bench::rays::scene_rays`), and UV spheres
//! and random soups (`hemi::bench::rays`) of 16 to 256 triangles with random
//! rays in the unit cube (closest hit: random directions; any hit: between
//! two random points). Each figure is the best of `repeats` passes, the two
//! methods alternated. `flat::USE_FLAT` says whether the renderer would use
//! the flat test in this build at all.

use glam::Vec3;
use hemi::bench::rays::{cube_rays, scene_rays, soup, sphere};
use hemi::bvh::flat::{Flat, FLAT_ANY_MAX, FLAT_MAX, USE_FLAT};
use hemi::bvh::Bvh;
use hemi::geometry::Ray;
use hemi::render::PreparedScene;
use std::time::Instant;

fn arg<T: std::str::FromStr>(i: usize, default: T) -> T {
    std::env::args()
        .nth(i)
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Best-of-`repeats` ns per ray of `trace` over `rays`, and how many it hit.
fn time(rays: &[Ray], repeats: usize, trace: &dyn Fn(&Ray) -> bool) -> (f64, usize) {
    let mut best = f64::INFINITY;
    let mut hits = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        hits = rays.iter().filter(|r| trace(r)).count();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best * 1e9 / rays.len() as f64, hits)
}

fn compare(name: &str, bvh: &Bvh, flat: &Flat, closest: &[Ray], any: &[Ray], repeats: usize) {
    for (kind, rays, is_any) in [("closest", closest, false), ("any", any, true)] {
        let mut walk = (f64::INFINITY, 0);
        let mut all = (f64::INFINITY, 0);
        for _ in 0..repeats {
            let w = if is_any {
                time(rays, 1, &|r| bvh.occluder_wide(r).is_some())
            } else {
                time(rays, 1, &|r| bvh.intersect_wide(r).is_some())
            };
            let f = if is_any {
                time(rays, 1, &|r| bvh.occluder_flat(flat, r).is_some())
            } else {
                time(rays, 1, &|r| bvh.intersect_flat(flat, r).is_some())
            };
            walk = (walk.0.min(w.0), w.1);
            all = (all.0.min(f.0), f.1);
        }
        assert_eq!(
            walk.1, all.1,
            "{name} {kind}: the two tests disagree on what is hit"
        );
        println!(
            "{name:>12} {:>4} tris {kind:>7}: walk {:6.1} ns/ray, flat {:6.1} ns/ray, flat/walk {:.2}",
            bvh.tri_order.len(),
            walk.0,
            all.0,
            all.0 / walk.0
        );
    }
}

fn main() {
    let n_rays: usize = arg(1, 400_000);
    let repeats: usize = arg(2, 5);
    println!(
        "USE_FLAT {USE_FLAT} (the renderer tests the boxed groups of scenes up to {FLAT_MAX} triangles, {FLAT_ANY_MAX} for any hits)"
    );
    let boxes = [
        ("cornell", hemi::scene::builtin::cornell_box()),
        ("multilight", hemi::scene::builtin::cornell_multilight()),
    ];
    for (name, scene) in boxes {
        let ps = PreparedScene::new(scene);
        let [camera, bounce, shadow] = scene_rays(&ps, 256, 256, n_rays);
        let s = &ps.scene;
        let corners = |i: usize| s.indices[i].map(|v| Vec3::from(s.positions[v as usize]));
        let flat = Flat::new(corners, &ps.bvh.tri_order);
        compare(
            &format!("{name} cam"),
            &ps.bvh,
            &flat,
            &camera,
            &shadow,
            repeats,
        );
        compare(
            &format!("{name} bnc"),
            &ps.bvh,
            &flat,
            &bounce,
            &shadow,
            repeats,
        );
    }
    let closest = cube_rays(n_rays, false, 9);
    let any = cube_rays(n_rays, true, 9);
    let mut spheres = Vec::new();
    for n in [16, 32, 48, 64, 96, 128, 256] {
        for (name, tris) in [("sphere", sphere(n)), ("soup", soup(n))] {
            // `sphere` rounds to whole rings: print each size once.
            if name == "sphere" && spheres.contains(&tris.len()) {
                continue;
            }
            spheres.extend((name == "sphere").then_some(tris.len()));
            let bvh = Bvh::build(&tris);
            let flat = Flat::new(|i| tris[i], &bvh.tri_order);
            compare(name, &bvh, &flat, &closest, &any, repeats);
        }
    }
}
