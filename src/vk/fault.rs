//! Fault injection for the Vulkan error paths, so tests can make a device
//! fail on demand on any driver (lavapipe in CI included).
//!
//! `HEMI_VK_FAULT=CALL[:N]` makes the `N`th (default: first) call named
//! `CALL` in this process fail with the error a real driver would return for
//! it: `VK_ERROR_DEVICE_LOST` for `vkQueueSubmit`/`vkWaitForFences`,
//! `VK_ERROR_OUT_OF_DEVICE_MEMORY` for `vkAllocateMemory`/`vkCreateBuffer`,
//! `VK_ERROR_INITIALIZATION_FAILED` for anything else (shader modules,
//! pipelines, instance, device). Without the variable [`check`] is one
//! relaxed atomic load.

use super::VkError;
use ash::vk;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

struct Plan {
    call: String,
    nth: u64,
    seen: AtomicU64,
}

fn plan() -> Option<&'static Plan> {
    static PLAN: OnceLock<Option<Plan>> = OnceLock::new();
    PLAN.get_or_init(|| {
        let spec = std::env::var("HEMI_VK_FAULT").ok()?;
        let (call, nth) = match spec.split_once(':') {
            Some((c, n)) => (c.to_string(), n.parse().unwrap_or(1)),
            None => (spec, 1),
        };
        Some(Plan {
            call,
            nth: nth.max(1),
            seen: AtomicU64::new(0),
        })
    })
    .as_ref()
}

/// The result a driver would give for a failing `call`.
pub fn injected_result(call: &str) -> vk::Result {
    match call {
        "vkQueueSubmit" | "vkWaitForFences" => vk::Result::ERROR_DEVICE_LOST,
        "vkAllocateMemory" | "vkCreateBuffer" => vk::Result::ERROR_OUT_OF_DEVICE_MEMORY,
        _ => vk::Result::ERROR_INITIALIZATION_FAILED,
    }
}

/// Call before the real `call`: `Err` when the plan says this one fails.
pub fn check(call: &'static str) -> Result<(), VkError> {
    let Some(p) = plan() else {
        return Ok(());
    };
    if p.call != call {
        return Ok(());
    }
    if p.seen.fetch_add(1, Ordering::Relaxed) + 1 == p.nth {
        return Err(VkError::call(call, injected_result(call)));
    }
    Ok(())
}
