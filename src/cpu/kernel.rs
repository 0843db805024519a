//! One path sample on the CPU (twin: `shaders/pathtrace.comp`, same function names).
//!
//! The estimator is the seed's "Modified Path Tracing Algorithm": at every
//! vertex, direct light by next-event estimation (one light from a CDF, one
//! uniform point on it, a shadow ray, divided by `pick probability × area pdf`
//! converted to solid angle, `d²/(A·cosθ_light)`), and indirect light by a
//! cosine-weighted bounce (pdf `cosθ/π`, so the Lambertian weight is the albedo).
//! Emitters hit by a bounce are not counted again; the camera ray sees them.
//! With [`Estimator::Naive`] there is no NEE and emitters count wherever hit.
//! [`Estimator::Mis`] uses both strategies for every path that ends on a
//! light, each weighted by Veach's power heuristic over the two pdfs in solid
//! angle (`pick pmf·d²/(A·cosθ_light)` and `cosθ/π`); the weights of one path
//! sum to one, so it is unbiased, and near a light, where the NEE pdf's `d²`
//! makes its samples heavy-tailed, the bounce takes over.
//!
//! Depth counts path segments, as in Mitsuba: `max_depth = 1` shows only
//! emitters seen directly, `2` adds direct lighting, and so on. Russian roulette
//! starts after [`RR_START_BOUNCE`] vertices with survival `min(1, max(β))`.
//! Unlike the seed's sketch, a path does not stop at an emitter: glTF emitters
//! also reflect, and the furnace test depends on it.
//!
//! The kernel is specialised per scene ([`crate::specialize`]): the const
//! generic `S` of [`trace_path_with`] holds the compiled skips, and
//! [`path_kernel`] / `cpu::render`'s `TILE_KERNELS` pick the monomorphised copy once per
//! render. `S = 0` is the general kernel.
//!
//! The path loop's body is split in two, [`at_hit`] (the hit and the
//! emission seen there) and [`leave`] (NEE, the bounce, the roulette), so
//! that the CPU tiles (`cpu::packet`) can run eight paths' vertices side by
//! side with the sampler drawn between the halves; the loop itself,
//! [`finish_path`], also finishes a lane group's last paths one at a
//! time. The GLSL loop keeps the same steps in one body.

use crate::bvh::Hit;
use crate::geometry::{offset_ray_origin, shadow_ray_to, spawn_point, surface_point, Ray};
use crate::lights::{Light, LightPick};
use crate::render::PreparedScene;
use crate::sampling::{
    cosine_hemisphere, cosine_hemisphere_pdf, frame_from_normal, power_heuristic, Dim, Rng,
    Sampler, VertexSamples,
};
use crate::specialize::{Skip, Specialization};
use glam::{Vec2, Vec3, Vec4Swizzles};
use std::f32::consts::FRAC_1_PI;

pub const RR_START_BOUNCE: u32 = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Estimator {
    /// Cosine bounces only; emitters count where a path hits them.
    Naive,
    /// The seed's estimator: NEE at every vertex, emitters hit by a bounce not counted.
    Nee,
    /// NEE and emitters hit by bounces, combined by the power heuristic.
    Mis,
}

/// Everything the kernel needs besides the scene.
#[derive(Clone, Copy, Debug)]
pub struct KernelParams {
    pub width: u32,
    pub height: u32,
    pub seed: u32,
    pub max_depth: u32,
    pub estimator: Estimator,
    pub light_pick: LightPick,
    pub sky: Option<Vec3>,
    /// Where the random dimensions come from.
    pub sampler: Sampler,
    /// The skips this render uses ([`Specialization::GENERAL`] for none).
    pub spec: Specialization,
}

/// Whether compiled-skip mask `s` holds `k` (a constant in each monomorphised kernel).
#[inline(always)]
pub(crate) const fn skips(s: u32, k: Skip) -> bool {
    s & k.bit() != 0
}

