//! Re-intersection: from points on triangles whose coordinates range over
//! 10⁻⁸ … 10⁸, rays spawned with [`offset_ray_origin`] in every direction
//! of the side they leave from (grazing ones included) must never hit their own
//! triangle again, and shadow rays between two facing triangles (built with
//! [`shadow_ray_to`], as the kernel builds them) must hit neither end.
//!
//! Every ray is first checked in f64 to be truly unable to meet the triangle:
//! its origin strictly on the chosen side of the triangle's exact plane and
//! its direction pointing away. A hit reported for such a ray is a rounding
//! failure. The same rays go through the geometry routine directly and through
//! the backend's tracer.
//!
//! The check can fail: `offset_factor` shrinks the offset (the test runs it at
//! 0, the bare hit point, and must see self-hits), and the full run sweeps it
//! to show how much margin the bound has.

use super::backend::StressBackend;
use super::{closest_on, occluded_on, Case, CheckReport, StressOptions};
use crate::geometry::SHADOW_END_SCALE;
use crate::geometry::{
    intersect_triangle, offset_ray_origin, shadow_ray_to, spawn_point, Ray, RayPrecomp, TriErrors,
};
use crate::render::PreparedScene;
use crate::scene::{degeneracy, triangle_normal, Scene};
use glam::{DVec3, Vec3};

/// SplitMix64: a small deterministic generator for the test geometry.
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
    pub fn unit(&mut self) -> DVec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }
    pub fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        }
    }
}

/// A random triangle of one of three kinds: far from the origin (centre of
/// magnitude 10^[−8, 8], size 10^[−5, 0] of that), straddling the origin (size
/// 10^[−8, 8]), or axis-aligned on a plane through a coordinate of 0 or
/// ±10^[−8, 8] (like the floor of a box), so that the largest error terms meet
/// the smallest hit coordinates.
fn random_triangle(rng: &mut SplitMix) -> [Vec3; 3] {
    loop {
        let kind = rng.next_u64() % 3;
        let tri: [DVec3; 3] = match kind {
            0 => {
                let m = 10f64.powf(rng.range(-8.0, 8.0));
                let c = DVec3::new(rng.sign(), rng.sign(), rng.sign()) * m * rng.range(0.5, 1.0);
                let size = m * 10f64.powf(rng.range(-5.0, 0.0));
                [0, 1, 2].map(|_| c + rng.unit() * size)
            }
            1 => {
                let size = 10f64.powf(rng.range(-8.0, 8.0));
                let c = rng.unit() * size * 0.3;
                [0, 1, 2].map(|_| c + rng.unit() * size)
            }
            _ => {
                let axis = (rng.next_u64() % 3) as usize;
                let size = 10f64.powf(rng.range(-8.0, 8.0));
                let plane = if rng.next_u64().is_multiple_of(2) {
                    0.0
                } else {
                    rng.sign() * size * 10f64.powf(rng.range(-3.0, 3.0))
                };
                let c = rng.unit() * size * 0.3;
                [0, 1, 2].map(|_| {
                    let mut p = c + rng.unit() * size;
                    p[axis] = plane;
                    p
                })
            }
        };
        let t = tri.map(|p| p.as_vec3());
        if degeneracy([0, 1, 2], t).is_none() {
            return t;
        }
    }
}

/// Exact-ish (f64) signed distance of `p` from the plane of `tri`, along the
/// unit normal `n64` of that plane.
fn side(tri: &[Vec3; 3], n64: DVec3, p: Vec3) -> f64 {
    (p.as_dvec3() - tri[0].as_dvec3()).dot(n64)
}

fn normal64(tri: &[Vec3; 3]) -> DVec3 {
    let [a, b, c] = tri.map(|p| p.as_dvec3());
    (b - a).cross(c - a).normalize()
}

/// Barycentric points on a triangle: random ones and ones close to vertices and edges.
fn points(rng: &mut SplitMix, n: usize) -> Vec<(f32, f32)> {
    (0..n)
        .map(|i| {
            let (mut b1, mut b2) = (rng.f64(), rng.f64());
            if b1 + b2 > 1.0 {
                (b1, b2) = (1.0 - b1, 1.0 - b2);
            }
            let eps = 10f64.powf(rng.range(-7.0, -2.0));
            match i % 4 {
                1 => (eps * b1, eps * b2),                         // near vertex 0
                2 => (1.0 - eps - eps * b2, eps * b2),             // near vertex 1
                3 => (b1 * (1.0 - eps), (1.0 - b1) * (1.0 - eps)), // near the edge 1–2
                _ => (b1, b2),
            }
        })
        .map(|(a, b)| (a as f32, b as f32))
        .collect()
}

