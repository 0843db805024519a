//! The one source of the GPU ABI (twin: `shaders/common.glsl`).
//!
//! Every struct the shaders read is defined here as `#[repr(C)]` +
//! [`bytemuck::Pod`], built from `[f32; N]` and `u32` only (no `Vec3`, whose
//! size and alignment depend on glam's features), with `const` asserts on its
//! size and field offsets. The GLSL declarations in `shaders/common.glsl`
//! follow std430 rules, under which each struct below has the same layout;
//! `tests/vulkan.rs` reads the member offsets and array strides back out of the
//! compiled SPIR-V and compares them with [`LAYOUTS`].
//!
//! Binding numbers, the workgroup size and the enum values the kernel switches
//! on reach GLSL as preprocessor macros ([`glsl_defines`]), so a renumbering
//! here cannot leave a shader behind.

use bytemuck::{Pod, Zeroable};
use std::mem::{offset_of, size_of};

/// Compute workgroup: 8×8 pixels, one invocation per pixel.
pub const WORKGROUP_X: u32 = 8;
pub const WORKGROUP_Y: u32 = 8;
/// Ray-batch kernel (`shaders/raycast.comp`): rays per workgroup, one invocation per ray.
pub const RAYCAST_WORKGROUP: u32 = 64;

/// Descriptor set 0: every binding is a storage buffer.
pub mod binding {
    /// Per pixel: `vec4(sum.rgb, non-finite count)`, `vec4(sum_sq.rgb, 0)` of one dispatch.
    pub const ACCUM: u32 = 0;
    /// `uint[4]`: camera, bounce and shadow rays, and self-hits, of one dispatch.
    pub const RAY_COUNTS: u32 = 1;
    /// `float[3·V]` world-space positions.
    pub const POSITIONS: u32 = 2;
    /// `uint[3·T]` vertex indices per triangle.
    pub const INDICES: u32 = 3;
    /// `float[2·V]` TEXCOORD_0 and TEXCOORD_1.
    pub const UV0: u32 = 4;
    pub const UV1: u32 = 5;
    /// `vec4[V]` linear vertex colours.
    pub const COLORS: u32 = 6;
    /// `uint[T]` material of each triangle.
    pub const TRI_MATERIAL: u32 = 7;
    /// `float[3·T]` unit geometric normal of each triangle.
    pub const TRI_NORMAL: u32 = 8;
    pub const MATERIALS: u32 = 9;
    pub const TEXTURES: u32 = 10;
    /// `vec4[]` linear texels of every texture, back to back.
    pub const TEXELS: u32 = 11;
    /// [`super::GpuNode`]: the CPU builder's flat node array.
    pub const NODES: u32 = 12;
    /// `float[9·T]` triangle corners in BVH leaf order (`Bvh::tris`).
    pub const BVH_TRIS: u32 = 13;
    /// `uint[T]` scene triangle index of each leaf slot (`Bvh::tri_order`).
    pub const TRI_ORDER: u32 = 14;
    pub const LIGHTS: u32 = 15;
    /// `float[L+1]` the power CDF and `float[L]` its pmf (as `Distribution1D` computes them).
    pub const LIGHT_CDF: u32 = 16;
    pub const LIGHT_PMF: u32 = 17;
    pub const CLUSTERS: u32 = 18;
    /// `uint[L]` light index of each cluster member slot.
    pub const CLUSTER_ORDER: u32 = 19;
    /// Per cluster member slot: `Distribution1D` CDF (one extra entry per cluster) and pmf.
    pub const CLUSTER_CDF: u32 = 20;
    pub const CLUSTER_PMF: u32 = 21;
    /// Conformance kernels only: what they write for the host to compare.
    pub const DEBUG: u32 = 22;
    /// `vec4[T]`: [`super::GpuTriErrors`] of each triangle (the ray-offset error bounds).
    pub const TRI_ERRORS: u32 = 23;
    /// Ray-batch kernel only: [`super::GpuRay`] in, one [`super::GpuHit`] per ray out.
    pub const RAYS: u32 = 24;
    pub const HITS: u32 = 25;
    /// Storage buffers are bindings `0..COUNT`.
    pub const COUNT: u32 = 26;
    /// Ray query variant only: the top-level acceleration structure.
    pub const TLAS: u32 = 26;
}