/// One path sample, as [`trace_path`] with a fixed skip mask.
pub type PathFn = fn(&PreparedScene, &KernelParams, u32, u32, u32, &mut RayCounts) -> Vec3;

/// `[f::<0>, f::<1>, …, f::<63>]`: one monomorphised copy per compiled-skip mask.
macro_rules! by_mask {
    ($f:ident) => {
        by_mask!(@ $f; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26
            27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53
            54 55 56 57 58 59 60 61 62 63)
    };
    (@ $f:ident; $($m:literal)*) => {
        [$($f::<$m>),*]
    };
}
pub(crate) use by_mask;

const _: () = assert!(Skip::COMPILED == 63, "by_mask! lists every compiled mask");

static PATH_KERNELS: [PathFn; 64] = by_mask!(trace_path_with);

/// The path kernel compiled for `spec`.
pub fn path_kernel(spec: Specialization) -> PathFn {
    PATH_KERNELS[spec.compiled_mask() as usize]
}

/// Ray counts of one sample, by kind, and the robustness counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    pub camera: u64,
    pub bounce: u64,
    pub shadow: u64,
    /// Spawned rays that hit the triangle they left from: a bounce ray whose
    /// closest hit is its own triangle, or a shadow ray blocked by its own
    /// triangle or by the light's triangle it aims at. A ray leaves a planar
    /// triangle from its offset origin towards the side it was offset to, so it
    /// can never truly meet that plane again, and the shadow ray ends short of
    /// the light's plane: every such hit is a rounding failure, at any `t`.
    pub self_hits: u64,
    /// Rays that hit nothing and left the scene's [`Enclosure`] through a closed
    /// face ([`Enclosure::is_leak`]); always zero without an enclosure.
    ///
    /// [`Enclosure`]: crate::scene::Enclosure
    /// [`Enclosure::is_leak`]: crate::scene::Enclosure::is_leak
    pub leaks: u64,
}

impl RayCounts {
    pub fn total(&self) -> u64 {
        self.camera + self.bounce + self.shadow
    }
    pub fn add(&mut self, o: &RayCounts) {
        self.camera += o.camera;
        self.bounce += o.bounce;
        self.shadow += o.shadow;
        self.self_hits += o.self_hits;
        self.leaks += o.leaks;
    }
}

/// Surface attributes at a hit.
pub(crate) struct Shading {
    pub(crate) albedo: Vec3,
    pub(crate) emission: Vec3,
}

#[inline]
fn interpolate2(a: [f32; 2], b: [f32; 2], c: [f32; 2], b1: f32, b2: f32) -> Vec2 {
    Vec2::from(a) * (1.0 - b1 - b2) + Vec2::from(b) * b1 + Vec2::from(c) * b2
}

/// Base colour × texture × vertex colour, and emission × emissive texture, at
/// barycentrics `(b1, b2)` of triangle `tri`.
#[inline]
pub(crate) fn shade<const S: u32>(
    ps: &PreparedScene,
    tri: usize,
    b1: f32,
    b2: f32,
    need_albedo: bool,
    need_emission: bool,
) -> Shading {
    let scene = &ps.scene;
    let mat = &scene.materials[scene.tri_material[tri] as usize];
    let [i0, i1, i2] = scene.indices[tri].map(|i| i as usize);
    let uv = |set: u32| {
        let a = if set == 1 { &scene.uv1 } else { &scene.uv0 };
        interpolate2(a[i0], a[i1], a[i2], b1, b2)
    };
    let mut albedo = Vec3::ZERO;
    if need_albedo {
        albedo = Vec3::from_slice(&mat.base_color[..3]);
        if let Some(t) = mat
            .base_color_texture
            .as_ref()
            .filter(|_| !skips(S, Skip::Textures))
        {
            albedo *= scene.textures[t.texture as usize]
                .sample(t.transform(uv(t.texcoord)))
                .xyz();
        }
        if !skips(S, Skip::VertexColors) && scene.features.vertex_colors {
            let c = |i: usize| glam::Vec4::from(scene.colors[i]).xyz();
            albedo *= c(i0) * (1.0 - b1 - b2) + c(i1) * b1 + c(i2) * b2;
        }
        albedo = albedo.clamp(Vec3::ZERO, Vec3::ONE);
    }
    let mut emission = Vec3::ZERO;
    if need_emission {
        emission = Vec3::from(mat.emission);
    }
    if emission != Vec3::ZERO && !skips(S, Skip::Textures) {
        if let Some(t) = &mat.emissive_texture {
            emission *= scene.textures[t.texture as usize]
                .sample(t.transform(uv(t.texcoord)))
                .xyz();
        }
    }
    Shading { albedo, emission }
}

