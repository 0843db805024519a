//! Malformed inputs, resource limits, bad flags and output problems through the
//! real `hemi` binary. Every case must end the same way: a non-zero exit, one
//! line on stderr naming the file and the problem, no panic or backtrace, no
//! output file and no temp file anywhere.
//!
//! The corpus is generated here, into a fresh folder per case, from the small
//! documents of `common::gltf` and from the sample models; the loader's own
//! tests (`gltf_loader.rs`) check the error values, these check what a user of
//! the binary sees.

mod common;
use common::{hemi_with as hemi, stderr};

use common::gltf::{buffer, data_uri, doc, embedded_doc, sample, textured_doc, TRI};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// Exit status `code`, exactly one line on stderr, an `hemi: error:` line
/// containing every needle (case-insensitive), and no sign of a panic.
fn assert_one_line_error(o: &Output, code: i32, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "exit status: {err}");
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE"] {
        assert!(!err.contains(bad), "{bad}: {err}");
    }
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one message expected, got: {err}");
    assert!(lines[0].starts_with("hemi: error: "), "{err}");
    let lower = lines[0].to_lowercase();
    for n in needles {
        assert!(
            lower.contains(&n.to_lowercase()),
            "message should mention {n:?}: {err}"
        );
    }
    assert!(
        o.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
}

/// A scene folder and an output folder, both fresh.
struct Case {
    _tmp: tempfile::TempDir,
    scene_dir: PathBuf,
    out_dir: PathBuf,
}

impl Case {
    fn new() -> Case {
        let tmp = tempfile::tempdir().unwrap();
        let scene_dir = tmp.path().join("scene");
        let out_dir = tmp.path().join("out");
        std::fs::create_dir_all(&scene_dir).unwrap();
        std::fs::create_dir_all(&out_dir).unwrap();
        Case {
            _tmp: tmp,
            scene_dir,
            out_dir,
        }
    }

    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.scene_dir.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn write_json(&self, name: &str, v: &Value) -> PathBuf {
        self.write(name, &serde_json::to_vec(v).unwrap())
    }

    fn outputs(&self) -> [String; 2] {
        ["x.png", "x.exr"].map(|f| self.out_dir.join(f).display().to_string())
    }

    /// Renders `scene` to a PNG and an EXR with `extra` flags.
    fn render(&self, scene: &Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
        let [png, exr] = self.outputs();
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "--spp",
            "1",
            "--width",
            "8",
            "--height",
            "8",
            "-o",
            &png,
            "-o",
            &exr,
        ];
        args.extend_from_slice(extra);
        hemi(&args, env)
    }

    /// The scene folder holds only `expected`; the output folder nothing.
    fn assert_nothing_written(&self, expected: &[&str]) {
        assert!(
            common::files_in(&self.out_dir).is_empty(),
            "output folder: {:?}",
            common::files_in(&self.out_dir)
        );
        let mut want: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
        want.sort();
        let mut have = Vec::new();
        walk(&self.scene_dir, &self.scene_dir, &mut have);
        have.sort();
        assert_eq!(have, want, "scene folder");
    }

    /// Renders `scene` and expects the clean failure with `needles`, plus the
    /// scene file's name; the scene folder must hold only `files` afterwards.
    fn expect_failure(&self, scene: &Path, files: &[&str], needles: &[&str]) {
        let o = self.render(scene, &[], &[]);
        let name = scene.file_name().unwrap().to_str().unwrap();
        let mut all = vec![name];
        all.extend_from_slice(needles);
        assert_one_line_error(&o, 1, &all);
        self.assert_nothing_written(files);
    }
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            walk(root, &p, out);
        } else {
            out.push(p.strip_prefix(root).unwrap().display().to_string());
        }
    }
}

fn box_glb() -> Vec<u8> {
    std::fs::read(sample("Box/glTF-Binary/Box.glb")).unwrap()
}

