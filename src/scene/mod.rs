//! The scene as the renderer sees it: flat arrays of world-space triangles with
//! per-vertex attributes, per-triangle materials, decoded textures and one camera.
//!
//! Every loader ([`gltf`], [`builtin`]) produces this one type, so the BVH builder,
//! the light list and every backend read the same data. Attributes are stored
//! per vertex even when a file has none (filled with the glTF defaults), so a
//! kernel never branches on "has UVs"; [`SceneFeatures`] records what was present.
//!
//! Use [`load`] with a path, or [`builtin::by_name`] for the embedded scenes.

pub mod builtin;
pub mod camera;
pub mod gltf;
pub mod texture;

use std::path::Path;

pub use camera::Camera;
pub use texture::{Texels, Texture, TextureRef, WrapMode};

/// A Lambertian material with optional emission, as hemi renders every glTF material.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Linear RGBA base colour factor (glTF `baseColorFactor`).
    pub base_color: [f32; 4],
    pub base_color_texture: Option<TextureRef>,
    /// Linear RGB emitted radiance factor: `emissiveFactor × KHR_materials_emissive_strength`.
    pub emission: [f32; 3],
    pub emissive_texture: Option<TextureRef>,
    /// Double-sided materials emit from both faces; single-sided ones only from the
    /// front (counter-clockwise) face. Both faces reflect either way.
    pub double_sided: bool,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            base_color: [1.0; 4],
            base_color_texture: None,
            emission: [0.0; 3],
            emissive_texture: None,
            double_sided: false,
        }
    }
}

impl Material {
    pub fn is_emissive(&self) -> bool {
        self.emission.iter().any(|&e| e > 0.0)
    }
}

/// What the scene file used, for reporting and (later) kernel specialisation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneFeatures {
    pub textured: bool,
    pub vertex_colors: bool,
    pub uv1: bool,
}

/// A loaded scene in world space.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// World-space vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// TEXCOORD_0 per vertex (zero when absent).
    pub uv0: Vec<[f32; 2]>,
    /// TEXCOORD_1 per vertex (zero when absent).
    pub uv1: Vec<[f32; 2]>,
    /// Linear COLOR_0 per vertex (RGBA, ones when absent).
    pub colors: Vec<[f32; 4]>,
    /// Counter-clockwise (front-facing) triangles, after the node transform's handedness was applied.
    pub indices: Vec<[u32; 3]>,
    /// Material index of each triangle.
    pub tri_material: Vec<u32>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub camera: Camera,
    /// Radiance of a uniform sky seen by rays that escape; `None` means black.
    pub sky: Option<[f32; 3]>,
    /// Human-readable notes from loading (approximations, skipped primitives, dropped triangles).
    pub warnings: Vec<String>,
    pub features: SceneFeatures,
    /// Where the scene came from, for messages.
    pub source: String,
    /// The region the scene's surfaces close off, when it is known (the built-in
    /// scenes), so renders can count rays that leak out of it.
    pub enclosure: Option<Enclosure>,
}

/// An axis-aligned box that a scene's surfaces close off, except through the
/// faces marked open. It defines a *light leak*: a ray spawned at a surface (or
/// a camera ray from inside the box) that hits nothing and leaves the box
/// through a closed face. In a watertight scene that is impossible, so any such
/// ray slipped through a wall, an edge or a vertex, or started on the wrong side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Enclosure {
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// Bit `2k` marks the face at `min[k]` open, bit `2k + 1` the face at `max[k]`.
    pub open_faces: u8,
}

impl Enclosure {
    /// The box `b`, open through the faces in `open_faces`.
    pub fn new(b: crate::geometry::Aabb, open_faces: u8) -> Enclosure {
        Enclosure {
            min: b.min.as_dvec3().to_array(),
            max: b.max.as_dvec3().to_array(),
            open_faces,
        }
    }

    /// The same faces open, around new bounds (after the scene was moved).
    pub fn with_bounds(&self, b: crate::geometry::Aabb) -> Enclosure {
        Enclosure::new(b, self.open_faces)
    }

    pub fn contains(&self, p: glam::Vec3) -> bool {
        (0..3).all(|k| (self.min[k]..=self.max[k]).contains(&(p[k] as f64)))
    }

