//! Vulkan failures: each injected fault (device lost, out of device memory,
//! shader module and pipeline creation failure) gives a clear error naming the
//! call, leaks nothing (the validation layer stays silent at device
//! destruction), and `--backend auto` falls back to the CPU saying why. A
//! machine without any Vulkan driver gets a clear error from `--backend
//! vulkan` and a CPU render from `--backend auto`.
//!
//! The library test is one `#[test]`, because the fault plan is process-wide.

mod common;
use common::hemi_with as hemi;

use hemi::accum::Accumulator;
use hemi::cpu::kernel::KernelParams;
use hemi::render::{NoProgress, PreparedScene};
use hemi::scene::builtin;
use hemi::vk::{fault, Context, ContextOptions, VulkanRenderer};

fn have_device() -> bool {
    fault::set(None);
    match Context::new(&ContextOptions::default()) {
        Ok(_) => true,
        Err(e) => {
            let msg = format!("SKIPPED: no usable Vulkan device: {e}");
            assert!(
                std::env::var_os("CI").is_none(),
                "{msg} (CI must have lavapipe)"
            );
            eprintln!("{msg}");
            false
        }
    }
}

fn try_render(ps: &PreparedScene) -> Result<(), hemi::vk::VkError> {
    let ctx = Context::new(&ContextOptions {
        device: None,
        validation: true,
        ..Default::default()
    })?;
    let log = ctx.validation_log();
    let result = (|| {
        let mut r = VulkanRenderer::new(&ctx, ps, false)?;
        // One sample per dispatch: four submissions, whatever the timing.
        r.max_batch = 1;
        let kp = KernelParams {
            width: 16,
            height: 16,
            seed: 0,
            max_depth: 8,
            estimator: hemi::cpu::kernel::Estimator::Nee,
            light_pick: hemi::lights::LightPick::Power,
            sky: None,
            sampler: hemi::sampling::Sampler::Sobol,
            spec: hemi::specialize::Specialization::GENERAL,
        };
        let mut acc = Accumulator::new(16, 16);
        let s = hemi::render::RenderSettings {
            spp: 4,
            ..Default::default()
        };
        r.render(ps, &kp, &mut acc, &s, &mut NoProgress).map(|_| ())
    })();
    drop(ctx);
    let messages = log.messages();
    assert!(
        messages.is_empty(),
        "validation after {result:?}:\n{}",
        messages.join("\n")
    );
    result
}

#[test]
fn injected_faults_fail_cleanly_and_leak_nothing() {
    if !have_device() {
        return;
    }
    let ps = PreparedScene::new(builtin::cornell_box());
    for (spec, call, result) in [
        ("vkQueueSubmit", "vkQueueSubmit", "ERROR_DEVICE_LOST"),
        ("vkQueueSubmit:3", "vkQueueSubmit", "ERROR_DEVICE_LOST"),
        ("vkWaitForFences:2", "vkWaitForFences", "ERROR_DEVICE_LOST"),
        (
            "vkAllocateMemory:5",
            "vkAllocateMemory",
            "ERROR_OUT_OF_DEVICE_MEMORY",
        ),
        (
            "vkCreateBuffer:2",
            "vkCreateBuffer",
            "ERROR_OUT_OF_DEVICE_MEMORY",
        ),
        (
            "vkCreateShaderModule",
            "vkCreateShaderModule",
            "ERROR_INITIALIZATION_FAILED",
        ),
        (
            "vkCreateComputePipelines",
            "vkCreateComputePipelines",
            "ERROR_INITIALIZATION_FAILED",
        ),
        (
            "vkCreateDevice",
            "vkCreateDevice",
            "ERROR_INITIALIZATION_FAILED",
        ),
    ] {
        fault::set(Some(spec));
        let err = try_render(&ps).expect_err(spec).to_string();
        println!("{spec}: {err}");
        assert!(err.contains(call) && err.contains(result), "{spec}: {err}");
    }
    fault::set(None);
    try_render(&ps).expect("without a fault the same render works");
}

/// Loader variables that hide every driver, old and new spelling.
const NO_DRIVER: &[(&str, &str)] = &[
    ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
    ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
];

#[test]
fn without_a_driver_vulkan_fails_clearly_and_auto_uses_the_cpu() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("a.pfm");
    let o = out.to_str().expect("utf-8 path");
    let args = [
        "render", "--width", "8", "--height", "8", "--spp", "2", "-o", o,
    ];
    let r = hemi(&[&args[..], &["--backend", "vulkan"]].concat(), NO_DRIVER);
    let stderr = String::from_utf8_lossy(&r.stderr);
    println!("vulkan: {stderr}");
    assert!(!r.status.success());
    assert!(
        stderr.contains("Vulkan") && stderr.contains("no Vulkan device"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "no output after a failed render");
    let r = hemi(&[&args[..], &["--backend", "auto"]].concat(), NO_DRIVER);
    let stderr = String::from_utf8_lossy(&r.stderr);
    println!("auto: {stderr}");
    assert!(r.status.success(), "{stderr}");
    assert!(stderr.contains("using the CPU because"), "{stderr}");
    assert!(out.exists());
}

#[test]
fn a_device_lost_midway_gives_a_clear_error_or_a_cpu_fallback() {
    if !have_device() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("a.pfm");
    let o = out.to_str().expect("utf-8 path");
    let args = [
        "render", "--width", "8", "--height", "8", "--spp", "2", "-o", o,
    ];
    let fault = [("HEMI_VK_FAULT", "vkQueueSubmit")];
    let r = hemi(&[&args[..], &["--backend", "vulkan"]].concat(), &fault);
    let stderr = String::from_utf8_lossy(&r.stderr);
    println!("vulkan: {stderr}");
    assert!(!r.status.success());
    assert!(
        stderr.contains("ERROR_DEVICE_LOST") && stderr.contains("device was lost"),
        "{stderr}"
    );
    assert!(!out.exists());
    // With --device, auto uses that device even where it is lavapipe.
    let r = hemi(
        &[&args[..], &["--backend", "auto", "--device", "0"]].concat(),
        &fault,
    );
    let stderr = String::from_utf8_lossy(&r.stderr);
    println!("auto: {stderr}");
    assert!(r.status.success(), "{stderr}");
    assert!(stderr.contains("using the CPU because") && stderr.contains("ERROR_DEVICE_LOST"));
    assert!(out.exists());
}
