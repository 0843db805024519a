//! Decoded textures and how materials refer to them.
//!
//! Sampling is a plain bilinear filter in linear space; wrap modes follow
//! glTF samplers. An 8-bit image keeps its sRGB bytes ([`Texels::Srgb8`],
//! 4 bytes a texel) and each fetched texel is decoded through a 256-entry
//! table, which gives exactly the values decoding at load would (the same
//! table) in a quarter of the memory and with no decoding pass at load
//! (ToyCar: peak memory 105 → 68 MB, load 0.075 → 0.045 s; render time the
//! same, as a fetch costs its cache miss either way). Other images (16-bit,
//! float) are decoded to linear f32 at load ([`Texels::Linear`]).

use glam::{Vec2, Vec4};
use std::sync::LazyLock;

/// A texture's texels, row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub enum Texels {
    /// Linear RGBA.
    Linear(Vec<[f32; 4]>),
    /// sRGB-encoded RGB and linear alpha, as 8-bit images store them.
    Srgb8(Vec<[u8; 4]>),
}

/// The decoding of an 8-bit texel: sRGB for colour, `a / 255` for alpha.
struct Srgb8Table {
    rgb: [f32; 256],
    alpha: [f32; 256],
}

static SRGB8: LazyLock<Srgb8Table> = LazyLock::new(|| Srgb8Table {
    rgb: std::array::from_fn(|v| srgb_to_linear(v as f32 / 255.0)),
    alpha: std::array::from_fn(|v| v as f32 / 255.0),
});

impl Srgb8Table {
    #[inline(always)]
    fn decode(&self, [r, g, b, a]: [u8; 4]) -> [f32; 4] {
        let c = |v: u8| self.rgb[usize::from(v)];
        [c(r), c(g), c(b), self.alpha[usize::from(a)]]
    }
}