/// The camera ray through pixel `(x, y)` for `sample`, jittered over the pixel (box filter).
#[inline]
pub fn camera_ray(ps: &PreparedScene, p: &KernelParams, x: u32, y: u32, rng: &Rng) -> Ray {
    camera_ray_jittered(ps, p, x, y, rng.get2(Dim::PIXEL_X))
}

/// [`camera_ray`] with the jitter (dimensions `PIXEL_X`, `PIXEL_Y`) given.
#[inline]
pub(crate) fn camera_ray_jittered(
    ps: &PreparedScene,
    p: &KernelParams,
    x: u32,
    y: u32,
    jitter: [f32; 2],
) -> Ray {
    let [jx, jy] = jitter;
    let (px, py) = (x as f32 + jx, y as f32 + jy);
    Ray {
        origin: ps.scene.camera.origin,
        dir: ps
            .scene
            .camera
            .direction(px, py, p.width, p.height)
            .normalize(),
        t_max: f32::INFINITY,
    }
}

/// Radiance of one path through pixel `(x, y)`, sample index `sample`, with
/// the kernel `p.spec` selects.
pub fn trace_path(
    ps: &PreparedScene,
    p: &KernelParams,
    x: u32,
    y: u32,
    sample: u32,
    counts: &mut RayCounts,
) -> Vec3 {
    path_kernel(p.spec)(ps, p, x, y, sample, counts)
}

/// [`trace_path`] with the compiled skips `S` (the per-sample skips come from `p.spec`).
#[inline]
pub fn trace_path_with<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    x: u32,
    y: u32,
    sample: u32,
    counts: &mut RayCounts,
) -> Vec3 {
    let rng = Rng::new(y * p.width + x, sample, p.seed, p.sampler);
    trace_path_rng::<S>(ps, p, x, y, &rng, counts)
}

/// [`trace_path_with`] with the path's random numbers given: `rng` must be
/// the one of pixel `(x, y)`. The CPU renderer's tiles run this loop's
/// halves ([`at_hit`], [`leave`]) for eight paths side by side
/// (`cpu::packet`), the same bits per sample.
#[inline]
pub fn trace_path_rng<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    x: u32,
    y: u32,
    rng: &Rng,
    counts: &mut RayCounts,
) -> Vec3 {
    let flags = PathFlags::new::<S>(ps, p);
    let (jitter, u) = rng.pixel_and_first_vertex();
    let mut path = Path::start(camera_ray_jittered(ps, p, x, y, jitter), u, counts);
    finish_path::<S>(ps, p, &flags, &mut path, rng, counts);
    path.radiance
}

