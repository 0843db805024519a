//! Robust intersection (twin: `shaders/geometry.glsl`).
//!
//! * [`intersect_triangle`]: the watertight test of Woop, Benthin and Wald
//!   (JCGT 2013): shear the triangle into ray space so edge functions are
//!   evaluated consistently for neighbouring triangles; a shared edge or vertex
//!   is never missed by both. Where an edge function is exactly zero in f32 it
//!   is recomputed in f64, as the paper prescribes.
//! * [`RayPrecomp::slab`]: the slab test with far distances scaled by `1 + 2γ₃`
//!   (Ize 2013, pbrt-v4) so rounding never culls a box the ray touches; the
//!   reciprocal of a zero direction component is ±∞, and a NaN from `0·∞`
//!   (origin exactly on a slab plane) makes that axis unconstrained.
//! * [`offset_ray_origin`]: pbrt-v4's `OffsetRayOrigin` (Pharr, Jakob and
//!   Humphreys, PBR 4th ed., §6.8.6): a spawned ray's origin is moved off its
//!   triangle along the geometric normal by a rounding-error bound, so spawned
//!   rays need no epsilon in `t`. The bound ([`error_scale`], precomputed as
//!   [`TriErrors`]) is the vertices' magnitude plus a sliver term, not pbrt's
//!   point magnitude; see the function for why, and why not Wächter and
//!   Binder's integer-ulp offset (Ray Tracing Gems, ch. 6), which this replaced.
//! * [`spawn_point`]: the hit point kept that bound inside its triangle's
//!   edges, so that at a concave edge it cannot round past the neighbour's
//!   plane (our addition; pbrt leaks there at a rate of order `u`).
//! * [`shadow_ray_to`]: a shadow ray ending at `t = 1` at the light point
//!   offset towards the shading point, so it hits neither the shading
//!   triangle early nor the light's triangle late.
//!
//! Not done here: pbrt-v4's conservative `t > δt` test in the intersector. It
//! would catch the sliver error that [`error_scale`]'s `κ·L` term covers
//! instead, but it also rejects true hits at tiny `t`, which lets rays through
//! walls at concave corners.
//!
//! The stress suite ([`crate::stress`]) checks all of this: zero escapes from
//! closed meshes, zero self-hits over coordinates 10⁻⁸ … 10⁸ (with the margin
//! of each bound measured by shrinking it), and scale invariance of renders.

use super::Ray;
use glam::{Vec3, Vec3A};

/// `γ₃ = 3u/(1 − 3u)` with `u = 2⁻²⁴`.
const GAMMA3: f32 = 3.0 * (f32::EPSILON * 0.5) / (1.0 - 3.0 * (f32::EPSILON * 0.5));

/// Per-ray constants of the watertight test and the slab test.
#[derive(Clone, Copy, Debug)]
pub struct RayPrecomp {
    pub origin: Vec3A,
    /// `1/dir`; a zero component gives ±∞ (see [`RayPrecomp::slab`]).
    pub inv_dir: Vec3A,
    /// Whether some component of `inv_dir` is infinite (a zero or denormal
    /// direction component): only then can the slab test meet `0·∞`, so only
    /// then does it pay for the NaN mask.
    pub zero_dir: bool,
    /// Permutation: `kz` is the dominant axis of `dir`, `(kx, ky)` the others, winding-preserving.
    pub kx: usize,
    pub ky: usize,
    pub kz: usize,
    pub sx: f32,
    pub sy: f32,
    pub sz: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    /// Barycentrics of vertices 1 and 2 (vertex 0 gets `1 − b1 − b2`).
    pub b1: f32,
    pub b2: f32,
}

/// The axis of `v`'s largest magnitude, ties to the later axis: `x` only
/// where it beats both others, `y` where it beats `z` and not `x`, else `z`
/// (a NaN too). Branch-free: for diffuse rays each comparison is a coin
/// flip, and as nested `if`s they mispredicted about once per ray
/// (callgrind's branch simulation of the Cornell box).
#[inline(always)]
fn max_dim(v: Vec3) -> usize {
    let a = v.abs();
    let x_wins = (a.x > a.y) & (a.x > a.z);
    let y_wins = !(a.x > a.y) & (a.y > a.z);
    2 - 2 * usize::from(x_wins) - usize::from(y_wins)
}