/// Directions on the side of `n`: uniform ones, the normal, and grazing ones
/// at `cos θ = 10^[−6, −1]`.
fn directions(rng: &mut SplitMix, n: DVec3, count: usize) -> Vec<Vec3> {
    let (t, b) = n.any_orthonormal_pair();
    (0..count)
        .map(|i| {
            let d = match i % 3 {
                0 => {
                    let u = rng.unit();
                    if u.dot(n) < 0.0 {
                        u - 2.0 * u.dot(n) * n
                    } else {
                        u
                    }
                }
                1 if i == 1 => n,
                _ => {
                    let c = 10f64.powf(rng.range(-6.0, -1.0));
                    let phi = rng.range(0.0, std::f64::consts::TAU);
                    n * c + (t * phi.cos() + b * phi.sin()) * (1.0 - c * c).sqrt()
                }
            };
            d.as_vec3()
        })
        .collect()
}

/// What one configuration of the check found.
#[derive(Clone, Copy, Debug, Default)]
pub struct Counts {
    pub triangles: usize,
    pub rays: usize,
    /// Rays dropped because, after rounding, they could truly meet the plane.
    pub skipped: usize,
    pub self_hits: usize,
    pub backend_self_hits: usize,
    pub shadow_rays: usize,
    pub shadow_hits: usize,
    pub backend_shadow_hits: usize,
    /// Smallest non-zero and largest absolute coordinate of the hit points.
    pub min_coord: f32,
    pub max_coord: f32,
}

/// Runs the check with the offset scale multiplied by `offset_factor` (1 as
/// the kernel does it). `backend` also traces every ray when given.
pub fn run_counts(
    backend: Option<&dyn StressBackend>,
    triangles: usize,
    seed: u64,
    offset_factor: f32,
) -> Counts {
    let mut rng = SplitMix(seed);
    let mut c = Counts {
        min_coord: f32::INFINITY,
        ..Counts::default()
    };
    for _ in 0..triangles {
        let tri = random_triangle(&mut rng);
        let [p0, p1, p2] = tri;
        let n64 = normal64(&tri);
        let n = triangle_normal(p0, p1, p2);
        c.triangles += 1;
        let errors = TriErrors::new(p0, p1, p2);
        let scale = errors.scale;
        let mut rays = Vec::new();
        for (b1, b2) in points(&mut rng, 8) {
            let hit = spawn_point(p0, p1, p2, b1, b2, &errors);
            for k in 0..3 {
                if hit[k] != 0.0 {
                    c.min_coord = c.min_coord.min(hit[k].abs());
                }
            }
            c.max_coord = c.max_coord.max(hit.abs().max_element());
            for s in [1.0f32, -1.0] {
                let origin = offset_ray_origin(hit, scale * offset_factor, n * s);
                let on = n64 * s as f64;
                for d in directions(&mut rng, on, 12) {
                    // Only rays that truly cannot meet the plane again.
                    if !(side(&tri, on, origin) > 0.0 && d.as_dvec3().dot(on) > 0.0) {
                        c.skipped += 1;
                        continue;
                    }
                    rays.push(Ray {
                        origin,
                        dir: d,
                        t_max: f32::INFINITY,
                    });
                }
            }
        }
        c.rays += rays.len();
        for r in &rays {
            if intersect_triangle(&RayPrecomp::new(r), p0, p1, p2, r.t_max).is_some() {
                c.self_hits += 1;
            }
        }
        // The facing triangle for shadow rays: this one moved along its normal
        // by 10^[−6, 1] of its size, wound to face back.
        let size = (p1 - p0).length().max((p2 - p0).length()) as f64;
        let h = size * 10f64.powf(rng.range(-6.0, 1.0));
        let other = [p0, p2, p1].map(|p| (p.as_dvec3() + n64 * h).as_vec3());
        let mut shadow = Vec::new();
        if degeneracy([0, 1, 2], other).is_none() {
            let [q0, q1, q2] = other;
            let m64 = normal64(&other); // faces back towards `tri`
            let m = triangle_normal(q0, q1, q2);
            let q_errors = TriErrors::new(q0, q1, q2);
            for ((b1, b2), (c1, c2)) in points(&mut rng, 8).into_iter().zip(points(&mut rng, 8)) {
                let p = spawn_point(p0, p1, p2, b1, b2, &errors);
                let q = spawn_point(q0, q1, q2, c1, c2, &q_errors);
                let q_scale = q_errors.scale;
                let origin = offset_ray_origin(p, scale * offset_factor, n);
                let mut ray = shadow_ray_to(origin, q, q_scale, m);
                if offset_factor != 1.0 {
                    let end = offset_ray_origin(
                        q,
                        q_scale.max(SHADOW_END_SCALE * (q - origin).abs().max_element())
                            * offset_factor,
                        m,
                    );
                    ray.dir = end - origin;
                }
                let end = ray.origin + ray.dir;
                // Both ends strictly between the two planes, so the segment
                // cannot cross either, and each end nearer its own plane than
                // the other's: where the gap is under four times an offset,
                // the offsets of the two ends overlap, which no bound can
                // resolve in f32 (surfaces closer than their rounding error);
                // those rays are skipped and counted.
                let (d_o, d_e) = (side(&tri, n64, origin), side(&other, m64, end));
                if !(d_o > 0.0 && d_e > 0.0 && h > 4.0 * d_o.max(d_e)) {
                    c.skipped += 1;
                    continue;
                }
                shadow.push(ray);
            }
        }
        c.shadow_rays += shadow.len();
        for r in &shadow {
            let pre = RayPrecomp::new(r);
            let ha = intersect_triangle(&pre, p0, p1, p2, r.t_max);
            let hb = intersect_triangle(&pre, other[0], other[1], other[2], r.t_max);
            if ha.is_some() || hb.is_some() {
                c.shadow_hits += 1;
            }
        }
        if let Some(b) = backend {
            let alone = PreparedScene::new(triangles_scene(&[tri]));
            c.backend_self_hits += closest_on(b, &alone, &rays).iter().flatten().count();
            let pair = PreparedScene::new(triangles_scene(&[tri, other]));
            c.backend_shadow_hits += occluded_on(b, &pair, &shadow)
                .iter()
                .filter(|&&o| o)
                .count();
        }
    }
    c
}

