//! The lane loop of `cpu::packet` in structure-of-arrays form: the eight
//! paths' state is kept as one array per coordinate, and each step of a
//! path vertex (the hit's point and normal, the light sample and its shadow
//! ray, the bounce and the roulette) runs for all eight lanes in one
//! branch-free loop that the compiler turns into 256-bit vector
//! instructions. What cannot run side by side stays one lane at a time:
//! the rays' traversals, the light pick's CDF search, the loads of each
//! lane's triangle and light, and the rare point that must be moved off a
//! triangle's edge.
//!
//! Every loop body calls the one-path kernel's own functions
//! ([`super::kernel`]'s and `geometry`'s: `surface_point`,
//! `offset_ray_origin`, `shadow_ray_to`, `frame_from_normal`,
//! `cosine_hemisphere`, `direct_radiance`…) on one lane's values, and
//! every test of `at_hit`, `leave` and `sample_direct` is made, in the same
//! order of operations, as a mask; so each lane computes the same f32 bits
//! as `trace_path` (`tests/render.rs`), and a lane whose path has ended
//! computes values nobody reads. It serves the kernels that need no texture
//! or vertex colour (their lookups are per lane) and no MIS (its weights
//! are per lane too); the others run `cpu::packet`'s loop of whole lanes.
//! The GPU has no twin of this: each GLSL invocation is one lane.

use super::kernel::{
    direct_radiance, escape, finish_path, light_corners, light_pdf_solid_angle, light_side, shade,
    skips, KernelParams, Path, PathFlags, RayCounts, RR_START_BOUNCE,
};
use super::packet::LANES;
use crate::bvh::flat::bit_mask;
use crate::geometry::{
    offset_ray_origin, shadow_ray_to, spawn_needs_inset, spawn_point, surface_point, Ray, TriErrors,
};
use crate::lights::light_point;
use crate::render::PreparedScene;
use crate::sampling::rng::{pixel_and_first_vertex_lanes, vertex_lanes, LaneKeys};
use crate::sampling::{
    cosine_hemisphere, cosine_hemisphere_pdf, frame_from_normal, uniform_triangle, Dim,
};
use crate::specialize::Skip;
use glam::Vec3;

/// Whether the kernel with compiled skips `S` and the render's `flags` can
/// run its lanes here.
#[inline(always)]
pub(super) fn applies<const S: u32>(flags: &PathFlags) -> bool {
    skips(S, Skip::Textures) && skips(S, Skip::VertexColors) && !flags.mis
}

/// `v == Vec3::ZERO` without its branches.
#[inline(always)]
fn is_zero(v: Vec3) -> bool {
    (v.x == 0.0) & (v.y == 0.0) & (v.z == 0.0)
}

/// Eight vectors, one array per coordinate.
#[derive(Clone, Copy, Default)]
struct V3 {
    x: [f32; LANES],
    y: [f32; LANES],
    z: [f32; LANES],
}

impl V3 {
    #[inline(always)]
    fn get(&self, i: usize) -> Vec3 {
        Vec3::new(self.x[i], self.y[i], self.z[i])
    }
    #[inline(always)]
    fn set(&mut self, i: usize, v: Vec3) {
        (self.x[i], self.y[i], self.z[i]) = (v.x, v.y, v.z);
    }
}

/// Eight triangles' error figures ([`TriErrors`]), one array per field.
#[derive(Clone, Copy, Default)]
struct Errors {
    scale: [f32; LANES],
    inv_height: [[f32; LANES]; 3],
}

impl Errors {
    #[inline(always)]
    fn get(&self, i: usize) -> TriErrors {
        TriErrors {
            scale: self.scale[i],
            inv_height: [0, 1, 2].map(|k| self.inv_height[k][i]),
        }
    }
    #[inline(always)]
    fn set(&mut self, i: usize, e: &TriErrors) {
        self.scale[i] = e.scale;
        for k in 0..3 {
            self.inv_height[k][i] = e.inv_height[k];
        }
    }
}

/// The eight paths between two vertices: what `Path` holds, lane by lane.
#[derive(Default)]
struct Paths {
    origin: V3,
    dir: V3,
    beta: V3,
    radiance: V3,
    from_tri: [u32; LANES],
    from_p: V3,
    pdf_bounce: [f32; LANES],
}

