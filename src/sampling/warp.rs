//! Warps from the unit square to the domains the path tracer integrates over.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

/// Cosine-weighted direction on the +Z hemisphere (the seed's Global Illumination
/// Compendium mapping): `x = cos(2πr₁)√(1−r₂)`, `y = sin(2πr₁)√(1−r₂)`, `z = √r₂`.
/// Its pdf is `cosθ/π` per unit solid angle ([`cosine_hemisphere_pdf`]).
#[inline]
pub fn cosine_hemisphere(r1: f32, r2: f32) -> Vec3 {
    let phi = 2.0 * PI * r1;
    let sin_theta = (1.0 - r2).max(0.0).sqrt();
    let (s, c) = phi.sin_cos();
    Vec3::new(c * sin_theta, s * sin_theta, r2.sqrt())
}

#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// An orthonormal basis `(t, b)` with `t × b = n` (Duff et al., JCGT 2017).
#[inline]
pub fn frame_from_normal(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// Uniform barycentrics `(b1, b2)` on a triangle (pdf `1/area` in area measure),
/// using the square-root-free fold-over mapping: points with `u + v > 1` are
/// reflected back into the triangle.
#[inline]
pub fn uniform_triangle(u: f32, v: f32) -> Vec2 {
    if u + v > 1.0 {
        Vec2::new(1.0 - u, 1.0 - v)
    } else {
        Vec2::new(u, v)
    }
}

/// Veach's power heuristic (β = 2): the MIS weight `f²/(f² + g²)` of a sample
/// drawn with pdf `pdf_f` when strategy `g` could also have drawn it. Written
/// as `1/(1 + (g/f)²)` so that it stays in `[0, 1]` when a pdf overflows the
/// square or is infinite; `0.5` where the two cannot be told apart (both zero
/// or both infinite). It never divides by zero (the GPU twin must not).
#[inline]
pub fn power_heuristic(pdf_f: f32, pdf_g: f32) -> f32 {
    if !(pdf_f > 0.0) {
        return if pdf_g > 0.0 { 0.0 } else { 0.5 };
    }
    let r = pdf_g / pdf_f;
    if r.is_nan() {
        return 0.5;
    }
    1.0 / (1.0 + r * r)
}
