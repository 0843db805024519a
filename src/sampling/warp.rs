//! Warps from the unit square to the domains the path tracer integrates over.

use glam::{Vec2, Vec3};
use std::f32::consts::FRAC_1_PI;

/// Cosine-weighted direction on the +Z hemisphere (the seed's Global Illumination
/// Compendium mapping): `x = cos(2πr₁)√(1−r₂)`, `y = sin(2πr₁)√(1−r₂)`, `z = √r₂`.
/// Its pdf is `cosθ/π` per unit solid angle ([`cosine_hemisphere_pdf`]).
#[inline]
pub fn cosine_hemisphere(r1: f32, r2: f32) -> Vec3 {
    let sin_theta = (1.0 - r2).max(0.0).sqrt();
    let (s, c) = sin_cos_turns(r1);
    Vec3::new(c * sin_theta, s * sin_theta, r2.sqrt())
}

/// `(sin 2πr, cos 2πr)` for `r ∈ [0, 1]`, within 1e-7 of the f64 values
/// (`tests/sampling.rs`; libm's `sincosf` is within 6e-8). Inline and
/// branch-free where `sincosf` is a library call that handles any argument
/// (4–5 % of a Cornell-box sample): the angle here is a fraction of a turn,
/// so the reduction is exact. `4r` is split into the nearest quarter turn
/// `q` and a remainder `f ∈ [-½, ½]` (both exact in f32); Taylor polynomials
/// of degree 9 and 10 in `x = f·π/2 ∈ [-π/4, π/4]` leave truncation errors
/// of ~2e-9 and ~1e-10, below f32 rounding; the quarter turn then permutes
/// and negates them. The GLSL twin (`shaders/sampling.glsl`) does the same.
#[inline(always)]
pub fn sin_cos_turns(r: f32) -> (f32, f32) {
    let four_r = 4.0 * r;
    // Halves round up, as GLSL's `floor(x + 0.5)` does (its `round` may not).
    let q = (four_r + 0.5).floor();
    let x = (four_r - q) * std::f32::consts::FRAC_PI_2;
    let x2 = x * x;
    let sin = x
        * (1.0
            + x2 * (-1.0 / 6.0
                + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let cos = 1.0
        + x2 * (-0.5
            + x2 * (1.0 / 24.0
                + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0)))));
    // Bit masks rather than branches: the quarter is random per sample.
    let quarter = (q as i32 as u32) & 3;
    let swap = 0u32.wrapping_sub(quarter & 1);
    let (sin_bits, cos_bits) = (sin.to_bits(), cos.to_bits());
    let s = (sin_bits & !swap) | (cos_bits & swap);
    let c = (cos_bits & !swap) | (sin_bits & swap);
    // sin flips sign in quarters 2 and 3, cos in quarters 1 and 2.
    let s_sign = (quarter & 2) << 30;
    let c_sign = ((quarter + 1) & 2) << 30;
    (f32::from_bits(s ^ s_sign), f32::from_bits(c ^ c_sign))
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