impl Paths {
    #[inline(always)]
    fn ray(&self, i: usize) -> Ray {
        Ray {
            origin: self.origin.get(i),
            dir: self.dir.get(i),
            t_max: f32::INFINITY,
        }
    }
}

/// One vertex's hits, lane by lane: what `at_hit` reads of the triangle hit.
#[derive(Default)]
struct Hits {
    hit: [bool; LANES],
    tri: [u32; LANES],
    b1: [f32; LANES],
    b2: [f32; LANES],
    p0: V3,
    p1: V3,
    p2: V3,
    ng: V3,
    errors: Errors,
    albedo: V3,
    emission: V3,
    double_sided: [bool; LANES],
}

/// One vertex's light samples, lane by lane: the light picked and what
/// `sample_direct` reads of it.
#[derive(Default)]
struct LightSamples {
    picked: [bool; LANES],
    pick_pmf: [f32; LANES],
    tri: [u32; LANES],
    p0: V3,
    e1: V3,
    e2: V3,
    normal: V3,
    area: [f32; LANES],
    double_sided: [bool; LANES],
    le: V3,
    errors: Errors,
}

/// One vertex's shadow rays, lane by lane, and `sample_direct`'s tests of them.
#[derive(Default)]
struct Shadows {
    dir: V3,
    /// Traced: a light point was sampled, and without the cull it can carry light.
    trace: [bool; LANES],
    /// The ray leaves the shading surface and reaches the light's emitting side.
    leaves: [bool; LANES],
    /// Unblocked, it carries light: it leaves, and both cosines are positive.
    carries: [bool; LANES],
}

impl Shadows {
    /// Lane `i`'s shadow ray from a point of normal `n` to a light point of
    /// normal `side`, with `(sampled, facing, worth, cull)`: a light point
    /// was drawn, both cosines are positive, the albedo and the emission
    /// are not zero, and the kernel culls.
    #[inline(always)]
    fn set(&mut self, i: usize, shadow: Ray, n: Vec3, side: Vec3, test: (bool, bool, bool, bool)) {
        let (sampled, facing, worth, cull) = test;
        let out = (n.dot(shadow.dir) > 0.0) & (side.dot(shadow.dir) < 0.0);
        self.trace[i] = sampled & (!cull | (worth & out));
        self.carries[i] = facing & out;
        self.leaves[i] = out;
        self.dir.set(i, shadow.dir);
    }
}

/// What one vertex gathers, lane by lane.
#[derive(Default)]
struct Scratch {
    hits: Hits,
    lights: LightSamples,
}

/// The radiance of the first `live` paths of `keys` (lane `l` through
/// pixel `xy[l]`): `cpu::packet`'s `run_lanes` for the kernels [`applies`]
/// accepts, the same bits.
#[inline(never)]
pub(super) fn run_lanes<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    flags: &PathFlags,
    keys: &LaneKeys,
    xy: &[(u32, u32); LANES],
    live: usize,
    counts: &mut RayCounts,
) -> [[f32; 3]; LANES] {
    let mut paths = Paths {
        beta: V3 {
            x: [1.0; LANES],
            y: [1.0; LANES],
            z: [1.0; LANES],
        },
        from_tri: [u32::MAX; LANES],
        ..Paths::default()
    };
    // Reused by every vertex: zeroing it there cost 44 instructions per
    // sample. A lane that no hit or pick writes keeps stale values, which
    // only that lane's unused results read.
    let mut scratch = Scratch::default();
    let (jitter, mut u) = pixel_and_first_vertex_lanes(keys);
    for l in 0..live {
        let (x, y) = xy[l];
        let j = [jitter[0][l], jitter[1][l]];
        let ray = super::kernel::camera_ray_jittered(ps, params, x, y, j);
        paths.origin.set(l, ray.origin);
        paths.dir.set(l, ray.dir);
    }
    counts.camera += live as u64;
    // The lanes still going, ascending, compacted after every vertex (see
    // `cpu::packet`).
    let mut going: [u8; LANES] = std::array::from_fn(|l| l as u8);
    let mut n_going = live;
    let mut bounce = 0;
    while n_going > 0 {
        if n_going <= super::packet::TAIL {
            for &l in &going[..n_going] {
                let l = usize::from(l);
                let mut path = Path::resume(
                    paths.ray(l),
                    paths.beta.get(l),
                    paths.radiance.get(l),
                    bounce,
                    paths.from_tri[l],
                    paths.from_p.get(l),
                    paths.pdf_bounce[l],
                    std::array::from_fn(|k| u[k][l]),
                );
                finish_path::<S>(ps, params, flags, &mut path, &keys.rng(l), counts);
                paths.radiance.set(l, path.radiance);
            }
            break;
        }
        // Drawn before the rays (see `cpu::packet`).
        let u_next = vertex_lanes(keys, bounce + 1);
        let step = (&mut paths, &mut scratch, &u, bounce);
        let on = vertex::<S>(ps, params, flags, step, &going[..n_going], counts);
        let mut kept = 0;
        for i in 0..n_going {
            let l = going[i];
            going[kept] = l;
            kept += usize::from(on[usize::from(l)]);
        }
        counts.bounce += kept as u64;
        n_going = kept;
        u = u_next;
        bounce += 1;
    }
    std::array::from_fn(|l| paths.radiance.get(l).to_array())
}

