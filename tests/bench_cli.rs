//! `hemi bench` and `hemi export-mitsuba` end to end, on tiny sweeps.

mod common;
use common::{hemi, stderr};

use std::path::Path;

#[test]
fn a_tiny_bench_writes_csv_json_and_png_with_the_right_columns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let o = hemi(&[
        "bench",
        "--quick",
        "--width",
        "16",
        "--height",
        "12",
        "--spp-max",
        "4",
        "--seeds",
        "2",
        "--reference-spp",
        "64",
        "--rays",
        "2000",
        "--threads",
        "2",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "s to target",
        "slope",
        "M samples/s",
        "cpu/bvh/nee/power/sobol",
        "M rays/s",
        "ms/Mtri",
    ] {
        assert!(table.contains(needle), "table lacks {needle:?}:\n{table}");
    }

    // CSV: the documented columns, one row per (config, spp, seed).
    let csv = std::fs::read_to_string(dir.path().join("bench.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, hemi::bench::CSV_COLUMNS);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // naive + nee × 3 light picks = 4 configurations; spp 1, 2, 4; 2 seeds.
    assert_eq!(rows.len(), 4 * 3 * 2, "{csv}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for r in &rows {
        assert_eq!(r.len(), header.len(), "{r:?}");
        assert_eq!((r[col("width")], r[col("height")]), ("16", "12"));
        let rel: f64 = r[col("rel_mse")].parse().unwrap();
        let rmse: f64 = r[col("rmse")].parse().unwrap();
        let render: f64 = r[col("render_s")].parse().unwrap();
        assert!(rel > 0.0 && rmse > 0.0 && render > 0.0, "{r:?}");
    }
    let configs: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[col("config")]).collect();
    assert_eq!(
        configs.into_iter().collect::<Vec<_>>(),
        vec![
            "cpu/bvh/naive/sobol",
            "cpu/bvh/nee/contribution/sobol",
            "cpu/bvh/nee/power/sobol",
            "cpu/bvh/nee/uniform/sobol"
        ]
    );

    // JSON: the same runs, a summary per configuration, the ray benchmarks.
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("bench.json")).unwrap()).unwrap();
    assert_eq!(j["runs"].as_array().unwrap().len(), rows.len());
    let sums = j["summaries"].as_array().unwrap();
    assert_eq!(sums.len(), 4);
    for s in sums {
        assert_eq!(s["curve"].as_array().unwrap().len(), 3, "{s}");
        assert!(s["slope"]["slope"].as_f64().unwrap().is_finite(), "{s}");
        assert!(s["time_to_target"]["kind"].is_string(), "{s}");
        assert!(s["samples_per_s"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(j["reference"]["spp"], 64);
    assert!(j["reference"]["noise_rel_mse"].as_f64().unwrap() > 0.0);
    let rays = &j["rays"]["backends"][0];
    for k in ["camera", "bounce", "shadow"] {
        assert!(
            rays[k]["rays_per_second"].as_f64().unwrap() > 0.0,
            "{k}: {rays}"
        );
    }
    assert!(j["rays"]["builds"][1]["ms_per_mtri"].as_f64().unwrap() > 0.0);

    // PNG: a real image.
    let png = image::open(dir.path().join("bench.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1600, 720));
    let (w, h, _) = hemi::image_io::read_exr(&dir.path().join("reference.exr")).unwrap();
    assert_eq!((w, h), (16, 12));
}

#[test]
fn ray_benchmarks_run_on_every_traversal_the_sweep_uses() {
    // Both Vulkan traversals and the samplers as configurations of their own;
    // the ray benchmark then traces its batches on each traversal, and the
    // fractions hit agree with each other (the same rays, the same geometry).
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let o = hemi(&[
        "bench",
        "--width",
        "16",
        "--height",
        "12",
        "--spp-max",
        "1",
        "--seeds",
        "1",
        "--reference-spp",
        "4",
        "--rays",
        "3000",
        "--estimator",
        "nee",
        "--light-pick",
        "power",
        "--backend",
        "cpu,vulkan",
        "--accel",
        "bvh,rayquery",
        "--sampler",
        "sobol,independent",
        "--json",
        "--out",
        &out,
    ]);
    if !o.status.success() && std::env::var_os("CI").is_none() && stderr(&o).contains("Vulkan") {
        println!("skipped: no Vulkan device here: {}", stderr(&o));
        return;
    }
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let configs: Vec<&str> = j["summaries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["config"].as_str().unwrap())
        .collect();
    for c in [
        "cpu/bvh/nee/power/sobol",
        "cpu/bvh/nee/power/independent",
        "vulkan/bvh/nee/power/sobol",
        "vulkan/rayquery/nee/power/independent",
    ] {
        assert!(configs.contains(&c), "{c} missing from {configs:?}");
    }
    let rays = j["rays"]["backends"].as_array().unwrap();
    let names: Vec<&str> = rays
        .iter()
        .map(|r| r["backend"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["cpu", "vulkan-bvh", "vulkan-rayquery"]);
    for k in ["camera", "bounce", "shadow"] {
        let cpu = rays[0][k]["hit_fraction"].as_f64().unwrap();
        for r in rays {
            assert!(r[k]["rays_per_second"].as_f64().unwrap() > 0.0, "{k}: {r}");
            let f = r[k]["hit_fraction"].as_f64().unwrap();
            // Ray query on lavapipe is not watertight (docs/stress.md): allow 2 %.
            assert!(
                (f - cpu).abs() <= 0.02,
                "{k}: {} hits {f}, cpu {cpu}",
                r["backend"]
            );
        }
    }
}

#[test]
fn a_reference_file_is_used_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let refpath = dir.path().join("ref.exr");
    let r = refpath.to_str().unwrap();
    let o = hemi(&[
        "render", "--width", "8", "--height", "8", "--spp", "16", "-o", r,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("b").display().to_string();
    let bench = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "--spp-max",
            "2",
            "--seeds",
            "1",
            "--no-rays",
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        hemi(&args)
    };
    let o = bench(&["--width", "8", "--height", "8", "--reference", r, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["reference"]["source"]
        .as_str()
        .unwrap()
        .ends_with("ref.exr"));
    assert!(j["rays"].is_null());
    // A reference of another size, or none at all, is a clean error.
    let o = bench(&["--width", "9", "--height", "8", "--reference", r]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("8x8"), "{}", stderr(&o));
    let missing = dir.path().join("none.exr").display().to_string();
    let o = bench(&["--width", "8", "--height", "8", "--reference", &missing]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("none.exr"), "{}", stderr(&o));
}

fn ply_counts(path: &Path) -> (usize, usize) {
    let data = std::fs::read(path).unwrap();
    let end = data.windows(11).position(|w| w == b"end_header\n").unwrap();
    let header = String::from_utf8_lossy(&data[..end]);
    let count = |el: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {el} ")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (v, f) = (count("vertex"), count("face"));
    // 5 floats per vertex, 1 + 3·4 bytes per face.
    assert_eq!(data.len() - end - 11, v * 20 + f * 13, "{}", path.display());
    (v, f)
}

/// The PLY's vertex positions (x, y, z of each 20-byte vertex).
fn ply_positions(path: &Path) -> Vec<[f32; 3]> {
    let (v, _) = ply_counts(path);
    let data = std::fs::read(path).unwrap();
    let start = data.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let f = |at: usize| f32::from_le_bytes(data[at..at + 4].try_into().unwrap());
    (0..v)
        .map(|i| [0, 1, 2].map(|k| f(start + 20 * i + 4 * k)))
        .collect()
}

/// The export is the scene scaled by a power of two to 64–128 units (so
/// Mitsuba's absolute ray offsets stay negligible): every exported vertex is
/// a scene vertex times that power exactly, and the camera moves with it.
#[test]
fn export_mitsuba_scales_the_scene_exactly_by_a_power_of_two() {
    use hemi::bench::mitsuba::{export, export_scale, ExportOptions, MitsubaSampler};
    for size in [1e-3f32, 0.108, 1.0, 64.0, 100.0, 555.0, 3e7] {
        let s = export_scale(size);
        assert_eq!(s.to_bits() & 0x007f_ffff, 0, "{s} is not a power of two");
        assert!((64.0..128.0).contains(&(size * s)), "{size} · {s}");
    }
    let toycar = common::gltf::sample("ToyCar/glTF/ToyCar.gltf");
    let scene = hemi::scene::load(toycar.to_str().unwrap(), &Default::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = ExportOptions {
        width: 32,
        height: 32,
        spp: 1,
        max_depth: 5,
        sky: Some([1.0; 3]),
        sampler: MitsubaSampler::Independent,
    };
    let summary = export(&scene, dir.path(), &opts).unwrap();
    // ToyCar is about 0.1 units across: scaled by 2^10.
    assert_eq!(summary.scale, 1024.0);
    let scaled: std::collections::HashSet<[u32; 3]> = scene
        .positions
        .iter()
        .map(|p| p.map(|c| (c * summary.scale).to_bits()))
        .collect();
    let mut checked = 0;
    for m in ["m0.ply", "m1.ply", "m2.ply"] {
        for p in ply_positions(&dir.path().join("meshes").join(m)) {
            assert!(scaled.contains(&p.map(f32::to_bits)), "{m}: {p:?}");
            checked += 1;
        }
    }
    assert!(checked > 1000);
    let xml = std::fs::read_to_string(&summary.xml).unwrap();
    let key = r#"<lookat origin=""#;
    let at = xml.find(key).unwrap() + key.len();
    let origin: Vec<f32> = xml[at..]
        .split('"')
        .next()
        .unwrap()
        .split(", ")
        .map(|c| c.parse().unwrap())
        .collect();
    assert_eq!(origin, (scene.camera.origin * summary.scale).to_array());
}

#[test]
fn export_mitsuba_writes_twosided_bsdfs_one_sided_emitters_and_the_camera() {
    let dir = tempfile::tempdir().unwrap();
    let o = hemi(&[
        "export-mitsuba",
        "builtin:cornell-multilight",
        dir.path().to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "64",
        "--max-depth",
        "7",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let xml = std::fs::read_to_string(dir.path().join("scene.xml")).unwrap();
    for needle in [
        r#"<rfilter type="box"/>"#,
        r#"<string name="fov_axis" value="y"/>"#,
        r#"<default name="max_depth" value="7"/>"#,
        r#"<integer name="rr_depth" value="3"/>"#,
        r#"<default name="resx" value="96"/>"#,
        r#"<integrator type="path">"#,
        "<lookat ",
    ] {
        assert!(xml.contains(needle), "no {needle} in\n{xml}");
    }
    // Every BSDF is two-sided; 5 lights, one of them double-sided (a back-facing twin).
    assert_eq!(
        xml.matches(r#"<bsdf type="diffuse">"#).count(),
        xml.matches(r#"type="twosided""#).count()
    );
    assert_eq!(xml.matches(r#"<emitter type="area">"#).count(), 6, "{xml}");
    assert!(
        !xml.contains(r#"type="constant""#),
        "a scene with emitters has no sky"
    );
    // The Cornell box's fov: 2·atan(12.5/35) in degrees.
    let fov = 2.0 * (12.5f64 / 35.0).atan().to_degrees();
    let key = r#"<float name="fov" value=""#;
    let at = xml.find(key).unwrap() + key.len();
    let written: f64 = xml[at..].split('"').next().unwrap().parse().unwrap();
    assert!((written - fov).abs() < 1e-4, "fov {written} vs {fov}");
    // All 40 triangles are in the meshes (+ 2 for the back twin).
    let mut faces = 0;
    for e in std::fs::read_dir(dir.path().join("meshes")).unwrap() {
        faces += ply_counts(&e.unwrap().path()).1;
    }
    assert_eq!(faces, 40 + 2);

    // --sky becomes a constant emitter.
    let d2 = tempfile::tempdir().unwrap();
    let o = hemi(&[
        "export-mitsuba",
        "builtin:cornell",
        d2.path().to_str().unwrap(),
        "--sky",
        "0.5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let xml = std::fs::read_to_string(d2.path().join("scene.xml")).unwrap();
    assert!(
        xml.contains(r#"<emitter type="constant"><rgb name="radiance" value="5e-1, 5e-1, 5e-1"/>"#),
        "{xml}"
    );
}