/// A buffer of positions (possibly non-finite) and u16 indices, embedded.
fn positions_doc(positions: &[[f32; 3]], indices: &[u16]) -> Value {
    doc(positions, indices, &data_uri(&buffer(positions, indices)))
}

// ------------------------------------------------------------ the corpus

#[test]
fn truncated_json() {
    let c = Case::new();
    let p = c.write(
        "truncated.gltf",
        br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":["#,
    );
    c.expect_failure(&p, &["truncated.gltf"], &["JSON"]);
}

#[test]
fn invalid_json() {
    let c = Case::new();
    let p = c.write("invalid.gltf", b"this is not JSON at all");
    c.expect_failure(&p, &["invalid.gltf"], &["JSON"]);
    // Valid JSON, but not a glTF document.
    let p = c.write("array.gltf", b"[1, 2, 3]");
    c.expect_failure(&p, &["invalid.gltf", "array.gltf"], &["JSON"]);
}

#[test]
fn empty_file() {
    let c = Case::new();
    let p = c.write("empty.gltf", b"");
    c.expect_failure(&p, &["empty.gltf"], &["JSON"]);
    let p = c.write("empty.glb", b"");
    c.expect_failure(&p, &["empty.gltf", "empty.glb"], &["magic"]);
}

#[test]
fn wrong_glb_magic() {
    let c = Case::new();
    let mut glb = box_glb();
    glb[..4].copy_from_slice(b"glTX");
    let p = c.write("magic.glb", &glb);
    c.expect_failure(&p, &["magic.glb"], &["magic"]);
}

#[test]
fn wrong_glb_version() {
    let c = Case::new();
    let mut glb = box_glb();
    glb[4..8].copy_from_slice(&1u32.to_le_bytes());
    let p = c.write("v1.glb", &glb);
    c.expect_failure(&p, &["v1.glb"], &["GLB version 1"]);
}

#[test]
fn wrong_glb_length() {
    let c = Case::new();
    let mut glb = box_glb();
    let claimed = glb.len() as u32 + 100;
    glb[8..12].copy_from_slice(&claimed.to_le_bytes());
    let p = c.write("long.glb", &glb);
    c.expect_failure(&p, &["long.glb"], &["truncated", &claimed.to_string()]);
}

#[test]
fn truncated_glb() {
    let c = Case::new();
    let glb = box_glb();
    let p = c.write("cut.glb", &glb[..glb.len() / 2]);
    c.expect_failure(&p, &["cut.glb"], &["truncated"]);
}

#[test]
fn glb_chunk_past_the_end() {
    let c = Case::new();
    let mut glb = box_glb();
    // The JSON chunk's length field.
    glb[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    let p = c.write("chunk.glb", &glb);
    c.expect_failure(&p, &["chunk.glb"], &["chunk", "past the end"]);
}

#[test]
fn accessor_outside_its_buffer_view() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]["count"] = json!(100);
    let p = c.write_json("accessor.gltf", &d);
    c.expect_failure(&p, &["accessor.gltf"], &["accessor 0", "runs past"]);
}

#[test]
fn buffer_view_outside_its_buffer() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["bufferViews"][0]["byteLength"] = json!(4096);
    let p = c.write_json("view.gltf", &d);
    c.expect_failure(
        &p,
        &["view.gltf"],
        &["bufferView 0", "past the end of buffer 0"],
    );
}

#[test]
fn buffer_shorter_than_its_byte_length() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["buffers"][0]["byteLength"] = json!(1000);
    let p = c.write_json("short.gltf", &d);
    c.expect_failure(&p, &["short.gltf"], &["buffer 0", "byteLength is 1000"]);
}

#[test]
fn index_out_of_range() {
    let c = Case::new();
    let p = c.write_json("index.gltf", &embedded_doc(&TRI, &[0, 1, 7]));
    c.expect_failure(&p, &["index.gltf"], &["index 7", "out of range"]);
}

