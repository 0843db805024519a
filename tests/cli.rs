//! The `hemi` binary end to end: outputs, JSON, and clean failures (a non-zero
//! exit, one message naming the file and the problem, no panic, no output file).

mod common;
use common::{hemi, stderr};

use std::path::Path;
use std::process::{Command, Output};

fn assert_clean_failure(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "expected failure, got success: {err}");
    assert_eq!(
        o.status.code(),
        Some(1),
        "exit code (a panic exits 101): {err}"
    );
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "message should mention {n:?}: {err}");
    }
}

#[test]
fn renders_the_default_scene_to_every_format_with_a_json_report() {
    let dir = tempfile::tempdir().unwrap();
    let outs: Vec<String> = ["png", "exr", "hdr", "pfm"]
        .iter()
        .map(|e| dir.path().join(format!("c.{e}")).display().to_string())
        .collect();
    let mut args = vec![
        "render", "--spp", "4", "--width", "48", "--height", "32", "--json",
    ];
    for o in &outs {
        args.extend(["-o", o.as_str()]);
    }
    let o = hemi(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("stdout is one JSON object");
    assert_eq!(j["backend"], "cpu");
    assert_eq!(j["width"], 48);
    assert_eq!(j["height"], 32);
    assert_eq!(j["spp"], 4);
    assert_eq!(j["scene"], "builtin:cornell");
    assert!(j["triangles"].as_u64().unwrap() > 30);
    assert_eq!(j["lights"], 2);
    assert!(j["rays"]["total"].as_u64().unwrap() >= 48 * 32 * 4);
    assert_eq!(j["rays"]["camera"].as_u64().unwrap(), 48 * 32 * 4);
    assert!(j["rays"]["per_second"].as_f64().unwrap() > 0.0);
    assert!(j["bvh"]["nodes"].as_u64().is_some());
    for k in ["load", "bvh_build", "prepare", "render"] {
        assert!(j["seconds"][k].as_f64().is_some(), "seconds.{k}");
    }
    // Only the four images: no temp files left behind.
    assert_eq!(
        common::files_in(dir.path()),
        vec!["c.exr", "c.hdr", "c.pfm", "c.png"]
    );
    #[cfg(unix)]
    for o in &outs {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(o).unwrap().permissions().mode() & 0o777;
        assert_eq!(
            mode, 0o644,
            "{o}: an image must be readable like any file, not 0600 like its temp file"
        );
    }
    let png = image::open(&outs[0]).unwrap();
    assert_eq!((png.width(), png.height()), (48, 32));
    let exr = image::open(&outs[1]).unwrap().into_rgb32f();
    let (w, h, pfm) = hemi::image_io::read_pfm(Path::new(&outs[3])).unwrap();
    assert_eq!((w, h), (48, 32));
    // EXR and PFM hold the same linear values.
    for (i, p) in exr.pixels().enumerate() {
        for (e, f) in p.0.iter().zip(pfm[i]) {
            assert!((e - f).abs() <= 1e-6 * f.abs().max(1.0));
        }
    }
}

#[test]
fn bad_output_paths_fail_before_rendering() {
    let dir = tempfile::tempdir().unwrap();
    let bad_ext = dir.path().join("x.bmp").display().to_string();
    let o = hemi(&["render", "--spp", "1", "-o", &bad_ext]);
    assert_clean_failure(&o, &["x.bmp", "extension"]);
    let missing = dir.path().join("no/such/dir/x.png").display().to_string();
    let o = hemi(&["render", "--spp", "1", "-o", &missing]);
    assert_clean_failure(&o, &["x.png", "does not exist"]);
    assert!(
        common::files_in(dir.path()).is_empty(),
        "{:?}",
        common::files_in(dir.path())
    );
}

#[test]
fn bad_scenes_and_flags_fail_cleanly_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.png").display().to_string();
    let missing = dir.path().join("nothing.gltf").display().to_string();
    assert_clean_failure(&hemi(&["render", &missing, "-o", &out]), &["nothing.gltf"]);
    let junk = dir.path().join("junk.gltf");
    std::fs::write(&junk, b"{ not json").unwrap();
    assert_clean_failure(
        &hemi(&["render", junk.to_str().unwrap(), "-o", &out]),
        &["junk.gltf"],
    );
    assert_clean_failure(
        &hemi(&["render", "builtin:nope", "-o", &out]),
        &["builtin:nope", "unknown"],
    );
    assert_clean_failure(&hemi(&["render", "--spp", "0", "-o", &out]), &["spp"]);
    assert_clean_failure(
        &hemi(&[
            "render", "--width", "100000", "--height", "100000", "-o", &out,
        ]),
        &["too large"],
    );
    // A Vulkan device that is asked for and not there: tests/vulkan_faults.rs.
    assert_clean_failure(
        &hemi(&[
            "render",
            "--backend",
            "vulkan",
            "--device",
            "no-such-gpu",
            "-o",
            &out,
        ]),
        &["no-such-gpu"],
    );
    // clap rejects malformed numbers with its own exit code 2.
    let o = hemi(&["render", "--time-limit", "NaN", "-o", &out]);
    assert!(!o.status.success() && !stderr(&o).contains("panicked"));
    let o = hemi(&["render", "--sky", "1,-2,3", "-o", &out]);
    assert!(!o.status.success() && !stderr(&o).contains("panicked"));
    assert!(
        common::files_in(dir.path())
            .iter()
            .all(|f| f == "junk.gltf"),
        "{:?}",
        common::files_in(dir.path())
    );
}