/// One vertex of the paths in lanes `going` (`at_hit` then `leave`), whose
/// values are `u`: returns the lanes that go on, on their new rays.
#[inline(always)]
fn vertex<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    flags: &PathFlags,
    (paths, scratch, u, bounce): (&mut Paths, &mut Scratch, &[[f32; LANES]; 6], u32),
    going: &[u8],
    counts: &mut RayCounts,
) -> [bool; LANES] {
    let scene = &ps.scene;
    let last = bounce + 1 >= params.max_depth;
    let Scratch { hits: h, lights } = scratch;
    h.hit = [false; LANES];
    for &l in going {
        let l = usize::from(l);
        let ray = paths.ray(l);
        let Some(hit) = ps.bvh.intersect(&ray) else {
            let sky = escape::<S>(ps, params, bounce, &ray, paths.beta.get(l), counts);
            paths.radiance.set(l, paths.radiance.get(l) + sky);
            continue;
        };
        if hit.tri == paths.from_tri[l] {
            counts.self_hits += 1;
        }
        let tri = hit.tri as usize;
        (h.hit[l], h.tri[l], h.b1[l], h.b2[l]) = (true, hit.tri, hit.b1, hit.b2);
        let [p0, p1, p2] = scene.triangle(tri);
        h.p0.set(l, p0);
        h.p1.set(l, p1);
        h.p2.set(l, p2);
        h.ng.set(l, ps.tri_normal[tri]);
        h.errors.set(l, &ps.tri_errors[tri]);
        // The emission whether or not it is seen: the side is tested below.
        let s = shade::<S>(ps, tri, hit.b1, hit.b2, !last, true);
        h.albedo.set(l, s.albedo);
        h.emission.set(l, s.emission);
        let mat = &scene.materials[scene.tri_material[tri] as usize];
        h.double_sided[l] = mat.double_sided;
    }

    // `at_hit`: the emission seen, the point and the side left from.
    let emits_here = flags.hit_emission && (bounce == 0 || !flags.nee);
    let mut on = [false; LANES];
    let mut hit_p = V3::default();
    let mut n = V3::default();
    let mut origin = V3::default();
    let mut inset = [false; LANES];
    for i in 0..LANES {
        let ng = h.ng.get(i);
        let front = ng.dot(paths.dir.get(i)) < 0.0;
        let emits = emits_here & (front | h.double_sided[i]);
        let emission = if emits { h.emission.get(i) } else { Vec3::ZERO };
        let old = paths.radiance.get(i);
        let radiance = old + paths.beta.get(i) * emission;
        paths.radiance.set(i, if h.hit[i] { radiance } else { old });
        let (p0, p1, p2) = (h.p0.get(i), h.p1.get(i), h.p2.get(i));
        let p = surface_point(p0, p1, p2, h.b1[i], h.b2[i]);
        hit_p.set(i, p);
        let stop = last | (flags.zero_throughput & is_zero(h.albedo.get(i)));
        on[i] = h.hit[i] & !stop;
        let side = if front { ng } else { -ng };
        n.set(i, side);
        let e = h.errors.get(i);
        inset[i] = spawn_needs_inset(h.b1[i], h.b2[i], &e);
        // `spawn_point` is `surface_point` unless it insets (below).
        origin.set(i, offset_ray_origin(p, e.scale, side));
    }
    let moved = bit_mask::<LANES>(std::array::from_fn(|i| on[i] & inset[i]));
    if moved != 0 {
        move_origins(h, &n, moved, &mut origin);
    }
    if !on.iter().any(|&o| o) {
        return on;
    }

    if flags.nee {
        let at = (&*h, &on, &hit_p, &n, &origin);
        direct::<S>(ps, params, at, lights, u, paths, counts);
        if flags.last_useful && bounce + 2 >= params.max_depth {
            return [false; LANES];
        }
    }

    // `leave`: the cosine bounce and the roulette.
    let roulette = bounce + 1 >= RR_START_BOUNCE;
    for i in 0..LANES {
        let n = n.get(i);
        let (t, b) = frame_from_normal(n);
        let local = cosine_hemisphere(u[Dim::BSDF_U as usize][i], u[Dim::BSDF_V as usize][i]);
        let dir = t * local.x + b * local.y + n * local.z;
        let mut beta = paths.beta.get(i) * h.albedo.get(i);
        if roulette {
            let survive = beta.max_element().min(1.0);
            let cut = survive < 1.0;
            on[i] &= !cut | (u[Dim::ROULETTE as usize][i] < survive);
            beta = if cut { beta / survive } else { beta };
        }
        paths.beta.set(i, beta);
        paths.origin.set(i, origin.get(i));
        paths.dir.set(i, dir);
        paths.from_tri[i] = h.tri[i];
        paths.from_p.set(i, hit_p.get(i));
        paths.pdf_bounce[i] = cosine_hemisphere_pdf(local.z);
    }
    on
}

