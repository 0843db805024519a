//! Bounded, deterministic fuzzing of the bytes → scene path, in process:
//! mutants of the sample models go through [`hemi::scene::gltf::load_bytes`],
//! which must return `Ok` or `Err` and never panic; a scene it accepts must
//! hold its invariants, and some of them are rendered (1 spp, 4 × 4) to check
//! that the BVH and the kernel take what the loader lets through.
//!
//! Mutations: random bytes, "interesting" integers and floats (0, -1, 2³¹,
//! 2³²-1, NaN, ∞ …) at random offsets, truncation, duplicated and deleted
//! ranges, and, inside the JSON (of a `.gltf`, or of a `.glb`'s JSON chunk,
//! whose container is rebuilt with the right lengths), a number replaced by an
//! interesting one, so the mutants get past the parser to the accessors.
//! A `.glb`'s BIN chunk is also mutated alone, container intact.
//!
//! By default each seed gets a fixed number of mutants (about 15 s in all
//! on one core of the development machine, so `make test` stays short);
//! `HEMI_FUZZ_SECONDS=N` instead runs for N seconds, cycling over the seeds
//! with fresh random streams. A failing input is saved under the test's tmp
//! folder and named in the failure.

mod common;

use common::gltf::sample;
use hemi::limits::MemoryBudget;
use hemi::render::{render, NoProgress, PreparedScene, RenderSettings};
use hemi::scene::gltf::load_bytes;
use hemi::scene::LoadOptions;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Small models (under 64 KB with their resources, all loading in
/// milliseconds) that between them have: GLB and external and embedded
/// buffers, indexed and non-indexed, strips and fans, sparse accessors,
/// interleaving, quantized attributes, instancing, cameras, several scenes,
/// textures with samplers and transforms, vertex colours, two UV sets, a
/// required extension, emissive materials, and a mirroring node.
const SEEDS: &[&str] = &[
    "Box/glTF-Binary/Box.glb",
    "Box/glTF/Box.gltf",
    "Box/glTF-Embedded/Box.gltf",
    "Box/glTF-Draco/Box.gltf",
    "BoxInterleaved/glTF/BoxInterleaved.gltf",
    "BoxTextured/glTF-Embedded/BoxTextured.gltf",
    "Triangle/glTF-Embedded/Triangle.gltf",
    "TriangleWithoutIndices/glTF-Embedded/TriangleWithoutIndices.gltf",
    "SimpleMeshes/glTF/SimpleMeshes.gltf",
    "SimpleSparseAccessor/glTF-Embedded/SimpleSparseAccessor.gltf",
    "SimpleInstancing/glTF/SimpleInstancing.gltf",
    "MeshPrimitiveModes/glTF/MeshPrimitiveModes.gltf",
    "MultipleScenes/glTF/MultipleScenes.gltf",
    "Cameras/glTF/Cameras.gltf",
    "AnimatedMorphCube/glTF-Quantized/AnimatedMorphCube.gltf",
    "TextureTransformTest/glTF/TextureTransformTest.gltf",
    "Unicode❤♻Test/glTF-Binary/Unicode❤♻Test.glb",
    "EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb",
    "VertexColorTest/glTF-Binary/VertexColorTest.glb",
    "MultiUVTest/glTF-Binary/MultiUVTest.glb",
    "TextureSettingsTest/glTF-Binary/TextureSettingsTest.glb",
    "OrientationTest/glTF-Binary/OrientationTest.glb",
    "NegativeScaleTest/glTF-Binary/NegativeScaleTest.glb",
];

/// Mutants per seed by default: 23 seeds × 300 = 6900 loads, the ~15 s above.
const DEFAULT_PER_SEED: u64 = 300;

/// One in this many accepted mutants is also rendered: a render of even a
/// tiny image costs about as much as a load, and the accepted mutants mostly
/// differ in ways (names, colours) that do not change the geometry.
const RENDER_EVERY: u64 = 8;

/// SplitMix64: a tiny, well-mixed generator, deterministic per stream.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const INTERESTING_U32: &[u32] = &[
    0,
    1,
    2,
    3,
    0x7F,
    0x80,
    0xFF,
    0x100,
    0x7FFF,
    0x8000,
    0xFFFF,
    0x1_0000,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFE,
    0xFFFF_FFFF,
    0x7FC0_0000, // f32 NaN
    0x7F80_0000, // f32 +inf
    0xFF80_0000, // f32 -inf
    0x7F7F_FFFF, // f32 max
    0x0000_0001, // f32 smallest subnormal
];