    /// The face (`2k` or `2k + 1`, as in [`Enclosure::open_faces`]) through which
    /// a ray from `origin` along `dir` leaves the box, in f64; `None` for a zero
    /// or non-finite direction. An origin outside the box on the side the ray
    /// moves away from counts as leaving through that face.
    pub fn exit_face(&self, origin: glam::Vec3, dir: glam::Vec3) -> Option<u8> {
        let mut best: Option<(f64, u8)> = None;
        for k in 0..3 {
            let (o, d) = (origin[k] as f64, dir[k] as f64);
            if !(d != 0.0) || !d.is_finite() || !o.is_finite() {
                continue;
            }
            let (plane, face) = if d > 0.0 {
                (self.max[k], 2 * k as u8 + 1)
            } else {
                (self.min[k], 2 * k as u8)
            };
            let t = (plane - o) / d;
            if best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, face));
            }
        }
        best.map(|(_, f)| f)
    }

    /// Whether a ray that hit nothing leaked: it leaves through a closed face.
    pub fn is_leak(&self, origin: glam::Vec3, dir: glam::Vec3) -> bool {
        match self.exit_face(origin, dir) {
            Some(f) => self.open_faces & (1 << f) == 0,
            None => false,
        }
    }
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    /// The three world-space corners of triangle `t`.
    #[inline]
    pub fn triangle(&self, t: usize) -> [glam::Vec3; 3] {
        let [a, b, c] = self.indices[t];
        [
            glam::Vec3::from(self.positions[a as usize]),
            glam::Vec3::from(self.positions[b as usize]),
            glam::Vec3::from(self.positions[c as usize]),
        ]
    }

    /// Axis-aligned bounds of all vertices referenced by triangles.
    pub fn bounds(&self) -> crate::geometry::Aabb {
        let mut b = crate::geometry::Aabb::EMPTY;
        for tri in &self.indices {
            for &i in tri {
                b.grow(glam::Vec3::from(self.positions[i as usize]));
            }
        }
        b
    }

    pub fn has_emitters(&self) -> bool {
        self.tri_material
            .iter()
            .any(|&m| self.materials[m as usize].is_emissive())
    }

    /// Drops triangles that cannot be traced and returns how many were dropped,
    /// with one warning giving the count of each kind. Loaders call this once.
    /// See [`degeneracy`] for the kinds.
    pub fn drop_degenerate_triangles(&mut self) -> usize {
        let before = self.indices.len();
        let mut counts = [0usize; Degeneracy::ALL.len()];
        let mut keep_mat = Vec::with_capacity(before);
        let mut keep_idx = Vec::with_capacity(before);
        for (t, (tri, &m)) in self.indices.iter().zip(&self.tri_material).enumerate() {
            match degeneracy(*tri, self.triangle(t)) {
                Some(d) => counts[d as usize] += 1,
                None => {
                    keep_idx.push(*tri);
                    keep_mat.push(m);
                }
            }
        }
        self.indices = keep_idx;
        self.tri_material = keep_mat;
        let dropped = before - self.indices.len();
        if dropped > 0 {
            let kinds: Vec<String> = Degeneracy::ALL
                .iter()
                .zip(counts)
                .filter(|(_, n)| *n > 0)
                .map(|(d, n)| format!("{n} {}", d.describe()))
                .collect();
            self.warnings.push(format!(
                "dropped {dropped} degenerate triangle(s): {}",
                kinds.join(", ")
            ));
        }
        dropped
    }

    /// Checks the invariants every consumer relies on; loaders call it last.
    pub fn validate(&self) -> Result<(), SceneError> {
        let n = self.positions.len();
        if self.uv0.len() != n || self.uv1.len() != n || self.colors.len() != n {
            return Err(SceneError::Invalid(
                "per-vertex attribute arrays differ in length".into(),
            ));
        }
        if self.tri_material.len() != self.indices.len() {
            return Err(SceneError::Invalid(
                "per-triangle material count differs from triangle count".into(),
            ));
        }
        if self.indices.iter().flatten().any(|&i| i as usize >= n) {
            return Err(SceneError::Invalid("vertex index out of range".into()));
        }
        if self
            .tri_material
            .iter()
            .any(|&m| m as usize >= self.materials.len())
        {
            return Err(SceneError::Invalid("material index out of range".into()));
        }
        if self.indices.is_empty() {
            return Err(SceneError::Empty { dropped: 0 });
        }
        Ok(())
    }
}

/// Why a triangle cannot be traced; see [`degeneracy`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Degeneracy {
    /// A coordinate is NaN or infinite.
    NonFinite,
    /// Coordinates beyond [`MAX_COORDINATE`].
    OutOfRange,
    /// Two corners are the same vertex index or the same point.
    RepeatedVertex,
    /// Three distinct, collinear points (exactly, in f64).
    ZeroArea,
}

