//! What a cheap prefilter in front of the watertight test could save on the
//! Cornell box (a measurement for BENCHMARKS.md, not used by the renderer).
//!
//! ```text
//! cargo run --release --example prefilter_probe -- [margin]
//! ```
//!
//! Every triangle gets the plane and edge planes of Havel and Herout's test
//! (`n`, `n·p0`; `n1 = e2×n/|n|²`, `n2 = n×e1/|n|²` and their offsets), 16
//! lanes at a time with fused multiply-adds and no division. A lane is a
//! candidate when its barycentrics and `t` pass with `margin·|det|` of slack;
//! only candidates would need the exact test, timed here too (the scalar
//! `intersect_triangle` on each candidate in position order, as a closest-hit
//! query would run them). The margin here is a plain
//! relative slack, not an error bound, so the counts are indicative: a
//! conservative prefilter needs a bound on the FMA chains and on the rounded
//! edge planes. Prints, per ray kind of `hemi::bench::rays::scene_rays`, the
//! prefilter's ns per ray (best of 5), the candidates per ray, and the flat
//! exact test's ns per ray for comparison.

use glam::Vec3;
use hemi::bench::rays::scene_rays;
use hemi::geometry::{intersect_triangle, Ray, RayPrecomp};
use hemi::render::PreparedScene;
use std::time::Instant;

const L: usize = 16;

/// Sixteen triangles' planes, SoA.
#[derive(Default)]
struct Planes {
    n: [[f32; L]; 3],
    d: [f32; L],
    n1: [[f32; L]; 3],
    d1: [f32; L],
    n2: [[f32; L]; 3],
    d2: [f32; L],
    lanes: u32,
}

fn planes(tris: &[[Vec3; 3]]) -> Vec<Planes> {
    tris.chunks(L)
        .map(|c| {
            let mut p = Planes::default();
            for (i, t) in c.iter().enumerate() {
                let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
                let n = e1.cross(e2);
                let (n1, n2) = (
                    e2.cross(n) / n.length_squared(),
                    n.cross(e1) / n.length_squared(),
                );
                for a in 0..3 {
                    (p.n[a][i], p.n1[a][i], p.n2[a][i]) = (n[a], n1[a], n2[a]);
                }
                (p.d[i], p.d1[i], p.d2[i]) = (n.dot(t[0]), -n1.dot(t[0]), -n2.dot(t[0]));
                p.lanes |= 1 << i;
            }
            p
        })
        .collect()
}

fn bit_mask(f: [bool; L]) -> u32 {
    let b = u128::from_le_bytes(f.map(u8::from));
    let m = |x: u64| (x.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32;
    m(b as u64) | m((b >> 64) as u64) << 8
}

/// The candidates' exact watertight tests (closest-hit style, in position
/// order), after the prefilter: how many hit.
#[inline(never)]
fn prefiltered_exact(groups: &[Planes], tris: &[[Vec3; 3]], r: &Ray, margin: f32) -> u32 {
    let pre = RayPrecomp::new(r);
    let mut t_max = r.t_max;
    let mut hits = 0;
    for (g, p) in groups.iter().enumerate() {
        let mut mask = candidate_mask(p, r, margin);
        while mask != 0 {
            let lane = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let [p0, p1, p2] = tris[L * g + lane];
            if let Some(h) = intersect_triangle(&pre, p0, p1, p2, t_max) {
                t_max = h.t;
                hits += 1;
            }
        }
    }
    hits
}

#[inline(never)]
fn candidates(groups: &[Planes], r: &Ray, margin: f32) -> u32 {
    groups
        .iter()
        .map(|p| candidate_mask(p, r, margin).count_ones())
        .sum()
}

#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn candidate_mask(p: &Planes, r: &Ray, margin: f32) -> u32 {
    let (o, dir) = (r.origin, r.dir);
    let fma = f32::mul_add;
    {
        let mut ok = [false; L];
        for i in 0..L {
            let det = fma(p.n[0][i], dir.x, fma(p.n[1][i], dir.y, p.n[2][i] * dir.z));
            let tp = p.d[i] - fma(p.n[0][i], o.x, fma(p.n[1][i], o.y, p.n[2][i] * o.z));
            let (px, py, pz) = (
                fma(det, o.x, tp * dir.x),
                fma(det, o.y, tp * dir.y),
                fma(det, o.z, tp * dir.z),
            );
            let u = fma(
                p.n1[0][i],
                px,
                fma(p.n1[1][i], py, fma(p.n1[2][i], pz, det * p.d1[i])),
            );
            let v = fma(
                p.n2[0][i],
                px,
                fma(p.n2[1][i], py, fma(p.n2[2][i], pz, det * p.d2[i])),
            );
            let w = det - u - v;
            let m = margin * det.abs();
            let s = if det < 0.0 { -1.0 } else { 1.0 };
            let inside = (u * s >= -m) & (v * s >= -m) & (w * s >= -m);
            let ahead = (tp * s > -m) & (tp * s < r.t_max * det.abs() + m);
            ok[i] = inside & ahead & (det != 0.0);
        }
        bit_mask(ok) & p.lanes
    }
}

fn main() {
    let margin: f32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2e-6);
    let ps = PreparedScene::new(hemi::scene::builtin::cornell_box());
    let s = &ps.scene;
    let tris: Vec<[Vec3; 3]> = (ps.bvh.tri_order.iter())
        .map(|&i| s.indices[i as usize].map(|v| Vec3::from(s.positions[v as usize])))
        .collect();
    let groups = planes(&tris);
    let [camera, bounce, shadow] = scene_rays(&ps, 256, 256, 200_000);
    println!("margin {margin}");
    for (kind, rays, any) in [
        ("camera", &camera, false),
        ("bounce", &bounce, false),
        ("shadow", &shadow, true),
    ] {
        let best = |f: &dyn Fn() -> u64| {
            let mut best = f64::INFINITY;
            let mut out = 0;
            for _ in 0..5 {
                let t = Instant::now();
                out = std::hint::black_box(f());
                best = best.min(t.elapsed().as_secs_f64());
            }
            (best * 1e9 / rays.len() as f64, out)
        };
        let (pre_ns, cands) = best(&|| {
            rays.iter()
                .map(|r| candidates(&groups, r, margin) as u64)
                .sum()
        });
        let (both_ns, _) = best(&|| {
            (rays.iter())
                .map(|r| prefiltered_exact(&groups, &tris, r, margin) as u64)
                .sum()
        });
        let (exact_ns, _) = best(&|| {
            (rays.iter())
                .filter(|r| {
                    if any {
                        ps.bvh.occluder(r).is_some()
                    } else {
                        ps.bvh.intersect(r).is_some()
                    }
                })
                .count() as u64
        });
        println!(
            "{kind:>7}: prefilter {pre_ns:5.1} ns/ray, {:.2} candidates/ray, with their scalar exact tests {both_ns:5.1}; exact flat test {exact_ns:5.1} ns/ray",
            cands as f64 / rays.len() as f64
        );
    }
}