/// `GpuParams::estimator`.
pub const ESTIMATOR_NAIVE: u32 = 0;
pub const ESTIMATOR_NEE: u32 = 1;
pub const ESTIMATOR_MIS: u32 = 2;
pub const SAMPLER_INDEPENDENT: u32 = crate::sampling::Sampler::Independent.gpu_id();
pub const SAMPLER_SOBOL: u32 = crate::sampling::Sampler::Sobol.gpu_id();
/// `GpuParams::light_pick`.
pub const PICK_UNIFORM: u32 = 0;
pub const PICK_POWER: u32 = 1;
pub const PICK_CONTRIBUTION: u32 = 2;
/// `GpuTexRef::texture` when there is no texture.
pub const NO_TEXTURE: u32 = u32::MAX;
/// `GpuHit::tri` of a ray that hit nothing.
pub const NO_HIT: u32 = u32::MAX;
/// `GpuTexture::flags`: wrap mode of s in bits 0..2, of t in bits 2..4, nearest in bit 4.
pub const WRAP_REPEAT: u32 = 0;
pub const WRAP_MIRRORED: u32 = 1;
pub const WRAP_CLAMP: u32 = 2;
pub const TEX_NEAREST: u32 = 16;
/// Values per pixel written by the conformance kernel, see `shaders/conformance.comp`.
pub const CONFORMANCE_RANDOMS: u32 = 16;
pub const CONFORMANCE_STRIDE: u32 = CONFORMANCE_RANDOMS + 4;
/// Depth of the per-invocation traversal stack (the builder's depth limit fits).
pub const STACK_SIZE: u32 = crate::bvh::traverse::STACK_SIZE as u32;

/// Push constants: everything that changes per render or per dispatch (128 bytes,
/// the minimum every Vulkan device guarantees).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuParams {
    pub cam_origin: [f32; 3],
    pub tan_half: f32,
    pub cam_right: [f32; 3],
    pub aspect: f32,
    pub cam_up: [f32; 3],
    pub width: u32,
    pub cam_back: [f32; 3],
    pub height: u32,
    pub sky: [f32; 3],
    pub has_sky: u32,
    pub seed: u32,
    pub max_depth: u32,
    pub sample_base: u32,
    pub sample_count: u32,
    pub estimator: u32,
    pub light_pick: u32,
    pub light_count: u32,
    pub cluster_count: u32,
    pub vertex_colors: u32,
    /// The band of rows this dispatch covers: images whose per-pixel sums
    /// exceed `maxStorageBufferRange` (128 MiB on lavapipe) go in bands.
    pub row_offset: u32,
    pub band_rows: u32,
    /// `SAMPLER_INDEPENDENT` or `SAMPLER_SOBOL` ([`crate::sampling::Sampler`]).
    pub sampler_kind: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTexRef {
    /// The two rows of the KHR_texture_transform matrix (`w` unused).
    pub row0: [f32; 4],
    pub row1: [f32; 4],
    pub texture: u32,
    pub texcoord: u32,
    pub _pad: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    pub base_color: [f32; 4],
    pub emission: [f32; 3],
    pub double_sided: u32,
    pub base_tex: GpuTexRef,
    pub emissive_tex: GpuTexRef,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTexture {
    pub width: u32,
    pub height: u32,
    /// Index of the first texel in the `TEXELS` buffer.
    pub offset: u32,
    pub flags: u32,
}

/// The 32-byte node, exactly [`crate::bvh::Node`].
pub type GpuNode = crate::bvh::Node;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    pub p0: [f32; 3],
    pub tri: u32,
    pub e1: [f32; 3],
    pub double_sided: u32,
    pub e2: [f32; 3],
    pub area: f32,
    pub normal: [f32; 3],
    pub luminance: f32,
    pub centroid_pos: [f32; 3],
    /// [`crate::lights::Light::slot`]: its entry in `CLUSTER_ORDER`/`CLUSTER_PMF`.
    pub slot: u32,
}

/// [`crate::geometry::TriErrors`], read in GLSL as one `vec4` (scale, inv_height).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriErrors {
    pub scale: f32,
    pub inv_height: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuCluster {
    pub center: [f32; 3],
    pub radius2: f32,
    pub power: f32,
    /// First member slot in `CLUSTER_ORDER`/`CLUSTER_PMF`.
    pub first: u32,
    pub count: u32,
    /// First entry of this cluster's CDF in `CLUSTER_CDF` (`count + 1` entries).
    pub cdf_offset: u32,
}

/// One ray of a batch for `shaders/raycast.comp`: a [`crate::geometry::Ray`]
/// and what to ask of it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuRay {
    pub origin: [f32; 3],
    pub t_max: f32,
    pub dir: [f32; 3],
    /// 0: the closest hit (`trace_closest`, [`crate::bvh::Bvh::intersect`]);
    /// 1: any hit (`trace_occluder`, [`crate::bvh::Bvh::occluder`]).
    pub any_hit: u32,
}

/// What `shaders/raycast.comp` found for one [`GpuRay`]: a
/// [`crate::bvh::Hit`], with `tri` in the scene's numbering, or `tri =`
/// [`NO_HIT`]. Any-hit rays report the blocking triangle only (`t`, `b1`, `b2`
/// are 0).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuHit {
    pub t: f32,
    pub tri: u32,
    pub b1: f32,
    pub b2: f32,
}

