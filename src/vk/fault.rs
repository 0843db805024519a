//! Fault injection for the Vulkan error paths, so tests can make a device
//! fail on demand on any driver (lavapipe in CI included).
//!
//! `HEMI_VK_FAULT=CALL[:N]` (or [`set`] from a test) makes the `N`th (default:
//! first) call named `CALL` fail with the error a real driver would return
//! for it: `VK_ERROR_DEVICE_LOST` for `vkQueueSubmit`/`vkWaitForFences`,
//! `VK_ERROR_OUT_OF_DEVICE_MEMORY` for `vkAllocateMemory`/`vkCreateBuffer`,
//! `VK_ERROR_INITIALIZATION_FAILED` for anything else (shader modules,
//! pipelines, instance, device). Unarmed, [`check`] is one atomic load.

use super::VkError;
use ash::vk;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, Once};

struct Plan {
    call: String,
    nth: u64,
    seen: u64,
}

static ARMED: AtomicBool = AtomicBool::new(false);
static PLAN: Mutex<Option<Plan>> = Mutex::new(None);
static FROM_ENV: Once = Once::new();

fn parse(spec: &str) -> Plan {
    let (call, nth) = match spec.split_once(':') {
        Some((c, n)) => (c.to_string(), n.parse().unwrap_or(1)),
        None => (spec.to_string(), 1),
    };
    Plan {
        call,
        nth: nth.max(1),
        seen: 0,
    }
}

/// Arms (`Some("CALL[:N]")`) or disarms (`None`) the fault, replacing `HEMI_VK_FAULT`.
pub fn set(spec: Option<&str>) {
    FROM_ENV.call_once(|| {});
    let mut p = PLAN.lock().unwrap_or_else(|e| e.into_inner());
    *p = spec.map(parse);
    ARMED.store(p.is_some(), Ordering::SeqCst);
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
    FROM_ENV.call_once(|| {
        if let Ok(spec) = std::env::var("HEMI_VK_FAULT") {
            *PLAN.lock().unwrap_or_else(|e| e.into_inner()) = Some(parse(&spec));
            ARMED.store(true, Ordering::SeqCst);
        }
    });
    if !ARMED.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut guard = PLAN.lock().unwrap_or_else(|e| e.into_inner());
    let Some(p) = guard.as_mut() else {
        return Ok(());
    };
    if p.call != call {
        return Ok(());
    }
    p.seen += 1;
    if p.seen == p.nth {
        return Err(VkError::call(call, injected_result(call)));
    }
    Ok(())
}