/// The lanes of `moved`, whose point `spawn_point` moves inside the
/// triangle: their rays' origins from the moved points.
#[cold]
#[inline(never)]
fn move_origins(h: &Hits, n: &V3, moved: u32, origin: &mut V3) {
    for i in (0..LANES).filter(|&i| moved & (1 << i) != 0) {
        let e = h.errors.get(i);
        let (p0, p1, p2) = (h.p0.get(i), h.p1.get(i), h.p2.get(i));
        let p = spawn_point(p0, p1, p2, h.b1[i], h.b2[i], &e);
        origin.set(i, offset_ray_origin(p, e.scale, n.get(i)));
    }
}

/// `sample_direct` for the lanes `on`: adds each one's direct light, times
/// its throughput, to its radiance.
#[allow(clippy::type_complexity)]
#[inline(always)]
fn direct<const S: u32>(
    ps: &PreparedScene,
    params: &KernelParams,
    (h, on, hit_p, n, origin): (&Hits, &[bool; LANES], &V3, &V3, &V3),
    ls: &mut LightSamples,
    u: &[[f32; LANES]; 6],
    paths: &mut Paths,
    counts: &mut RayCounts,
) {
    let lights = &ps.lights;
    let cull = params.spec.has(Skip::ShadowCull);
    ls.picked = [false; LANES];
    for i in (0..LANES).filter(|&i| on[i]) {
        let (li, pick_pmf) = if skips(S, Skip::LightCdf) {
            (0, 1.0)
        } else {
            let u_pick = u[Dim::LIGHT_PICK as usize][i];
            match lights.pick(params.light_pick, hit_p.get(i), u_pick) {
                Some(pick) => pick,
                None => continue,
            }
        };
        let light = &lights.lights[li];
        (ls.picked[i], ls.pick_pmf[i], ls.tri[i]) = (true, pick_pmf, light.tri);
        ls.p0.set(i, light.p0);
        ls.e1.set(i, light.e1);
        ls.e2.set(i, light.e2);
        ls.normal.set(i, light.normal);
        ls.area[i] = light.area;
        ls.double_sided[i] = light.double_sided;
        let tri = light.tri as usize;
        // Without textures (`applies`) the emission does not depend on the point.
        let le = shade::<S>(ps, tri, 0.0, 0.0, false, true).emission;
        ls.le.set(i, le);
        ls.errors.set(i, &ps.tri_errors[tri]);
    }

    // The light point, the cosines, and the shadow ray.
    let mut sh = Shadows::default();
    let mut sampled = [false; LANES];
    let mut worth = [false; LANES];
    let mut facings = [false; LANES];
    let mut inset = [false; LANES];
    let mut ln = V3::default();
    let mut d2s = [0f32; LANES];
    let mut cos_ss = [0f32; LANES];
    let mut cos_ls = [0f32; LANES];
    for i in 0..LANES {
        let b = uniform_triangle(u[Dim::LIGHT_U as usize][i], u[Dim::LIGHT_V as usize][i]);
        let (p0, e1, e2) = (ls.p0.get(i), ls.e1.get(i), ls.e2.get(i));
        let q = light_point(p0, e1, e2, b);
        let to_light = q - hit_p.get(i);
        let d2 = to_light.length_squared();
        let wi = to_light / d2.sqrt();
        let n = n.get(i);
        let cos_s = n.dot(wi);
        let normal = ls.normal.get(i);
        let cos_l = -normal.dot(wi);
        let cos_l = if ls.double_sided[i] {
            cos_l.abs()
        } else {
            cos_l
        };
        let facing = (cos_s > 0.0) & (cos_l > 0.0);
        let le = ls.le.get(i);
        // `shadow_ray_to_light`, with `spawn_point`'s common case.
        let side = light_side(normal, wi);
        let e = ls.errors.get(i);
        inset[i] = spawn_needs_inset(b.x, b.y, &e);
        let [l0, l1, l2] = light_corners(p0, e1, e2);
        let end_p = surface_point(l0, l1, l2, b.x, b.y);
        sampled[i] = on[i] & ls.picked[i] & (d2 > 0.0);
        worth[i] = facing & !is_zero(h.albedo.get(i)) & !is_zero(le);
        facings[i] = facing;
        let test = (sampled[i], facing, worth[i], cull);
        sh.set(
            i,
            shadow_ray_to(origin.get(i), end_p, e.scale, side),
            n,
            side,
            test,
        );
        ln.set(i, side);
        (d2s[i], cos_ss[i], cos_ls[i]) = (d2, cos_s, cos_l);
    }
    let moved = bit_mask::<LANES>(std::array::from_fn(|i| on[i] & ls.picked[i] & inset[i]));
    if moved != 0 {
        // Recomputed whole for the few lanes whose light point is moved.
        for i in (0..LANES).filter(|&i| moved & (1 << i) != 0) {
            let b = uniform_triangle(u[Dim::LIGHT_U as usize][i], u[Dim::LIGHT_V as usize][i]);
            let (p0, e1, e2) = (ls.p0.get(i), ls.e1.get(i), ls.e2.get(i));
            let e = ls.errors.get(i);
            let [l0, l1, l2] = light_corners(p0, e1, e2);
            let end_p = spawn_point(l0, l1, l2, b.x, b.y, &e);
            let side = ln.get(i);
            let test = (sampled[i], facings[i], worth[i], cull);
            let shadow = shadow_ray_to(origin.get(i), end_p, e.scale, side);
            sh.set(i, shadow, n.get(i), side, test);
        }
    }

    let mut blocked = [false; LANES];
    for i in (0..LANES).filter(|&i| sh.trace[i]) {
        counts.shadow += 1;
        let shadow = Ray {
            origin: origin.get(i),
            dir: sh.dir.get(i),
            t_max: 1.0,
        };
        if let Some(blocker) = ps.bvh.occluder(&shadow) {
            if sh.leaves[i] && (blocker == h.tri[i] || blocker == ls.tri[i]) {
                counts.self_hits += 1;
            }
            blocked[i] = true;
        }
    }

    for i in 0..LANES {
        let pdf = light_pdf_solid_angle(ls.pick_pmf[i], d2s[i], ls.area[i], cos_ls[i]);
        let lit = direct_radiance(h.albedo.get(i), ls.le.get(i), cos_ss[i], 1.0, pdf);
        let lit = if sh.trace[i] & !blocked[i] & sh.carries[i] {
            lit
        } else {
            Vec3::ZERO
        };
        let old = paths.radiance.get(i);
        let radiance = old + paths.beta.get(i) * lit;
        paths.radiance.set(i, if on[i] { radiance } else { old });
    }
}