/// The rest of `path` (which holds its next vertex's values), vertex by
/// vertex, drawing each next vertex's values from `rng`: the loop of
/// [`trace_path_rng`], and of the CPU tiles' last paths (`cpu::packet`).
#[inline(always)]
pub(crate) fn finish_path<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    flags: &PathFlags,
    path: &mut Path,
    rng: &Rng,
    counts: &mut RayCounts,
) {
    loop {
        let hit = ps.bvh.intersect(&path.ray);
        let Some(v) = at_hit::<S>(ps, p, flags, path, hit, counts) else {
            return;
        };
        // `path.u` holds this vertex's values; the next vertex's are drawn
        // now, although only its ray needs them, so that their hash chains
        // (some 90 cycles of dependent multiplies) overlap this vertex's
        // shadow and bounce rays instead of stalling the next vertex.
        let u_next = rng.vertex(path.bounce + 1);
        if !leave::<S>(ps, p, flags, path, &v, u_next, counts) {
            return;
        }
    }
}

/// The per-render choices of the path loop, fixed before its first sample.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PathFlags {
    pub(crate) nee: bool,
    pub(crate) mis: bool,
    pub(crate) hit_emission: bool,
    pub(crate) zero_throughput: bool,
    /// With NEE alone and no sky, a hit after the last vertex adds nothing.
    pub(crate) last_useful: bool,
}

impl PathFlags {
    #[inline(always)]
    pub(crate) fn new<const S: u32>(ps: &PreparedScene, p: &KernelParams) -> PathFlags {
        let nee = !skips(S, Skip::Nee) && p.estimator != Estimator::Naive && !ps.lights.is_empty();
        let mis = nee && p.estimator == Estimator::Mis;
        PathFlags {
            nee,
            mis,
            hit_emission: !skips(S, Skip::HitEmission),
            zero_throughput: p.spec.has(Skip::ZeroThroughput),
            last_useful: p.spec.has(Skip::LastBounce)
                && nee
                && !mis
                && (skips(S, Skip::Sky) || p.sky.is_none()),
        }
    }
}

/// A path between two of its vertices: the ray it is on and what it carries.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Path {
    pub(crate) ray: Ray,
    pub(crate) beta: Vec3,
    pub(crate) radiance: Vec3,
    /// Vertices behind the path (0 on the camera ray).
    pub(crate) bounce: u32,
    /// The triangle the ray left from (none for the camera ray).
    from_tri: u32,
    /// The vertex the ray left from and the pdf of its direction, for the
    /// MIS weight of an emitter it hits.
    from_p: Vec3,
    pdf_bounce: f32,
    /// The values of the vertex the ray will reach.
    u: VertexSamples,
}

impl Path {
    /// A path on camera ray `ray`, reaching a vertex with values `u` (both
    /// from [`Rng::pixel_and_first_vertex`]).
    #[inline(always)]
    pub(crate) fn start(ray: Ray, u: VertexSamples, counts: &mut RayCounts) -> Path {
        counts.camera += 1;
        Path {
            ray,
            beta: Vec3::ONE,
            radiance: Vec3::ZERO,
            bounce: 0,
            from_tri: u32::MAX,
            from_p: Vec3::ZERO,
            pdf_bounce: 0.0,
            u,
        }
    }

    /// A path between vertices `bounce` and `bounce + 1`, the state the
    /// structure-of-arrays lane loop (`cpu::soa`) keeps, to be finished by
    /// [`finish_path`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn resume(
        ray: Ray,
        beta: Vec3,
        radiance: Vec3,
        bounce: u32,
        from_tri: u32,
        from_p: Vec3,
        pdf_bounce: f32,
        u: VertexSamples,
    ) -> Path {
        Path {
            ray,
            beta,
            radiance,
            bounce,
            from_tri,
            from_p,
            pdf_bounce,
            u,
        }
    }
}

/// Where a path met a surface and goes on from, between [`at_hit`] and [`leave`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Vertex {
    tri: u32,
    hit_p: Vec3,
    /// The ray's origin off the surface and the normal on its side.
    origin: Vec3,
    n: Vec3,
    albedo: Vec3,
}

