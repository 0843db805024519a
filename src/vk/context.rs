//! The Vulkan context: loader, instance (with the validation layer when asked),
//! one physical device, a logical device with one compute queue, a command
//! pool and the `gpu-allocator` allocator.
//!
//! [`Context`] is shared as an `Arc`: every resource wrapper ([`super::Buffer`],
//! [`super::pipeline::ComputePipeline`]) holds one, so the context is always
//! destroyed last, and its own `Drop` tears down in reverse creation order,
//! the allocator before the device (vk_mini_path_tracer's teardown).
//!
//! Validation messages (warnings and errors, including the leak report the
//! layer prints when the device is destroyed) go to a [`ValidationLog`] that
//! outlives the context, so a test can check it after everything is gone.

use super::fault;
use super::{DeviceInfo, VkError};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::ffi::{c_void, CStr};
use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Warnings and errors reported by the validation layer.
#[derive(Debug, Default)]
pub struct ValidationLog {
    messages: Mutex<Vec<String>>,
}

impl ValidationLog {
    pub fn messages(&self) -> Vec<String> {
        self.messages.lock().map(|m| m.clone()).unwrap_or_default()
    }

    fn push(&self, m: String) {
        if let Ok(mut v) = self.messages.lock() {
            v.push(m);
        }
    }
}

/// How to open a device.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// `INDEX` or a case-insensitive part of the device name; `None` picks the
    /// best: discrete > integrated > virtual > CPU.
    pub device: Option<String>,
    /// Enable `VK_LAYER_KHRONOS_validation` (an error if it is not installed).
    pub validation: bool,
    /// Enable ray query and acceleration structures where the device has them
    /// (the features must be on before any structure is built).
    pub ray_query: bool,
}

impl ContextOptions {
    /// Options from the environment: `HEMI_VALIDATION=1` turns validation on.
    pub fn from_env(device: Option<String>) -> ContextOptions {
        ContextOptions {
            device,
            validation: std::env::var("HEMI_VALIDATION").is_ok_and(|v| v != "0" && !v.is_empty()),
            ray_query: false,
        }
    }
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    if user.is_null() || data.is_null() {
        return vk::FALSE;
    }
    // SAFETY: `user` is the `ValidationLog` of an `Arc` the context keeps alive
    // until after the instance is destroyed; `data` is valid for this call.
    let log = unsafe { &*(user as *const ValidationLog) };
    // SAFETY: the layer passes a valid callback-data struct with a NUL-terminated message.
    let msg = unsafe { (*data).message_as_c_str() }
        .map(|m| m.to_string_lossy().into_owned())
        .unwrap_or_default();
    log.push(format!("{severity:?}: {msg}"));
    vk::FALSE
}

/// What the ray query path needs from the device.
pub struct AccelSupport {
    pub loader: ash::khr::acceleration_structure::Device,
    pub min_scratch_alignment: u32,
    pub max_primitive_count: u64,
    pub max_instance_count: u64,
    pub max_geometry_count: u64,
}

pub struct Context {
    pub(crate) allocator: ManuallyDrop<Mutex<Allocator>>,
    pub(crate) command_pool: vk::CommandPool,
    pub(crate) queue: vk::Queue,
    pub(crate) device: ash::Device,
    #[allow(dead_code)]
    pub(crate) physical_device: vk::PhysicalDevice,
    pub info: DeviceInfo,
    pub limits: vk::PhysicalDeviceLimits,
    /// `shaderFloat64` is enabled (the triangle test's exact-zero fallback uses it).
    pub float64: bool,
    /// Ray query and acceleration structures, when asked for and supported.
    pub accel: Option<AccelSupport>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    pub(crate) instance: ash::Instance,
    _entry: ash::Entry,
    log: Arc<ValidationLog>,
}

fn device_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