#[test]
fn overflowing_counts() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]["count"] = json!(u64::MAX / 2);
    let p = c.write_json("count.gltf", &d);
    c.expect_failure(&p, &["count.gltf"], &["accessor 0"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["bufferViews"][1]["byteOffset"] = json!(u64::MAX - 2);
    let p = c.write_json("offset.gltf", &d);
    c.expect_failure(&p, &["count.gltf", "offset.gltf"], &["bufferView 1"]);

    // An accessor without a bufferView is zeros; nothing in the file bounds it.
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    d["accessors"][0]["count"] = json!(u32::MAX);
    let p = c.write_json("zeros.gltf", &d);
    c.expect_failure(
        &p,
        &["count.gltf", "offset.gltf", "zeros.gltf"],
        &["accessor 0", "too large"],
    );
}

#[test]
fn nan_positions() {
    let c = Case::new();
    let nan = [
        [f32::NAN, 0.0, 0.0],
        [1.0, f32::NAN, 0.0],
        [0.0, 1.0, f32::NAN],
    ];
    let p = c.write_json("nan.gltf", &positions_doc(&nan, &[0, 1, 2]));
    c.expect_failure(&p, &["nan.gltf"], &["no triangles", "non-finite"]);
}

#[test]
fn infinite_positions() {
    let c = Case::new();
    let inf = [
        [f32::INFINITY, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, f32::NEG_INFINITY, 0.0],
    ];
    let p = c.write_json("inf.gltf", &positions_doc(&inf, &[0, 1, 2]));
    c.expect_failure(&p, &["inf.gltf"], &["no triangles", "non-finite"]);
    // Finite corners whose edge vectors overflow f32 are just as untraceable.
    let big = [[-3e38, 0.0, 0.0], [3e38, 0.0, 0.0], [0.0, 3e38, 0.0]];
    let p = c.write_json("huge.gltf", &positions_doc(&big, &[0, 1, 2]));
    c.expect_failure(&p, &["inf.gltf", "huge.gltf"], &["degenerate"]);
}

#[test]
fn vertex_far_beyond_the_rest() {
    // Found by tests/fuzz.rs: one finite but huge coordinate framed the
    // automatic camera at infinity and rendered the sky alone. Triangles with
    // a coordinate beyond ±1e18 are now dropped as degenerate (the triangle
    // test would overflow there), with a warning; the rest renders.
    let c = Case::new();
    let pos = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1e30, 0.0, 0.0],
        [1e30, 1.0, 0.0],
        [1e30, 0.0, 1.0],
    ];
    let p = c.write_json("far.gltf", &positions_doc(&pos, &[0, 1, 2, 3, 4, 5]));
    let o = c.render(&p, &[], &[]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("beyond ±1e18") && err.contains("far.gltf"),
        "{err}"
    );
}

#[test]
fn scene_spanning_more_than_the_traceable_extent() {
    // Every coordinate is below 1e18, but the scene spans 1.8e18: refused.
    let c = Case::new();
    let (a, b) = (9e17f32, -9e17f32);
    let pos = [
        [a, 0.0, 0.0],
        [a, a, 0.0],
        [a, 0.0, a],
        [b, 0.0, 0.0],
        [b, b, 0.0],
        [b, 0.0, b],
    ];
    let p = c.write_json("wide.gltf", &positions_doc(&pos, &[0, 1, 2, 3, 4, 5]));
    c.expect_failure(&p, &["wide.gltf"], &["bounds", "too far to trace"]);
}

#[test]
fn some_nan_triangles_are_dropped_with_a_warning() {
    // Not an error: the good triangle renders, the bad one is counted.
    let c = Case::new();
    let pos = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [f32::NAN, 0.0, 0.0],
    ];
    let p = c.write_json("mixed.gltf", &positions_doc(&pos, &[0, 1, 2, 0, 1, 3]));
    let o = c.render(&p, &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("dropped 1 degenerate triangle"),
        "{}",
        stderr(&o)
    );
    assert_eq!(common::files_in(&c.out_dir), vec!["x.exr", "x.png"]);
}