/// The first half of a path vertex: the ray's hit (or escape), the emission
/// it sees there. Returns the vertex to go on from, or `None` where the path
/// ends.
#[inline(always)]
pub(crate) fn at_hit<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    f: &PathFlags,
    path: &mut Path,
    hit: Option<Hit>,
    counts: &mut RayCounts,
) -> Option<Vertex> {
    let ray = &path.ray;
    let Some(hit) = hit else {
        path.radiance += escape::<S>(ps, p, path.bounce, ray, path.beta, counts);
        return None;
    };
    if hit.tri == path.from_tri {
        counts.self_hits += 1;
    }
    let tri = hit.tri as usize;
    let ng = ps.tri_normal[tri];
    let front = ng.dot(ray.dir) < 0.0;
    let mat = &ps.scene.materials[ps.scene.tri_material[tri] as usize];
    let last = path.bounce + 1 >= p.max_depth;
    let emits =
        f.hit_emission && (path.bounce == 0 || !f.nee || f.mis) && (front || mat.double_sided);
    let s = shade::<S>(ps, tri, hit.b1, hit.b2, !last, emits);
    let [p0, p1, p2] = ps.scene.triangle(tri);
    let hit_p = surface_point(p0, p1, p2, hit.b1, hit.b2);
    if f.mis && path.bounce > 0 && s.emission != Vec3::ZERO {
        let w =
            emitter_hit_weight::<S>(ps, p, hit.tri, path.from_p, hit_p, ray.dir, path.pdf_bounce);
        path.radiance += path.beta * s.emission * w;
    } else {
        path.radiance += path.beta * s.emission;
    }
    if last || (f.zero_throughput && s.albedo == Vec3::ZERO) {
        return None;
    }
    // Shade on the side the ray arrived from: both faces reflect.
    let n = if front { ng } else { -ng };
    // Rays leave from the hit point kept off the triangle's edges and
    // lifted off its plane by error bounds (no epsilon in t).
    let errors = &ps.tri_errors[tri];
    let spawn_p = spawn_point(p0, p1, p2, hit.b1, hit.b2, errors);
    Some(Vertex {
        tri: hit.tri,
        hit_p,
        origin: offset_ray_origin(spawn_p, errors.scale, n),
        n,
        albedo: s.albedo,
    })
}

/// What a ray that hit nothing adds, `β·sky` (zero without a sky), after
/// `bounce` vertices; counts it if it left the scene's enclosure.
#[inline(always)]
pub(crate) fn escape<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    bounce: u32,
    ray: &Ray,
    beta: Vec3,
    counts: &mut RayCounts,
) -> Vec3 {
    if let Some(enc) = &ps.scene.enclosure {
        if (bounce > 0 || enc.contains(ray.origin)) && enc.is_leak(ray.origin, ray.dir) {
            counts.leaks += 1;
        }
    }
    match p.sky.filter(|_| !skips(S, Skip::Sky)) {
        Some(sky) => beta * sky,
        None => Vec3::ZERO,
    }
}

/// The second half of a path vertex: direct light by NEE, then the cosine
/// bounce and Russian roulette, given the next vertex's values `u_next`.
/// Returns whether the path goes on (on `path.ray`).
#[inline(always)]
pub(crate) fn leave<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    f: &PathFlags,
    path: &mut Path,
    v: &Vertex,
    u_next: VertexSamples,
    counts: &mut RayCounts,
) -> bool {
    let u = &path.u;
    if f.nee {
        path.radiance += path.beta
            * sample_direct::<S>(ps, p, u, v.tri, v.hit_p, v.origin, v.n, v.albedo, counts);
        if f.last_useful && path.bounce + 2 >= p.max_depth {
            return false;
        }
    }
    let n = v.n;
    let (t, b) = frame_from_normal(n);
    let local = cosine_hemisphere(u[Dim::BSDF_U as usize], u[Dim::BSDF_V as usize]);
    let dir = t * local.x + b * local.y + n * local.z;
    // f·cosθ/pdf = (albedo/π)·cosθ / (cosθ/π) = albedo.
    path.beta *= v.albedo;
    if path.bounce + 1 >= RR_START_BOUNCE {
        let survive = path.beta.max_element().min(1.0);
        if survive < 1.0 {
            if u[Dim::ROULETTE as usize] >= survive {
                return false;
            }
            path.beta /= survive;
        }
    }
    path.ray = Ray {
        origin: v.origin,
        dir,
        t_max: f32::INFINITY,
    };
    counts.bounce += 1;
    path.bounce += 1;
    path.u = u_next;
    path.from_tri = v.tri;
    path.from_p = v.hit_p;
    path.pdf_bounce = cosine_hemisphere_pdf(local.z);
    true
}

