//! The scene on the device and the progressive dispatch loop.
//!
//! [`VulkanRenderer::new`] uploads the prepared scene exactly as the CPU uses
//! it: positions, indices, per-triangle material and normal, the BVH nodes and
//! leaf-ordered triangles as the CPU builder flattened them, materials, linear
//! texels, the lights with their CDF and pmf, and the light clusters.
//! [`VulkanRenderer::render`] then dispatches a few samples per pixel at a time
//! (each dispatch sized to take about [`DISPATCH_SECONDS`]). Each pixel's
//! invocation keeps the running f32 mean and sum of squared deviations of
//! the render's samples (Welford), carried from dispatch to dispatch in
//! sample order, so the image does not depend on the dispatch sizes (the
//! same seed gives the same bytes) and the variance does not cancel; the
//! host turns them into the f64 sums of the [`Accumulator`].
//! [`VulkanRenderer::closest`] and [`VulkanRenderer::occluded`] trace batches
//! of rays against the same uploaded scene with the same traversal
//! (`shaders/raycast.comp`), for the stress checks that test it directly.
//!
//! Compiled kernels live in a [`PipelineCache`]: [`VulkanRenderer::new`] makes
//! its own, and [`VulkanRenderer::with_pipelines`] shares one, so a caller
//! that goes through many scenes on one device (the stress backends) compiles
//! each kernel, and each specialisation of the path tracer, once instead of
//! once per scene.

use super::pipeline::ComputePipeline;
use super::shaders::{self, Variant};
use super::{Buffer, Context, VkError};
use crate::accum::Accumulator;
use crate::bvh::{Binary, Hit};
use crate::cpu::kernel::{Estimator, KernelParams, RayCounts};
use crate::geometry::Ray;
use crate::gpu_abi::*;
use crate::lights::{LightList, LightPick};
use crate::render::{PreparedScene, Progress, RenderSettings, StopReason};
use crate::scene::texture::WrapMode;
use crate::scene::Scene;
use crate::specialize::{Skip, Specialization};
use ash::vk;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Target length of one dispatch: short enough that a desktop GPU never
/// stalls its display for long, long enough to amortise the readback.
pub const DISPATCH_SECONDS: f64 = 0.05;
/// Most samples per pixel in one dispatch.
pub const MAX_BATCH: u32 = 256;

/// Where the time of setting up and running went, in seconds.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct GpuSeconds {
    pub context: f64,
    pub upload: f64,
    /// Software BVH: refining the CPU-built tree into the full binary one
    /// (`Bvh::binary`, the first time a scene is uploaded) and uploading
    /// it. Ray query: building the
    /// acceleration structures on the device (and compacting them).
    pub bvh_upload: f64,
    pub shader_compile: f64,
    pub pipeline: f64,
    pub dispatch: f64,
    pub readback: f64,
}

#[derive(Clone, Debug, Default)]
pub struct GpuRenderStats {
    pub rays: RayCounts,
    pub nonfinite_samples: u64,
    pub seconds: f64,
    pub dispatches: u32,
}

/// Per-pixel moments, as `shaders/pathtrace.comp` keeps them: `[mean.rgb,
/// non-finite count, m2.rgb, finite count]`, where the mean and `m2` (the sum
/// of squared deviations from it) cover the finite samples only. The counts
/// are f32, exact to 2²⁴ samples.
pub struct Batch {
    pub moments: Vec<[f32; 8]>,
    /// Rays of this batch's samples only.
    pub rays: RayCounts,
}

/// One pixel's [`Batch`] moments as its finite samples' (sum, sum of
/// squares) in f64, what the [`Accumulator`] holds, and its count of
/// non-finite samples.
fn moment_sums(m: &[f32; 8]) -> ([f64; 3], [f64; 3], u32) {
    let (nonfinite, n) = (m[3] as u32, m[7] as f64);
    let mean = [m[0] as f64, m[1] as f64, m[2] as f64];
    let sum = mean.map(|x| n * x);
    let sum_sq = [0, 1, 2].map(|c| m[4 + c] as f64 + n * mean[c] * mean[c]);
    (sum, sum_sq, nonfinite)
}

struct SceneBuffers {
    /// In binding order, except the per-render ACCUM, RAY_COUNTS and DEBUG.
    by_binding: Vec<Option<Buffer>>,
}

/// Acceleration-structure figures of the ray query path, for `--json`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct AccelReport {
    pub build_seconds: f64,
    pub blas_bytes: u64,
    pub blas_bytes_before_compaction: u64,
    pub tlas_bytes: u64,
}

/// The kernels of one context, each compiled on first use: SPIR-V by (entry
/// file, ray query), pipelines by that and their specialisation constants.
/// Renderers sharing a cache run one at a time (as every user of a
/// [`Context`] must: its queue and command pool are not shared between
/// threads), because a pipeline has one descriptor set.
pub struct PipelineCache {
    spirv: Mutex<HashMap<KernelKey, Arc<Vec<u32>>>>,
    pipelines: Mutex<HashMap<PipelineKey, Arc<ComputePipeline>>>,
    ctx: Arc<Context>,
}

