//! Ray throughput microbenchmarks: BVH build time per million triangles (with
//! the SAH cost of the result), and closest-hit / any-hit rays per second for
//! the three kinds of rays a path tracer casts: camera rays, diffuse-bounce
//! rays from the first hits, and shadow rays from those hits to points on the
//! lights. Rays are generated first (untimed) and traced in parallel on the
//! calling thread pool.
//!
//! [`soup`] and [`sphere`] are the synthetic meshes of `examples/bvh_bench.rs`
//! and `examples/flat_bench.rs`, [`cube_rays`] their rays.

use crate::bvh::{BuildParams, Bvh};
use crate::cpu::kernel::{camera_ray, shadow_ray_to_light, Estimator, KernelParams};
use crate::geometry::{offset_ray_origin, spawn_point, Ray};
use crate::lights::LightPick;
use crate::render::{PreparedScene, RenderError};
use crate::sampling::rng::SeqRng;
use crate::sampling::{cosine_hemisphere, frame_from_normal, Dim, Rng};
use crate::stress::backend::StressBackend;
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

fn v3(r: &mut SeqRng) -> Vec3 {
    Vec3::new(r.next_f32(), r.next_f32(), r.next_f32())
}

/// `n` small random triangles in the unit cube, with a few overlaps per cell.
pub fn soup(n: usize) -> Vec<[Vec3; 3]> {
    let mut r = SeqRng::new(1, 1);
    let size = 2.0 * (1.0 / n.max(1) as f32).cbrt();
    (0..n)
        .map(|_| {
            let c = v3(&mut r);
            let mut o = || (v3(&mut r) - 0.5) * size;
            [c + o(), c + o(), c + o()]
        })
        .collect()
}

/// A UV sphere of radius 0.45 centred in the unit cube, about `n` triangles
/// (a closed mesh, more like real geometry than [`soup`]).
pub fn sphere(n: usize) -> Vec<[Vec3; 3]> {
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

/// `n` rays from random points in the unit cube, where [`soup`] and
/// [`sphere`] lie: with `occlusion`, segments to a second random point
/// (`t_max = 1`, like shadow rays), else uniformly random directions with no
/// end. `seed` picks the set.
pub fn cube_rays(n: usize, occlusion: bool, seed: u32) -> Vec<Ray> {
    let mut r = SeqRng::new(2, seed);
    (0..n)
        .map(|_| {
            let origin = v3(&mut r);
            if occlusion {
                Ray {
                    origin,
                    dir: v3(&mut r) - origin,
                    t_max: 1.0,
                }
            } else {
                Ray {
                    origin,
                    dir: (v3(&mut r) * 2.0 - 1.0).normalize_or(Vec3::X),
                    t_max: f32::INFINITY,
                }
            }
        })
        .collect()
}

/// One BVH build measurement.
#[derive(Clone, Debug, Serialize)]
pub struct BuildBench {
    pub input: String,
    pub triangles: usize,
    /// Best of `repeats` builds (the least disturbed by other load on the machine).
    pub ms: f64,
    pub ms_per_mtri: f64,
    pub repeats: usize,
    /// The tree as built (its leaves the subtrees of at most 8 triangles
    /// that the CPU's wide tree tests as one group).
    pub sah_cost: f32,
    pub nodes: usize,
    pub max_depth: u32,
    /// Refining it into the full binary tree the GPU's software BVH walks
    /// ([`Bvh::binary`], once per scene, with the upload), and that tree's SAH cost.
    pub refine_ms: f64,
    pub full_sah_cost: f32,
}

/// Builds a BVH over `tris` `repeats` times with `params` and keeps the fastest.
pub fn build_bench(
    input: &str,
    tris: &[[Vec3; 3]],
    params: &BuildParams,
    repeats: usize,
) -> (BuildBench, Bvh) {
    let mut best = f64::INFINITY;
    let mut bvh = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let b = Bvh::build_with(tris, params);
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
        bvh = Some(b);
    }
    let bvh = bvh.expect("at least one build");
    let s = bvh.stats();
    let full = bvh.binary();
    let b = BuildBench {
        input: input.into(),
        triangles: tris.len(),
        ms: best,
        ms_per_mtri: best / (tris.len().max(1) as f64 / 1e6),
        repeats: repeats.max(1),
        sah_cost: s.sah_cost,
        nodes: s.nodes,
        max_depth: s.max_depth,
        refine_ms: full.seconds * 1e3,
        full_sah_cost: full.stats().sah_cost,
    };
    (b, bvh)
}

/// Throughput of one kind of ray.
#[derive(Clone, Debug, Serialize)]
pub struct RayKindBench {
    pub kind: &'static str,
    pub rays: usize,
    pub seconds: f64,
    pub rays_per_second: f64,
    /// Closest-hit rays that hit something, or shadow rays that were occluded.
    pub hit_fraction: f64,
}

/// Ray throughput on one scene and backend.
#[derive(Clone, Debug, Serialize)]
pub struct RayBench {
    /// `cpu`, `vulkan-bvh` or `vulkan-rayquery` (the stress suite's names).
    pub backend: String,
    pub device: String,
    /// Worker threads for the CPU; 0 for a Vulkan device.
    pub threads: usize,
    pub camera: RayKindBench,
    pub bounce: RayKindBench,
    pub shadow: RayKindBench,
}