impl Texels {
    pub fn len(&self) -> usize {
        match self {
            Texels::Linear(v) => v.len(),
            Texels::Srgb8(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Texel `i` in linear RGBA.
    #[inline]
    pub fn get(&self, i: usize) -> [f32; 4] {
        match self {
            Texels::Linear(v) => v[i],
            Texels::Srgb8(v) => SRGB8.decode(v[i]),
        }
    }

    /// Every texel in linear RGBA (what the GPU's texel buffer holds).
    pub fn to_linear(&self) -> Vec<[f32; 4]> {
        match self {
            Texels::Linear(v) => v.clone(),
            Texels::Srgb8(v) => {
                let table = &*SRGB8;
                v.iter().map(|&t| table.decode(t)).collect()
            }
        }
    }
}

impl From<Vec<[f32; 4]>> for Texels {
    fn from(v: Vec<[f32; 4]>) -> Texels {
        Texels::Linear(v)
    }
}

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
    pub texels: Texels,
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
        _ => c - 2.0 * floor(0.5 * c),
    }
}

/// `x.floor()` for finite `x`, up to the sign of a zero result. This build's
/// x86-64 baseline (SSE2) has no rounding instruction, so `f32::floor` is a
/// libm call: four per texture lookup were 1 % of a textured render.
#[inline(always)]
fn floor(x: f32) -> f32 {
    // From 2²³ on, every f32 is an integer.
    if x.abs() < 8_388_608.0 {
        let t = x as i32 as f32;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x
    }
}

#[inline]
fn wrap(i: i32, n: u32, mode: WrapMode) -> usize {
    let n = n as i32;
    let r = match mode {
        // The common case first: inside the texture, every mode is the identity.
        _ if (0..n).contains(&i) => i,
        // A reduced coordinate lies in [0, 2], so a texel index of a
        // repeating texture mostly in [n, 2n): no division for those.
        WrapMode::Repeat if (n..2 * n).contains(&i) => i - n,
        WrapMode::Repeat => i.rem_euclid(n),
        WrapMode::ClampToEdge => i.clamp(0, n - 1),
        WrapMode::MirroredRepeat => {
            let p = if (0..2 * n).contains(&i) {
                i
            } else {
                i.rem_euclid(2 * n)
            };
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
            texels: Texels::Linear(vec![rgba]),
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
        Vec4::from(self.texels.get(yi * self.width as usize + xi))
    }

    /// Filtered lookup at `uv`; texel centres sit at half-integer coordinates.
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        if !uv.is_finite() {
            return self.texel(0, 0);
        }
        let u = reduce(uv.x, self.wrap_s) * self.width as f32;
        let v = reduce(uv.y, self.wrap_t) * self.height as f32;
        if self.nearest {
            return self.texel(floor(u) as i32, floor(v) as i32);
        }
        let (fx, fy) = (u - 0.5, v - 0.5);
        let (x0, y0) = (floor(fx), floor(fy));
        let (tx, ty) = (fx - x0, fy - y0);
        let (mut x0, mut y0) = (x0 as i32, y0 as i32);
        let (w, h) = (self.width as i32, self.height as i32);
        // A repeating texture's reduced coordinate lies in [0, 2]: its second
        // period reads the same texels one width (height) lower, which lets
        // the fast path below take it too.
        if self.wrap_s == WrapMode::Repeat && x0 >= w {
            x0 -= w;
        }
        if self.wrap_t == WrapMode::Repeat && y0 >= h {
            y0 -= h;
        }
        // Away from the edges no texel needs wrapping: two adjacent pairs.
        let [t00, t10, t01, t11] = if x0 >= 0 && y0 >= 0 && x0 + 1 < w && y0 + 1 < h {
            let i = y0 as usize * w as usize + x0 as usize;
            let j = i + w as usize;
            match &self.texels {
                Texels::Linear(t) => {
                    let (r0, r1) = (&t[i..i + 2], &t[j..j + 2]);
                    [r0[0], r0[1], r1[0], r1[1]].map(Vec4::from)
                }
                Texels::Srgb8(t) => {
                    let table = &*SRGB8;
                    let (r0, r1) = (&t[i..i + 2], &t[j..j + 2]);
                    [r0[0], r0[1], r1[0], r1[1]].map(|t| Vec4::from(table.decode(t)))
                }
            }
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
        let sum: Vec4 = (0..self.texels.len())
            .map(|i| Vec4::from(self.texels.get(i)))
            .sum();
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
            texels: Texels::Linear((0..4).map(|i| [i as f32, 0.0, 0.0, 1.0]).collect()),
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

    #[test]
    fn the_local_floor_is_floor() {
        let mut x = 1.0e-3f32;
        let mut values = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 8_388_607.5, -8_388_607.5];
        while x < 1e12 {
            values.extend([x, -x, x + 0.5, -x - 0.5, x.next_up(), (-x).next_down()]);
            x *= 1.37;
        }
        for v in values {
            assert_eq!(floor(v), v.floor(), "floor({v})");
        }
    }

    /// The lookup as written first, with libm's floor, a division per
    /// wrapped texel and the texels decoded up front: the fast paths and the
    /// 8-bit storage must give the same bits in every mode.
    fn reference_sample(t: &Texture, uv: Vec2) -> Vec4 {
        let reduce = |c: f32, mode| match mode {
            WrapMode::ClampToEdge => c.clamp(-1.0, 2.0),
            _ => c - 2.0 * (0.5 * c).floor(),
        };
        let wrap = |i: i32, n: i32, mode| match mode {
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
        } as usize;
        let linear = t.texels.to_linear();
        let texel = |x: i32, y: i32| {
            let (xi, yi) = (
                wrap(x, t.width as i32, t.wrap_s),
                wrap(y, t.height as i32, t.wrap_t),
            );
            Vec4::from(linear[yi * t.width as usize + xi])
        };
        let u = reduce(uv.x, t.wrap_s) * t.width as f32;
        let v = reduce(uv.y, t.wrap_t) * t.height as f32;
        if t.nearest {
            return texel(u.floor() as i32, v.floor() as i32);
        }
        let (fx, fy) = (u - 0.5, v - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as i32, y0 as i32);
        let a = texel(x0, y0).lerp(texel(x0 + 1, y0), tx);
        let b = texel(x0, y0 + 1).lerp(texel(x0 + 1, y0 + 1), tx);
        a.lerp(b, ty)
    }

    #[test]
    fn fast_paths_give_the_reference_lookup_bit_for_bit() {
        let modes = [
            WrapMode::Repeat,
            WrapMode::MirroredRepeat,
            WrapMode::ClampToEdge,
        ];
        let mut rng = crate::sampling::rng::SeqRng::new(3, 9);
        let mut checked = 0;
        for ws in modes {
            for wt in modes {
                for (nearest, srgb8) in [(false, false), (true, false), (false, true), (true, true)]
                {
                    let (width, height) = (5, 3);
                    let n = (width * height) as usize;
                    let texels = if srgb8 {
                        Texels::Srgb8(
                            (0..n)
                                .map(|_| [0; 4].map(|_| (rng.next_f32() * 256.0) as u8))
                                .collect(),
                        )
                    } else {
                        Texels::Linear((0..n).map(|_| [0; 4].map(|_| rng.next_f32())).collect())
                    };
                    let t = Texture {
                        width,
                        height,
                        texels,
                        wrap_s: ws,
                        wrap_t: wt,
                        nearest,
                        name: "random".into(),
                    };
                    for _ in 0..4000 {
                        let uv = Vec2::new(rng.next_f32(), rng.next_f32()) * 8.0 - 4.0;
                        let (got, want) = (t.sample(uv), reference_sample(&t, uv));
                        assert_eq!(
                            got.to_array().map(f32::to_bits),
                            want.to_array().map(f32::to_bits),
                            "{ws:?}/{wt:?} nearest {nearest} sRGB8 {srgb8} at {uv}"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 9 * 4 * 4000);
    }
}