impl RayPrecomp {
    #[inline]
    pub fn new(ray: &Ray) -> RayPrecomp {
        let d = ray.dir;
        let kz = max_dim(d);
        // The next axis, cyclically (a table: `% 3` costs a multiply per ray).
        const NEXT: [usize; 3] = [1, 2, 0];
        let (kx, ky) = (NEXT[kz], NEXT[NEXT[kz]]);
        // Arrays, not `Vec3[k]`: glam indexes a vector through a `match`,
        // a branch on `k` per access. The swap keeps the winding for a
        // negative `d[kz]` and is a select, for the same reason as `max_dim`.
        let da = d.to_array();
        let flip = da[kz] < 0.0;
        let (kx, ky) = (
            std::hint::select_unpredictable(flip, ky, kx),
            std::hint::select_unpredictable(flip, kx, ky),
        );
        let inv_dir = Vec3A::ONE / Vec3A::from(d);
        // `1/d[kz]`, the same correctly rounded quotient, without a second division.
        let sz = inv_dir.to_array()[kz];
        RayPrecomp {
            origin: ray.origin.into(),
            inv_dir,
            zero_dir: !inv_dir.is_finite(),
            kx,
            ky,
            kz,
            sx: da[kx] * sz,
            sy: da[ky] * sz,
            sz,
        }
    }

    /// Conservative slab test against `[min, max]` for `t ∈ [0, t_max)`.
    /// Returns the entry distance, or `None`.
    #[inline(always)]
    pub fn slab(&self, min: Vec3A, max: Vec3A, t_max: f32) -> Option<f32> {
        let t0 = (min - self.origin) * self.inv_dir;
        let t1 = (max - self.origin) * self.inv_dir;
        // A 0·∞ NaN means the origin lies exactly on a slab plane and the direction
        // component is zero: the ray runs inside that (closed) slab, so the axis must
        // not constrain t. `min/max` alone would return the other operand, ±∞, and
        // wrongly reject the box; the mask turns the axis into (−∞, ∞) instead.
        let (mut tnear, mut tfar) = (t0.min(t1), t0.max(t1) * (1.0 + 2.0 * GAMMA3));
        if self.zero_dir {
            let on_plane = t0.is_nan_mask() | t1.is_nan_mask();
            tnear = Vec3A::select(on_plane, Vec3A::NEG_INFINITY, tnear);
            tfar = Vec3A::select(on_plane, Vec3A::INFINITY, tfar);
        }
        let enter = tnear.max_element().max(0.0);
        let exit = tfar.min_element().min(t_max);
        if enter <= exit {
            Some(enter)
        } else {
            None
        }
    }

    /// [`RayPrecomp::slab`] for `N` boxes, `lo[axis][lane]`..`hi[axis][lane]`
    /// (the wide tree's eight child boxes, the flat groups' boxes), written
    /// lane by lane so that the compiler vectorises it at the build's width.
    /// Every lane computes exactly what `slab` computes for its box: the same
    /// operations in the same order, with `min` and `max` as the vector
    /// instructions take them (`a < b ? a : b`, the second operand where
    /// either is NaN), and the far scaling after the minimum gives the same
    /// value, as rounding is monotonic. Returns the entry distances and a flag
    /// per lane hit: entry `≤` exit, and entry `< +∞` (what `slab`'s callers
    /// treat as a miss anyway). An unused lane with the box `lo = hi = +∞` is
    /// never hit (its entry is `+∞` or its exit `−∞`).
    #[inline(always)]
    pub fn slab_lanes<const N: usize>(
        &self,
        lo: &[[f32; N]; 3],
        hi: &[[f32; N]; 3],
        t_max: f32,
    ) -> ([f32; N], [bool; N]) {
        let (o, inv) = (self.origin.to_array(), self.inv_dir.to_array());
        let mut enter = [0.0; N];
        let mut hit = [false; N];
        // Two copies of one loop, so that neither branches per lane.
        if self.zero_dir {
            for i in 0..N {
                (enter[i], hit[i]) = slab_lane(&o, &inv, lo, hi, i, t_max, true);
            }
        } else {
            for i in 0..N {
                (enter[i], hit[i]) = slab_lane(&o, &inv, lo, hi, i, t_max, false);
            }
        }
        (enter, hit)
    }
}