impl Degeneracy {
    pub const ALL: [Degeneracy; 4] = [
        Degeneracy::NonFinite,
        Degeneracy::OutOfRange,
        Degeneracy::RepeatedVertex,
        Degeneracy::ZeroArea,
    ];

    pub fn describe(self) -> &'static str {
        match self {
            Degeneracy::NonFinite => "with NaN or infinite coordinates",
            Degeneracy::OutOfRange => "with coordinates beyond ±1e18",
            Degeneracy::RepeatedVertex => "with a repeated vertex",
            Degeneracy::ZeroArea => "of zero area (collinear)",
        }
    }
}

/// The largest coordinate magnitude traced. The watertight test multiplies two
/// vertex coordinates relative to the ray origin; beyond this, those products
/// (up to `(2·10¹⁸)² = 4·10³⁶`) would approach f32's maximum, 3.4·10³⁸.
pub const MAX_COORDINATE: f32 = 1e18;

/// Why triangle `indices` with corners `p` cannot be traced, or `None` if it
/// can. The area test is done in f64, whose 53-bit products of f32 edge
/// components lose nothing for triangles of sensible aspect; a triangle with
/// an f64 cross product of exactly zero is collinear far below anything f32
/// can resolve. (One that is collinear but rounds to a non-zero f64 area is
/// harmless: the watertight test finds a zero or tiny determinant and misses.)
pub fn degeneracy(indices: [u32; 3], p: [glam::Vec3; 3]) -> Option<Degeneracy> {
    if p.iter().any(|v| !v.is_finite()) {
        return Some(Degeneracy::NonFinite);
    }
    if p.iter().any(|v| v.abs().max_element() > MAX_COORDINATE) {
        return Some(Degeneracy::OutOfRange);
    }
    let [i0, i1, i2] = indices;
    if i0 == i1 || i1 == i2 || i0 == i2 || p[0] == p[1] || p[1] == p[2] || p[0] == p[2] {
        return Some(Degeneracy::RepeatedVertex);
    }
    let [a, b, c] = p.map(|v| v.as_dvec3());
    if (b - a).cross(c - a) == glam::DVec3::ZERO {
        return Some(Degeneracy::ZeroArea);
    }
    None
}

/// Unit normal of the counter-clockwise face of `(a, b, c)`, computed in f64
/// so that neither tiny nor huge (up to [`MAX_COORDINATE`]) triangles underflow
/// or overflow; zero only for a degenerate triangle.
pub fn triangle_normal(a: glam::Vec3, b: glam::Vec3, c: glam::Vec3) -> glam::Vec3 {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    (b - a).cross(c - a).normalize_or_zero().as_vec3()
}

/// Area of `(a, b, c)` in f64 (then rounded to f32).
pub fn triangle_area(a: glam::Vec3, b: glam::Vec3, c: glam::Vec3) -> f32 {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    (0.5 * (b - a).cross(c - a).length()) as f32
}

/// Why a scene could not be loaded. The CLI prefixes the file name.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{0}")]
    Io(String),
    #[error("invalid glTF: {0}")]
    Gltf(String),
    #[error("required extension {0} is not supported by hemi")]
    UnsupportedExtension(String),
    /// No triangle is left to render; `dropped` were degenerate.
    #[error("the scene has no triangles to render{}", if *.dropped > 0 {
        format!(" (all {} it had are degenerate: zero area or non-finite coordinates)", .dropped)
    } else { String::new() })]
    Empty { dropped: usize },
    /// Loading the scene would not fit in memory (checked before allocating).
    #[error(transparent)]
    Memory(#[from] crate::limits::MemoryError),
    #[error("{0}")]
    Invalid(String),
}

/// Options that change how a file is turned into a [`Scene`].
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// `--camera`: an index or a name; `None` takes the first camera.
    pub camera: Option<String>,
    /// Allow URIs that are absolute or leave the scene's folder.
    pub allow_external_uris: bool,
    /// Refuse, before allocating, a scene whose geometry and textures would
    /// need more memory than this (see [`crate::limits`]); `None`: no check.
    pub memory_budget: Option<crate::limits::MemoryBudget>,
}

/// Loads a scene: `builtin:NAME` for an embedded scene, otherwise a `.gltf`/`.glb` file.
pub fn load(spec: &str, opts: &LoadOptions) -> Result<Scene, SceneError> {
    if let Some(name) = spec.strip_prefix("builtin:") {
        return builtin::by_name(name);
    }
    gltf::load(Path::new(spec), opts)
}