fn triangles_scene(tris: &[[Vec3; 3]]) -> Scene {
    let mut s = Scene {
        source: "stress:reintersect".into(),
        materials: vec![Default::default()],
        ..Scene::default()
    };
    for &tri in tris {
        let base = s.positions.len() as u32;
        for p in tri {
            s.positions.push(p.to_array());
            s.uv0.push([0.0; 2]);
            s.uv1.push([0.0; 2]);
            s.colors.push([1.0; 4]);
        }
        s.indices.push([base, base + 1, base + 2]);
        s.tri_material.push(0);
    }
    s
}

pub fn run(b: &dyn StressBackend, o: &StressOptions) -> CheckReport {
    let triangles = if o.quick { 2000 } else { 20000 };
    let mut report = CheckReport::new(
        "reintersect",
        b,
        format!(
            "{triangles} random triangles with coordinates 1e-8 … 1e8 (far, straddling the \
             origin, axis-aligned), 8 points each (random, near vertices and edges) × 2 sides × \
             12 directions (uniform, normal, grazing to cos θ = 1e-6), plus 8 shadow rays to a \
             facing triangle: 0 self-hits in the geometry routine and in the backend"
        ),
    );
    let factors: &[f32] = if o.quick {
        &[1.0]
    } else {
        &[1.0, 0.5, 0.25, 0.125, 1.0 / 16.0, 1.0 / 64.0, 0.0]
    };
    for &f in factors {
        let c = run_counts(Some(b), triangles, 0x5eed, f);
        let mut case = Case::new(if f == 1.0 {
            "offset as rendered".to_string()
        } else {
            format!("offset ×{f}")
        });
        case.expected_to_hold = f == 1.0;
        let ok = |v: usize| f != 1.0 || v == 0;
        case.fig("triangles", c.triangles as f64)
            .fig("min_coord", c.min_coord)
            .fig("max_coord", c.max_coord)
            .fig("rays", c.rays as f64)
            .require("self_hits", c.self_hits as f64, ok(c.self_hits))
            .require(
                "backend_self_hits",
                c.backend_self_hits as f64,
                ok(c.backend_self_hits),
            )
            .fig("shadow_rays", c.shadow_rays as f64)
            .require("shadow_hits", c.shadow_hits as f64, ok(c.shadow_hits))
            .require(
                "backend_shadow_hits",
                c.backend_shadow_hits as f64,
                ok(c.backend_shadow_hits),
            )
            .fig("skipped", c.skipped as f64);
        if f != 1.0 {
            case.passed = c.self_hits + c.shadow_hits == 0;
            case.note = Some(format!(
                "the offset shrunk to ×{f} of the rendered one, to show the margin (not a failure)"
            ));
        }
        report.push(case);
    }
    report
}