/// A kernel: its entry file, and whether it traverses with ray query.
type KernelKey = (&'static str, bool);
/// A kernel and the values of its specialisation constants.
type PipelineKey = (KernelKey, Vec<bool>);

fn poisoned<T>(_: T) -> VkError {
    VkError::Other("the pipeline cache lock was poisoned".into())
}

impl PipelineCache {
    pub fn new(ctx: &Arc<Context>) -> Arc<PipelineCache> {
        Arc::new(PipelineCache {
            spirv: Mutex::default(),
            pipelines: Mutex::default(),
            ctx: ctx.clone(),
        })
    }

    /// The SPIR-V of `entry_file`, with the seconds spent compiling it now
    /// (0 when this renderer had it; the time to read it when it came from
    /// the disk cache of [`shaders::compile_cached`]).
    fn spirv(
        &self,
        entry_file: &'static str,
        ray_query: bool,
    ) -> Result<(Arc<Vec<u32>>, f64), VkError> {
        let mut map = self.spirv.lock().map_err(poisoned)?;
        if let Some(words) = map.get(&(entry_file, ray_query)) {
            return Ok((words.clone(), 0.0));
        }
        let t = Instant::now();
        let (words, _) = shaders::compile_cached(&Variant {
            entry_file,
            float64: self.ctx.float64,
            ray_query,
        })?;
        let words = Arc::new(words);
        map.insert((entry_file, ray_query), words.clone());
        Ok((words, t.elapsed().as_secs_f64()))
    }

    /// The pipeline of `entry_file` with the boolean specialisation constant
    /// `i` set to `constants[i]` (none: the defaults), and the seconds spent
    /// compiling the shader and creating the pipeline now (0 when cached).
    fn pipeline(
        &self,
        entry_file: &'static str,
        ray_query: bool,
        constants: &[bool],
    ) -> Result<(Arc<ComputePipeline>, f64, f64), VkError> {
        let key = ((entry_file, ray_query), constants.to_vec());
        if let Some(p) = self.pipelines.lock().map_err(poisoned)?.get(&key) {
            return Ok((p.clone(), 0.0, 0.0));
        }
        let (spirv, compile) = self.spirv(entry_file, ray_query)?;
        let t = Instant::now();
        let p = Arc::new(ComputePipeline::specialized(
            &self.ctx, &spirv, ray_query, constants,
        )?);
        self.pipelines
            .lock()
            .map_err(poisoned)?
            .insert(key, p.clone());
        Ok((p, compile, t.elapsed().as_secs_f64()))
    }
}

pub struct VulkanRenderer {
    /// The path-tracing pipeline for the last specialisation asked for.
    pipeline: Option<(Specialization, Arc<ComputePipeline>)>,
    pipelines: Arc<PipelineCache>,
    /// Ray query only; `None` means the software BVH.
    accel: Option<super::accel::SceneAccel>,
    /// [`PreparedScene::id`] of the scene uploaded.
    pub scene_id: u64,
    scene: SceneBuffers,
    ray_counts: Buffer,
    /// The per-pixel sums of the current image size, and a 16-byte stand-in
    /// for the buffers a kernel does not use.
    accum: Option<(u32, u32, Buffer)>,
    placeholder: Buffer,
    light_count: u32,
    cluster_count: u32,
    vertex_colors: bool,
    pub times: GpuSeconds,
    /// Caps the per-band sums below the device limit (tests use it to
    /// exercise banding on small images).
    pub band_bytes: Option<u64>,
    /// Most samples per pixel in one dispatch ([`MAX_BATCH`] unless a test
    /// needs a fixed number of submissions).
    pub max_batch: u32,
    /// Caps the rays per dispatch of [`VulkanRenderer::closest`] and
    /// [`VulkanRenderer::occluded`] below the device limits (tests use it to
    /// exercise chunking on small batches).
    pub max_cast_rays: Option<usize>,
    ctx: Arc<Context>,
}

fn wrap_bits(w: WrapMode) -> u32 {
    match w {
        WrapMode::Repeat => WRAP_REPEAT,
        WrapMode::MirroredRepeat => WRAP_MIRRORED,
        WrapMode::ClampToEdge => WRAP_CLAMP,
    }
}

fn texref(t: &Option<crate::scene::TextureRef>) -> GpuTexRef {
    match t {
        None => GpuTexRef {
            texture: NO_TEXTURE,
            ..Default::default()
        },
        Some(t) => {
            let m = t.uv_transform;
            GpuTexRef {
                row0: [m[0][0], m[0][1], m[0][2], 0.0],
                row1: [m[1][0], m[1][1], m[1][2], 0.0],
                texture: t.texture,
                texcoord: t.texcoord,
                _pad: [0; 2],
            }
        }
    }
}

fn materials(scene: &Scene) -> Vec<GpuMaterial> {
    scene
        .materials
        .iter()
        .map(|m| GpuMaterial {
            base_color: m.base_color,
            emission: m.emission,
            double_sided: m.double_sided as u32,
            base_tex: texref(&m.base_color_texture),
            emissive_tex: texref(&m.emissive_texture),
        })
        .collect()
}

fn textures(scene: &Scene) -> Result<(Vec<GpuTexture>, Vec<[f32; 4]>), VkError> {
    let mut descs = Vec::new();
    let mut texels = Vec::new();
    for t in &scene.textures {
        let offset = u32::try_from(texels.len())
            .map_err(|_| VkError::Other("the scene's textures exceed 2³² texels".into()))?;
        descs.push(GpuTexture {
            width: t.width,
            height: t.height,
            offset,
            flags: wrap_bits(t.wrap_s)
                | (wrap_bits(t.wrap_t) << 2)
                | ((t.nearest as u32) * TEX_NEAREST),
        });
        texels.extend(t.texels.to_linear());
    }
    Ok((descs, texels))
}

struct LightData {
    lights: Vec<GpuLight>,
    cdf: Vec<f32>,
    pmf: Vec<f32>,
    clusters: Vec<GpuCluster>,
    cluster_order: Vec<u32>,
    cluster_cdf: Vec<f32>,
    cluster_pmf: Vec<f32>,
}

fn light_data(list: &LightList) -> LightData {
    let lights = list
        .lights
        .iter()
        .map(|l| GpuLight {
            p0: l.p0.to_array(),
            tri: l.tri,
            e1: l.e1.to_array(),
            double_sided: l.double_sided as u32,
            e2: l.e2.to_array(),
            area: l.area,
            normal: l.normal.to_array(),
            luminance: l.luminance,
            centroid_pos: l.centroid.to_array(),
            slot: l.slot,
        })
        .collect();
    let (cdf, pmf) = match &list.power_dist {
        Some(d) => (d.cdf.clone(), (0..d.len()).map(|i| d.pmf(i)).collect()),
        None => (Vec::new(), Vec::new()),
    };
    let mut clusters = Vec::new();
    let mut cluster_cdf = Vec::new();
    let mut cluster_pmf = vec![0.0; list.cluster_order.len()];
    for c in &list.clusters {
        clusters.push(GpuCluster {
            center: c.center.to_array(),
            radius2: c.radius2,
            power: c.power,
            first: c.first,
            count: c.count,
            cdf_offset: cluster_cdf.len() as u32,
        });
        cluster_cdf.extend_from_slice(&c.dist.cdf);
        for j in 0..c.count as usize {
            cluster_pmf[c.first as usize + j] = c.dist.pmf(j);
        }
    }
    LightData {
        lights,
        cdf,
        pmf,
        clusters,
        cluster_order: list.cluster_order.clone(),
        cluster_cdf,
        cluster_pmf,
    }
}

fn bvh_tris(bvh: &Binary) -> Vec<[f32; 9]> {
    bvh.tris
        .iter()
        .map(|[a, b, c]| [a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z])
        .collect()
}

impl VulkanRenderer {
    /// Uploads `ps`; `ray_query` traverses hardware acceleration structures
    /// (built here) instead of the software BVH (then not uploaded).
    pub fn new(
        ctx: &Arc<Context>,
        ps: &PreparedScene,
        ray_query: bool,
    ) -> Result<VulkanRenderer, VkError> {
        Self::with_pipelines(ps, ray_query, &PipelineCache::new(ctx))
    }

    /// [`VulkanRenderer::new`] on the context of `pipelines`, taking its
    /// kernels from there and compiling only those it does not hold yet.
    pub fn with_pipelines(
        ps: &PreparedScene,
        ray_query: bool,
        pipelines: &Arc<PipelineCache>,
    ) -> Result<VulkanRenderer, VkError> {
        let ctx = &pipelines.ctx;
        if ray_query && ctx.accel.is_none() {
            return Err(VkError::Other(format!(
                "{} does not support VK_KHR_ray_query (see `hemi info`); use --accel bvh",
                ctx.info.name
            )));
        }
        let scene = &ps.scene;
        if scene.triangle_count() == 0 || ps.bvh.nodes.is_empty() {
            return Err(VkError::Other("the scene has no triangles to trace".into()));
        }
        let mut times = GpuSeconds::default();
        let t = Instant::now();
        let max_range = ctx.limits.max_storage_buffer_range as usize;
        let storage = |bytes: &[u8], name: &str| -> Result<Option<Buffer>, VkError> {
            if bytes.len() > max_range {
                return Err(VkError::Other(format!(
                    "{name} needs {} MiB in one storage buffer; {} allows {} MiB",
                    bytes.len() >> 20,
                    ctx.info.name,
                    max_range >> 20
                )));
            }
            Buffer::storage(ctx, bytes, name).map(Some)
        };
        let tri_normal: Vec<[f32; 3]> = ps.tri_normal.iter().map(|n| n.to_array()).collect();
        let (tex_descs, texels) = textures(scene)?;
        let ld = light_data(&ps.lights);
        let empty: &[u8] = &[];
        let mut by_binding: Vec<Option<Buffer>> = (0..binding::COUNT).map(|_| None).collect();
        let mut put = |b: u32, buf: Option<Buffer>| by_binding[b as usize] = buf;
        let geometry_usage = if ray_query {
            vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR
                | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
        } else {
            vk::BufferUsageFlags::empty()
        };
        let positions = bytemuck::cast_slice(&scene.positions);
        let indices = bytemuck::cast_slice(&scene.indices);
        put(
            binding::POSITIONS,
            Some(Buffer::storage_with(
                ctx,
                positions,
                "positions",
                geometry_usage,
            )?),
        );
        put(
            binding::INDICES,
            Some(Buffer::storage_with(
                ctx,
                indices,
                "indices",
                geometry_usage,
            )?),
        );
        // Texture coordinates and colours only where a scene uses them.
        fn used(set: &[[f32; 2]], used: bool) -> &[u8] {
            if used {
                bytemuck::cast_slice(set)
            } else {
                &[]
            }
        }
        let uv_sets = crate::specialize::uv_sets_read(scene);
        put(
            binding::UV0,
            storage(used(&scene.uv0, uv_sets.contains(&0)), "uv0")?,
        );
        put(
            binding::UV1,
            storage(used(&scene.uv1, uv_sets.contains(&1)), "uv1")?,
        );
        let vertex_colors = crate::specialize::vertex_colors_vary(scene);
        let colors = if vertex_colors {
            bytemuck::cast_slice(&scene.colors)
        } else {
            empty
        };
        put(binding::COLORS, storage(colors, "colors")?);
        put(
            binding::TRI_MATERIAL,
            storage(bytemuck::cast_slice(&scene.tri_material), "tri_material")?,
        );
        put(
            binding::TRI_NORMAL,
            storage(bytemuck::cast_slice(&tri_normal), "tri_normal")?,
        );
        let tri_errors: Vec<GpuTriErrors> = ps
            .tri_errors
            .iter()
            .map(|e| GpuTriErrors {
                scale: e.scale,
                inv_height: e.inv_height,
            })
            .collect();
        put(
            binding::TRI_ERRORS,
            storage(bytemuck::cast_slice(&tri_errors), "tri_errors")?,
        );
        put(
            binding::MATERIALS,
            storage(bytemuck::cast_slice(&materials(scene)), "materials")?,
        );
        put(
            binding::TEXTURES,
            storage(bytemuck::cast_slice(&tex_descs), "textures")?,
        );
        put(
            binding::TEXELS,
            storage(bytemuck::cast_slice(&texels), "texels")?,
        );
        put(
            binding::LIGHTS,
            storage(bytemuck::cast_slice(&ld.lights), "lights")?,
        );
        put(
            binding::LIGHT_CDF,
            storage(bytemuck::cast_slice(&ld.cdf), "light_cdf")?,
        );
        put(
            binding::LIGHT_PMF,
            storage(bytemuck::cast_slice(&ld.pmf), "light_pmf")?,
        );
        put(
            binding::CLUSTERS,
            storage(bytemuck::cast_slice(&ld.clusters), "clusters")?,
        );
        put(
            binding::CLUSTER_ORDER,
            storage(bytemuck::cast_slice(&ld.cluster_order), "cluster_order")?,
        );
        put(
            binding::CLUSTER_CDF,
            storage(bytemuck::cast_slice(&ld.cluster_cdf), "cluster_cdf")?,
        );
        put(
            binding::CLUSTER_PMF,
            storage(bytemuck::cast_slice(&ld.cluster_pmf), "cluster_pmf")?,
        );
        times.upload = t.elapsed().as_secs_f64();
        let t = Instant::now();
        if ray_query {
            for b in [binding::NODES, binding::BVH_TRIS] {
                put(b, storage(empty, "unused")?);
            }
            // Ray query reports the primitive's index in the structure's
            // input, which is in BVH leaf order (see accel.rs): this maps it back.
            put(
                binding::TRI_ORDER,
                storage(bytemuck::cast_slice(&ps.bvh.tri_order), "tri_order")?,
            );
        } else {
            // The full binary tree (refined here from the build's, once per scene).
            let binary = ps.bvh.binary();
            put(
                binding::NODES,
                storage(bytemuck::cast_slice(&binary.nodes), "bvh_nodes")?,
            );
            put(
                binding::BVH_TRIS,
                storage(bytemuck::cast_slice(&bvh_tris(binary)), "bvh_tris")?,
            );
            put(
                binding::TRI_ORDER,
                storage(bytemuck::cast_slice(&binary.tri_order), "tri_order")?,
            );
        }
        let mut accel = None;
        if ray_query {
            let buf = |b: u32| by_binding[b as usize].as_ref().expect("uploaded above");
            // The triangles in the CPU BVH's leaf order, spatially coherent:
            // lavapipe's builder is 35× slower to trace when fed ToyCar's own
            // order (BENCHMARKS.md); on other drivers it costs nothing.
            let leaf_order: Vec<[u32; 3]> = ps
                .bvh
                .tri_order
                .iter()
                .map(|&t| scene.indices[t as usize])
                .collect();
            let ordered = Buffer::storage_with(
                ctx,
                bytemuck::cast_slice(&leaf_order),
                "indices in BVH order",
                geometry_usage,
            )?;
            accel = Some(super::accel::SceneAccel::build(
                ctx,
                buf(binding::POSITIONS),
                scene.positions.len() as u32,
                &ordered,
                scene.triangle_count() as u32,
            )?);
        }
        times.bvh_upload = t.elapsed().as_secs_f64();
        let ray_counts = Buffer::readback(ctx, 16, "ray_counts")?;
        times.shader_compile = pipelines.spirv(Variant::PATHTRACE, ray_query)?.1;
        Ok(VulkanRenderer {
            pipeline: None,
            pipelines: pipelines.clone(),
            accel,
            scene_id: ps.id,
            scene: SceneBuffers { by_binding },
            ray_counts,
            accum: None,
            placeholder: Buffer::readback(ctx, 16, "placeholder")?,
            light_count: ps.lights.len() as u32,
            cluster_count: ps.lights.clusters.len() as u32,
            vertex_colors,
            times,
            band_bytes: None,
            max_batch: MAX_BATCH,
            max_cast_rays: None,
            ctx: ctx.clone(),
        })
    }

    /// Makes the path-tracing pipeline for `spec` unless it is the current one.
    fn specialize(&mut self, spec: Specialization) -> Result<(), VkError> {
        if self.pipeline.as_ref().is_some_and(|(s, _)| *s == spec) {
            return Ok(());
        }
        self.pipeline = None;
        let constants: Vec<bool> = Skip::ALL.iter().map(|&k| spec.has(k)).collect();
        let (p, compile, create) =
            self.pipelines
                .pipeline(Variant::PATHTRACE, self.accel.is_some(), &constants)?;
        self.times.shader_compile += compile;
        self.times.pipeline += create;
        // Some drivers make a pipeline's machine code at its first dispatch,
        // not at its creation: lavapipe (llvmpipe's JIT) spent 5.3 s there on
        // the Cornell box's kernel with a cold shader cache, which the render
        // time then showed and a `--time-limit` overran by. One empty dispatch
        // (the image is 0×0, so every invocation returns at its bounds check)
        // makes that happen here, in the set-up's `pipeline` time. A pipeline
        // from the cache (`create` is 0) had its dispatch when it was made.
        if create > 0.0 {
            let t = Instant::now();
            let outputs = [(binding::ACCUM, &self.placeholder)];
            self.run(&p, &GpuParams::default(), &outputs, [1, 1, 1])?;
            self.times.pipeline += t.elapsed().as_secs_f64();
        }
        self.pipeline = Some((spec, p));
        Ok(())
    }

    /// What this renderer uploaded and built, and left out, for `--explain`.
    pub fn notes(&self) -> Vec<String> {
        let mut uploaded = vec!["positions", "indices", "materials", "per-triangle normals"];
        let mut skipped = Vec::new();
        for (name, used) in [
            ("uv0", self.uploaded(binding::UV0)),
            ("uv1", self.uploaded(binding::UV1)),
            ("vertex colours", self.uploaded(binding::COLORS)),
            ("texels", self.uploaded(binding::TEXELS)),
            ("BVH nodes", self.uploaded(binding::NODES)),
        ] {
            if used {
                uploaded.push(name);
            } else {
                skipped.push(name);
            }
        }
        let mut notes = vec![
            format!("Vulkan: uploaded {}", uploaded.join(", ")),
            format!(
                "Vulkan: not uploaded (unused by this scene or traversal): {}",
                if skipped.is_empty() {
                    "nothing".into()
                } else {
                    skipped.join(", ")
                }
            ),
        ];
        notes.push(if self.accel.is_some() {
            "Vulkan: ray query module compiled; BLAS + TLAS built on the device (the CPU BVH gives only their triangle order)".into()
        } else {
            "Vulkan: software BVH traversal; no ray query module, no acceleration structure".into()
        });
        if let Some((spec, _)) = &self.pipeline {
            notes.push(format!(
                "Vulkan: pipeline specialised with {} of {} skip constants true",
                Skip::ALL.iter().filter(|&&k| spec.has(k)).count(),
                Skip::ALL.len()
            ));
        }
        notes
    }

    /// Whether binding `b` holds data (not the empty placeholder).
    fn uploaded(&self, b: u32) -> bool {
        self.scene.by_binding[b as usize]
            .as_ref()
            .is_some_and(|buf| buf.requested > 0)
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The acceleration structures' figures, on the ray query path.
    pub fn accel_report(&self) -> Option<AccelReport> {
        self.accel.as_ref().map(|a| AccelReport {
            build_seconds: a.build_seconds,
            blas_bytes: a.blas.size,
            blas_bytes_before_compaction: a.blas_bytes_before_compaction,
            tlas_bytes: a.tlas.size,
        })
    }

    /// The push constants for `params`, before the per-dispatch sample range.
    pub fn gpu_params(&self, ps: &PreparedScene, p: &KernelParams) -> GpuParams {
        let cam = &ps.scene.camera;
        let sky = p.sky.unwrap_or_default();
        GpuParams {
            cam_origin: cam.origin.to_array(),
            // The CPU's own expressions, so both sides start from the same floats.
            tan_half: cam.tan_half_yfov,
            cam_right: cam.world_from_camera.x_axis.to_array(),
            aspect: p.width as f32 / p.height as f32,
            cam_up: cam.world_from_camera.y_axis.to_array(),
            width: p.width,
            cam_back: cam.world_from_camera.z_axis.to_array(),
            height: p.height,
            sky: sky.to_array(),
            has_sky: p.sky.is_some() as u32,
            seed: p.seed,
            max_depth: p.max_depth,
            sample_base: 0,
            sample_count: 0,
            estimator: match p.estimator {
                Estimator::Naive => ESTIMATOR_NAIVE,
                Estimator::Nee => ESTIMATOR_NEE,
                Estimator::Mis => ESTIMATOR_MIS,
            },
            light_pick: match p.light_pick {
                LightPick::Uniform => PICK_UNIFORM,
                LightPick::Power => PICK_POWER,
                LightPick::Contribution => PICK_CONTRIBUTION,
            },
            light_count: self.light_count,
            cluster_count: self.cluster_count,
            vertex_colors: self.vertex_colors as u32,
            row_offset: 0,
            band_rows: p.height,
            sampler_kind: p.sampler.gpu_id(),
        }
    }

    /// The buffer of every binding: the scene's, the ray counters, and
    /// `outputs` (a kernel's own inputs and outputs: ACCUM, DEBUG, RAYS,
    /// HITS), with the 16-byte placeholder for those a kernel does not use.
    fn bound_buffers<'a>(&'a self, outputs: &[(u32, &'a Buffer)]) -> Vec<&'a Buffer> {
        (0..binding::COUNT)
            .map(|b| match outputs.iter().find(|(ob, _)| *ob == b) {
                Some((_, buf)) => *buf,
                None => match b {
                    binding::RAY_COUNTS => &self.ray_counts,
                    binding::ACCUM | binding::DEBUG | binding::RAYS | binding::HITS => {
                        &self.placeholder
                    }
                    _ => self.scene.by_binding[b as usize]
                        .as_ref()
                        .expect("every scene binding is uploaded"),
                },
            })
            .collect()
    }

    fn run(
        &self,
        pipeline: &ComputePipeline,
        params: &GpuParams,
        outputs: &[(u32, &Buffer)],
        groups: [u32; 3],
    ) -> Result<(), VkError> {
        pipeline.bind(
            &self.bound_buffers(outputs),
            self.accel.as_ref().map(|a| a.tlas.raw),
        );
        let device = &self.ctx.device;
        let counts = self.ray_counts.raw;
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: `cmd` is recording; the counter buffer is live and 16 bytes long.
            unsafe { device.cmd_fill_buffer(cmd, counts, 0, vk::WHOLE_SIZE, 0) };
            let before = [vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE)];
            // SAFETY: a global barrier between the fill and the dispatch.
            unsafe {
                device.cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::DependencyFlags::empty(),
                    &before,
                    &[],
                    &[],
                )
            };
            pipeline.record_dispatch(cmd, params, groups);
            let after = [vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE)
                .dst_access_mask(vk::AccessFlags::HOST_READ)];
            // SAFETY: makes the shader's writes visible to the host after the fence.
            unsafe {
                device.cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &after,
                    &[],
                    &[],
                )
            };
        })
    }

    /// Rows per band: as many as fit one storage buffer of per-pixel sums.
    fn band_rows(&self, width: u32, height: u32) -> u32 {
        let per_row = width as u64 * 32;
        let range = self.ctx.limits.max_storage_buffer_range as u64;
        let fit = self.band_bytes.unwrap_or(range).min(range) / per_row.max(1);
        (fit.min(height as u64) as u32).max(1)
    }

    /// One dispatch (per band of rows) of samples `sample_base .. sample_base +
    /// sample_count` for every pixel: their moments alone.
    pub fn batch(
        &mut self,
        params: &GpuParams,
        spec: Specialization,
        sample_base: u32,
        sample_count: u32,
    ) -> Result<Batch, VkError> {
        self.batch_from(params, spec, sample_base, sample_count, None)
    }

    /// [`VulkanRenderer::batch`] continuing from `state`, the moments of the
    /// samples before `sample_base` as an earlier batch returned them: each
    /// pixel's invocation loads them and goes on in sample order, so the
    /// moments after any sequence of batches are the same bits as after one
    /// batch of all their samples, whatever the dispatch sizes were.
    pub fn batch_from(
        &mut self,
        params: &GpuParams,
        spec: Specialization,
        sample_base: u32,
        sample_count: u32,
        state: Option<&[[f32; 8]]>,
    ) -> Result<Batch, VkError> {
        self.specialize(spec)?;
        let (w, h) = (params.width, params.height);
        let pixels = w as usize * h as usize;
        if state.is_some_and(|s| s.len() != pixels) {
            return Err(VkError::Other(format!(
                "batch state of {} pixels for a {w}×{h} image",
                state.map_or(0, <[_]>::len)
            )));
        }
        let band = self.band_rows(w, h);
        if !matches!(&self.accum, Some((aw, ab, _)) if (*aw, *ab) == (w, band)) {
            self.accum = None;
            let bytes = w as u64 * band as u64 * 32;
            self.accum = Some((w, band, Buffer::readback(&self.ctx, bytes, "accum")?));
        }
        // Out of `self` while the bands run, so it can be written between dispatches.
        let (aw, ab, mut accum) = self.accum.take().expect("made above");
        let result = self.bands(params, sample_base, sample_count, state, band, &mut accum);
        self.accum = Some((aw, ab, accum));
        let (moments, rays) = result?;
        Ok(Batch { moments, rays })
    }

    /// The dispatches of [`VulkanRenderer::batch_from`], one per band of
    /// `band` rows, through the host-visible `accum` buffer.
    fn bands(
        &mut self,
        params: &GpuParams,
        sample_base: u32,
        sample_count: u32,
        state: Option<&[[f32; 8]]>,
        band: u32,
        accum: &mut Buffer,
    ) -> Result<(Vec<[f32; 8]>, RayCounts), VkError> {
        let (w, h) = (params.width, params.height);
        let mut moments: Vec<[f32; 8]> = Vec::with_capacity(w as usize * h as usize);
        let mut rays = RayCounts::default();
        let mut row = 0;
        while row < h {
            let rows = band.min(h - row);
            let range = (row * w) as usize..((row + rows) * w) as usize;
            let zeros;
            let start: &[[f32; 8]] = match state {
                Some(s) => &s[range],
                None => {
                    zeros = vec![[0.0; 8]; range.len()];
                    &zeros
                }
            };
            if !accum.write(bytemuck::cast_slice(start)) {
                return Err(VkError::Other(
                    "the accumulation buffer is not host-visible".into(),
                ));
            }
            let p = GpuParams {
                sample_base,
                sample_count,
                row_offset: row,
                band_rows: rows,
                ..*params
            };
            let t = Instant::now();
            let pipeline = &self
                .pipeline
                .as_ref()
                .expect("specialised before a batch")
                .1;
            let groups = [w.div_ceil(WORKGROUP_X), rows.div_ceil(WORKGROUP_Y), 1];
            self.run(pipeline, &p, &[(binding::ACCUM, &*accum)], groups)?;
            self.times.dispatch += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let n = (w * rows) as usize * 32;
            moments.extend_from_slice(bytemuck::cast_slice::<u8, [f32; 8]>(&accum.mapped()?[..n]));
            let c: Vec<u32> = bytemuck::pod_collect_to_vec(&self.ray_counts.mapped()?[..16]);
            rays.add(&RayCounts {
                camera: c[0] as u64,
                bounce: c[1] as u64,
                shadow: c[2] as u64,
                self_hits: c[3] as u64,
                leaks: 0,
            });
            self.times.readback += t.elapsed().as_secs_f64();
            row += rows;
        }
        Ok((moments, rays))
    }

    /// The conformance kernel's output: per pixel [`CONFORMANCE_STRIDE`] floats.
    pub fn conformance(&mut self, params: &GpuParams, sample: u32) -> Result<Vec<f32>, VkError> {
        let (pipeline, _, _) =
            self.pipelines
                .pipeline(Variant::CONFORMANCE, self.accel.is_some(), &[])?;
        let n = (params.width * params.height * CONFORMANCE_STRIDE) as usize;
        let debug = Buffer::readback(&self.ctx, n as u64 * 4, "debug")?;
        let p = GpuParams {
            sample_base: sample,
            sample_count: 1,
            row_offset: 0,
            band_rows: params.height,
            ..*params
        };
        let groups = [
            params.width.div_ceil(WORKGROUP_X),
            params.height.div_ceil(WORKGROUP_Y),
            1,
        ];
        self.run(&pipeline, &p, &[(binding::DEBUG, &debug)], groups)?;
        Ok(bytemuck::pod_collect_to_vec(&debug.mapped()?[..n * 4]))
    }

    /// The closest hit (`0 < t < t_max`) of every ray, as
    /// [`Bvh::intersect`] gives it, traced on the device by the path
    /// tracer's own `trace_closest`.
    pub fn closest(&mut self, rays: &[Ray]) -> Result<Vec<Option<Hit>>, VkError> {
        Ok(self
            .cast(rays, false)?
            .into_iter()
            .map(|h| {
                (h.tri != NO_HIT).then_some(Hit {
                    t: h.t,
                    tri: h.tri,
                    b1: h.b1,
                    b2: h.b2,
                })
            })
            .collect())
    }

    /// Whether each ray hits anything (`0 < t < t_max`), as [`Bvh::occluded`]
    /// says, traced on the device by the path tracer's own `trace_occluder`.
    pub fn occluded(&mut self, rays: &[Ray]) -> Result<Vec<bool>, VkError> {
        Ok(self
            .cast(rays, true)?
            .into_iter()
            .map(|h| h.tri != NO_HIT)
            .collect())
    }

    /// One dispatch of `shaders/raycast.comp` per chunk of `rays`, each chunk
    /// as large as one storage buffer and one row of workgroups allow.
    fn cast(&mut self, rays: &[Ray], any_hit: bool) -> Result<Vec<GpuHit>, VkError> {
        let (pipeline, _, _) =
            self.pipelines
                .pipeline(Variant::RAYCAST, self.accel.is_some(), &[])?;
        let limits = &self.ctx.limits;
        let per_buffer = limits.max_storage_buffer_range as usize / size_of::<GpuRay>();
        let per_dispatch =
            limits.max_compute_work_group_count[0] as usize * RAYCAST_WORKGROUP as usize;
        let chunk = per_buffer
            .min(per_dispatch)
            .min(self.max_cast_rays.unwrap_or(usize::MAX))
            .max(1);
        let mut hits = Vec::with_capacity(rays.len());
        for part in rays.chunks(chunk) {
            let batch: Vec<GpuRay> = part
                .iter()
                .map(|r| GpuRay {
                    origin: r.origin.to_array(),
                    t_max: r.t_max,
                    dir: r.dir.to_array(),
                    any_hit: any_hit as u32,
                })
                .collect();
            // Sized exactly: the kernel takes the batch's length from the range.
            let ray_buf = Buffer::storage(&self.ctx, bytemuck::cast_slice(&batch), "rays")?;
            let bytes = part.len() * size_of::<GpuHit>();
            let hit_buf = Buffer::readback(&self.ctx, bytes as u64, "hits")?;
            let groups = [(part.len() as u32).div_ceil(RAYCAST_WORKGROUP), 1, 1];
            let t = Instant::now();
            let outputs = [(binding::RAYS, &ray_buf), (binding::HITS, &hit_buf)];
            self.run(&pipeline, &GpuParams::default(), &outputs, groups)?;
            self.times.dispatch += t.elapsed().as_secs_f64();
            let t = Instant::now();
            hits.extend(bytemuck::pod_collect_to_vec::<u8, GpuHit>(
                &hit_buf.mapped()?[..bytes],
            ));
            self.times.readback += t.elapsed().as_secs_f64();
        }
        Ok(hits)
    }

    /// Progressive render into `acc` until `s.spp`, `s.time_limit` or a stop
    /// request (`s.cancel` or `progress`).
    pub fn render(
        &mut self,
        ps: &PreparedScene,
        kp: &KernelParams,
        acc: &mut Accumulator,
        s: &RenderSettings,
        progress: &mut dyn Progress,
    ) -> Result<(GpuRenderStats, StopReason), VkError> {
        let (target_spp, time_limit, cancel) = (s.spp, s.time_limit, &s.cancel);
        // Set-up (reported as `pipeline`), not render time.
        self.specialize(kp.spec)?;
        let start = Instant::now();
        let params = self.gpu_params(ps, kp);
        let mut stats = GpuRenderStats::default();
        let mut batch_spp = 1u32;
        // The moments of this render's samples so far, carried from batch to
        // batch (so the image does not depend on the dispatch sizes, which
        // follow the clock), and what `acc` held before them (no copy of an
        // empty accumulator, 48 bytes a pixel).
        let before = (acc.spp > 0).then(|| acc.clone());
        let mut state: Option<Vec<[f32; 8]>> = None;
        let reason = loop {
            if acc.spp >= target_spp {
                break StopReason::SppReached;
            }
            if time_limit.is_some_and(|l| start.elapsed() >= l) {
                break StopReason::TimeLimit;
            }
            // Checked between dispatches: every finished dispatch covers every
            // pixel, so a cancelled image holds the same count everywhere.
            if progress.should_stop() || cancel.is_cancelled() {
                break StopReason::Interrupted;
            }
            let s0 = acc.spp;
            let s1 = s0.saturating_add(batch_spp).min(target_spp);
            let t = Instant::now();
            let b = self.batch_from(&params, kp.spec, s0, s1 - s0, state.as_deref())?;
            let mut nonfinite = 0;
            for (i, m) in b.moments.iter().enumerate() {
                let (sum, sum_sq, bad) = moment_sums(m);
                let (prev, prev_sq) = before
                    .as_ref()
                    .map_or(([0.0; 3], [0.0; 3]), |a| (a.sum[i], a.sum_sq[i]));
                acc.sum[i] = [0, 1, 2].map(|c| prev[c] + sum[c]);
                acc.sum_sq[i] = [0, 1, 2].map(|c| prev_sq[c] + sum_sq[c]);
                nonfinite += bad as u64;
            }
            stats.nonfinite_samples = nonfinite;
            state = Some(b.moments);
            acc.spp = s1;
            stats.rays.add(&b.rays);
            stats.dispatches += 1;
            progress.update(acc.spp, target_spp, start.elapsed());
            let per_spp = t.elapsed().as_secs_f64() / (s1 - s0) as f64;
            let mut next =
                (DISPATCH_SECONDS / per_spp.max(1e-9)).clamp(1.0, self.max_batch.max(1) as f64);
            if let Some(limit) = time_limit {
                let left = limit.saturating_sub(start.elapsed()).as_secs_f64();
                next = next.min((left / per_spp.max(1e-9)).max(1.0));
            }
            batch_spp = next as u32;
        };
        stats.seconds = start.elapsed().as_secs_f64();
        Ok((stats, reason))
    }
}