/// The MIS weight of the emission of triangle `tri` at `light_p`, hit by a
/// bounce in unit direction `dir` from `from_p` drawn with `pdf_bounce`: the
/// power heuristic against the pdf with which [`sample_direct`] at `from_p`
/// would have drawn the same point (1 where it cannot: an emissive triangle
/// that is not a light, or a light seen edge-on). Kept out of line: only MIS
/// calls it, and inlined it grows the path loop of every estimator (callgrind:
/// NEE's Cornell render +1.5 % instructions, `shadow_ray_to_light` no longer
/// inlined).
#[inline(never)]
pub fn emitter_hit_weight<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    tri: u32,
    from_p: Vec3,
    light_p: Vec3,
    dir: Vec3,
    pdf_bounce: f32,
) -> f32 {
    let Some(li) = ps.lights.light_of_tri(tri) else {
        return 1.0;
    };
    let light = &ps.lights.lights[li];
    let cos_l = light.normal.dot(dir).abs();
    if !(cos_l > 0.0) {
        return 1.0;
    }
    let pick_pmf = if skips(S, Skip::LightCdf) {
        1.0
    } else {
        ps.lights.pmf(p.light_pick, from_p, li)
    };
    let d2 = (light_p - from_p).length_squared();
    power_heuristic(
        pdf_bounce,
        light_pdf_solid_angle(pick_pmf, d2, light.area, cos_l),
    )
}

/// The solid-angle pdf with which [`sample_direct`] draws a point of `light`
/// (area `area`) at squared distance `d2` seen at `cos_l`: `pick pmf ·
/// d²/(A·cosθ_light)`. Both sides of an MIS weight take it from here, so
/// they agree.
#[inline(always)]
pub(crate) fn light_pdf_solid_angle(pick_pmf: f32, d2: f32, area: f32, cos_l: f32) -> f32 {
    pick_pmf * d2 / (area * cos_l)
}

/// The direct radiance of one light sample: `f·Le·cosθ·w/pdf`, the
/// Lambertian `f = albedo/π`, the sample's MIS weight `w` (1 without MIS)
/// and its solid-angle pdf.
#[inline(always)]
pub(crate) fn direct_radiance(albedo: Vec3, le: Vec3, cos_s: f32, weight: f32, pdf: f32) -> Vec3 {
    albedo * FRAC_1_PI * le * (cos_s * weight / pdf)
}

/// The shadow ray from `origin` to the point at barycentrics `b` of `light`,
/// `wi` pointing from the shading point to it. The ray ends at the light point
/// kept off the light's edges and offset towards the shading point, so it
/// stops short of the light itself with no epsilon in t. Also returns the
/// light's normal on the side that faces the shading point.
#[inline(always)]
pub fn shadow_ray_to_light(
    ps: &PreparedScene,
    light: &Light,
    b: Vec2,
    origin: Vec3,
    wi: Vec3,
) -> (Ray, Vec3) {
    let ln = light_side(light.normal, wi);
    let errors = &ps.tri_errors[light.tri as usize];
    let [l0, l1, l2] = light_corners(light.p0, light.e1, light.e2);
    let end_p = spawn_point(l0, l1, l2, b.x, b.y, errors);
    (shadow_ray_to(origin, end_p, errors.scale, ln), ln)
}

