// Twin of src/gpu_abi.rs: the structs and bindings every kernel shares. Binding
// numbers and constants are macros defined by the host (gpu_abi::glsl_defines);
// struct layouts follow std430 and are checked against the Rust ones by a test.
#ifndef HEMI_COMMON_GLSL
#define HEMI_COMMON_GLSL

struct TexRef {
    vec4 row0;
    vec4 row1;
    uint texture;
    uint texcoord;
    uint pad0;
    uint pad1;
};

struct Material {
    vec4 base_color;
    vec3 emission;
    uint double_sided;
    TexRef base_tex;
    TexRef emissive_tex;
};

struct Texture {
    uint width;
    uint height;
    uint offset;
    uint flags;
};

struct Node {
    vec3 min;
    uint left_first;
    vec3 max;
    uint count;
};

struct Light {
    vec3 p0;
    uint tri;
    vec3 e1;
    uint double_sided;
    vec3 e2;
    float area;
    vec3 normal;
    float luminance;
    vec3 centroid_pos;
    uint slot;
};

struct Cluster {
    vec3 center;
    float radius2;
    float power;
    uint first;
    uint count;
    uint cdf_offset;
};

layout(push_constant, std430) uniform Params {
    vec3 cam_origin;
    float tan_half;
    vec3 cam_right;
    float aspect;
    vec3 cam_up;
    uint width;
    vec3 cam_back;
    uint height;
    vec3 sky;
    uint has_sky;
    uint seed;
    uint max_depth;
    uint sample_base;
    uint sample_count;
    uint estimator;
    uint light_pick;
    uint light_count;
    uint cluster_count;
    uint vertex_colors;
    uint row_offset;
    uint band_rows;
    uint sampler_kind;
} params;

layout(std430, set = 0, binding = B_ACCUM) buffer AccumBuf { vec4 accum[]; };
layout(std430, set = 0, binding = B_RAY_COUNTS) buffer RayCountBuf { uint ray_counts[4]; };
layout(std430, set = 0, binding = B_POSITIONS) readonly buffer PositionBuf { float positions[]; };
layout(std430, set = 0, binding = B_INDICES) readonly buffer IndexBuf { uint indices[]; };
layout(std430, set = 0, binding = B_UV0) readonly buffer Uv0Buf { float uv0[]; };
layout(std430, set = 0, binding = B_UV1) readonly buffer Uv1Buf { float uv1[]; };
layout(std430, set = 0, binding = B_COLORS) readonly buffer ColorBuf { vec4 colors[]; };
layout(std430, set = 0, binding = B_TRI_MATERIAL) readonly buffer TriMaterialBuf { uint tri_material[]; };
layout(std430, set = 0, binding = B_TRI_NORMAL) readonly buffer TriNormalBuf { float tri_normal[]; };
layout(std430, set = 0, binding = B_MATERIALS) readonly buffer MaterialBuf { Material materials[]; };
layout(std430, set = 0, binding = B_TEXTURES) readonly buffer TextureBuf { Texture textures[]; };
layout(std430, set = 0, binding = B_TEXELS) readonly buffer TexelBuf { vec4 texels[]; };
layout(std430, set = 0, binding = B_NODES) readonly buffer NodeBuf { Node nodes[]; };
layout(std430, set = 0, binding = B_BVH_TRIS) readonly buffer BvhTriBuf { float bvh_tris[]; };
layout(std430, set = 0, binding = B_TRI_ORDER) readonly buffer TriOrderBuf { uint tri_order[]; };
layout(std430, set = 0, binding = B_LIGHTS) readonly buffer LightBuf { Light lights[]; };
layout(std430, set = 0, binding = B_LIGHT_CDF) readonly buffer LightCdfBuf { float light_cdf[]; };
layout(std430, set = 0, binding = B_LIGHT_PMF) readonly buffer LightPmfBuf { float light_pmf[]; };
layout(std430, set = 0, binding = B_CLUSTERS) readonly buffer ClusterBuf { Cluster clusters[]; };
layout(std430, set = 0, binding = B_CLUSTER_ORDER) readonly buffer ClusterOrderBuf { uint cluster_order[]; };
layout(std430, set = 0, binding = B_CLUSTER_CDF) readonly buffer ClusterCdfBuf { float cluster_cdf[]; };
layout(std430, set = 0, binding = B_CLUSTER_PMF) readonly buffer ClusterPmfBuf { float cluster_pmf[]; };
layout(std430, set = 0, binding = B_DEBUG) buffer DebugBuf { float debug_out[]; };
// GpuTriErrors: x = scale, yzw = inv_height (a vec4 array has Rust's 16-byte stride).
layout(std430, set = 0, binding = B_TRI_ERRORS) readonly buffer TriErrorBuf { vec4 tri_errors[]; };

vec3 position(uint v) { return vec3(positions[3u * v], positions[3u * v + 1u], positions[3u * v + 2u]); }
vec3 triangle_normal(uint t) { return vec3(tri_normal[3u * t], tri_normal[3u * t + 1u], tri_normal[3u * t + 2u]); }

#endif