#[test]
fn missing_bin() {
    let c = Case::new();
    let p = c.write_json("nobin.gltf", &doc(&TRI, &[0, 1, 2], "missing.bin"));
    c.expect_failure(
        &p,
        &["nobin.gltf"],
        &["buffer 0", "missing.bin", "no such file"],
    );
}

#[test]
fn missing_image() {
    let c = Case::new();
    let p = c.write_json("noimage.gltf", &textured_doc("gone.png"));
    c.expect_failure(
        &p,
        &["noimage.gltf"],
        &["image 0", "gone.png", "no such file"],
    );
}

#[test]
fn image_that_is_not_an_image() {
    let c = Case::new();
    c.write("notimage.png", b"this is not a PNG");
    let p = c.write_json("notimage.gltf", &textured_doc("notimage.png"));
    c.expect_failure(
        &p,
        &["notimage.gltf", "notimage.png"],
        &["notimage.png", "not a readable image"],
    );
}

#[test]
fn truncated_image() {
    let c = Case::new();
    let png = std::fs::read(sample("BoxTextured/glTF/CesiumLogoFlat.png")).unwrap();
    c.write("cut.png", &png[..png.len() / 3]);
    let p = c.write_json("cutimage.gltf", &textured_doc("cut.png"));
    c.expect_failure(&p, &["cutimage.gltf", "cut.png"], &["cut.png", "image"]);
}

#[test]
fn bad_base64_data_uri() {
    let c = Case::new();
    let d = doc(
        &TRI,
        &[0, 1, 2],
        "data:application/octet-stream;base64,@@not base64@@",
    );
    let p = c.write_json("b64.gltf", &d);
    c.expect_failure(&p, &["b64.gltf"], &["buffer 0", "base64"]);
    let d = doc(&TRI, &[0, 1, 2], "data:application/octet-stream;base64");
    let p = c.write_json("nocomma.gltf", &d);
    c.expect_failure(&p, &["b64.gltf", "nocomma.gltf"], &["malformed data URI"]);
}

#[test]
fn unsupported_required_extension() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
    d["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
    let p = c.write_json("draco.gltf", &d);
    c.expect_failure(
        &p,
        &["draco.gltf"],
        &["KHR_draco_mesh_compression", "not supported"],
    );
}

#[test]
fn nonexistent_scene_index() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["scene"] = json!(3);
    let p = c.write_json("scene3.gltf", &d);
    c.expect_failure(&p, &["scene3.gltf"], &["scene 3 does not exist"]);
}

#[test]
fn nonexistent_node_mesh_and_camera() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["scenes"][0]["nodes"] = json!([0, 9]);
    let p = c.write_json("node.gltf", &d);
    c.expect_failure(&p, &["node.gltf"], &["node 9 does not exist"]);
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["nodes"][0]["mesh"] = json!(4);
    let p = c.write_json("mesh.gltf", &d);
    c.expect_failure(&p, &["node.gltf", "mesh.gltf"], &["mesh 4 does not exist"]);
    let p = c.write_json("cam.gltf", &embedded_doc(&TRI, &[0, 1, 2]));
    let o = c.render(&p, &["--camera", "5"], &[]);
    assert_one_line_error(&o, 1, &["cam.gltf", "camera 5 does not exist"]);
    c.assert_nothing_written(&["node.gltf", "mesh.gltf", "cam.gltf"]);
}

#[test]
fn empty_scene() {
    let c = Case::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["nodes"] = json!([{"name": "no mesh"}]);
    let p = c.write_json("empty-scene.gltf", &d);
    c.expect_failure(&p, &["empty-scene.gltf"], &["no triangles to render"]);
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["scenes"] = json!([]);
    d.as_object_mut().unwrap().remove("scene");
    let p = c.write_json("no-scenes.gltf", &d);
    c.expect_failure(&p, &["empty-scene.gltf", "no-scenes.gltf"], &["no scenes"]);
}

