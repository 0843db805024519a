//! Decoded textures (linear RGBA f32) and how materials refer to them.
//!
//! Colour textures are sRGB-decoded once at load, so sampling is a plain
//! bilinear filter in linear space. Wrap modes follow glTF samplers.

use glam::{Vec2, Vec4};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapMode {
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// Row-major, top row first (glTF UV (0,0) is the top-left texel corner).
    pub texels: Vec<[f32; 4]>,
    pub wrap_s: WrapMode,
    pub wrap_t: WrapMode,
    /// Nearest-neighbour when the sampler's magFilter says NEAREST; bilinear otherwise.
    pub nearest: bool,
    pub name: String,
}

/// A material's reference to a texture: which one, which UV set, and the
/// KHR_texture_transform as a 2×3 affine matrix (rows) applied to the UV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub texture: u32,
    pub texcoord: u32,
    pub uv_transform: [[f32; 3]; 2],
}

impl TextureRef {
    pub const IDENTITY: [[f32; 3]; 2] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    pub fn new(texture: u32) -> TextureRef {
        TextureRef {
            texture,
            texcoord: 0,
            uv_transform: Self::IDENTITY,
        }
    }

    /// KHR_texture_transform: `T · R · S` applied to `uv` (offset, rotation, scale).
    pub fn from_transform(
        texture: u32,
        texcoord: u32,
        offset: [f32; 2],
        rotation: f32,
        scale: [f32; 2],
    ) -> TextureRef {
        let (s, c) = rotation.sin_cos();
        // glTF's rotation matrix is [[c, s], [-s, c]] acting on column vectors.
        let m = [
            [c * scale[0], s * scale[1], offset[0]],
            [-s * scale[0], c * scale[1], offset[1]],
        ];
        TextureRef {
            texture,
            texcoord,
            uv_transform: m,
        }
    }

    #[inline]
    pub fn transform(&self, uv: Vec2) -> Vec2 {
        let m = &self.uv_transform;
        Vec2::new(
            m[0][0] * uv.x + m[0][1] * uv.y + m[0][2],
            m[1][0] * uv.x + m[1][1] * uv.y + m[1][2],
        )
    }
}

/// Brings a texture coordinate into a small range without changing the texel it
/// selects, so texel coordinates convert to i32 exactly: repeat and mirrored
/// repeat have period 2, and clamp-to-edge is constant outside [−1, 2] (the
/// bilinear footprint reaches half a texel beyond [0, 1]).
#[inline]
fn reduce(c: f32, mode: WrapMode) -> f32 {
    match mode {
        WrapMode::ClampToEdge => c.clamp(-1.0, 2.0),
        _ => c - 2.0 * (0.5 * c).floor(),
    }
}

#[inline]
fn wrap(i: i32, n: u32, mode: WrapMode) -> usize {
    let n = n as i32;
    let r = match mode {
        // The common case first: inside the texture, every mode is the identity.
        _ if (0..n).contains(&i) => i,
        WrapMode::Repeat => i.rem_euclid(n),
        WrapMode::ClampToEdge => i.clamp(0, n - 1),
        WrapMode::MirroredRepeat => {
            let p = i.rem_euclid(2 * n);
            if p < n {
                p
            } else {
                2 * n - 1 - p
            }
        }
    };
    r as usize
}

impl Texture {
    /// A 1×1 texture, handy for tests.
    pub fn solid(rgba: [f32; 4]) -> Texture {
        Texture {
            width: 1,
            height: 1,
            texels: vec![rgba],
            wrap_s: WrapMode::Repeat,
            wrap_t: WrapMode::Repeat,
            nearest: false,
            name: "solid".into(),
        }
    }

    #[inline]
    fn texel(&self, x: i32, y: i32) -> Vec4 {
        let xi = wrap(x, self.width, self.wrap_s);
        let yi = wrap(y, self.height, self.wrap_t);
        Vec4::from(self.texels[yi * self.width as usize + xi])
    }

