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
pub use texture::{Texture, TextureRef, WrapMode};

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

    /// Drops triangles that cannot be traced (zero area, repeated vertices, non-finite
    /// coordinates) and returns how many were dropped. Loaders call this once.
    pub fn drop_degenerate_triangles(&mut self) -> usize {
        let before = self.indices.len();
        let positions = &self.positions;
        let mut keep_mat = Vec::with_capacity(before);
        let mut keep_idx = Vec::with_capacity(before);
        for (tri, &m) in self.indices.iter().zip(&self.tri_material) {
            let [a, b, c] = tri.map(|i| glam::Vec3::from(positions[i as usize]));
            let finite = a.is_finite() && b.is_finite() && c.is_finite();
            let cross = (b - a).cross(c - a);
            if finite && cross.is_finite() && cross.length_squared() > 0.0 {
                keep_idx.push(*tri);
                keep_mat.push(m);
            }
        }
        self.indices = keep_idx;
        self.tri_material = keep_mat;
        let dropped = before - self.indices.len();
        if dropped > 0 {
            self.warnings.push(format!(
                "dropped {dropped} degenerate triangle(s) (zero area or non-finite coordinates)"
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