/// Lane `i` of [`RayPrecomp::slab_lanes`]; `zero_dir`: whether the ray has
/// a zero direction component (then a 0·∞ NaN leaves its axis
/// unconstrained, as in [`RayPrecomp::slab`]).
#[inline(always)]
fn slab_lane<const N: usize>(
    o: &[f32; 3],
    inv: &[f32; 3],
    lo: &[[f32; N]; 3],
    hi: &[[f32; N]; 3],
    i: usize,
    t_max: f32,
    zero_dir: bool,
) -> (f32, bool) {
    let min = |a: f32, b: f32| if a < b { a } else { b };
    let max = |a: f32, b: f32| if a > b { a } else { b };
    let mut enter = f32::NEG_INFINITY;
    let mut exit = f32::INFINITY;
    for a in 0..3 {
        let t0 = (lo[a][i] - o[a]) * inv[a];
        let t1 = (hi[a][i] - o[a]) * inv[a];
        let (mut near, mut far) = (min(t0, t1), max(t0, t1));
        if zero_dir {
            let on_plane = t0.is_nan() | t1.is_nan();
            near = if on_plane { f32::NEG_INFINITY } else { near };
            far = if on_plane { f32::INFINITY } else { far };
        }
        enter = max(enter, near);
        exit = min(exit, far);
    }
    let enter = max(enter, 0.0);
    let exit = min(exit * (1.0 + 2.0 * GAMMA3), t_max);
    (enter, (enter <= exit) & (enter < f32::INFINITY))
}

/// Watertight ray/triangle intersection; hits with `0 < t < t_max` count.
#[inline(always)]
pub fn intersect_triangle(
    r: &RayPrecomp,
    p0: Vec3,
    p1: Vec3,
    p2: Vec3,
    t_max: f32,
) -> Option<TriHit> {
    let o = r.origin;
    let a = (Vec3A::from(p0) - o).to_array();
    let b = (Vec3A::from(p1) - o).to_array();
    let c = (Vec3A::from(p2) - o).to_array();
    let (kx, ky, kz) = (r.kx, r.ky, r.kz);
    let ax = a[kx] - r.sx * a[kz];
    let ay = a[ky] - r.sy * a[kz];
    let bx = b[kx] - r.sx * b[kz];
    let by = b[ky] - r.sy * b[kz];
    let cx = c[kx] - r.sx * c[kz];
    let cy = c[ky] - r.sy * c[kz];
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        let (ax, ay, bx, by, cx, cy) = (
            ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
        );
        u = (cx * by - cy * bx) as f32;
        v = (ax * cy - ay * cx) as f32;
        w = (bx * ay - by * ax) as f32;
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let az = r.sz * a[kz];
    let bz = r.sz * b[kz];
    let cz = r.sz * c[kz];
    let t_scaled = u * az + v * bz + w * cz;
    // Compare t·det against the range with det's sign, avoiding a division on misses.
    if det < 0.0 && (t_scaled >= 0.0 || t_scaled < t_max * det) {
        return None;
    }
    if det > 0.0 && (t_scaled <= 0.0 || t_scaled > t_max * det) {
        return None;
    }
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    if !(t > 0.0 && t < t_max) {
        return None;
    }
    Some(TriHit {
        t,
        b1: v * inv_det,
        b2: w * inv_det,
    })
}

/// Unit roundoff of f32, `u = 2⁻²⁴`.
pub const UNIT_ROUNDOFF: f32 = f32::EPSILON * 0.5;

/// `γₙ = n·u/(1 − n·u)`: the relative error bound of `n` chained f32 roundings
/// (Higham; pbrt-v4 §6.8.1).
pub const fn gamma(n: u32) -> f32 {
    let nu = n as f32 * UNIT_ROUNDOFF;
    nu / (1.0 - nu)
}