    /// Filtered lookup at `uv`; texel centres sit at half-integer coordinates.
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        if !uv.is_finite() {
            return self.texel(0, 0);
        }
        let u = reduce(uv.x, self.wrap_s) * self.width as f32;
        let v = reduce(uv.y, self.wrap_t) * self.height as f32;
        if self.nearest {
            return self.texel(u.floor() as i32, v.floor() as i32);
        }
        let (fx, fy) = (u - 0.5, v - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as i32, y0 as i32);
        let (w, h) = (self.width as i32, self.height as i32);
        // Away from the edges no texel needs wrapping: two adjacent pairs.
        let [t00, t10, t01, t11] = if x0 >= 0 && y0 >= 0 && x0 + 1 < w && y0 + 1 < h {
            let i = y0 as usize * w as usize + x0 as usize;
            let j = i + w as usize;
            let (r0, r1) = (&self.texels[i..i + 2], &self.texels[j..j + 2]);
            [r0[0], r0[1], r1[0], r1[1]].map(Vec4::from)
        } else {
            [
                self.texel(x0, y0),
                self.texel(x0 + 1, y0),
                self.texel(x0, y0 + 1),
                self.texel(x0 + 1, y0 + 1),
            ]
        };
        let a = t00.lerp(t10, tx);
        let b = t01.lerp(t11, tx);
        a.lerp(b, ty)
    }

    /// Mean of all texels, used to estimate a textured light's power.
    pub fn mean(&self) -> Vec4 {
        let sum: Vec4 = self.texels.iter().map(|&t| Vec4::from(t)).sum();
        sum / self.texels.len().max(1) as f32
    }
}

/// The sRGB electro-optical transfer function, texel value to linear.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(wrap: WrapMode) -> Texture {
        Texture {
            width: 4,
            height: 1,
            texels: (0..4).map(|i| [i as f32, 0.0, 0.0, 1.0]).collect(),
            wrap_s: wrap,
            wrap_t: wrap,
            nearest: true,
            name: "ramp".into(),
        }
    }

    #[test]
    fn wrap_modes_pick_the_right_texels_far_from_the_unit_square() {
        let at = |t: &Texture, u: f32| t.sample(Vec2::new(u, 0.5)).x;
        let r = ramp(WrapMode::Repeat);
        let m = ramp(WrapMode::MirroredRepeat);
        let c = ramp(WrapMode::ClampToEdge);
        for k in [-3.0f32, -1.0, 0.0, 1.0, 2.0, 7.0] {
            assert_eq!(at(&r, k + 0.125), 0.0, "repeat at {k}");
            assert_eq!(at(&r, k + 0.875), 3.0, "repeat at {k}");
        }
        // Mirrored: [0,1) forwards, [1,2) backwards.
        assert_eq!(at(&m, 0.125), 0.0);
        assert_eq!(at(&m, 1.125), 3.0);
        assert_eq!(at(&m, 2.125), 0.0);
        assert_eq!(at(&m, -0.125), 0.0);
        assert_eq!(at(&m, -1.125), 3.0);
        // Clamp: everything left is the first texel, everything right the last.
        assert_eq!(at(&c, -5.0), 0.0);
        assert_eq!(at(&c, 2.5), 3.0);
        assert_eq!(at(&c, 1e9), 3.0);
        assert_eq!(at(&c, 0.6), 2.0);
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres() {
        let mut t = ramp(WrapMode::ClampToEdge);
        t.nearest = false;
        // Texel centres at (i + 0.5)/4.
        assert!((t.sample(Vec2::new(0.375, 0.5)).x - 1.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(0.5, 0.5)).x - 1.5).abs() < 1e-6);
        assert_eq!(t.sample(Vec2::new(-0.5, 0.5)).x, 0.0);
        let mut r = ramp(WrapMode::Repeat);
        r.nearest = false;
        // Between the last and (wrapped) first texel.
        assert!((r.sample(Vec2::new(1.0, 0.5)).x - 1.5).abs() < 1e-6);
        assert!((r.sample(Vec2::new(5.0, 0.5)).x - 1.5).abs() < 1e-6);
    }
}