#[test]
fn only_degenerate_triangles() {
    let c = Case::new();
    let line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    let p = c.write_json("line.gltf", &embedded_doc(&line, &[0, 1, 2, 0, 0, 1]));
    c.expect_failure(&p, &["line.gltf"], &["no triangles", "all 2", "degenerate"]);
}

#[test]
fn missing_scene_file() {
    let c = Case::new();
    let p = c.scene_dir.join("nothing.gltf");
    c.expect_failure(&p, &[], &["cannot read", "no such file"]);
    let o = c.render(Path::new("builtin:nope"), &[], &[]);
    assert_one_line_error(&o, 1, &["builtin:nope", "unknown"]);
}

/// A PNG whose header claims `width × height` (the CRC is right; the data is one row).
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut png = Vec::new();
    image::RgbaImage::new(1, 1)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    // Signature (8), IHDR length (4), "IHDR" (4), width, height, then 5 bytes and the CRC.
    png[16..20].copy_from_slice(&width.to_be_bytes());
    png[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = crc32(&png[12..29]);
    png[29..33].copy_from_slice(&crc.to_be_bytes());
    png
}

#[test]
fn texture_too_large_for_memory() {
    let c = Case::new();
    c.write("huge.png", &png_claiming(100_000, 100_000));
    let p = c.write_json("bigtex.gltf", &textured_doc("huge.png"));
    c.expect_failure(
        &p,
        &["bigtex.gltf", "huge.png"],
        &["huge.png", "100000x100000", "needs about", "GiB"],
    );
}

// ------------------------------------------------------------ URIs

/// `scene/sub/s.gltf` whose buffer is `uri`, with the data at `scene/data.bin`.
fn escaping_case(uri: impl FnOnce(&Case) -> String) -> (Case, PathBuf) {
    let c = Case::new();
    c.write("data.bin", &buffer(&TRI, &[0, 1, 2]));
    let uri = uri(&c);
    let p = c.write_json("sub/s.gltf", &doc(&TRI, &[0, 1, 2], &uri));
    (c, p)
}

fn assert_renders(c: &Case, o: &Output) {
    assert!(o.status.success(), "{}", stderr(o));
    assert_eq!(common::files_in(&c.out_dir), vec!["x.exr", "x.png"]);
}

#[test]
fn dot_dot_uri_needs_the_flag() {
    let (c, p) = escaping_case(|_| "../data.bin".into());
    c.expect_failure(
        &p,
        &["data.bin", "sub/s.gltf"],
        &["../data.bin", "refused", "leaves the scene's folder"],
    );
    assert_renders(&c, &c.render(&p, &["--allow-external-uris"], &[]));
}

#[test]
fn absolute_uri_needs_the_flag() {
    let (c, p) = escaping_case(|c| c.scene_dir.join("data.bin").display().to_string());
    c.expect_failure(&p, &["data.bin", "sub/s.gltf"], &["refused", "absolute"]);
    assert_renders(&c, &c.render(&p, &["--allow-external-uris"], &[]));
}

#[test]
fn file_uri_needs_the_flag() {
    let (c, p) = escaping_case(|c| format!("file://{}", c.scene_dir.join("data.bin").display()));
    c.expect_failure(&p, &["data.bin", "sub/s.gltf"], &["refused", "file:"]);
    assert_renders(&c, &c.render(&p, &["--allow-external-uris"], &[]));
}

#[test]
fn network_uris_are_always_refused() {
    for uri in [
        "https://example.com/data.bin",
        "http://127.0.0.1/data.bin",
        "ftp://example.com/data.bin",
    ] {
        let c = Case::new();
        let p = c.write_json("net.gltf", &doc(&TRI, &[0, 1, 2], uri));
        let scheme = uri.split(':').next().unwrap();
        for extra in [&[][..], &["--allow-external-uris"][..]] {
            let o = c.render(&p, extra, &[]);
            assert_one_line_error(
                &o,
                1,
                &["net.gltf", uri, &format!("does not fetch {scheme}:")],
            );
            c.assert_nothing_written(&["net.gltf"]);
        }
    }
}