/// How many roundings' worth of a triangle's [`error_scale`] a spawned ray's
/// origin is moved off it; see [`offset_ray_origin`] for the derivation and
/// the stress suite's re-intersection check, which sweeps this offset down to
/// show its margin.
pub const OFFSET_GAMMA_N: u32 = 16;

/// The largest absolute coordinate of the three vertices.
#[inline(always)]
pub fn coord_scale(p0: Vec3, p1: Vec3, p2: Vec3) -> f32 {
    p0.abs().max(p1.abs()).max(p2.abs()).max_element()
}

/// A triangle's rounding-error figures, for [`spawn_point`] and
/// [`offset_ray_origin`]; a renderer computes them once per triangle
/// ([`TriErrors::new`]), so spawning a ray costs a few multiplications.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriErrors {
    /// `M + κ·L` (see [`error_scale`]).
    pub scale: f32,
    /// `1/hᵢ`, the reciprocal altitude onto the edge opposite vertex `i`.
    pub inv_height: [f32; 3],
}

impl TriErrors {
    pub fn new(p0: Vec3, p1: Vec3, p2: Vec3) -> TriErrors {
        tri_errors(p0, p1, p2)
    }
}

#[inline(always)]
fn tri_errors(p0: Vec3, p1: Vec3, p2: Vec3) -> TriErrors {
    const KAPPA_MAX: f32 = 1.0 / (64.0 * gamma(OFFSET_GAMMA_N));
    let m = coord_scale(p0, p1, p2);
    let (e1, e2, e3) = (p1 - p0, p2 - p0, p2 - p1);
    let l = e1.abs().max(e2.abs()).max(e3.abs()).max_element();
    if !(l > 0.0) {
        return TriErrors {
            scale: m,
            inv_height: [f32::INFINITY; 3],
        };
    }
    // Edges scaled by 1/l (components at most 1), so nothing under- or overflows.
    let inv_l = 1.0 / l;
    let (u1, u2, u3) = (e1 * inv_l, e2 * inv_l, e3 * inv_l);
    // |û1 × û2| = 2·area/l².
    let cross = u1.cross(u2).length();
    let (n1, n2, n3) = (u1.length(), u2.length(), u3.length());
    let longest = n1.max(n2).max(n3);
    let kappa = if cross > 0.0 {
        (longest * longest / cross).min(KAPPA_MAX)
    } else {
        KAPPA_MAX
    };
    // hᵢ = 2·area/|opposite edge| = l·cross/|ûᵢ|.
    let inv_h = 1.0 / (l * cross);
    TriErrors {
        scale: m + kappa * l * longest,
        inv_height: [n3 * inv_h, n2 * inv_h, n1 * inv_h],
    }
}

/// The scale of the rounding errors made computing a point on triangle
/// `(p0, p1, p2)` and intersecting a ray leaving it: `M + κ·L`, with `M` the
/// largest absolute vertex coordinate ([`coord_scale`]), `L` the longest edge
/// and `κ = L²/(2·area) ≥ 2/√3` its aspect ratio (large for slivers). `κ` is
/// capped at `2⁻⁶/γ₁₆`, so the sliver term never moves a point by more than
/// `L/64`: beyond that the triangle is a segment for f32, and a rare self-hit
/// on it is counted rather than hidden. Computed from edges divided by their
/// largest component, so nothing under- or overflows up to
/// [`crate::scene::MAX_COORDINATE`].
#[inline]
pub fn error_scale(p0: Vec3, p1: Vec3, p2: Vec3) -> f32 {
    tri_errors(p0, p1, p2).scale
}