macro_rules! assert_layout {
    ($t:ty, $size:expr, $( $field:ident = $off:expr ),* ) => {
        const _: () = assert!(size_of::<$t>() == $size);
        $( const _: () = assert!(offset_of!($t, $field) == $off); )*
    };
}

assert_layout!(
    GpuParams,
    128,
    cam_origin = 0,
    tan_half = 12,
    cam_right = 16,
    aspect = 28,
    cam_up = 32,
    width = 44,
    cam_back = 48,
    height = 60,
    sky = 64,
    has_sky = 76,
    seed = 80,
    max_depth = 84,
    sample_base = 88,
    sample_count = 92,
    estimator = 96,
    light_pick = 100,
    light_count = 104,
    cluster_count = 108,
    vertex_colors = 112,
    row_offset = 116,
    band_rows = 120,
    sampler_kind = 124
);
assert_layout!(
    GpuTexRef,
    48,
    row0 = 0,
    row1 = 16,
    texture = 32,
    texcoord = 36
);
assert_layout!(
    GpuMaterial,
    128,
    base_color = 0,
    emission = 16,
    double_sided = 28,
    base_tex = 32,
    emissive_tex = 80
);
assert_layout!(
    GpuTexture,
    16,
    width = 0,
    height = 4,
    offset = 8,
    flags = 12
);
assert_layout!(GpuTriErrors, 16, scale = 0, inv_height = 4);
assert_layout!(GpuNode, 32, min = 0, left_first = 12, max = 16, count = 28);
assert_layout!(
    GpuLight,
    80,
    p0 = 0,
    tri = 12,
    e1 = 16,
    double_sided = 28,
    e2 = 32,
    area = 44,
    normal = 48,
    luminance = 60,
    centroid_pos = 64,
    slot = 76
);
assert_layout!(GpuRay, 32, origin = 0, t_max = 12, dir = 16, any_hit = 28);
assert_layout!(GpuHit, 16, t = 0, tri = 4, b1 = 8, b2 = 12);
assert_layout!(
    GpuCluster,
    32,
    center = 0,
    radius2 = 12,
    power = 16,
    first = 20,
    count = 24,
    cdf_offset = 28
);

/// A struct's name in GLSL, its size, and its members' (name, offset), for the
/// SPIR-V layout test.
pub struct Layout {
    pub glsl_name: &'static str,
    pub size: usize,
    pub members: &'static [(&'static str, usize)],
}

macro_rules! layout {
    ($glsl:literal, $t:ty, $( $field:ident ),* ) => {
        Layout {
            glsl_name: $glsl,
            size: size_of::<$t>(),
            members: &[ $( (stringify!($field), offset_of!($t, $field)) ),* ],
        }
    };
}

/// Every shared struct, as the layout test checks them.
pub const LAYOUTS: &[Layout] = &[
    layout!(
        "Params",
        GpuParams,
        cam_origin,
        tan_half,
        cam_right,
        aspect,
        cam_up,
        width,
        cam_back,
        height,
        sky,
        has_sky,
        seed,
        max_depth,
        sample_base,
        sample_count,
        estimator,
        light_pick,
        light_count,
        cluster_count,
        vertex_colors,
        row_offset,
        band_rows,
        sampler_kind
    ),
    layout!("TexRef", GpuTexRef, row0, row1, texture, texcoord),
    layout!(
        "Material",
        GpuMaterial,
        base_color,
        emission,
        double_sided,
        base_tex,
        emissive_tex
    ),
    layout!("Texture", GpuTexture, width, height, offset, flags),
    layout!("Node", GpuNode, min, left_first, max, count),
    layout!(
        "Light",
        GpuLight,
        p0,
        tri,
        e1,
        double_sided,
        e2,
        area,
        normal,
        luminance,
        centroid_pos,
        slot
    ),
    layout!("Cluster", GpuCluster, center, radius2, power, first, count, cdf_offset),
    layout!("CastRay", GpuRay, origin, t_max, dir, any_hit),
    layout!("CastHit", GpuHit, t, tri, b1, b2),
];