impl Context {
    pub fn new(opts: &ContextOptions) -> Result<Arc<Context>, VkError> {
        let log = Arc::new(ValidationLog::default());
        // SAFETY: loading the system Vulkan loader; ash resolves the entry points it needs.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| VkError::NoLoader(e.to_string()))?;
        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if opts.validation {
            // SAFETY: plain query of the loader.
            let available = unsafe { entry.enumerate_instance_layer_properties() }
                .map_err(|r| VkError::call("vkEnumerateInstanceLayerProperties", r))?;
            if !available
                .iter()
                .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER))
            {
                return Err(VkError::Other(
                    "validation was requested (HEMI_VALIDATION) but VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)".into(),
                ));
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let app = vk::ApplicationInfo::default()
            .application_name(c"hemi")
            .api_version(vk::API_VERSION_1_2);
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                    | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(debug_callback))
            .user_data(Arc::as_ptr(&log) as *mut c_void);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if opts.validation {
            // Chained, the messenger also sees instance creation and destruction.
            info = info.push_next(&mut messenger_info);
        }
        fault::check("vkCreateInstance")?;
        // SAFETY: `info` and everything it points to live until the call returns.
        let instance = unsafe { entry.create_instance(&info, None) }.map_err(|r| match r {
            // What the loader says when it found no driver at all.
            vk::Result::ERROR_INCOMPATIBLE_DRIVER => VkError::NoDevice,
            r => VkError::call("vkCreateInstance", r),
        })?;
        let mut partial = Partial {
            entry: Some(entry),
            instance: Some(instance),
            messenger: None,
        };
        if opts.validation {
            let inst = partial.instance.as_ref().expect("set above");
            let du = ash::ext::debug_utils::Instance::new(
                partial.entry.as_ref().expect("set above"),
                inst,
            );
            // SAFETY: the instance is live and was created with the debug-utils extension.
            let m = unsafe { du.create_debug_utils_messenger(&messenger_info, None) }
                .map_err(|r| VkError::call("vkCreateDebugUtilsMessengerEXT", r))?;
            partial.messenger = Some((du, m));
        }
        let instance = partial.instance.as_ref().expect("set above");
        let devices = super::describe_devices(instance)?;
        let chosen = choose_device(&devices, opts.device.as_deref())?;
        // SAFETY: the instance is live.
        let physical = unsafe { instance.enumerate_physical_devices() }
            .map_err(|r| VkError::call("vkEnumeratePhysicalDevices", r))?[chosen.index];
        // SAFETY: `physical` belongs to this instance.
        let families = unsafe { instance.get_physical_device_queue_family_properties(physical) };
        let family = families
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
            .ok_or_else(|| VkError::Other(format!("{} has no compute queue", chosen.name)))?
            as u32;
        // SAFETY: `physical` belongs to this instance.
        let features = unsafe { instance.get_physical_device_features(physical) };
        // SAFETY: `physical` belongs to this instance.
        let props = unsafe { instance.get_physical_device_properties(physical) };
        if props.api_version < vk::API_VERSION_1_2 {
            return Err(VkError::Other(format!(
                "{} supports Vulkan {} only; hemi needs 1.2",
                chosen.name, chosen.api_version
            )));
        }
        let float64 = features.shader_float64 == vk::TRUE;
        let ray_query = opts.ray_query && chosen.ray_query && chosen.acceleration_structure && {
            let mut bda = vk::PhysicalDeviceVulkan12Features::default();
            let mut asf = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default();
            let mut rqf = vk::PhysicalDeviceRayQueryFeaturesKHR::default();
            let mut f2 = vk::PhysicalDeviceFeatures2::default()
                .push_next(&mut bda)
                .push_next(&mut asf)
                .push_next(&mut rqf);
            // SAFETY: `physical` belongs to this instance; the chain lives on the stack.
            unsafe { instance.get_physical_device_features2(physical, &mut f2) };
            bda.buffer_device_address == vk::TRUE
                && asf.acceleration_structure == vk::TRUE
                && rqf.ray_query == vk::TRUE
        };
        let mut v12 =
            vk::PhysicalDeviceVulkan12Features::default().buffer_device_address(ray_query);
        let mut asf = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default()
            .acceleration_structure(true);
        let mut rqf = vk::PhysicalDeviceRayQueryFeaturesKHR::default().ray_query(true);
        let mut enabled = vk::PhysicalDeviceFeatures2::default()
            .features(vk::PhysicalDeviceFeatures::default().shader_float64(float64))
            .push_next(&mut v12);
        let mut device_extensions = Vec::new();
        if ray_query {
            enabled = enabled.push_next(&mut asf).push_next(&mut rqf);
            device_extensions = vec![
                ash::khr::acceleration_structure::NAME.as_ptr(),
                ash::khr::ray_query::NAME.as_ptr(),
                ash::khr::deferred_host_operations::NAME.as_ptr(),
            ];
        }
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_extension_names(&device_extensions)
            .push_next(&mut enabled);
        fault::check("vkCreateDevice")?;
        // SAFETY: `device_info` points to live arrays; `physical` belongs to this instance.
        let device = unsafe { instance.create_device(physical, &device_info, None) }
            .map_err(|r| VkError::call("vkCreateDevice", r))?;
        // SAFETY: family `family` with one queue was requested above.
        let queue = unsafe { device.get_device_queue(family, 0) };
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: the device is live.
        let command_pool = match unsafe { device.create_command_pool(&pool_info, None) } {
            Ok(p) => p,
            Err(r) => {
                // SAFETY: nothing was created from the device yet.
                unsafe { device.destroy_device(None) };
                return Err(VkError::call("vkCreateCommandPool", r));
            }
        };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: ray_query,
            allocation_sizes: Default::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: only the pool was created from the device.
                unsafe { device.destroy_command_pool(command_pool, None) };
                // SAFETY: nothing else was created from the device.
                unsafe { device.destroy_device(None) };
                return Err(VkError::Other(format!("gpu-allocator: {e}")));
            }
        };
        let accel = ray_query.then(|| {
            let mut asp = vk::PhysicalDeviceAccelerationStructurePropertiesKHR::default();
            let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut asp);
            // SAFETY: `physical` belongs to this instance; the chain lives on the stack.
            unsafe { instance.get_physical_device_properties2(physical, &mut p2) };
            AccelSupport {
                loader: ash::khr::acceleration_structure::Device::new(instance, &device),
                min_scratch_alignment: asp.min_acceleration_structure_scratch_offset_alignment,
                max_primitive_count: asp.max_primitive_count,
                max_instance_count: asp.max_instance_count,
                max_geometry_count: asp.max_geometry_count,
            }
        });
        let (entry, instance, messenger) = partial.take();
        Ok(Arc::new(Context {
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            command_pool,
            queue,
            device,
            physical_device: physical,
            info: chosen,
            limits: props.limits,
            float64,
            accel,
            messenger,
            instance,
            _entry: entry,
            log,
        }))
    }

    /// The validation log; it stays readable after the context is dropped.
    pub fn validation_log(&self) -> Arc<ValidationLog> {
        self.log.clone()
    }

    /// Records commands into a fresh command buffer, submits it and waits.
    pub(crate) fn submit_and_wait(
        &self,
        record: impl FnOnce(vk::CommandBuffer),
    ) -> Result<(), VkError> {
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.command_pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool belongs to this device and is used from one thread at a time.
        let cmd = unsafe { self.device.allocate_command_buffers(&alloc) }
            .map_err(|r| VkError::call("vkAllocateCommandBuffers", r))?[0];
        let result = self.record_submit_wait(cmd, record);
        // SAFETY: the submission has completed (or never started) when we get here.
        unsafe { self.device.free_command_buffers(self.command_pool, &[cmd]) };
        result
    }

    fn record_submit_wait(
        &self,
        cmd: vk::CommandBuffer,
        record: impl FnOnce(vk::CommandBuffer),
    ) -> Result<(), VkError> {
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: `cmd` was just allocated and is not in use.
        unsafe { self.device.begin_command_buffer(cmd, &begin) }
            .map_err(|r| VkError::call("vkBeginCommandBuffer", r))?;
        record(cmd);
        // SAFETY: `cmd` is recording.
        unsafe { self.device.end_command_buffer(cmd) }
            .map_err(|r| VkError::call("vkEndCommandBuffer", r))?;
        // SAFETY: plain object creation on a live device.
        let fence = unsafe {
            self.device
                .create_fence(&vk::FenceCreateInfo::default(), None)
        }
        .map_err(|r| VkError::call("vkCreateFence", r))?;
        let cmds = [cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        let result = fault::check("vkQueueSubmit").and_then(|_| {
            // SAFETY: `cmd` is executable, the queue is used from one thread, `fence` is unsignalled.
            unsafe { self.device.queue_submit(self.queue, &submit, fence) }
                .map_err(|r| VkError::call("vkQueueSubmit", r))?;
            fault::check("vkWaitForFences")?;
            // SAFETY: `fence` belongs to this device.
            unsafe { self.device.wait_for_fences(&[fence], true, u64::MAX) }
                .map_err(|r| VkError::call("vkWaitForFences", r))
        });
        if result.is_err() {
            // Whatever was submitted must be finished before its resources go away.
            // SAFETY: the device is live.
            let _ = unsafe { self.device.device_wait_idle() };
        }
        // SAFETY: the fence is no longer in use: waited for, or never submitted.
        unsafe { self.device.destroy_fence(fence, None) };
        result
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: every resource wrapper holds an `Arc<Context>`, so none is
        // alive here; waiting makes sure the device has finished with them.
        let _ = unsafe { self.device.device_wait_idle() };
        // SAFETY: dropped exactly once, here, before the device it uses.
        unsafe { ManuallyDrop::drop(&mut self.allocator) };
        // SAFETY: the pool's command buffers were all freed after use.
        unsafe { self.device.destroy_command_pool(self.command_pool, None) };
        // SAFETY: every child object of the device is destroyed.
        unsafe { self.device.destroy_device(None) };
        if let Some((du, m)) = self.messenger.take() {
            // SAFETY: the messenger belongs to this instance and is destroyed once.
            unsafe { du.destroy_debug_utils_messenger(m, None) };
        }
        // SAFETY: every child object of the instance is destroyed.
        unsafe { self.instance.destroy_instance(None) };
    }
}

