//! Hardware acceleration structures for the ray query path.
//!
//! The scene is already flattened into world space, so there is one
//! bottom-level structure holding every triangle (one geometry, indexed) and
//! one top-level structure with a single identity instance. The triangles go
//! in in the CPU BVH's leaf order, which is spatially coherent: lavapipe's
//! builder traces 35× slower when given ToyCar's own triangle order. The
//! shader maps `rayQueryGetIntersectionPrimitiveIndexEXT` back to the scene's
//! triangle through `tri_order`, the same index the software BVH returns.
//!
//! Build choices, on purpose:
//! * `OPAQUE` geometry: hemi has no alpha testing, so no any-hit work is ever
//!   needed and the traversal can accept the first candidate it confirms.
//! * `PREFER_FAST_TRACE`: a render traces millions of rays per build.
//! * `ALLOW_COMPACTION`, then a compacting copy when the compacted size is
//!   smaller (reported in `--json`).
//! * The instance disables face culling: both faces of a surface reflect.
//!
//! Built on the device, with scratch memory from `gpu-allocator` aligned to
//! `minAccelerationStructureScratchOffsetAlignment`.

use super::context::AccelSupport;
use super::{Buffer, Context, VkError};
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

pub struct AccelStruct {
    pub raw: vk::AccelerationStructureKHR,
    pub size: u64,
    /// The memory the structure lives in, released after the structure.
    _buffer: Buffer,
    ctx: Arc<Context>,
}

impl AccelStruct {
    fn new(
        ctx: &Arc<Context>,
        ty: vk::AccelerationStructureTypeKHR,
        size: u64,
    ) -> Result<AccelStruct, VkError> {
        let a = support(ctx)?;
        let buffer = Buffer::new(
            ctx,
            size,
            vk::BufferUsageFlags::ACCELERATION_STRUCTURE_STORAGE_KHR
                | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            MemoryLocation::GpuOnly,
            "acceleration structure",
        )?;
        let info = vk::AccelerationStructureCreateInfoKHR::default()
            .buffer(buffer.raw)
            .size(size)
            .ty(ty);
        // SAFETY: the buffer is live, large enough, and has the storage usage.
        let raw = unsafe { a.loader.create_acceleration_structure(&info, None) }
            .map_err(|r| VkError::call("vkCreateAccelerationStructureKHR", r))?;
        Ok(AccelStruct {
            raw,
            size,
            _buffer: buffer,
            ctx: ctx.clone(),
        })
    }

    pub fn device_address(&self) -> Result<vk::DeviceAddress, VkError> {
        let info = vk::AccelerationStructureDeviceAddressInfoKHR::default()
            .acceleration_structure(self.raw);
        // SAFETY: the structure is live.
        Ok(unsafe {
            support(&self.ctx)?
                .loader
                .get_acceleration_structure_device_address(&info)
        })
    }
}

impl Drop for AccelStruct {
    fn drop(&mut self) {
        if let Some(a) = self.ctx.accel.as_ref() {
            // SAFETY: no pending command uses the structure (callers wait for
            // their submissions); destroyed once, before its buffer.
            unsafe { a.loader.destroy_acceleration_structure(self.raw, None) };
        }
        // `_buffer` is dropped after this body: the structure goes before its memory.
    }
}

fn support(ctx: &Context) -> Result<&AccelSupport, VkError> {
    ctx.accel
        .as_ref()
        .ok_or_else(|| VkError::Other(format!("{} has no ray query support", ctx.info.name)))
}

/// The scene's structures and what building them measured.
pub struct SceneAccel {
    pub tlas: AccelStruct,
    pub blas: AccelStruct,
    pub build_seconds: f64,
    pub blas_bytes_before_compaction: u64,
    /// Kept alive for the TLAS build only; dropped with the structures.
    _instances: Buffer,
}

const BUILD_FLAGS: vk::BuildAccelerationStructureFlagsKHR =
    vk::BuildAccelerationStructureFlagsKHR::from_raw(
        vk::BuildAccelerationStructureFlagsKHR::PREFER_FAST_TRACE.as_raw()
            | vk::BuildAccelerationStructureFlagsKHR::ALLOW_COMPACTION.as_raw(),
    );

