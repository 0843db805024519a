//! The Vulkan backend, and the only module with `unsafe`: every unsafe block
//! wraps one driver call and says why it is sound.
//!
//! * [`context`]: loader (opened at run time, so a machine without Vulkan still
//!   runs the CPU path), instance, device choice, queue, allocator, validation.
//! * [`buffer`]: storage buffers from `gpu-allocator`, uploads and readback.
//! * [`shaders`]: the GLSL sources in `shaders/`, compiled by shaderc with the
//!   ABI macros of [`crate::gpu_abi`].
//! * [`pipeline`]: compute pipeline, descriptor set, push constants.
//! * [`accel`]: hardware acceleration structures for the ray query path.
//! * [`renderer`]: the scene on the device and the progressive dispatch loop.
//! * [`fault`]: fault injection for the error-path tests.
//!
//! `hemi info` uses [`list_devices`].
#![allow(unsafe_code)]

pub mod accel;
pub mod buffer;
pub mod context;
pub mod fault;
pub mod pipeline;
pub mod renderer;
pub mod shaders;

pub use buffer::Buffer;
pub use context::{Context, ContextOptions, ValidationLog};
pub use renderer::VulkanRenderer;

use ash::vk;
use serde::Serialize;
use std::ffi::CStr;

#[derive(Clone, Debug, Serialize)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub kind: String,
    pub api_version: String,
    pub driver: String,
    pub ray_query: bool,
    pub acceleration_structure: bool,
    /// The acceleration-structure limits that matter, where supported.
    pub acceleration_structure_limits: Option<AccelLimits>,
    /// Largest storage buffer: bounds the scene arrays and the image's sums.
    pub max_storage_buffer_range: u32,
    #[serde(skip)]
    pub device_type: vk::PhysicalDeviceType,
}

#[derive(Clone, Debug, Serialize)]
pub struct AccelLimits {
    pub max_geometry_count: u64,
    pub max_instance_count: u64,
    pub max_primitive_count: u64,
    pub max_descriptor_set_acceleration_structures: u32,
    pub min_scratch_offset_alignment: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum VkError {
    #[error("no Vulkan loader found ({0})")]
    NoLoader(String),
    #[error("no Vulkan device found (`hemi info` lists what the loader sees)")]
    NoDevice,
    #[error("Vulkan call {call} failed: {result:?}{}", hint(*result))]
    Call {
        call: &'static str,
        result: vk::Result,
    },
    #[error("shader {file}: {message}")]
    Shader { file: String, message: String },
    #[error("{0}")]
    Other(String),
}

impl VkError {
    pub fn call(call: &'static str, result: vk::Result) -> VkError {
        VkError::Call { call, result }
    }
}

fn hint(r: vk::Result) -> &'static str {
    match r {
        vk::Result::ERROR_DEVICE_LOST => {
            " (the device was lost: a driver reset, a GPU hang, or a kernel that ran too long)"
        }
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY => {
            " (out of device memory: try a smaller image or scene)"
        }
        vk::Result::ERROR_OUT_OF_HOST_MEMORY => " (out of host memory)",
        _ => "",
    }
}

fn version(v: u32) -> String {
    format!(
        "{}.{}.{}",
        vk::api_version_major(v),
        vk::api_version_minor(v),
        vk::api_version_patch(v)
    )
}

/// Lists the physical devices with the properties `hemi info` prints.
pub fn list_devices() -> Result<Vec<DeviceInfo>, VkError> {
    // SAFETY: loading the system Vulkan loader library; ash checks the entry points it needs.
    let entry = unsafe { ash::Entry::load() }.map_err(|e| VkError::NoLoader(e.to_string()))?;
    let app = vk::ApplicationInfo::default()
        .application_name(c"hemi")
        .api_version(vk::API_VERSION_1_2);
    let info = vk::InstanceCreateInfo::default().application_info(&app);
    // SAFETY: `info` and what it points to outlive the call.
    let instance = unsafe { entry.create_instance(&info, None) }
        .map_err(|r| VkError::call("vkCreateInstance", r))?;
    let result = describe_devices(&instance);
    // SAFETY: nothing created from the instance outlives this point.
    unsafe { instance.destroy_instance(None) };
    result
}

/// The physical devices of `instance`, in enumeration order.
pub(crate) fn describe_devices(instance: &ash::Instance) -> Result<Vec<DeviceInfo>, VkError> {
    // SAFETY: `instance` is a live instance.
    let devices = unsafe { instance.enumerate_physical_devices() }
        .map_err(|r| VkError::call("vkEnumeratePhysicalDevices", r))?;
    let mut out = Vec::new();
    for (index, &pd) in devices.iter().enumerate() {
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver);
        // SAFETY: `pd` comes from this instance; the output chain lives on the stack.
        unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
        let props = props2.properties;
        // SAFETY: `pd` comes from this instance.
        let exts = unsafe { instance.enumerate_device_extension_properties(pd) }
            .map_err(|r| VkError::call("vkEnumerateDeviceExtensionProperties", r))?;
        let has = |name: &CStr| exts.iter().any(|e| e.extension_name_as_c_str() == Ok(name));
        let acceleration_structure_limits =
            has(ash::khr::acceleration_structure::NAME).then(|| {
                let mut a = vk::PhysicalDeviceAccelerationStructurePropertiesKHR::default();
                let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut a);
                // SAFETY: `pd` comes from this instance and has the extension; the chain is on the stack.
                unsafe { instance.get_physical_device_properties2(pd, &mut p2) };
                AccelLimits {
                    max_geometry_count: a.max_geometry_count,
                    max_instance_count: a.max_instance_count,
                    max_primitive_count: a.max_primitive_count,
                    max_descriptor_set_acceleration_structures: a
                        .max_descriptor_set_acceleration_structures,
                    min_scratch_offset_alignment: a
                        .min_acceleration_structure_scratch_offset_alignment,
                }
            });
        let cstr = |s: Result<&CStr, _>| {
            s.map(|c: &CStr| c.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        out.push(DeviceInfo {
            index,
            name: cstr(props.device_name_as_c_str()),
            kind: format!("{:?}", props.device_type),
            api_version: version(props.api_version),
            driver: format!(
                "{} {}",
                cstr(driver.driver_name_as_c_str()),
                cstr(driver.driver_info_as_c_str())
            ),
            ray_query: has(ash::khr::ray_query::NAME),
            acceleration_structure: has(ash::khr::acceleration_structure::NAME),
            acceleration_structure_limits,
            max_storage_buffer_range: props.limits.max_storage_buffer_range,
            device_type: props.device_type,
        });
    }
    Ok(out)
}