/// The instance (and messenger) while the rest of the context is being made,
/// destroyed on an early return.
struct Partial {
    entry: Option<ash::Entry>,
    instance: Option<ash::Instance>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
}

type PartialParts = (
    ash::Entry,
    ash::Instance,
    Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
);

impl Partial {
    fn take(&mut self) -> PartialParts {
        (
            self.entry.take().expect("taken once"),
            self.instance.take().expect("taken once"),
            self.messenger.take(),
        )
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        if let Some((du, m)) = self.messenger.take() {
            // SAFETY: the messenger belongs to the instance below and is destroyed once.
            unsafe { du.destroy_debug_utils_messenger(m, None) };
        }
        if let Some(i) = self.instance.take() {
            // SAFETY: no device was created from this instance, or it was destroyed.
            unsafe { i.destroy_instance(None) };
        }
    }
}

/// Picks by `--device INDEX|NAME`, or the best kind of device.
pub fn choose_device(devices: &[DeviceInfo], want: Option<&str>) -> Result<DeviceInfo, VkError> {
    if devices.is_empty() {
        return Err(VkError::NoDevice);
    }
    let names = || {
        devices
            .iter()
            .map(|d| format!("{}: {}", d.index, d.name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(w) = want {
        let found = match w.parse::<usize>() {
            Ok(i) => devices.iter().find(|d| d.index == i),
            Err(_) => {
                let lw = w.to_lowercase();
                devices.iter().find(|d| d.name.to_lowercase().contains(&lw))
            }
        };
        return found.cloned().ok_or_else(|| {
            VkError::Other(format!(
                "no Vulkan device matches --device {w:?} (have {})",
                names()
            ))
        });
    }
    Ok(devices
        .iter()
        .min_by_key(|d| (device_rank(d.device_type), d.index))
        .cloned()
        .expect("not empty"))
}
