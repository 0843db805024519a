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
//! * [`offset_ray_origin`]: the integer-ULP offset of Wächter and Binder
//!   (Ray Tracing Gems ch. 6), which moves a hit point off its surface along the
//!   geometric normal by an amount that scales with the magnitude of the point,
//!   so spawned rays need no epsilon in `t`.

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

#[inline]
fn max_dim(v: Vec3) -> usize {
    let a = v.abs();
    if a.x > a.y {
        if a.x > a.z {
            0
        } else {
            2
        }
    } else if a.y > a.z {
        1
    } else {
        2
    }
}

impl RayPrecomp {
    #[inline]
    pub fn new(ray: &Ray) -> RayPrecomp {
        let d = ray.dir;
        let kz = max_dim(d);
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let da = d.to_array();
        let sz = 1.0 / da[kz];
        let inv_dir = Vec3A::ONE / Vec3A::from(d);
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

/// Moves `p` off its surface along `n` (pointing to the side the new ray leaves
/// from) by a few ULPs of `p`'s own magnitude; near the origin, where ULPs are
/// tiny, by a fixed small distance instead.
#[inline]
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let mut out = [0.0f32; 3];
    for k in 0..3 {
        let of_i = (INT_SCALE * n[k]) as i32;
        let bits = p[k].to_bits() as i32;
        let moved = f32::from_bits(if p[k] < 0.0 {
            bits.wrapping_sub(of_i)
        } else {
            bits.wrapping_add(of_i)
        } as u32);
        out[k] = if p[k].abs() < ORIGIN {
            p[k] + FLOAT_SCALE * n[k]
        } else {
            moved
        };
    }
    Vec3::from(out)
}