// ------------------------------------------------------------ resource limits

#[test]
fn image_size_limit_says_what_it_needs() {
    let c = Case::new();
    let [png, _] = c.outputs();
    let o = hemi(
        &[
            "render", "--width", "100000", "--height", "100000", "-o", &png,
        ],
        &[],
    );
    assert_one_line_error(
        &o,
        1,
        &["100000x100000", "too large", "GiB", "96 bytes per pixel"],
    );
    c.assert_nothing_written(&[]);
}

#[test]
fn render_larger_than_free_memory_is_refused_before_loading() {
    let c = Case::new();
    let [png, _] = c.outputs();
    // 512 × 512 × 96 bytes = 24 MiB of sample buffers against a 1 MiB budget.
    let o = hemi(&["render", "-o", &png], &[("HEMI_MEMORY_LIMIT", "1M")]);
    assert_one_line_error(
        &o,
        1,
        &["512x512", "24.0 MiB", "1.0 MiB", "HEMI_MEMORY_LIMIT"],
    );
    // The scene is not even read: a missing file gives the same memory error.
    let missing = c.scene_dir.join("missing.gltf").display().to_string();
    let o = hemi(
        &["render", &missing, "-o", &png],
        &[("HEMI_MEMORY_LIMIT", "1M")],
    );
    assert_one_line_error(&o, 1, &["512x512", "HEMI_MEMORY_LIMIT"]);
    c.assert_nothing_written(&[]);
}

#[test]
fn scene_larger_than_free_memory_is_refused_while_loading() {
    let c = Case::new();
    // 64 triangles over 192 vertices: 64 × 48 + 192 × 144 bytes = 30 KiB to
    // decode (see limits.rs), against the 16 KiB budget less the 8 × 8 image's 6 KiB.
    let mut pos = Vec::new();
    for i in 0..64 {
        let x = i as f32;
        pos.extend([[x, 0.0, 0.0], [x + 1.0, 0.0, 0.0], [x, 1.0, 0.0]]);
    }
    let idx: Vec<u16> = (0..pos.len() as u16).collect();
    let p = c.write_json("many.gltf", &positions_doc(&pos, &idx));
    let o = c.render(&p, &[], &[("HEMI_MEMORY_LIMIT", "16K")]);
    assert_one_line_error(
        &o,
        1,
        &[
            "many.gltf",
            "64 triangles",
            "needs about",
            "10.0 KiB",
            "HEMI_MEMORY_LIMIT",
        ],
    );
    c.assert_nothing_written(&["many.gltf"]);
    // With the machine's own memory it renders.
    assert_renders(&c, &c.render(&p, &[], &[]));
}

#[test]
fn many_primitives_sharing_one_accessor_are_refused_before_decoding() {
    // A 1 MB file whose 20000 primitives each read the same 300-triangle
    // accessor: 6·10⁶ triangles over 1.8·10⁷ vertices, about 5 GiB by the
    // estimate. The count is checked before each primitive is decoded, so the
    // budget stops it after a few hundred.
    let c = Case::new();
    let mut pos = Vec::new();
    for i in 0..300 {
        let x = i as f32;
        pos.extend([[x, 0.0, 0.0], [x + 1.0, 0.0, 0.0], [x, 1.0, 0.0]]);
    }
    let idx: Vec<u16> = (0..pos.len() as u16).collect();
    let mut d = doc(&pos, &idx, "b.bin");
    c.write("b.bin", &buffer(&pos, &idx));
    let prim = d["meshes"][0]["primitives"][0].clone();
    d["meshes"][0]["primitives"] = Value::Array(vec![prim; 20_000]);
    let p = c.write_json("bomb.gltf", &d);
    let o = c.render(&p, &[], &[("HEMI_MEMORY_LIMIT", "256M")]);
    assert_one_line_error(
        &o,
        1,
        &["bomb.gltf", "triangles", "needs about", "HEMI_MEMORY_LIMIT"],
    );
    c.assert_nothing_written(&["bomb.gltf", "b.bin"]);
}

