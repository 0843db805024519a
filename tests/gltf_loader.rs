//! Integration tests for the glTF loader: the Khronos sample corpus in
//! `../shared/assets/gltf-samples` and small synthetic (often malformed) files.

use hemi::scene::{load, LoadOptions, Scene, SceneError, TextureRef, WrapMode};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

mod common;

use common::gltf::{buffer, data_uri, doc, embedded_doc, sample, textured_doc, SAMPLES, TRI};

fn load_path(p: &Path, opts: &LoadOptions) -> Result<Scene, SceneError> {
    load(p.to_str().expect("test paths are UTF-8"), opts)
}

fn load_sample(rel: &str) -> Scene {
    let p = sample(rel);
    load_path(&p, &LoadOptions::default()).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn with_camera(rel: &str, cam: &str) -> Result<Scene, SceneError> {
    let opts = LoadOptions {
        camera: Some(cam.into()),
        ..LoadOptions::default()
    };
    load_path(&sample(rel), &opts)
}

fn bounds(s: &Scene) -> ([f32; 3], [f32; 3]) {
    let b = s.bounds();
    (b.min.to_array(), b.max.to_array())
}

fn close3(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("sample folder is readable") {
        let p = entry.expect("dir entry").path();
        if p.is_dir() {
            walk(&p, out);
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("gltf") | Some("glb")
        ) {
            out.push(p);
        }
    }
}

/// Triangle counts of the flattened default scene, from INDEX.md.
const EXPECTED_TRIANGLES: &[(&str, usize)] = &[
    ("CornellBox/glTF/cornellBox.gltf", 16_732),
    (
        "EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb",
        90,
    ),
    ("EmissiveStrengthTest/glTF/EmissiveStrengthTest.gltf", 90),
    ("LightsPunctualLamp/glTF/LightsPunctualLamp.gltf", 6_000),
    (
        "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb",
        1_040_409,
    ),
    ("TransmissionTest/glTF-Binary/TransmissionTest.glb", 128_775),
    ("SheenCloth/glTF/SheenCloth.gltf", 115_200),
    ("ToyCar/glTF/ToyCar.gltf", 108_936),
    ("Triangle/glTF-Embedded/Triangle.gltf", 1),
    ("Triangle/glTF/Triangle.gltf", 1),
    (
        "TriangleWithoutIndices/glTF-Embedded/TriangleWithoutIndices.gltf",
        1,
    ),
    ("TriangleWithoutIndices/glTF/TriangleWithoutIndices.gltf", 1),
    ("Box/glTF-Binary/Box.glb", 12),
    ("Box/glTF-Embedded/Box.gltf", 12),
    ("Box/glTF/Box.gltf", 12),
    ("BoxInterleaved/glTF/BoxInterleaved.gltf", 12),
    ("BoxTextured/glTF-Embedded/BoxTextured.gltf", 12),
    ("BoxTextured/glTF/BoxTextured.gltf", 12),
    (
        "SimpleSparseAccessor/glTF-Embedded/SimpleSparseAccessor.gltf",
        12,
    ),
    ("SimpleSparseAccessor/glTF/SimpleSparseAccessor.gltf", 12),
    ("SimpleMeshes/glTF/SimpleMeshes.gltf", 2),
    ("MeshPrimitiveModes/glTF/MeshPrimitiveModes.gltf", 16),
    ("Cameras/glTF/Cameras.gltf", 2),
    ("MultipleScenes/glTF/MultipleScenes.gltf", 2),
    ("OrientationTest/glTF-Binary/OrientationTest.glb", 524),
    ("NegativeScaleTest/glTF-Binary/NegativeScaleTest.glb", 7_724),
    (
        "RecursiveSkeletons/glTF-Binary/RecursiveSkeletons.glb",
        6_384,
    ),
    ("SimpleInstancing/glTF/SimpleInstancing.gltf", 1_500),
    ("MultiUVTest/glTF-Binary/MultiUVTest.glb", 12),
    ("TextureCoordinateTest/glTF/TextureCoordinateTest.gltf", 10),
    (
        "TextureSettingsTest/glTF-Binary/TextureSettingsTest.glb",
        72,
    ),
    ("TextureTransformTest/glTF/TextureTransformTest.gltf", 24),
    (
        "AnimatedMorphCube/glTF-Quantized/AnimatedMorphCube.gltf",
        12,
    ),
    ("AnimatedMorphCube/glTF/AnimatedMorphCube.gltf", 12),
    ("VertexColorTest/glTF-Binary/VertexColorTest.glb", 36),
    ("AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb", 61),
    ("Box With Spaces/glTF/Box With Spaces.gltf", 12),
    ("Unicode❤♻Test/glTF-Binary/Unicode❤♻Test.glb", 2),
    ("Unicode❤♻Test/glTF/Unicode❤♻Test.gltf", 2),
    ("Suzanne/glTF/Suzanne.gltf", 3_936),
];

#[test]
fn corpus_loads_or_fails_cleanly() {
    let mut files = Vec::new();
    walk(Path::new(SAMPLES), &mut files);
    files.sort();
    assert!(files.len() >= 40, "found only {} sample files", files.len());
    let mut loaded = 0;
    for f in &files {
        let rel = f
            .strip_prefix(SAMPLES)
            .expect("under SAMPLES")
            .to_string_lossy()
            .replace('\\', "/");
        match load_path(f, &LoadOptions::default()) {
            Ok(s) => {
                loaded += 1;
                println!(
                    "ok   {rel}: {} triangles, {} materials, {} textures, camera '{}', warnings {:?}",
                    s.triangle_count(),
                    s.materials.len(),
                    s.textures.len(),
                    s.camera.name,
                    s.warnings
                );
                assert!(s.triangle_count() > 0, "{rel}: no triangles");
                assert!(
                    s.positions.iter().flatten().all(|v| v.is_finite()),
                    "{rel}: non-finite position"
                );
                assert!(s.camera.origin.is_finite() && s.camera.yfov > 0.0);
                if let Some(&(_, n)) = EXPECTED_TRIANGLES.iter().find(|(p, _)| *p == rel) {
                    // INDEX.md counts before degenerate triangles are dropped.
                    let dropped: usize = s
                        .warnings
                        .iter()
                        .find_map(|w| w.strip_prefix("dropped "))
                        .and_then(|w| w.split(' ').next())
                        .map_or(0, |n| n.parse().expect("count"));
                    assert_eq!(s.triangle_count() + dropped, n, "{rel}: triangle count");
                } else {
                    panic!("{rel} loaded but is not in the expected table");
                }
            }
            Err(e) => {
                println!("err  {rel}: {e}");
                assert!(!e.to_string().is_empty());
                // The only sample that must be refused is the Draco box.
                assert_eq!(rel, "Box/glTF-Draco/Box.gltf", "{rel} failed: {e}");
            }
        }
    }
    assert_eq!(loaded, files.len() - 1);
}

#[test]
fn draco_is_refused_by_name() {
    let err = load_path(&sample("Box/glTF-Draco/Box.gltf"), &LoadOptions::default())
        .expect_err("Draco is not implemented");
    assert!(
        matches!(&err, SceneError::UnsupportedExtension(n) if n == "KHR_draco_mesh_compression"),
        "{err}"
    );
    assert!(err.to_string().contains("KHR_draco_mesh_compression"));
}

#[test]
fn box_variants_agree() {
    let a = load_sample("Box/glTF/Box.gltf");
    assert_eq!(a.triangle_count(), 12);
    for other in [
        "Box/glTF-Binary/Box.glb",
        "Box/glTF-Embedded/Box.gltf",
        "BoxInterleaved/glTF/BoxInterleaved.gltf",
    ] {
        let b = load_sample(other);
        assert_eq!(b.triangle_count(), a.triangle_count(), "{other}");
        let (amin, amax) = bounds(&a);
        let (bmin, bmax) = bounds(&b);
        assert!(
            close3(amin, bmin, 1e-6) && close3(amax, bmax, 1e-6),
            "{other}"
        );
    }
    // The Box is a unit cube rotated by its root node (Y-up from Z-up).
    let (min, max) = bounds(&a);
    assert!(close3(min, [-0.5; 3], 1e-5) && close3(max, [0.5; 3], 1e-5));
    // No camera in the file: the automatic framing camera.
    assert_eq!(a.camera.name, "auto");
}

#[test]
fn triangle_without_indices_matches_indexed() {
    let a = load_sample("Triangle/glTF/Triangle.gltf");
    let b = load_sample("TriangleWithoutIndices/glTF/TriangleWithoutIndices.gltf");
    let c = load_sample("Triangle/glTF-Embedded/Triangle.gltf");
    assert_eq!(a.triangle_count(), 1);
    for s in [&b, &c] {
        assert_eq!(s.triangle_count(), 1);
        assert_eq!(s.triangle(0), a.triangle(0));
    }
    assert_eq!(
        a.triangle(0).map(|v| v.to_array()),
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    );
}

#[test]
fn sparse_accessor_substitutes_values() {
    for rel in [
        "SimpleSparseAccessor/glTF/SimpleSparseAccessor.gltf",
        "SimpleSparseAccessor/glTF-Embedded/SimpleSparseAccessor.gltf",
    ] {
        let s = load_sample(rel);
        // Base positions are a 7×2 grid with y ∈ {0, 1}; the sparse values move
        // vertices 8, 10 and 12 to y = 2, 3 and 4.
        let has = |p: [f32; 3]| s.positions.contains(&p);
        assert!(has([1.0, 2.0, 0.0]) && has([3.0, 3.0, 0.0]) && has([5.0, 4.0, 0.0]));
        assert!(!has([1.0, 1.0, 0.0]) && !has([3.0, 1.0, 0.0]) && !has([5.0, 1.0, 0.0]));
        assert!(has([2.0, 1.0, 0.0]), "unsubstituted vertex kept");
        let (_, max) = bounds(&s);
        assert_eq!(max, [6.0, 4.0, 0.0]);
    }
}

#[test]
fn primitive_modes_triangulate_and_skip_lines() {
    let s = load_sample("MeshPrimitiveModes/glTF/MeshPrimitiveModes.gltf");
    // TRIANGLES 6 indices → 2, TRIANGLE_STRIP 6 → 4, TRIANGLE_FAN 8 → 6... per INDEX: 16 total.
    assert_eq!(s.triangle_count(), 16);
    let w: Vec<&String> = s
        .warnings
        .iter()
        .filter(|w| w.contains("not triangles"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", s.warnings);
    for kind in ["POINTS 1", "LINES 1", "LINE_LOOP 1", "LINE_STRIP 1"] {
        assert!(w[0].contains(kind), "{}", w[0]);
    }
    // All the meshes lie in z = 0 facing +Z: strips and fans must keep that winding.
    for t in 0..s.triangle_count() {
        let [a, b, c] = s.triangle(t);
        assert!((b - a).cross(c - a).z > 0.0, "triangle {t} faces away");
    }
}

#[test]
fn multiple_scenes_honours_scene_index() {
    let rel = "MultipleScenes/glTF/MultipleScenes.gltf";
    let s = load_sample(rel);
    assert_eq!(s.triangle_count(), 2, "default scene is scenes[1]");

    // The same file with "scene": 0 gives the other scene's single triangle.
    let dir = tempfile::tempdir().unwrap();
    let src_dir = sample("MultipleScenes/glTF");
    let mut doc: Value = serde_json::from_slice(&std::fs::read(sample(rel)).unwrap()).unwrap();
    for b in doc["buffers"].as_array().unwrap() {
        if let Some(uri) = b["uri"].as_str() {
            if !uri.starts_with("data:") {
                std::fs::copy(src_dir.join(uri), dir.path().join(uri)).unwrap();
            }
        }
    }
    doc["scene"] = json!(0);
    let p = dir.path().join("scene0.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let s0 = load_path(&p, &LoadOptions::default()).unwrap();
    assert_eq!(s0.triangle_count(), 1);

    doc["scene"] = json!(5);
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let e = load_path(&p, &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("scene 5"), "{e}");
}

/// Groups triangles into vertex-connected components (vertices are per instance,
/// so each instanced primitive is one or more components).
fn components(s: &Scene) -> Vec<Vec<usize>> {
    let n = s.positions.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for t in &s.indices {
        let a = find(&mut parent, t[0] as usize);
        for &v in &t[1..] {
            let b = find(&mut parent, v as usize);
            parent[b] = a;
        }
    }
    let mut groups: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    for (i, t) in s.indices.iter().enumerate() {
        groups
            .entry(find(&mut parent, t[0] as usize))
            .or_default()
            .push(i);
    }
    groups.into_values().collect()
}

#[test]
fn negative_scale_keeps_outward_winding() {
    let s = load_sample("NegativeScaleTest/glTF-Binary/NegativeScaleTest.glb");
    assert_eq!(s.triangle_count(), 7_724);
    // Relative to a point inside a convex closed surface, every outward
    // counter-clockwise triangle has a positive cone volume. For each component
    // take its vertex centroid; flat parts (labels, backdrop) give ~0, so any
    // clearly negative total means a flipped instance.
    let mut positive = 0;
    for comp in components(&s) {
        let pts: Vec<glam::Vec3> = comp.iter().flat_map(|&t| s.triangle(t)).collect();
        let centre = pts.iter().copied().sum::<glam::Vec3>() / pts.len() as f32;
        let (lo, hi) = pts.iter().fold(
            (
                glam::Vec3::splat(f32::INFINITY),
                glam::Vec3::splat(f32::NEG_INFINITY),
            ),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let scale = f64::from((hi - lo).length()).powi(3);
        let mut vol = 0.0f64;
        for &t in &comp {
            let [a, b, c] = s.triangle(t).map(|v| v - centre);
            vol += f64::from(a.dot(b.cross(c)));
        }
        assert!(
            vol >= -1e-3 * scale,
            "component with inward winding: {vol} vs {scale}"
        );
        // A sphere gives 8πr³ against (2√3·r)³, about 0.6.
        if vol > 0.1 * scale {
            positive += 1;
        }
    }
    // Six mirrored/unmirrored spheres at least (and the solid test meshes).
    assert!(positive >= 6, "only {positive} closed components found");
}

#[test]
fn instancing_repeats_meshes() {
    let s = load_sample("SimpleMeshes/glTF/SimpleMeshes.gltf");
    assert_eq!(s.triangle_count(), 2);
    let (t0, t1) = (s.triangle(0), s.triangle(1));
    assert_ne!(t0, t1, "the second node has its own translation");
    assert!(close3((t1[0] - t0[0]).to_array(), [1.0, 0.0, 0.0], 1e-6));

    let s = load_sample("SimpleInstancing/glTF/SimpleInstancing.gltf");
    assert_eq!(s.triangle_count(), 125 * 12, "EXT_mesh_gpu_instancing");
}

/// Meshes that read the same accessors (as MetalRoughSpheres' 102 do) share
/// one decoded copy of them; each keeps its own material and node
/// transform, and a primitive that reads them in another mode (a strip over
/// a fan's four indices) is decoded on its own.
#[test]
fn meshes_sharing_accessors_keep_their_materials_and_modes() {
    let t = Tmp::new();
    let quad = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let mut d = embedded_doc(&quad, &[0, 1, 2, 3]);
    d["accessors"][1]["count"] = json!(3);
    d["accessors"]
        .as_array_mut()
        .unwrap()
        .push(json!({"bufferView": 1, "componentType": 5123, "count": 4, "type": "SCALAR"}));
    let prim = |material: u32, indices: u32, mode: u32| json!({"attributes": {"POSITION": 0}, "indices": indices, "material": material, "mode": mode});
    d["meshes"] = json!([
        {"primitives": [prim(0, 1, 4)]},
        {"primitives": [prim(1, 1, 4)]},
        {"primitives": [prim(1, 2, 6)]},
        {"primitives": [prim(1, 2, 5)]}
    ]);
    d["materials"] = json!([
        {"pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]}},
        {"pbrMetallicRoughness": {"baseColorFactor": [0, 1, 0, 1]}}
    ]);
    d["nodes"] = json!([
        {"mesh": 0},
        {"mesh": 1, "translation": [0, 0, 5]},
        {"mesh": 2, "translation": [0, 0, 9]},
        {"mesh": 3, "translation": [0, 0, 9]}
    ]);
    d["scenes"] = json!([{"nodes": [0, 1, 2, 3]}]);
    let s = t.load("shared.gltf", &d).unwrap();
    assert_eq!(
        s.triangle_count(),
        6,
        "two triangles, a fan and a strip of two"
    );
    let color = |tri: usize| s.materials[s.tri_material[tri] as usize].base_color;
    assert_eq!(color(0)[..3], [1.0, 0.0, 0.0]);
    assert_eq!(color(1)[..3], [0.0, 1.0, 0.0]);
    assert_eq!(s.triangle(0)[2], glam::Vec3::new(1.0, 1.0, 0.0));
    assert_eq!(s.triangle(1)[2], glam::Vec3::new(1.0, 1.0, 5.0));
    // The fan's second triangle has the first vertex; the strip's, over the
    // same accessors, has not.
    let v0 = glam::Vec3::new(0.0, 0.0, 9.0);
    assert!(s.triangle(3).contains(&v0), "{:?}", s.triangle(3));
    assert!(!s.triangle(5).contains(&v0), "{:?}", s.triangle(5));
}

#[test]
fn cameras_pick_and_select() {
    let rel = "Cameras/glTF/Cameras.gltf";
    let s = load_sample(rel);
    assert!((s.camera.yfov - 0.7).abs() < 1e-6);
    assert!(close3(s.camera.origin.to_array(), [0.5, 0.5, 3.0], 1e-6));
    // glTF cameras look down −Z: the "back" column is +Z for an unrotated node.
    assert!(close3(
        s.camera.world_from_camera.z_axis.to_array(),
        [0.0, 0.0, 1.0],
        1e-6
    ));

    let s0 = with_camera(rel, "0").unwrap();
    assert_eq!(s0.camera, s.camera);
    let e = with_camera(rel, "1").unwrap_err();
    assert!(e.to_string().contains("perspective"), "{e}");
    let e = with_camera(rel, "7").unwrap_err();
    assert!(e.to_string().contains("camera 7"), "{e}");
    let e = with_camera(rel, "nope").unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");

    let toy = "ToyCar/glTF/ToyCar.gltf";
    let c3 = with_camera(toy, "Camera003").unwrap();
    assert_eq!(c3.camera.name, "Camera003");
    let c3i = with_camera(toy, "2").unwrap();
    assert_eq!(c3i.camera, c3.camera);
    let m = c3.camera.world_from_camera;
    // Orthonormal even though the car's nodes are scaled.
    for (a, b) in [
        (m.x_axis, m.y_axis),
        (m.y_axis, m.z_axis),
        (m.x_axis, m.z_axis),
    ] {
        assert!(a.dot(b).abs() < 1e-4);
    }
    for c in [m.x_axis, m.y_axis, m.z_axis] {
        assert!((c.length() - 1.0).abs() < 1e-4);
    }
    assert!(m.determinant() > 0.0);
}

#[test]
fn cornell_box_has_light_and_camera() {
    let s = load_sample("CornellBox/glTF/cornellBox.gltf");
    assert!(s.has_emitters());
    assert!(s
        .materials
        .iter()
        .any(|m| m.emission.iter().any(|&e| e >= 10.0)));
    assert!(
        (s.camera.origin.z - 20.0).abs() < 0.05,
        "{:?}",
        s.camera.origin
    );
    assert!(s
        .warnings
        .iter()
        .any(|w| w.contains("approximated as diffuse")));
}

#[test]
fn emissive_strength_multiplies() {
    let s = load_sample("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb");
    let mut peaks: Vec<f32> = s
        .materials
        .iter()
        .filter(|m| m.is_emissive())
        .map(|m| m.emission[2])
        .collect();
    peaks.sort_by(f32::total_cmp);
    let want = [0.9, 1.8, 3.6, 7.2, 14.4];
    assert_eq!(peaks.len(), want.len(), "{peaks:?}");
    for (p, w) in peaks.iter().zip(want) {
        assert!((p - w).abs() < 1e-5, "{peaks:?}");
    }
}

#[test]
fn texture_transform_is_applied() {
    let s = load_sample("TextureTransformTest/glTF/TextureTransformTest.gltf");
    let tref = |name: &str| -> TextureRef {
        s.materials
            .iter()
            .find(|m| m.name == name)
            .and_then(|m| m.base_color_texture)
            .unwrap_or_else(|| panic!("material {name}"))
    };
    assert_eq!(
        tref("Offset U").uv_transform,
        [[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]]
    );
    assert_eq!(tref("Correct").uv_transform, TextureRef::IDENTITY);
    let scale = tref("Scale").uv_transform;
    assert!((scale[0][0] - 1.5).abs() < 1e-6 && (scale[1][1] - 1.5).abs() < 1e-6);
    let rot = tref("Rotation").uv_transform;
    assert!((rot[0][1] - std::f32::consts::FRAC_PI_8.sin()).abs() < 1e-6);
    assert!(s.features.textured);
    assert!(!s.textures.is_empty());
}

#[test]
fn multi_uv_uses_texcoord_1() {
    let s = load_sample("MultiUVTest/glTF-Binary/MultiUVTest.glb");
    assert!(s.features.uv1 && s.features.textured);
    let m = &s.materials[s.tri_material[0] as usize];
    assert_eq!(m.base_color_texture.unwrap().texcoord, 0);
    assert_eq!(m.emissive_texture.unwrap().texcoord, 1);
    assert_eq!(m.emission, [1.0; 3]);
    assert!(s.uv1.iter().any(|&uv| uv != [0.0, 0.0]));
    assert!(s.uv1.iter().zip(&s.uv0).any(|(a, b)| a != b));
}

#[test]
fn vertex_colors_and_samplers() {
    let s = load_sample("VertexColorTest/glTF-Binary/VertexColorTest.glb");
    assert!(s.features.vertex_colors);
    assert!(s.colors.iter().any(|c| c[..3] != [1.0, 1.0, 1.0]));
    assert!(s.colors.iter().flatten().all(|v| (0.0..=1.0).contains(v)));

    let s = load_sample("TextureSettingsTest/glTF-Binary/TextureSettingsTest.glb");
    let modes: Vec<(WrapMode, WrapMode)> =
        s.textures.iter().map(|t| (t.wrap_s, t.wrap_t)).collect();
    assert!(
        modes.contains(&(WrapMode::Repeat, WrapMode::ClampToEdge)),
        "{modes:?}"
    );
    assert!(
        modes.contains(&(WrapMode::MirroredRepeat, WrapMode::Repeat)),
        "{modes:?}"
    );
    assert!(s.materials.iter().any(|m| m.double_sided));
    assert!(s.materials.iter().any(|m| !m.double_sided));
}

#[test]
fn textures_decode_to_linear() {
    for rel in [
        "BoxTextured/glTF/BoxTextured.gltf",
        "BoxTextured/glTF-Embedded/BoxTextured.gltf",
        "Box With Spaces/glTF/Box With Spaces.gltf",
        "Unicode❤♻Test/glTF/Unicode❤♻Test.gltf",
        "Unicode❤♻Test/glTF-Binary/Unicode❤♻Test.glb",
    ] {
        let s = load_sample(rel);
        assert!(s.features.textured, "{rel}");
        for t in &s.textures {
            assert_eq!(t.texels.len(), (t.width * t.height) as usize, "{rel}");
            assert!(t
                .texels
                .to_linear()
                .iter()
                .flatten()
                .all(|v| (0.0..=1.0).contains(v)));
            // 8-bit PNGs keep their bytes, a quarter of the memory.
            assert!(matches!(t.texels, hemi::scene::Texels::Srgb8(_)), "{rel}");
        }
    }
    let a = load_sample("BoxTextured/glTF/BoxTextured.gltf");
    let b = load_sample("BoxTextured/glTF-Embedded/BoxTextured.gltf");
    assert_eq!(a.textures[0].texels, b.textures[0].texels);
    // The Cesium logo texture has mid-tones; sRGB decoding must darken them.
    let t = &a.textures[0];
    assert!(t
        .texels
        .to_linear()
        .iter()
        .any(|p| p[0] > 0.0 && p[0] < 0.5));
}

#[test]
fn quantized_matches_float_variant() {
    let q = load_sample("AnimatedMorphCube/glTF-Quantized/AnimatedMorphCube.gltf");
    let f = load_sample("AnimatedMorphCube/glTF/AnimatedMorphCube.gltf");
    assert_eq!(q.triangle_count(), f.triangle_count());
    let (qmin, qmax) = bounds(&q);
    let (fmin, fmax) = bounds(&f);
    let extent = (0..3).map(|i| fmax[i] - fmin[i]).fold(0.0, f32::max);
    assert!(extent > 0.0);
    assert!(close3(qmin, fmin, 1e-3 * extent), "{qmin:?} vs {fmin:?}");
    assert!(close3(qmax, fmax, 1e-3 * extent), "{qmax:?} vs {fmax:?}");
    assert!(
        q.warnings.iter().any(|w| w.contains("morph")),
        "{:?}",
        q.warnings
    );
}

// ------------------------------------------------------------ synthetic files

struct Tmp {
    dir: tempfile::TempDir,
}

impl Tmp {
    fn new() -> Tmp {
        Tmp {
            dir: tempfile::tempdir().unwrap(),
        }
    }
    fn path(&self, name: &str) -> PathBuf {
        let p = self.dir.path().join(name);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        p
    }
    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
    fn write_json(&self, name: &str, v: &Value) -> PathBuf {
        self.write(name, &serde_json::to_vec(v).unwrap())
    }
    fn load(&self, name: &str, v: &Value) -> Result<Scene, SceneError> {
        let p = self.write_json(name, v);
        load_path(&p, &LoadOptions::default())
    }
}

fn expect_err(r: Result<Scene, SceneError>, needles: &[&str]) -> SceneError {
    let e = match r {
        Ok(s) => panic!("expected an error, loaded {} triangles", s.triangle_count()),
        Err(e) => e,
    };
    let msg = e.to_string();
    for n in needles {
        assert!(msg.contains(n), "error '{msg}' should mention '{n}'");
    }
    e
}

#[test]
fn synthetic_valid_triangle_loads() {
    let t = Tmp::new();
    let s = t.load("ok.gltf", &embedded_doc(&TRI, &[0, 1, 2])).unwrap();
    assert_eq!(s.triangle_count(), 1);
    assert_eq!(s.materials.len(), 1, "the default material");
    assert_eq!(s.materials[0], hemi::scene::Material::default());
    assert_eq!(s.uv0, vec![[0.0, 0.0]; 3]);
    assert_eq!(s.colors, vec![[1.0; 4]; 3]);
    assert!(!s.features.textured && !s.features.vertex_colors && !s.features.uv1);
    assert!(s.source.ends_with("ok.gltf"));
    assert!(s.sky.is_none());
}

#[test]
fn json_with_byte_order_mark_loads() {
    let t = Tmp::new();
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend(serde_json::to_vec(&embedded_doc(&TRI, &[0, 1, 2])).unwrap());
    let p = t.write("bom.gltf", &bytes);
    assert_eq!(
        load_path(&p, &LoadOptions::default())
            .unwrap()
            .triangle_count(),
        1
    );
}

#[test]
fn truncated_json_is_an_error() {
    let t = Tmp::new();
    let p = t.write(
        "t.gltf",
        br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":["#,
    );
    expect_err(load_path(&p, &LoadOptions::default()), &["JSON"]);
}

#[test]
fn bad_glb_is_an_error() {
    let t = Tmp::new();
    let p = t.write("bad.glb", b"glTX\x02\0\0\0\x14\0\0\0\0\0\0\0\0\0\0\0");
    expect_err(load_path(&p, &LoadOptions::default()), &["magic"]);

    // A valid header whose length claims more than the file holds.
    let mut glb = b"glTF".to_vec();
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&1000u32.to_le_bytes());
    let p = t.write("short.glb", &glb);
    expect_err(load_path(&p, &LoadOptions::default()), &["truncated"]);

    // A chunk that runs past the end.
    let mut glb = b"glTF".to_vec();
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&20u32.to_le_bytes());
    glb.extend_from_slice(&u32::MAX.to_le_bytes());
    glb.extend_from_slice(&0x4E4F_534Au32.to_le_bytes());
    let p = t.write("chunk.glb", &glb);
    expect_err(load_path(&p, &LoadOptions::default()), &["chunk"]);
}

#[test]
fn glb_roundtrip_loads() {
    let t = Tmp::new();
    let bin = buffer(&TRI, &[0, 1, 2]);
    let mut d = doc(&TRI, &[0, 1, 2], "unused");
    d["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut js = serde_json::to_vec(&d).unwrap();
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let mut glb = b"glTF".to_vec();
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&((12 + 8 + js.len() + 8 + bin.len()) as u32).to_le_bytes());
    glb.extend_from_slice(&(js.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&js);
    glb.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin);
    let p = t.write("ok.glb", &glb);
    let s = load_path(&p, &LoadOptions::default()).unwrap();
    assert_eq!(s.triangle_count(), 1);
}

#[test]
fn accessor_out_of_bounds_is_an_error() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]["count"] = json!(100);
    expect_err(t.load("a.gltf", &d), &["accessor 0", "runs past"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]["count"] = json!(u64::MAX / 2);
    expect_err(t.load("b.gltf", &d), &["accessor 0"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["bufferViews"][1]["byteOffset"] = json!(u64::MAX - 2);
    expect_err(t.load("c.gltf", &d), &["bufferView 1"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][0]["byteOffset"] = json!(8);
    expect_err(t.load("d.gltf", &d), &["runs past"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(9);
    expect_err(t.load("e.gltf", &d), &["accessor 9 does not exist"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["accessors"][1]["bufferView"] = json!(4);
    expect_err(t.load("f.gltf", &d), &["bufferView 4 does not exist"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["buffers"][0]["byteLength"] = json!(1000);
    expect_err(t.load("g.gltf", &d), &["byteLength"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["nodes"][0]["mesh"] = json!(3);
    expect_err(t.load("h.gltf", &d), &["mesh 3"]);

    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["nodes"][0]["children"] = json!([0]);
    expect_err(t.load("i.gltf", &d), &["node 0"]);
}

#[test]
fn index_out_of_range_is_an_error() {
    let t = Tmp::new();
    let d = embedded_doc(&TRI, &[0, 1, 7]);
    expect_err(t.load("i.gltf", &d), &["index 7", "out of range"]);
}

#[test]
fn bad_base64_is_an_error() {
    let t = Tmp::new();
    let d = doc(
        &TRI,
        &[0, 1, 2],
        "data:application/octet-stream;base64,@@not base64@@",
    );
    expect_err(t.load("b.gltf", &d), &["buffer 0", "base64"]);
}

#[test]
fn missing_bin_is_an_error() {
    let t = Tmp::new();
    let d = doc(&TRI, &[0, 1, 2], "missing.bin");
    let e = expect_err(t.load("m.gltf", &d), &["buffer 0", "missing.bin"]);
    assert!(matches!(e, SceneError::Io(_)));
}

#[test]
fn external_bin_with_percent_encoding_loads() {
    let t = Tmp::new();
    t.write("my data ❤.bin", &buffer(&TRI, &[0, 1, 2]));
    let d = doc(&TRI, &[0, 1, 2], "my%20data%20%E2%9D%A4.bin");
    assert_eq!(t.load("x.gltf", &d).unwrap().triangle_count(), 1);
}

#[test]
fn image_that_is_not_an_image_is_an_error() {
    let t = Tmp::new();
    t.write("notimage.png", b"this is not a PNG");
    expect_err(
        t.load("n.gltf", &textured_doc("notimage.png")),
        &["notimage.png", "image"],
    );
    expect_err(t.load("m.gltf", &textured_doc("gone.png")), &["gone.png"]);
}

#[test]
fn png_texture_decodes_srgb_once() {
    let t = Tmp::new();
    let mut png = Vec::new();
    let img = image::RgbaImage::from_fn(2, 1, |x, _| {
        if x == 0 {
            image::Rgba([255, 128, 0, 128])
        } else {
            image::Rgba([0, 0, 255, 255])
        }
    });
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    t.write("tex.png", &png);
    let s = t.load("t.gltf", &textured_doc("tex.png")).unwrap();
    assert_eq!(
        s.textures.len(),
        1,
        "base colour and emissive share one texture"
    );
    let tex = &s.textures[0];
    assert_eq!((tex.width, tex.height), (2, 1));
    assert!(tex.nearest);
    assert_eq!(
        (tex.wrap_s, tex.wrap_t),
        (WrapMode::ClampToEdge, WrapMode::Repeat)
    );
    let p = tex.texels.get(0);
    assert_eq!(p[0], 1.0);
    assert!(
        (p[1] - 0.2158605).abs() < 1e-4,
        "sRGB 128 → linear 0.2159, got {}",
        p[1]
    );
    assert!((p[3] - 128.0 / 255.0).abs() < 1e-6, "alpha stays linear");
    assert_eq!(tex.texels.get(1), [0.0, 0.0, 1.0, 1.0]);
    let m = &s.materials[0];
    assert_eq!(m.base_color_texture.unwrap().texture, 0);
    assert_eq!(m.emissive_texture.unwrap().texture, 0);
    assert!(s.features.textured);

    // KHR_texture_transform's texCoord overrides the textureInfo's.
    let mut d = textured_doc("tex.png");
    d["materials"][0]["emissiveTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"texCoord": 1, "scale": [2.0, 3.0]}});
    let s = t.load("tt.gltf", &d).unwrap();
    let e = s.materials[0].emissive_texture.unwrap();
    assert_eq!(e.texcoord, 1);
    assert_eq!(e.uv_transform, [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]]);
    assert_eq!(s.materials[0].base_color_texture.unwrap().texcoord, 0);
}

#[test]
fn unsupported_required_extension_is_named() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
    d["extensionsRequired"] = json!(["EXT_meshopt_compression"]);
    let e = expect_err(t.load("x.gltf", &d), &["EXT_meshopt_compression"]);
    assert!(matches!(e, SceneError::UnsupportedExtension(_)));

    // The implemented ones are accepted.
    d["extensionsRequired"] = json!(["KHR_mesh_quantization", "KHR_texture_transform"]);
    assert!(t.load("y.gltf", &d).is_ok());
}

#[test]
fn nonexistent_scene_is_an_error() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["scene"] = json!(3);
    expect_err(t.load("s.gltf", &d), &["scene 3"]);
}

#[test]
fn uri_escaping_the_folder_needs_the_flag() {
    let t = Tmp::new();
    t.write("data.bin", &buffer(&TRI, &[0, 1, 2]));
    let d = doc(&TRI, &[0, 1, 2], "../data.bin");
    let p = t.write_json("sub/scene.gltf", &d);
    let e = expect_err(
        load_path(&p, &LoadOptions::default()),
        &["../data.bin", "folder"],
    );
    assert!(matches!(e, SceneError::Invalid(_)));
    // Percent-encoded dots are still dots.
    let p2 = t.write_json("sub/enc.gltf", &doc(&TRI, &[0, 1, 2], "%2e%2e/data.bin"));
    expect_err(load_path(&p2, &LoadOptions::default()), &["folder"]);
    // Going down and up again stays inside.
    t.write("sub/in/data.bin", &buffer(&TRI, &[0, 1, 2]));
    let p3 = t.write_json(
        "sub/inside.gltf",
        &doc(&TRI, &[0, 1, 2], "in/../in/data.bin"),
    );
    assert!(load_path(&p3, &LoadOptions::default()).is_ok());

    let allow = LoadOptions {
        allow_external_uris: true,
        ..LoadOptions::default()
    };
    assert_eq!(load_path(&p, &allow).unwrap().triangle_count(), 1);

    let abs = t.path("data.bin");
    let p4 = t.write_json(
        "sub/abs.gltf",
        &doc(&TRI, &[0, 1, 2], abs.to_str().unwrap()),
    );
    expect_err(load_path(&p4, &LoadOptions::default()), &["absolute"]);
    assert!(load_path(&p4, &allow).is_ok());
}

#[test]
fn network_uri_is_refused() {
    let t = Tmp::new();
    let d = doc(&TRI, &[0, 1, 2], "https://example.com/data.bin");
    expect_err(
        t.load("n.gltf", &d),
        &["https://example.com/data.bin", "https"],
    );
    let allow = LoadOptions {
        allow_external_uris: true,
        ..LoadOptions::default()
    };
    let p = t.write_json("n2.gltf", &d);
    expect_err(load_path(&p, &allow), &["https"]);
}

#[test]
fn no_triangles_is_empty() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["nodes"] = json!([{"name": "nothing here"}]);
    assert!(matches!(
        t.load("e.gltf", &d),
        Err(SceneError::Empty { .. })
    ));

    // Only points: skipped, so nothing is left.
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["meshes"][0]["primitives"][0]["mode"] = json!(0);
    assert!(matches!(
        t.load("p.gltf", &d),
        Err(SceneError::Empty { .. })
    ));
}

#[test]
fn only_degenerate_triangles_is_empty() {
    let t = Tmp::new();
    let line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    let d = embedded_doc(&line, &[0, 1, 2, 0, 0, 1]);
    let e = t.load("d.gltf", &d).unwrap_err();
    assert!(matches!(e, SceneError::Empty { dropped: 2 }), "{e}");
    assert!(e.to_string().contains("all 2 it had are degenerate"), "{e}");
}

/// A tetrahedron with outward counter-clockwise faces.
const TETRA: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
];
const TETRA_IDX: [u16; 12] = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];

fn assert_outward(s: &Scene) {
    let c = s
        .positions
        .iter()
        .map(|&p| glam::Vec3::from(p))
        .sum::<glam::Vec3>()
        / s.positions.len() as f32;
    for t in 0..s.triangle_count() {
        let [a, b, cc] = s.triangle(t);
        let n = (b - a).cross(cc - a);
        assert!(
            n.dot((a + b + cc) / 3.0 - c) > 0.0,
            "triangle {t} faces inward"
        );
    }
}

#[test]
fn mirrored_node_flips_winding() {
    let t = Tmp::new();
    let d = embedded_doc(&TETRA, &TETRA_IDX);
    assert_outward(&t.load("plain.gltf", &d).unwrap());
    for (i, scale) in [[-1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [2.0, -0.5, 1.0]]
        .iter()
        .enumerate()
    {
        let mut d = embedded_doc(&TETRA, &TETRA_IDX);
        d["nodes"][0]["scale"] = json!(scale);
        let s = t.load(&format!("m{i}.gltf"), &d).unwrap();
        assert_outward(&s);
    }
    // Two mirrors cancel: a mirrored parent of a mirrored child.
    let mut d = embedded_doc(&TETRA, &TETRA_IDX);
    d["nodes"] = json!([{"scale": [-1, 1, 1], "children": [1]},
                        {"matrix": [1,0,0,0, 0,-1,0,0, 0,0,1,0, 3,0,0,1], "mesh": 0}]);
    let s = t.load("mm.gltf", &d).unwrap();
    assert_outward(&s);
    assert!(
        s.positions.iter().all(|p| p[0] <= -2.0 + 1e-6),
        "parent·child order"
    );
}

#[test]
fn strips_and_fans_keep_winding() {
    let t = Tmp::new();
    // A zig-zag strip of 5 vertices in z = 0 (3 triangles) and a fan of 5 (3 triangles).
    let strip = [
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    let strip_ccw = [
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [2.0, 1.0, 0.0],
    ];
    let fan = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
    ];
    for (name, pos, mode) in [
        ("strip", strip_ccw, 5),
        ("fan", fan, 6),
        ("strip_cw", strip, 5),
    ] {
        let mut d = embedded_doc(&pos, &[0, 1, 2, 3, 4]);
        d["meshes"][0]["primitives"][0]["mode"] = json!(mode);
        let s = t.load(&format!("{name}.gltf"), &d).unwrap();
        assert_eq!(s.triangle_count(), 3, "{name}");
        let want = if name == "strip_cw" { -1.0 } else { 1.0 };
        for i in 0..3 {
            let [a, b, c] = s.triangle(i);
            assert_eq!((b - a).cross(c - a).z.signum(), want, "{name} triangle {i}");
        }
    }
}

#[test]
fn sparse_without_buffer_view_and_quantized_attributes() {
    let t = Tmp::new();
    // Buffer: i16 positions (normalized) for 3 vertices (padded to 8 bytes each),
    // then u16 sparse indices, then f32 sparse values, then u16 triangle indices.
    let mut b: Vec<u8> = Vec::new();
    for v in [[0i16, 0, 0, 0], [32767, 0, 0, 0], [-32768, 32767, 0, 0]] {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    let sparse_idx_at = b.len();
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&0u16.to_le_bytes());
    let sparse_val_at = b.len();
    for v in [0.5f32, 0.25] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let idx_at = b.len();
    for i in [0u16, 1, 2] {
        b.extend_from_slice(&i.to_le_bytes());
    }
    b.extend_from_slice(&[0, 0]);
    let d = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3"},
            {"componentType": 5126, "count": 3, "type": "VEC2",
             "sparse": {"count": 1,
                        "indices": {"bufferView": 1, "componentType": 5123},
                        "values": {"bufferView": 2}}},
            {"bufferView": 3, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 24, "byteStride": 8},
            {"buffer": 0, "byteOffset": sparse_idx_at, "byteLength": 2},
            {"buffer": 0, "byteOffset": sparse_val_at, "byteLength": 8},
            {"buffer": 0, "byteOffset": idx_at, "byteLength": 6}
        ],
        "buffers": [{"uri": data_uri(&b), "byteLength": b.len()}]
    });
    let s = t.load("q.gltf", &d).unwrap();
    assert_eq!(
        s.positions,
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 1.0, 0.0]]
    );
    assert_eq!(s.uv0, vec![[0.0, 0.0], [0.0, 0.0], [0.5, 0.25]]);

    // A sparse index past the accessor's count is an error.
    let mut bad = d.clone();
    bad["accessors"][1]["count"] = json!(2);
    bad["meshes"][0]["primitives"][0]["attributes"]
        .as_object_mut()
        .unwrap()
        .remove("TEXCOORD_0");
    bad["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = json!(1);
    expect_err(t.load("bad.gltf", &bad), &["sparse"]);
}

#[test]
fn materials_and_approximation_warning() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["meshes"][0]["primitives"] = json!([
        {"attributes": {"POSITION": 0}, "indices": 1, "material": 0},
        {"attributes": {"POSITION": 0}, "indices": 1, "material": 1},
        {"attributes": {"POSITION": 0}, "indices": 1}
    ]);
    d["materials"] = json!([
        {"name": "lamp", "emissiveFactor": [1.0, 0.5, 0.25], "doubleSided": true,
         "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}},
         "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.3, 0.4, 1.0], "metallicFactor": 0.0}},
        {"name": "shiny", "alphaMode": "BLEND",
         "extensions": {"KHR_materials_sheen": {}}}
    ]);
    let s = t.load("m.gltf", &d).unwrap();
    assert_eq!(s.materials.len(), 3);
    let lamp = s.materials.iter().find(|m| m.name == "lamp").unwrap();
    assert_eq!(lamp.emission, [4.0, 2.0, 1.0]);
    assert_eq!(lamp.base_color, [0.2, 0.3, 0.4, 1.0]);
    assert!(lamp.double_sided);
    assert!(s.materials.contains(&hemi::scene::Material::default()));
    let w: Vec<&String> = s
        .warnings
        .iter()
        .filter(|w| w.contains("approximated"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", s.warnings);
    assert!(w[0].contains("alphaMode BLEND (1 material)"), "{}", w[0]);
    assert!(
        w[0].contains("KHR_materials_sheen (1 material)"),
        "{}",
        w[0]
    );
    assert!(w[0].contains("metallic-roughness (1 material)"), "{}", w[0]);
    // Three primitives in three materials, so tri_material is per triangle.
    let mut mats = s.tri_material.clone();
    mats.sort();
    assert_eq!(mats, vec![0, 1, 2]);
}

#[test]
fn explicit_camera_in_synthetic_file() {
    let t = Tmp::new();
    let mut d = embedded_doc(&TRI, &[0, 1, 2]);
    d["scenes"][0]["nodes"] = json!([0, 1, 2]);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    d["nodes"] = json!([
        {"mesh": 0},
        {"camera": 0, "translation": [0, 0, 5], "scale": [2, 2, 2]},
        {"camera": 1, "translation": [1, 2, 3], "rotation": [0, h, 0, h]}
    ]);
    d["cameras"] = json!([
        {"type": "orthographic", "name": "ortho", "orthographic": {"xmag": 1, "ymag": 1, "zfar": 10, "znear": 0.1}},
        {"type": "perspective", "name": "side", "perspective": {"yfov": 0.5, "znear": 0.1}}
    ]);
    let s = t.load("c.gltf", &d).unwrap();
    assert_eq!(s.camera.name, "side");
    assert!(
        s.warnings.iter().any(|w| w.contains("non-perspective")),
        "{:?}",
        s.warnings
    );
    // Rotated 90° about +Y: looking down world −X, so "back" is +X.
    assert!(close3(
        s.camera.world_from_camera.z_axis.to_array(),
        [1.0, 0.0, 0.0],
        1e-5
    ));
    assert!(close3(s.camera.origin.to_array(), [1.0, 2.0, 3.0], 1e-6));
    let p = t.write_json("c2.gltf", &d);
    let opts = LoadOptions {
        camera: Some("ortho".into()),
        ..LoadOptions::default()
    };
    expect_err(load_path(&p, &opts), &["ortho", "perspective"]);
}

#[test]
fn every_truncation_of_a_glb_is_refused() {
    // Random corruption of this and 22 other sample models is tests/fuzz.rs.
    let t = Tmp::new();
    let glb = std::fs::read(sample("Box/glTF-Binary/Box.glb")).unwrap();
    let p = t.path("c.glb");
    // Every truncation of the container: header, JSON chunk and BIN chunk.
    let mut truncated_ok = 0;
    for len in 0..glb.len() {
        std::fs::write(&p, &glb[..len]).unwrap();
        if load_path(&p, &LoadOptions::default()).is_ok() {
            truncated_ok += 1;
        }
    }
    // The header's length no longer matches, so every cut is refused.
    assert_eq!(truncated_ok, 0, "truncated files loaded");
}

#[test]
fn degenerate_triangles_are_dropped_by_kind_and_tiny_ones_kept() {
    let t = Tmp::new();
    let positions = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0], // 3: the same point as 1
        [2.0, 0.0, 0.0], // 4: collinear with 0 and 1
        [f32::NAN, 0.0, 0.0],
        [f32::INFINITY, 1.0, 0.0],
        [1e19, 0.0, 1.0], // beyond MAX_COORDINATE
        [1e-20, 0.0, 0.0],
        [0.0, 1e-20, 0.0],
    ];
    let indices = [
        0, 1, 2, // good
        0, 0, 1, // repeated index
        0, 1, 3, // repeated position
        0, 1, 4, // zero area
        0, 5, 2, // NaN
        6, 1, 2, // infinity
        0, 7, 2, // out of range
        0, 8, 9, // tiny (area 5e-41) but traceable
    ];
    let s = t
        .load("degenerate.gltf", &embedded_doc(&positions, &indices))
        .unwrap();
    assert_eq!(s.triangle_count(), 2, "{:?}", s.warnings);
    let w = s
        .warnings
        .iter()
        .find(|w| w.starts_with("dropped "))
        .expect("a warning about dropped triangles");
    for part in [
        "dropped 6 degenerate",
        "2 with NaN or infinite coordinates",
        "1 with coordinates beyond",
        "2 with a repeated vertex",
        "1 of zero area",
    ] {
        assert!(w.contains(part), "'{part}' missing from: {w}");
    }
    // The tiny triangle's f32 cross product underflows; its f64 normal does not.
    let ps = hemi::render::PreparedScene::new(s);
    for n in &ps.tri_normal {
        assert!((n.length() - 1.0).abs() < 1e-6, "normal {n:?}");
    }
}