/// The point at barycentrics `(b1, b2)` of triangle `(p0, p1, p2)` (whose
/// [`TriErrors`] are `e`), moved inside the triangle to at least
/// `d = γ₁₆·e.scale` from every edge: the point a spawned ray starts from,
/// before [`offset_ray_origin`] lifts it off the plane by `e.scale`.
///
/// Why the inset: a point computed on or near an edge can round past the
/// plane of a neighbouring triangle (by up to a few `u·M`), and where the two
/// meet at a concave edge (a wall and the floor) the offset along its own
/// normal does not bring it back; a ray from there escapes through the
/// neighbour (a light leak) or starts on its plane, where `t > 0` rejects the
/// hit. Keeping the point `d` inside its own triangle keeps it `d·sin φ` inside
/// a neighbour meeting it at interior angle `φ` (all of `d` for a right angle).
/// The inset moves the point by at most `d` within the surface, the same order
/// as the offset; a triangle too small to hold it gives its centroid.
#[inline]
pub fn spawn_point(p0: Vec3, p1: Vec3, p2: Vec3, b1: f32, b2: f32, e: &TriErrors) -> Vec3 {
    if !spawn_needs_inset(b1, b2, e) {
        return surface_point(p0, p1, p2, b1, b2);
    }
    let (b0, floor) = inset_floors(b1, b2, e);
    let (b1, b2) = inset_barycentrics([b0, b1, b2], floor);
    surface_point(p0, p1, p2, b1, b2)
}

/// Whether [`spawn_point`] moves the point at barycentrics `(b1, b2)`
/// (else it is [`surface_point`]'s): branch-free, for the lane loops that
/// compute the common case for eight points at once.
#[inline(always)]
pub fn spawn_needs_inset(b1: f32, b2: f32, e: &TriErrors) -> bool {
    let (b0, floor) = inset_floors(b1, b2, e);
    !((b0 >= floor[0])
        & (b1 >= floor[1])
        & (b2 >= floor[2])
        & (floor[0] + floor[1] + floor[2] < 0.75))
}

/// `b0` and the least barycentrics [`spawn_point`] keeps.
#[inline(always)]
fn inset_floors(b1: f32, b2: f32, e: &TriErrors) -> (f32, [f32; 3]) {
    let d = gamma(OFFSET_GAMMA_N) * e.scale;
    (1.0 - b1 - b2, e.inv_height.map(|ih| d * ih))
}

/// Barycentrics `b` moved into `bᵢ ≥ floorᵢ` (keeping their sum 1), or the
/// centroid when the floors leave no room.
#[cold]
fn inset_barycentrics(b: [f32; 3], floor: [f32; 3]) -> (f32, f32) {
    let room = 1.0 - (floor[0] + floor[1] + floor[2]);
    if !(room > 0.25) {
        return (1.0 / 3.0, 1.0 / 3.0);
    }
    // Shrink towards the inset triangle: bᵢ' = floorᵢ + room·max(bᵢ − floorᵢ, 0)/Σ.
    let excess = [0, 1, 2].map(|i| (b[i] - floor[i]).max(0.0));
    let total = excess[0] + excess[1] + excess[2];
    if !(total > 0.0) {
        return (1.0 / 3.0, 1.0 / 3.0);
    }
    let w = room / total;
    (floor[1] + w * excess[1], floor[2] + w * excess[2])
}

/// The next f32 above `x` (towards +∞); NaN and +∞ are returned unchanged.
#[inline]
pub fn next_float_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        return x;
    }
    let x = if x == 0.0 { 0.0 } else { x }; // −0 → +0
    let bits = x.to_bits();
    f32::from_bits(if x >= 0.0 { bits + 1 } else { bits - 1 })
}

/// The next f32 below `x` (towards −∞); NaN and −∞ are returned unchanged.
#[inline]
pub fn next_float_down(x: f32) -> f32 {
    -next_float_up(-x)
}

