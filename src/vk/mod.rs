//! The Vulkan module: the only place with `unsafe`. For now it answers
//! `hemi info`: which devices there are and whether each supports ray query.
//! The loader is opened at run time, so a machine without Vulkan still runs
//! the CPU path.
#![allow(unsafe_code)]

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
}

#[derive(Debug, thiserror::Error)]
pub enum VkError {
    #[error("no Vulkan loader found ({0})")]
    NoLoader(String),
    #[error("Vulkan call {call} failed: {result}")]
    Call {
        call: &'static str,
        result: vk::Result,
    },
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
    let instance =
        unsafe { entry.create_instance(&info, None) }.map_err(|result| VkError::Call {
            call: "vkCreateInstance",
            result,
        })?;
    let result = (|| {
        // SAFETY: `instance` is a live instance.
        let devices =
            unsafe { instance.enumerate_physical_devices() }.map_err(|result| VkError::Call {
                call: "vkEnumeratePhysicalDevices",
                result,
            })?;
        let mut out = Vec::new();
        for (index, &pd) in devices.iter().enumerate() {
            let mut driver = vk::PhysicalDeviceDriverProperties::default();
            let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver);
            // SAFETY: `pd` comes from this instance; the output chain lives on the stack.
            unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
            let props = props2.properties;
            // SAFETY: `pd` comes from this instance.
            let exts = unsafe { instance.enumerate_device_extension_properties(pd) }.map_err(
                |result| VkError::Call {
                    call: "vkEnumerateDeviceExtensionProperties",
                    result,
                },
            )?;
            let has = |name: &CStr| exts.iter().any(|e| e.extension_name_as_c_str() == Ok(name));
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
            });
        }
        Ok(out)
    })();
    // SAFETY: nothing created from the instance outlives this point.
    unsafe { instance.destroy_instance(None) };
    result
}