#[test]
fn malformed_memory_limit_is_an_error() {
    let c = Case::new();
    let [png, _] = c.outputs();
    let o = hemi(&["render", "-o", &png], &[("HEMI_MEMORY_LIMIT", "lots")]);
    assert_one_line_error(&o, 1, &["HEMI_MEMORY_LIMIT", "lots", "not a size"]);
    c.assert_nothing_written(&[]);
}

#[test]
fn bad_numeric_flags_fail_in_validation() {
    let c = Case::new();
    let [png, _] = c.outputs();
    for (flags, needles) in [
        (&["--spp", "0"][..], &["--spp", "at least 1"][..]),
        (&["--width", "0"], &["width", "at least 1"]),
        (&["--height", "0"], &["height", "at least 1"]),
        (&["--max-depth", "0"], &["--max-depth", "at least 1"]),
        (&["--threads", "0"], &["--threads", "at least 1"]),
    ] {
        let mut args = vec!["render", "-o", &png];
        args.extend_from_slice(flags);
        assert_one_line_error(&hemi(&args, &[]), 1, needles);
    }
    c.assert_nothing_written(&[]);
}

#[test]
fn negative_nan_and_infinite_flags_are_rejected_by_the_parser() {
    // clap's own errors: exit status 2, the flag and the value named, then a
    // usage hint (so more than one line).
    let c = Case::new();
    let [png, _] = c.outputs();
    for (flags, needles) in [
        (&["--spp", "-1"][..], &["-1"][..]),
        (&["--width", "-5"], &["-5"]),
        (&["--seed", "-3"], &["-3"]),
        (&["--spp", "NaN"], &["--spp", "NaN"]),
        (&["--time-limit", "NaN"], &["--time-limit", "positive"]),
        (&["--time-limit", "-2"], &["-2"]),
        (&["--time-limit", "0"], &["--time-limit", "positive"]),
        (&["--time-limit", "inf"], &["--time-limit", "positive"]),
        (&["--exposure", "NaN"], &["--exposure", "finite"]),
        (&["--exposure", "inf"], &["--exposure", "finite"]),
        (&["--sky", "1,nan,1"], &["--sky", "finite"]),
        (&["--sky", "1,-2,3"], &["--sky", "non-negative"]),
        (&["--sky", "inf"], &["--sky"]),
    ] {
        let mut args = vec!["render", "-o", &png];
        args.extend_from_slice(flags);
        let o = hemi(&args, &[]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{flags:?}: should mention {n:?}: {err}");
        }
    }
    c.assert_nothing_written(&[]);
}

// ------------------------------------------------------------ outputs

/// A render long enough that a check made after it would be noticed: a
/// 20-second budget against the few seconds these checks may take.
fn long_render(out: &str) -> Output {
    hemi(
        &[
            "render",
            "--time-limit",
            "20",
            "--width",
            "8",
            "--height",
            "8",
            "-o",
            out,
        ],
        &[],
    )
}

fn assert_fast_failure(out: &str, needles: &[&str]) {
    let start = Instant::now();
    let o = long_render(out);
    assert_one_line_error(&o, 1, needles);
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "the problem was found after rendering ({:?})",
        start.elapsed()
    );
}

#[test]
fn unknown_output_extension() {
    let c = Case::new();
    for name in ["x.bmp", "x", "x.png.tmp"] {
        let out = c.out_dir.join(name).display().to_string();
        assert_fast_failure(&out, &[name, "unknown image extension"]);
    }
    c.assert_nothing_written(&[]);
}

