//! Probe, not built into the renderer: how many groups of 8 triangles a
//! plane-side cull would let the Cornell box's own rays skip.
//!
//! ```text
//! cargo run --release --example cull_probe -- [rays]
//! ```
//!
//! A ray can only hit a triangle whose plane it crosses in `0 < t < t_max`:
//! with `s₀ = n·o − d` and `s₁ = s₀ + t_max·(n·dir)`, a triangle with both of
//! the same sign (by a margin) is out of reach. Testing that per lane is
//! cheap, but the vector test only saves work when all 8 lanes of a group
//! are out of reach. For two groupings of the box's 32 triangles — the
//! BVH's leaf order (what `bvh::flat` uses) and sorted by the dominant axis
//! and sign of the normal, then by plane offset — this prints the groups a
//! ray still has to test (of 4), closest hits narrowing `t_max` group by
//! group and any hits stopping at the first hit, and how many triangles a
//! ray approaches at all. The cull itself is evaluated in f64 with a margin
//! of 1e-4 scene units; every triangle the scalar test hits is asserted to
//! be one the cull keeps.

use glam::{DVec3, Vec3};
use hemi::bench::rays::scene_rays;
use hemi::geometry::{intersect_triangle, Ray, RayPrecomp};
use hemi::render::PreparedScene;

fn main() {
    let n_rays: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200_000);
    let ps = PreparedScene::new(hemi::scene::builtin::cornell_box());
    let tris: Vec<[Vec3; 3]> = (0..ps.scene.triangle_count())
        .map(|i| ps.scene.triangle(i))
        .collect();
    // The plane n·x = d of each triangle.
    let planes: Vec<(DVec3, f64)> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|p| p.as_dvec3());
            let n = (b - a).cross(c - a).normalize();
            (n, n.dot(a))
        })
        .collect();
    let [camera, bounce, shadow] = scene_rays(&ps, 256, 256, n_rays);
    let reachable = |i: usize, r: &Ray, t_max: f64| -> bool {
        const MARGIN: f64 = 1e-4;
        let (n, d) = planes[i];
        let s0 = n.dot(r.origin.as_dvec3()) - d;
        let dn = n.dot(r.dir.as_dvec3());
        let s1 = if t_max.is_finite() {
            s0 + t_max * dn
        } else {
            dn * f64::INFINITY
        };
        !((s0 > MARGIN && s1 > MARGIN) || (s0 < -MARGIN && s1 < -MARGIN))
    };
    let leaf_order: Vec<usize> = ps.bvh.tri_order.iter().map(|&x| x as usize).collect();
    let mut by_normal = leaf_order.clone();
    by_normal.sort_by_key(|&i| {
        let (n, d) = planes[i];
        let a = n.abs();
        let axis = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        (2 * axis + (n[axis] < 0.0) as usize, (d * 1000.0) as i64)
    });
    for (name, order) in [("leaf order", &leaf_order), ("by normal", &by_normal)] {
        for (kind, rays, any) in [
            ("camera", &camera, false),
            ("bounce", &bounce, false),
            ("shadow", &shadow, true),
        ] {
            let (mut groups, mut approached) = (0usize, 0usize);
            for r in rays.iter() {
                let pre = RayPrecomp::new(r);
                let mut t_max = r.t_max;
                for g in order.chunks(8) {
                    let kept = g.iter().filter(|&&i| reachable(i, r, t_max as f64)).count();
                    approached += kept;
                    if kept == 0 {
                        continue;
                    }
                    groups += 1;
                    let mut hit = false;
                    for &i in g {
                        let [a, b, c] = tris[i];
                        if let Some(h) = intersect_triangle(&pre, a, b, c, t_max) {
                            assert!(reachable(i, r, t_max as f64), "culled a hit: {r:?}");
                            t_max = h.t;
                            hit = true;
                        }
                    }
                    if any && hit {
                        break;
                    }
                }
            }
            let per_ray = |x: usize| x as f64 / rays.len() as f64;
            println!(
                "{name:>10} {kind:>6}: groups of 8 tested per ray {:.2} of 4, triangles approached {:.1} of 32",
                per_ray(groups),
                per_ray(approached)
            );
        }
    }
}