#[test]
fn time_limit_reports_the_samples_done() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.pfm").display().to_string();
    let o = hemi(&[
        "render",
        "--time-limit",
        "0.5",
        "--width",
        "32",
        "--height",
        "32",
        "--json",
        "-o",
        &out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["spp"].as_u64().unwrap() >= 1);
    assert_eq!(j["stop_reason"], "time_limit");
}

#[test]
fn info_lists_devices_or_says_there_is_no_loader() {
    let o = hemi(&["info"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(
        text.contains("ray query") || text.contains("no Vulkan loader"),
        "{text}"
    );
}

#[test]
fn integrate_reproduces_the_reference_values() {
    let o = hemi(&["integrate", "--json", "--runs", "50"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let eq3 = j["functions"]["eq3"]["reference"].as_f64().unwrap();
    assert!((eq3 - 3.12970).abs() < 5e-6, "{eq3}");
    assert!(!j["rows"].as_array().unwrap().is_empty());
}

#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    // `hemi integrate --json | head -c 1`: the reader goes away mid-output.
    let mut child = Command::new(env!("CARGO_BIN_EXE_hemi"))
        .args(["integrate", "--json", "--runs", "20"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "status {:?}: {err}", out.status);
}

#[test]
fn explain_and_json_say_which_code_paths_were_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.exr").display().to_string();
    let args = [
        "render",
        "builtin:furnace",
        "--sky",
        "1,1,1",
        "--spp",
        "2",
        "--width",
        "16",
        "--height",
        "16",
        "--explain",
        "--json",
        "-o",
        &out,
    ];
    let o = hemi(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    for needle in ["scene features:", "closed: yes", "code paths:"] {
        assert!(err.contains(needle), "--explain lacks {needle:?}: {err}");
    }
    for s in hemi::specialize::Skip::ALL {
        assert!(
            err.contains(s.name()),
            "--explain lacks {}: {err}",
            s.name()
        );
    }
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let skips = j["specialization"]["skips"].as_array().unwrap();
    assert_eq!(skips.len(), hemi::specialize::Skip::ALL.len());
    let used = |name: &str| {
        skips
            .iter()
            .find(|k| k["skip"] == name)
            .map(|k| k["used"].as_bool().unwrap())
    };
    // A closed furnace: the sky is skipped; its emitters need NEE and the CDF.
    assert_eq!(used("sky"), Some(true));
    assert_eq!(used("nee"), Some(false));
    assert_eq!(used("light-cdf"), Some(false));
    assert_eq!(j["specialization"]["features"]["closed"], true);

    // --skips none: the general kernel.
    let mut none = args.to_vec();
    none.extend(["--skips", "none"]);
    let o = hemi(&none);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["specialization"]["skips"]
        .as_array()
        .unwrap()
        .iter()
        .all(|k| k["used"] == false));

    // A usage error (clap's exit code 2), naming the bad skip and the good ones.
    let o = hemi(&["render", "--skips", "sky,warp", "-o", &out]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("warp") && err.contains("light-cdf"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