const INTERESTING_NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "3",
    "4",
    "5123",
    "5126",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "9007199254740993",
    "18446744073709551615",
    "18446744073709551616",
    "1e308",
    "1e400",
    "-1e400",
    "0.5",
    "-0.0",
    "1e-45",
    "3.4e38",
];

/// Splits a GLB into its JSON chunk and the rest (BIN and other chunks).
fn glb_parts(glb: &[u8]) -> Option<(Vec<u8>, Vec<u8>)> {
    let len = u32::from_le_bytes(glb.get(12..16)?.try_into().ok()?) as usize;
    let json = glb.get(20..20 + len)?.to_vec();
    let rest = glb.get(20 + len..)?.to_vec();
    Some((json, rest))
}

/// A GLB with `json` as its JSON chunk (padded with spaces) and `rest` after it.
fn glb_with(json: &[u8], rest: &[u8]) -> Vec<u8> {
    let mut json = json.to_vec();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + rest.len();
    let mut out = b"glTF".to_vec();
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(rest);
    out
}

/// Replaces one numeric token of JSON text with an interesting number.
fn mutate_json_number(json: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut spans = Vec::new();
    let mut i = 0;
    let mut in_string = false;
    while i < json.len() {
        let b = json[i];
        if in_string {
            if b == b'\\' {
                i += 1;
            } else if b == b'"' {
                in_string = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        if b == b'-' || b.is_ascii_digit() {
            let start = i;
            while i < json.len()
                && matches!(json[i], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E')
            {
                i += 1;
            }
            spans.push((start, i));
            continue;
        }
        i += 1;
    }
    if spans.is_empty() {
        return json.to_vec();
    }
    let (s, e) = spans[rng.below(spans.len())];
    let with = INTERESTING_NUMBERS[rng.below(INTERESTING_NUMBERS.len())];
    let mut out = json[..s].to_vec();
    out.extend_from_slice(with.as_bytes());
    out.extend_from_slice(&json[e..]);
    out
}

fn mutate_bytes(bytes: &mut Vec<u8>, rng: &mut Rng) {
    if bytes.is_empty() {
        bytes.push(rng.next() as u8);
        return;
    }
    match rng.below(5) {
        0 => {
            for _ in 0..1 + rng.below(4) {
                let at = rng.below(bytes.len());
                bytes[at] = rng.next() as u8;
            }
        }
        1 => {
            let v = INTERESTING_U32[rng.below(INTERESTING_U32.len())].to_le_bytes();
            let width = [1, 2, 4][rng.below(3)];
            let at = rng.below(bytes.len());
            for (k, b) in v.iter().take(width).enumerate() {
                if let Some(slot) = bytes.get_mut(at + k) {
                    *slot = *b;
                }
            }
        }
        2 => bytes.truncate(rng.below(bytes.len())),
        3 => {
            let a = rng.below(bytes.len());
            let n = 1 + rng.below(64.min(bytes.len() - a));
            let chunk = bytes[a..a + n].to_vec();
            let at = rng.below(bytes.len());
            bytes.splice(at..at, chunk);
        }
        _ => {
            let a = rng.below(bytes.len());
            let n = 1 + rng.below(64.min(bytes.len() - a));
            bytes.drain(a..a + n);
        }
    }
}

/// One mutant of `seed` (`glb`: whether it is a GLB container).
fn mutant(seed: &[u8], glb: bool, rng: &mut Rng) -> Vec<u8> {
    let parts = if glb { glb_parts(seed) } else { None };
    match (rng.below(3), parts) {
        // A number in the JSON: the mutant still parses, most of the time.
        (0, None) => mutate_json_number(seed, rng),
        (0, Some((json, rest))) => glb_with(&mutate_json_number(&json, rng), &rest),
        // The binary chunk alone, the container left intact.
        (1, Some((json, mut rest))) if rest.len() > 8 => {
            let mut bin = rest.split_off(8);
            mutate_bytes(&mut bin, rng);
            let mut header = rest;
            header[..4].copy_from_slice(&(bin.len() as u32).to_le_bytes());
            header.extend_from_slice(&bin);
            glb_with(&json, &header)
        }
        _ => {
            let mut b = seed.to_vec();
            mutate_bytes(&mut b, rng);
            b
        }
    }
}

fn opts() -> LoadOptions {
    LoadOptions {
        // A mutant of a seed under 64 KB has no business needing more; this
        // turns an allocation blow-up the loader failed to bound into an
        // error (and a blow-up that bypasses the budget into a visible OOM).
        memory_budget: Some(MemoryBudget::given(1 << 30)),
        ..LoadOptions::default()
    }
}

fn save_failure(name: &str, iter: u64, bytes: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(format!("{}-{iter}", name.replace(['/', ' '], "_")));
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Loads (and maybe renders) one mutant; `Err` describes a failure.
fn check_one(path: &Path, bytes: &[u8], render_it: bool) -> Result<bool, String> {
    let loaded = catch_unwind(AssertUnwindSafe(|| load_bytes(bytes, path, &opts())))
        .map_err(|_| "load_bytes panicked".to_string())?;
    let Ok(scene) = loaded else {
        return Ok(false);
    };
    scene
        .validate()
        .map_err(|e| format!("accepted scene is invalid: {e}"))?;
    if scene.triangle_count() == 0 {
        return Err("accepted scene has no triangles".into());
    }
    for t in 0..scene.triangle_count() {
        if scene.triangle(t).iter().any(|v| !v.is_finite()) {
            return Err(format!("accepted triangle {t} is not finite"));
        }
    }
    if !(scene.camera.origin.is_finite() && scene.camera.yfov > 0.0) {
        return Err("accepted scene has a bad camera".into());
    }
    if render_it {
        let settings = RenderSettings {
            width: 4,
            height: 4,
            spp: 1,
            max_depth: 4,
            threads: Some(1),
            ..RenderSettings::default()
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            let ps = PreparedScene::new(scene);
            render(&ps, &settings, &mut NoProgress).map(|(acc, _)| acc.mean())
        }))
        .map_err(|_| "rendering an accepted scene panicked".to_string())?;
        let px = r.map_err(|e| format!("render failed: {e}"))?;
        if px.iter().flatten().any(|v| !v.is_finite() || *v < 0.0) {
            return Err("render of an accepted scene is not finite and non-negative".into());
        }
    }
    Ok(true)
}

#[test]
fn mutated_sample_models_never_panic() {
    let seconds: Option<f64> = std::env::var("HEMI_FUZZ_SECONDS")
        .ok()
        .map(|s| s.parse().expect("HEMI_FUZZ_SECONDS is a number of seconds"));
    let seeds: Vec<(String, PathBuf, Vec<u8>)> = SEEDS
        .iter()
        .map(|rel| {
            let p = sample(rel);
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{rel}: {e}"));
            (rel.to_string(), p, bytes)
        })
        .collect();
    let start = Instant::now();
    let deadline = seconds.map(|s| start + Duration::from_secs_f64(s));
    let (mut loads, mut accepted, mut rendered) = (0u64, 0u64, 0u64);
    let mut failures = Vec::new();
    for round in 0u64.. {
        for (si, (name, path, bytes)) in seeds.iter().enumerate() {
            // Every (round, seed) pair has its own stream, so any failure can
            // be replayed from its numbers alone.
            let mut rng = Rng((round << 32) ^ (si as u64) ^ 0x5EED);
            let glb = bytes.starts_with(b"glTF");
            let per = if deadline.is_some() {
                50
            } else {
                DEFAULT_PER_SEED
            };
            for k in 0..per {
                let m = mutant(bytes, glb, &mut rng);
                loads += 1;
                let render_it = loads % RENDER_EVERY == 0;
                match check_one(path, &m, render_it) {
                    Ok(ok) => {
                        accepted += u64::from(ok);
                        rendered += u64::from(ok && render_it);
                    }
                    Err(why) => {
                        let iter = round * 1_000_000 + k;
                        let saved = save_failure(name, iter, &m);
                        failures.push(format!(
                            "{name} round {round} mutant {k}: {why} (input: {})",
                            saved.display()
                        ));
                    }
                }
            }
        }
        match deadline {
            None => break,
            Some(d) if Instant::now() >= d => break,
            Some(_) => {}
        }
    }
    println!(
        "fuzz: {loads} mutants of {} seeds in {:.1} s: {accepted} loaded, {rendered} rendered, {} failures",
        seeds.len(),
        start.elapsed().as_secs_f64(),
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The mutants must reach past the parser: a fuzzer whose every input is
    // refused at the first byte tests nothing.
    assert!(
        accepted * 20 > loads,
        "only {accepted} of {loads} mutants loaded"
    );
}