/// Moves `p`, a point computed on a triangle with [`error_scale`] `scale`, off
/// the triangle's plane along the unit normal `n` (pointing to the side the
/// new ray leaves from), far enough that a ray from the result never hits that
/// triangle again, whatever its direction on `n`'s side; the caller then needs
/// no epsilon in `t`. This is pbrt-v4's `OffsetRayOrigin` (Pharr, Jakob,
/// Humphreys, *Physically Based Rendering*, 4th ed., §6.8.6) with a different
/// error bound:
///
/// * the distance is `d = γ₁₆ · scale · ‖n‖₁`, i.e. the bound `γ₁₆·scale` on
///   every coordinate's error, projected on `n` (pbrt's `Dot(Abs(n), pError)`);
/// * pbrt then rounds every moved coordinate one more ulp away from `p`; here
///   the bound absorbs that rounding instead (it is branch-free on the hot
///   path): rounding to nearest never moves a coordinate back past `p`, and
///   loses at most half an ulp of it, so the distance kept along `n` is at
///   least `d − u·M·‖n‖₁ ≥ (15/16)·d`.
///
/// The two terms of `scale = M + κ·L` bound the two errors that could put a
/// ray's computed intersection with its own triangle at `t > 0`: (1) the
/// barycentric point `Σ bᵢpᵢ` is off the plane by up to `(γ₃ + γ₂)·M` per
/// coordinate; (2) the watertight test works on the vertices relative to the
/// origin (magnitude `L`), and its edge functions carry errors of order
/// `γ·L²` against a determinant of `2·area`, so the barycentrics of the ray's
/// foot are off by `γ·κ` and its `t` by `γ·κ·L`. Both, and the margin `d`,
/// grow as `1/cosθ` for a ray at angle `θ` from the normal, so grazing rays
/// are covered too. pbrt bounds only (1), from the point's own magnitude, and
/// handles (2) with a conservative `t > δt` test in the intersector, which
/// also drops true hits at tiny `t` (light leaks at concave corners);
/// Wächter and Binder (Ray Tracing Gems, ch. 6), which this replaced, offset
/// by 256 integer ulps of `p`, 16 mm at 10³ from the origin, and by a fixed
/// 1/65536 near it, which is not scale-invariant (a quarter of a Cornell box
/// scaled by 10⁻⁴). This bound is scale-invariant, and translation adds only
/// the `M` term it must.
#[inline(always)]
pub fn offset_ray_origin(p: Vec3, scale: f32, n: Vec3) -> Vec3 {
    p + n * (gamma(OFFSET_GAMMA_N) * scale * n.abs().element_sum())
}

/// The point at barycentrics `(b1, b2)` of triangle `(p0, p1, p2)`, as every
/// kernel computes it; within [`offset_ray_origin`]'s error bound of the plane.
#[inline(always)]
pub fn surface_point(p0: Vec3, p1: Vec3, p2: Vec3, b1: f32, b2: f32) -> Vec3 {
    p0 * (1.0 - b1 - b2) + p1 * b1 + p2 * b2
}

/// How far, in units of the shadow ray's length (its largest component), a
/// shadow ray's end at least stays short of the light: see [`shadow_ray_to`].
pub const SHADOW_END_SCALE: f32 = 8.0;

/// A shadow ray from `origin` (already offset off its own surface) to the
/// light point `q` (from [`spawn_point`]) on a triangle with [`error_scale`]
/// `q_scale` and unit normal `q_normal` facing `origin`'s side. The ray ends
/// at `t = 1` at `q` offset towards `origin`, so it stops short of the
/// light's plane with no epsilon in `t`. The offset's scale is at least
/// [`SHADOW_END_SCALE`] times the ray's length: the direction `end − origin`
/// is rounded, so the ray's point at `t = 1` misses `end` by up to `u·|dir|`
/// per component, and a margin of `16·8 = 128` such errors also keeps the end
/// clear of the traversal's cull margin (`1 + 64u` in `t`), which would
/// otherwise make every shadow ray visit the light's own leaf (about 20 %
/// more work per shadow ray in the Cornell box, measured). The end moves by
/// at most `~10⁻⁵` of the ray's length, an invisible bias of the visibility.
#[inline]
pub fn shadow_ray_to(origin: Vec3, q: Vec3, q_scale: f32, q_normal: Vec3) -> Ray {
    let length = (q - origin).abs().max_element();
    let end = offset_ray_origin(q, q_scale.max(SHADOW_END_SCALE * length), q_normal);
    Ray {
        origin,
        dir: end - origin,
        t_max: 1.0,
    }
}