/// The three ray sets of [`ray_bench`]: camera rays for `n` samples spread over
/// the image, then from each camera ray's hit a cosine-weighted bounce ray and
/// a shadow ray to a power-picked point on a light (or, without lights, a
/// bounded ray along the bounce direction, the length of the scene's diagonal).
pub fn scene_rays(ps: &PreparedScene, width: u32, height: u32, n: usize) -> [Vec<Ray>; 3] {
    let p = KernelParams {
        width,
        height,
        seed: 0x5eed,
        max_depth: 2,
        estimator: Estimator::Nee,
        light_pick: LightPick::Power,
        sky: None,
        sampler: crate::sampling::Sampler::Independent,
        spec: crate::specialize::Specialization::GENERAL,
    };
    let pixels = (width as usize * height as usize).max(1);
    let diag = ps.scene.bounds().diagonal().length().max(1e-3);
    let generated: Vec<(Ray, Option<(Ray, Ray)>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (pixel, sample) = ((i % pixels) as u32, (i / pixels) as u32);
            let (x, y) = (pixel % width, pixel / width);
            let rng = Rng::new(pixel, sample, p.seed, p.sampler);
            let cam = camera_ray(ps, &p, x, y, &rng);
            let next = ps.bvh.intersect(&cam).map(|hit| {
                let tri = hit.tri as usize;
                let ng = ps.tri_normal[tri];
                let n = if ng.dot(cam.dir) < 0.0 { ng } else { -ng };
                let [p0, p1, p2] = ps.scene.triangle(tri);
                let hp = p0 * (1.0 - hit.b1 - hit.b2) + p1 * hit.b1 + p2 * hit.b2;
                // Origins and shadow-ray ends as the path kernel makes them
                // (`cpu::kernel::sample_direct`): off the edges, off the plane,
                // and the shadow ray stopping short of the light, so that
                // whether a ray is blocked does not hang on rounding at its end.
                let errors = &ps.tri_errors[tri];
                let origin = offset_ray_origin(
                    spawn_point(p0, p1, p2, hit.b1, hit.b2, errors),
                    errors.scale,
                    n,
                );
                let (t, b) = frame_from_normal(n);
                let [u, v] = rng.get2(Dim::at(0, Dim::BSDF_U));
                let l = cosine_hemisphere(u, v);
                let dir = t * l.x + b * l.y + n * l.z;
                let bounce = Ray {
                    origin,
                    dir,
                    t_max: f32::INFINITY,
                };
                let light = ps
                    .lights
                    .pick(LightPick::Power, hp, rng.get(Dim::at(0, Dim::LIGHT_PICK)))
                    .map(|(li, _)| {
                        let [u, v] = rng.get2(Dim::at(0, Dim::LIGHT_U));
                        let (q, bary) = ps.lights.sample_point(li, u, v);
                        let light = &ps.lights.lights[li];
                        shadow_ray_to_light(ps, light, bary, origin, q - hp).0
                    });
                let shadow = match light {
                    Some(r) => r,
                    None => Ray {
                        origin,
                        dir: dir * diag,
                        t_max: 1.0,
                    },
                };
                (bounce, shadow)
            });
            (cam, next)
        })
        .collect();
    let mut out = [Vec::with_capacity(n), Vec::new(), Vec::new()];
    for (cam, next) in generated {
        out[0].push(cam);
        if let Some((b, s)) = next {
            out[1].push(b);
            out[2].push(s);
        }
    }
    out
}

/// Camera, bounce and shadow ray throughput of `backend` on `ps` (about `n`
/// rays of each kind; bounce and shadow rays exist only where camera rays
/// hit). The CPU traces on its rayon pool; a Vulkan backend traces each set as
/// batches through `shaders/raycast.comp` (the render kernel's traversal), so
/// its figures include writing the rays to and reading the hits from device
/// memory. A warm-up batch first uploads the scene and compiles the kernel.
pub fn ray_bench(
    backend: &dyn StressBackend,
    ps: &PreparedScene,
    width: u32,
    height: u32,
    n: usize,
) -> Result<RayBench, RenderError> {
    let [cam, bounce, shadow] = scene_rays(ps, width, height, n);
    backend.closest(ps, &cam[..cam.len().min(4096)])?;
    backend.occluded(ps, &shadow[..shadow.len().min(4096)])?;
    let closest = |kind, rays: &[Ray]| -> Result<RayKindBench, RenderError> {
        let t = Instant::now();
        let hits = backend
            .closest(ps, rays)?
            .iter()
            .filter(|h| h.is_some())
            .count();
        Ok(kind_bench(
            kind,
            rays.len(),
            hits,
            t.elapsed().as_secs_f64(),
        ))
    };
    let camera = closest("camera", &cam)?;
    let bounce = closest("bounce", &bounce)?;
    let t = Instant::now();
    let blocked = backend
        .occluded(ps, &shadow)?
        .iter()
        .filter(|&&b| b)
        .count();
    let shadow = kind_bench("shadow", shadow.len(), blocked, t.elapsed().as_secs_f64());
    let cpu = backend.name() == "cpu";
    Ok(RayBench {
        backend: backend.name(),
        device: backend.device(),
        threads: if cpu { rayon::current_num_threads() } else { 0 },
        camera,
        bounce,
        shadow,
    })
}

fn kind_bench(kind: &'static str, rays: usize, hits: usize, seconds: f64) -> RayKindBench {
    RayKindBench {
        kind,
        rays,
        seconds,
        rays_per_second: rays as f64 / seconds.max(1e-9),
        hit_fraction: hits as f64 / rays.max(1) as f64,
    }
}