/// A light's unit normal `normal` on the side that faces the shading point
/// it is seen from in direction `wi`.
#[inline(always)]
pub(crate) fn light_side(normal: Vec3, wi: Vec3) -> Vec3 {
    if normal.dot(wi) < 0.0 {
        normal
    } else {
        -normal
    }
}

/// The corners of the light triangle with corner `p0` and edges `e1`, `e2`.
#[inline(always)]
pub(crate) fn light_corners(p0: Vec3, e1: Vec3, e2: Vec3) -> [Vec3; 3] {
    [p0, p0 + e1, p0 + e2]
}

/// Next-event estimation at a surface point `hit_p` of triangle `tri` (ray
/// origin `origin`, already offset): returns the direct radiance
/// `f·Le·cosθ·cosθ_l·A/(d²·p_pick)` (zero when occluded or facing away),
/// times its power-heuristic weight under [`Estimator::Mis`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn sample_direct<const S: u32>(
    ps: &PreparedScene,
    p: &KernelParams,
    u: &VertexSamples,
    tri: u32,
    hit_p: Vec3,
    origin: Vec3,
    n: Vec3,
    albedo: Vec3,
    counts: &mut RayCounts,
) -> Vec3 {
    let cull = p.spec.has(Skip::ShadowCull);
    let (li, pick_pmf) = if skips(S, Skip::LightCdf) {
        (0, 1.0)
    } else {
        match ps
            .lights
            .pick(p.light_pick, hit_p, u[Dim::LIGHT_PICK as usize])
        {
            Some(pick) => pick,
            None => return Vec3::ZERO,
        }
    };
    let light = &ps.lights.lights[li];
    let (q, b) = ps
        .lights
        .sample_point(li, u[Dim::LIGHT_U as usize], u[Dim::LIGHT_V as usize]);
    let to_light = q - hit_p;
    let d2 = to_light.length_squared();
    if !(d2 > 0.0) {
        return Vec3::ZERO;
    }
    let wi = to_light / d2.sqrt();
    let cos_s = n.dot(wi);
    let mut cos_l = -light.normal.dot(wi);
    if light.double_sided {
        cos_l = cos_l.abs();
    }
    let facing = cos_s > 0.0 && cos_l > 0.0;
    if cull && !(facing && albedo != Vec3::ZERO) {
        return Vec3::ZERO;
    }
    let le = shade::<S>(ps, light.tri as usize, b.x, b.y, false, true).emission;
    if cull && le == Vec3::ZERO {
        return Vec3::ZERO;
    }
    let (shadow, ln) = shadow_ray_to_light(ps, light, b, origin, wi);
    // The ray must leave the shading surface and reach the light's emitting
    // side. With both ends offset this is robust where the cosines are not: a
    // light point on the shading point's own plane (the same or a coplanar
    // triangle) passes `cos > 0` by rounding alone; its true contribution is 0.
    let leaves = n.dot(shadow.dir) > 0.0 && ln.dot(shadow.dir) < 0.0;
    if cull && !leaves {
        return Vec3::ZERO;
    }
    // Without the cull (the general kernel), every sampled light point gets its
    // shadow ray, and what cannot carry light is zeroed after it.
    counts.shadow += 1;
    if let Some(blocker) = ps.bvh.occluder(&shadow) {
        // A ray that does not leave the surface meets it for real, not by rounding.
        if leaves && (blocker == tri || blocker == light.tri) {
            counts.self_hits += 1;
        }
        return Vec3::ZERO;
    }
    if !(facing && leaves) {
        return Vec3::ZERO;
    }
    let pdf_solid_angle = light_pdf_solid_angle(pick_pmf, d2, light.area, cos_l);
    let weight = if p.estimator == Estimator::Mis {
        power_heuristic(pdf_solid_angle, cosine_hemisphere_pdf(cos_s))
    } else {
        1.0
    };
    direct_radiance(albedo, le, cos_s, weight, pdf_solid_angle)
}
