//! Every sample model either renders (a small image, through the binary, with
//! finite pixels) or fails with a clear error naming the file: never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;

fn samples() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets/gltf-samples");
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if matches!(p.extension().and_then(|e| e.to_str()), Some("gltf" | "glb")) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_sample_model_renders_or_fails_clearly() {
    let models = samples();
    assert!(
        models.len() >= 31,
        "expected the 31 sample models, found {}",
        models.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let (mut rendered, mut failed) = (0, 0);
    for (i, m) in models.iter().enumerate() {
        let out = dir.path().join(format!("{i}.pfm"));
        let o = Command::new(env!("CARGO_BIN_EXE_hemi"))
            .args([
                "render",
                m.to_str().unwrap(),
                "--spp",
                "2",
                "--width",
                "24",
                "--height",
                "16",
                "--max-depth",
                "4",
                "-o",
            ])
            .arg(&out)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{}: panic: {err}", m.display());
        let name = m.file_name().unwrap().to_string_lossy();
        if o.status.success() {
            let (w, h, px) = hemi::image_io::read_pfm(&out).unwrap();
            assert_eq!((w, h), (24, 16));
            assert!(
                px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0),
                "{name}: bad pixels"
            );
            rendered += 1;
            println!("rendered {name}");
        } else {
            assert_eq!(o.status.code(), Some(1), "{name}: {err}");
            assert!(
                err.contains(&*name) && err.contains("error"),
                "{name}: message must name the file: {err}"
            );
            assert!(!out.exists(), "{name}: failed but wrote an image");
            failed += 1;
            println!("failed {name}: {}", err.trim());
        }
    }
    println!("{rendered} rendered, {failed} failed cleanly");
    // Only the Draco-compressed box is expected to be refused (unsupported required extension).
    assert!(failed <= 1, "{failed} models failed");
}