#[test]
fn missing_output_folder() {
    let c = Case::new();
    let out = c.out_dir.join("no/such/x.png").display().to_string();
    assert_fast_failure(&out, &["x.png", "does not exist"]);
    c.assert_nothing_written(&[]);
}

#[test]
fn output_path_is_a_folder_or_under_a_file() {
    let c = Case::new();
    let dir = c.out_dir.join("d.png");
    std::fs::create_dir(&dir).unwrap();
    assert_fast_failure(dir.to_str().unwrap(), &["d.png", "is a folder"]);
    let file = c.out_dir.join("f");
    std::fs::write(&file, b"x").unwrap();
    let under = file.join("x.png").display().to_string();
    assert_fast_failure(&under, &["x.png", "is not a folder"]);
    assert_eq!(common::files_in(&c.out_dir), vec!["d.png", "f"]);
}

/// A tmpfs mounted on a fresh folder, unmounted on drop. `None` (with the
/// reason printed) where mounting is not possible; under CI (`CI=true`, which
/// runs as root) that is a failure instead, so the test cannot pass silently.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(options: &str) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let r = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(dir.path())
            .output();
        let why = match r {
            Ok(o) if o.status.success() => return Some(Tmpfs { dir }),
            Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_string(),
            Err(e) => format!("cannot run mount: {e}"),
        };
        let msg = format!("cannot mount a tmpfs ({options}): {why}");
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{msg} (CI runs as root, so this must work there)");
        }
        eprintln!("SKIPPED: {msg}; run as root to test this");
        None
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

#[test]
fn unwritable_output_folder() {
    // As root, permission bits do not stop a write; a read-only mount does.
    let Some(fs) = Tmpfs::mount("ro,size=64k") else {
        return;
    };
    let out = fs.path().join("x.png").display().to_string();
    assert_fast_failure(&out, &["x.png", "cannot write in", "read-only"]);
    assert!(common::files_in(fs.path()).is_empty());
}

/// A failure after rendering: progress lines may precede the one error line.
fn assert_error_after_render(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let errors: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("hemi: error: "))
        .collect();
    assert_eq!(errors.len(), 1, "{err}");
    let others = err.lines().filter(|l| !l.starts_with("hemi: error: "));
    for l in others {
        assert!(
            l.contains(" spp after "),
            "only progress lines besides the error: {err}"
        );
    }
    for n in needles {
        assert!(
            errors[0].to_lowercase().contains(&n.to_lowercase()),
            "{n:?}: {err}"
        );
    }
}

#[test]
fn full_disk_leaves_no_partial_file() {
    let Some(fs) = Tmpfs::mount("size=64k") else {
        return;
    };
    // An earlier, complete image at the target must survive the failed write.
    let target = fs.path().join("x.pfm");
    std::fs::write(&target, b"old image").unwrap();
    let out = target.display().to_string();
    // 128 × 128 × 12 bytes = 192 KiB of PFM into 64 KiB.
    let o = hemi(
        &[
            "render", "--spp", "1", "--width", "128", "--height", "128", "-o", &out,
        ],
        &[],
    );
    assert_error_after_render(&o, &["x.pfm", "write failed", "no space left"]);
    assert_eq!(
        common::files_in(fs.path()),
        vec!["x.pfm"],
        "no temp file left"
    );
    assert_eq!(std::fs::read(&target).unwrap(), b"old image");

    // One image that fits and one that does not: the first is complete, the
    // second absent.
    std::fs::remove_file(&target).unwrap();
    let small = fs.path().join("small.png").display().to_string();
    let o = hemi(
        &[
            "render", "--spp", "1", "--width", "128", "--height", "128", "-o", &small, "-o", &out,
        ],
        &[],
    );
    assert_error_after_render(&o, &["x.pfm", "no space left"]);
    assert_eq!(common::files_in(fs.path()), vec!["small.png"]);
    let png = image::open(&small).expect("the PNG that fitted is complete");
    assert_eq!((png.width(), png.height()), (128, 128));
}