fn align_up(x: u64, a: u64) -> u64 {
    x.div_ceil(a.max(1)) * a.max(1)
}

/// Builds one structure from `geometry` into a new [`AccelStruct`].
fn build(
    ctx: &Arc<Context>,
    ty: vk::AccelerationStructureTypeKHR,
    geometry: &[vk::AccelerationStructureGeometryKHR<'_>],
    primitive_count: u32,
) -> Result<AccelStruct, VkError> {
    let a = support(ctx)?;
    let mut info = vk::AccelerationStructureBuildGeometryInfoKHR::default()
        .ty(ty)
        .flags(BUILD_FLAGS)
        .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
        .geometries(geometry);
    let mut sizes = vk::AccelerationStructureBuildSizesInfoKHR::default();
    // SAFETY: `info` describes `geometry`, one count per geometry.
    unsafe {
        a.loader.get_acceleration_structure_build_sizes(
            vk::AccelerationStructureBuildTypeKHR::DEVICE,
            &info,
            &[primitive_count],
            &mut sizes,
        )
    };
    let accel = AccelStruct::new(ctx, ty, sizes.acceleration_structure_size)?;
    let align = a.min_scratch_alignment as u64;
    let scratch = Buffer::new(
        ctx,
        sizes.build_scratch_size + align,
        vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
        MemoryLocation::GpuOnly,
        "acceleration structure scratch",
    )?;
    info = info
        .dst_acceleration_structure(accel.raw)
        .scratch_data(vk::DeviceOrHostAddressKHR {
            device_address: align_up(scratch.device_address(), align),
        });
    let range =
        [vk::AccelerationStructureBuildRangeInfoKHR::default().primitive_count(primitive_count)];
    let loader = &a.loader;
    ctx.submit_and_wait(|cmd| {
        // SAFETY: every address in `info` points to live buffers with the right usage.
        unsafe { loader.cmd_build_acceleration_structures(cmd, &[info], &[&range]) };
    })?;
    drop(scratch);
    Ok(accel)
}

/// Copies `accel` into a compacted structure when that is smaller.
fn compact(ctx: &Arc<Context>, accel: AccelStruct) -> Result<AccelStruct, VkError> {
    let a = support(ctx)?;
    let device = &ctx.device;
    let pool_info = vk::QueryPoolCreateInfo::default()
        .query_type(vk::QueryType::ACCELERATION_STRUCTURE_COMPACTED_SIZE_KHR)
        .query_count(1);
    // SAFETY: plain object creation on a live device.
    let pool = unsafe { device.create_query_pool(&pool_info, None) }
        .map_err(|r| VkError::call("vkCreateQueryPool", r))?;
    let result = (|| {
        let loader = &a.loader;
        ctx.submit_and_wait(|cmd| {
            // SAFETY: the pool is live and has one query.
            unsafe { device.cmd_reset_query_pool(cmd, pool, 0, 1) };
            // SAFETY: `accel` was built with ALLOW_COMPACTION and its build has completed.
            unsafe {
                loader.cmd_write_acceleration_structures_properties(
                    cmd,
                    &[accel.raw],
                    vk::QueryType::ACCELERATION_STRUCTURE_COMPACTED_SIZE_KHR,
                    pool,
                    0,
                )
            };
        })?;
        let mut size = [0u64];
        // SAFETY: the query was written by the submission waited for above.
        unsafe {
            device.get_query_pool_results(
                pool,
                0,
                &mut size,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .map_err(|r| VkError::call("vkGetQueryPoolResults", r))?;
        if size[0] == 0 || size[0] >= accel.size {
            return Ok(accel);
        }
        let small = AccelStruct::new(ctx, vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL, size[0])?;
        let info = vk::CopyAccelerationStructureInfoKHR::default()
            .src(accel.raw)
            .dst(small.raw)
            .mode(vk::CopyAccelerationStructureModeKHR::COMPACT);
        ctx.submit_and_wait(|cmd| {
            // SAFETY: both structures are live; `small` has the compacted size.
            unsafe { loader.cmd_copy_acceleration_structure(cmd, &info) };
        })?;
        Ok(small)
    })();
    // SAFETY: the queries were read (or never submitted); nothing uses the pool.
    unsafe { device.destroy_query_pool(pool, None) };
    result
}

impl SceneAccel {
    /// Builds the structures over `positions` (`R32G32B32_SFLOAT`) and
    /// `indices` (`u32`), which must have build-input and device-address usage.
    pub fn build(
        ctx: &Arc<Context>,
        positions: &Buffer,
        vertex_count: u32,
        indices: &Buffer,
        triangle_count: u32,
    ) -> Result<SceneAccel, VkError> {
        let a = support(ctx)?;
        if triangle_count as u64 > a.max_primitive_count {
            return Err(VkError::Other(format!(
                "{triangle_count} triangles exceed {}'s limit of {} per acceleration structure",
                ctx.info.name, a.max_primitive_count
            )));
        }
        let start = std::time::Instant::now();
        let triangles = vk::AccelerationStructureGeometryTrianglesDataKHR::default()
            .vertex_format(vk::Format::R32G32B32_SFLOAT)
            .vertex_data(vk::DeviceOrHostAddressConstKHR {
                device_address: positions.device_address(),
            })
            .vertex_stride(12)
            .max_vertex(vertex_count.saturating_sub(1))
            .index_type(vk::IndexType::UINT32)
            .index_data(vk::DeviceOrHostAddressConstKHR {
                device_address: indices.device_address(),
            });
        let geometry = [vk::AccelerationStructureGeometryKHR::default()
            .geometry_type(vk::GeometryTypeKHR::TRIANGLES)
            .geometry(vk::AccelerationStructureGeometryDataKHR { triangles })
            .flags(vk::GeometryFlagsKHR::OPAQUE)];
        let blas = build(
            ctx,
            vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL,
            &geometry,
            triangle_count,
        )?;
        let before = blas.size;
        let blas = compact(ctx, blas)?;
        let instances = Buffer::storage_with(
            ctx,
            &instance_bytes(blas.device_address()?),
            "instances",
            vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR
                | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
        )?;
        let inst = vk::AccelerationStructureGeometryInstancesDataKHR::default().data(
            vk::DeviceOrHostAddressConstKHR {
                device_address: instances.device_address(),
            },
        );
        let geometry = [vk::AccelerationStructureGeometryKHR::default()
            .geometry_type(vk::GeometryTypeKHR::INSTANCES)
            .geometry(vk::AccelerationStructureGeometryDataKHR { instances: inst })
            .flags(vk::GeometryFlagsKHR::OPAQUE)];
        let tlas = build(
            ctx,
            vk::AccelerationStructureTypeKHR::TOP_LEVEL,
            &geometry,
            1,
        )?;
        Ok(SceneAccel {
            tlas,
            blas,
            build_seconds: start.elapsed().as_secs_f64(),
            blas_bytes_before_compaction: before,
            _instances: instances,
        })
    }
}

/// One `VkAccelerationStructureInstanceKHR` (64 bytes): identity transform,
/// custom index 0, mask 0xFF, hit group 0, face culling off, the BLAS address.
fn instance_bytes(blas: vk::DeviceAddress) -> Vec<u8> {
    let mut b = Vec::with_capacity(64);
    let identity: [f32; 12] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    b.extend_from_slice(bytemuck::cast_slice(&identity));
    b.extend_from_slice(&(0xFFu32 << 24).to_le_bytes());
    let flags = vk::GeometryInstanceFlagsKHR::TRIANGLE_FACING_CULL_DISABLE.as_raw();
    b.extend_from_slice(&(flags << 24).to_le_bytes());
    b.extend_from_slice(&blas.to_le_bytes());
    debug_assert_eq!(
        b.len(),
        std::mem::size_of::<vk::AccelerationStructureInstanceKHR>()
    );
    b
}