/// The macro definitions every shader is compiled with.
pub fn glsl_defines() -> Vec<(String, String)> {
    use crate::sampling::Dim;
    use binding::*;
    // Sizes in layout qualifiers and array declarations stay plain integers;
    // everything else is compared with `uint`s and carries the `u` suffix.
    const PLAIN: &[&str] = &[
        "WORKGROUP_X",
        "WORKGROUP_Y",
        "RAYCAST_WORKGROUP",
        "STACK_SIZE",
        "MAX_CANDIDATES",
    ];
    let mut d: Vec<(&str, u32)> = vec![
        ("WORKGROUP_X", WORKGROUP_X),
        ("WORKGROUP_Y", WORKGROUP_Y),
        ("RAYCAST_WORKGROUP", RAYCAST_WORKGROUP),
        ("STACK_SIZE", STACK_SIZE),
        ("B_ACCUM", ACCUM),
        ("B_RAY_COUNTS", RAY_COUNTS),
        ("B_POSITIONS", POSITIONS),
        ("B_INDICES", INDICES),
        ("B_UV0", UV0),
        ("B_UV1", UV1),
        ("B_COLORS", COLORS),
        ("B_TRI_MATERIAL", TRI_MATERIAL),
        ("B_TRI_NORMAL", TRI_NORMAL),
        ("B_MATERIALS", MATERIALS),
        ("B_TEXTURES", TEXTURES),
        ("B_TEXELS", TEXELS),
        ("B_NODES", NODES),
        ("B_BVH_TRIS", BVH_TRIS),
        ("B_TRI_ORDER", TRI_ORDER),
        ("B_LIGHTS", LIGHTS),
        ("B_LIGHT_CDF", LIGHT_CDF),
        ("B_LIGHT_PMF", LIGHT_PMF),
        ("B_CLUSTERS", CLUSTERS),
        ("B_CLUSTER_ORDER", CLUSTER_ORDER),
        ("B_CLUSTER_CDF", CLUSTER_CDF),
        ("B_CLUSTER_PMF", CLUSTER_PMF),
        ("B_DEBUG", DEBUG),
        ("B_TLAS", TLAS),
        ("B_TRI_ERRORS", TRI_ERRORS),
        ("B_RAYS", RAYS),
        ("B_HITS", HITS),
        ("OFFSET_GAMMA_N", crate::geometry::intersect::OFFSET_GAMMA_N),
        ("ESTIMATOR_NAIVE", ESTIMATOR_NAIVE),
        ("ESTIMATOR_NEE", ESTIMATOR_NEE),
        ("ESTIMATOR_MIS", ESTIMATOR_MIS),
        ("SAMPLER_INDEPENDENT", SAMPLER_INDEPENDENT),
        ("SAMPLER_SOBOL", SAMPLER_SOBOL),
        ("PICK_UNIFORM", PICK_UNIFORM),
        ("PICK_POWER", PICK_POWER),
        ("PICK_CONTRIBUTION", PICK_CONTRIBUTION),
        ("NO_TEXTURE", NO_TEXTURE),
        ("NO_HIT", NO_HIT),
        ("WRAP_REPEAT", WRAP_REPEAT),
        ("WRAP_MIRRORED", WRAP_MIRRORED),
        ("WRAP_CLAMP", WRAP_CLAMP),
        ("TEX_NEAREST", TEX_NEAREST),
        ("CONFORMANCE_RANDOMS", CONFORMANCE_RANDOMS),
        ("CONFORMANCE_STRIDE", CONFORMANCE_STRIDE),
        ("RR_START_BOUNCE", crate::cpu::kernel::RR_START_BOUNCE),
        ("MAX_CANDIDATES", crate::lights::MAX_CANDIDATES as u32),
        ("DIM_PIXEL_X", Dim::PIXEL_X),
        ("DIM_PIXEL_Y", Dim::PIXEL_Y),
        ("DIM_FIRST_BOUNCE", Dim::FIRST_BOUNCE),
        ("DIM_PER_BOUNCE", Dim::PER_BOUNCE),
        ("DIM_LIGHT_PICK", Dim::LIGHT_PICK),
        ("DIM_LIGHT_U", Dim::LIGHT_U),
        ("DIM_LIGHT_V", Dim::LIGHT_V),
        ("DIM_BSDF_U", Dim::BSDF_U),
        ("DIM_BSDF_V", Dim::BSDF_V),
        ("DIM_ROULETTE", Dim::ROULETTE),
    ];
    d.sort_by_key(|(n, _)| *n);
    let mut defines: Vec<(String, String)> = d
        .into_iter()
        .map(|(n, v)| {
            let suffix = if PLAIN.contains(&n) { "" } else { "u" };
            (n.to_string(), format!("{v}{suffix}"))
        })
        .collect();
    // `constant_id` of each skip's specialisation constant (a layout qualifier: plain).
    defines.extend(
        crate::specialize::Skip::ALL
            .into_iter()
            .map(|s| (spec_id_macro(s), (s as u32).to_string())),
    );
    defines
}

/// The macro that carries skip `s`'s `constant_id` into GLSL.
pub fn spec_id_macro(s: crate::specialize::Skip) -> String {
    format!("SPEC_ID_{}", s.glsl_name())
}
