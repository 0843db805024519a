//! `hemi export-mitsuba`: the loaded [`Scene`] as a Mitsuba 3 scene, made to
//! converge to the same image as hemi, and the peer process that renders it
//! for `hemi bench --peer mitsuba` (`scripts/mitsuba_render.py`).
//!
//! Conventions, each matched on purpose (the z-test in `tests/mitsuba_peer.rs`
//! checks the result):
//!
//! * Meshes: one binary little-endian PLY per material (positions, the UV set
//!   the material's textures use, with `KHR_texture_transform` baked into the
//!   UVs), `face_normals` on, since hemi shades with the geometric normal.
//! * Reflection: hemi's surfaces reflect on both faces, Mitsuba's `diffuse` on
//!   its front only, so every BSDF is `twosided(diffuse)`. Reflectance is the
//!   base colour factor, or (if textured) the factor × texture baked into a
//!   linear float EXR `bitmap` with the sampler's filter and wrap mode.
//! * Emission: Mitsuba's `area` emitter emits from the front (counter-clockwise)
//!   face only, as hemi's single-sided emitters do. A double-sided hemi emitter
//!   gets a second, back-facing copy of its mesh (reversed winding) moved a hair
//!   (1e-5 of the scene's size) behind the front one, with the same BSDF.
//! * Camera: `perspective` with `fov_axis = y` and hemi's vertical field of
//!   view, placed with `lookat` from hemi's camera frame (glTF: looks down −Z,
//!   +Y up); the aspect follows the film, as in hemi. The near clip is
//!   1e-6 of the scene's size (hemi has none).
//! * Film: `hdrfilm`, RGB, float32, `box` reconstruction filter (hemi jitters
//!   each sample uniformly over its own pixel; so does Mitsuba with a box).
//! * Integrator: `path`, `max_depth` = hemi's (both count path segments) and
//!   `rr_depth = 3` = hemi's [`RR_START_BOUNCE`] (Russian roulette may stop a
//!   path after its third surface in both; Mitsuba caps survival at 0.95,
//!   hemi at 1, which changes the noise, not the mean).
//! * Sky: hemi's `--sky` (or its default white sky when the scene has no
//!   emitters) becomes a `constant` emitter.
//! * Scale: the whole scene (meshes, camera, clip planes) is written scaled
//!   by the power of two [`export_scale`] that brings its size to 64–128
//!   units; a power of two scales every coordinate exactly, and radiance does
//!   not depend on units, so the image is the same. Mitsuba offsets every
//!   ray it spawns by `(1 + max|p|)·8.9e-5` along the normal, an absolute
//!   offset for coordinates below 1: in ToyCar's 0.1-unit scene that is
//!   1/1000 of the scene, and light leaked through every crease. Measured
//!   (`max_depth 2`, 128², four seeds × 1024 spp each side): Mitsuba's image
//!   mean +0.373 % ± 0.004 % above hemi's at the scene's own size, −0.002 %
//!   ± 0.004 % scaled by 100 (hemi's offsets scale with the geometry, so its
//!   image does not change with the units; `tests/stress.rs` checks that).
//!
//! What is not exported: vertex colours (`COLOR_0`, a warning) and different
//! UV transforms for the base colour and emissive textures of one material
//! (the base colour's wins, with a warning).

use crate::cpu::kernel::RR_START_BOUNCE;
use crate::scene::{Scene, Texture, TextureRef, WrapMode};
use glam::Vec2;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// What the exported scene renders by default (each is also a Mitsuba
/// `<default>` parameter, so the driver can override it: `spp`, `resx`, `resy`, `max_depth`).
#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub max_depth: u32,
    /// The sky actually rendered (after hemi's default rule), `None` for black.
    pub sky: Option<[f32; 3]>,
    pub sampler: MitsubaSampler,
}

/// Mitsuba 3's sampler plugins. `independent` is plain Monte Carlo, like
/// hemi's `--sampler independent`; `ldsampler` (Kollig and Keller's scrambled
/// (0,2)-sequence, padded per pair of dimensions) is the closest to hemi's
/// default `sobol`, so the fair comparisons are those two pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MitsubaSampler {
    #[default]
    Independent,
    Stratified,
    Multijitter,
    Orthogonal,
    Ldsampler,
}

impl MitsubaSampler {
    pub const fn name(self) -> &'static str {
        match self {
            MitsubaSampler::Independent => "independent",
            MitsubaSampler::Stratified => "stratified",
            MitsubaSampler::Multijitter => "multijitter",
            MitsubaSampler::Orthogonal => "orthogonal",
            MitsubaSampler::Ldsampler => "ldsampler",
        }
    }
}

/// The power of two the exported scene is scaled by: the one that brings a
/// scene of size (bounding-box diagonal) `size` to `[64, 128)` units, as
/// far as `2^±100` goes (see the module docs).
pub fn export_scale(size: f32) -> f32 {
    let k = (64.0 / size as f64).log2().ceil();
    let k = if k.is_finite() {
        k.clamp(-100.0, 100.0)
    } else {
        0.0
    };
    2f64.powi(k as i32) as f32
}

/// What was written.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExportSummary {
    pub xml: PathBuf,
    /// The exported coordinates are hemi's × this ([`export_scale`]).
    pub scale: f32,
    pub meshes: usize,
    pub textures: usize,
    pub emitters: usize,
    pub triangles: usize,
    pub warnings: Vec<String>,
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn v3s(v: glam::Vec3) -> String {
    format!("{:e}, {:e}, {:e}", v.x, v.y, v.z)
}

fn rgb(c: [f32; 3]) -> String {
    format!("{:e}, {:e}, {:e}", c[0], c[1], c[2])
}

/// Writes a binary PLY of the given triangles (already reindexed).
fn write_ply(
    path: &Path,
    positions: &[[f32; 3]],
    uvs: &[[f32; 2]],
    faces: &[[u32; 3]],
) -> anyhow::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment written by hemi export-mitsuba\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float u\nproperty float v\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        positions.len(),
        faces.len()
    )?;
    for (p, uv) in positions.iter().zip(uvs) {
        for c in p.iter().chain(uv.iter()) {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    for f in faces {
        w.write_all(&[3u8])?;
        for i in f {
            w.write_all(&(*i as i32).to_le_bytes())?;
        }
    }
    w.flush()?;
    Ok(())
}

/// Writes `factor × texture` (RGB, linear) as a float EXR, clamped to `[0, 1]` when `clamp`.
fn write_texture(path: &Path, t: &Texture, factor: [f32; 3], clamp: bool) -> anyhow::Result<()> {
    let px: Vec<[f32; 3]> = t
        .texels
        .to_linear()
        .iter()
        .map(|x| {
            let v = [x[0] * factor[0], x[1] * factor[1], x[2] * factor[2]];
            if clamp {
                v.map(|c| c.clamp(0.0, 1.0))
            } else {
                v
            }
        })
        .collect();
    crate::image_io::write_image(path, t.width, t.height, &px, 0.0)?;
    Ok(())
}

fn bitmap_xml(name: &str, file: &str, t: &Texture, warnings: &mut Vec<String>) -> String {
    let wrap = |m: WrapMode| match m {
        WrapMode::Repeat => "repeat",
        WrapMode::MirroredRepeat => "mirror",
        WrapMode::ClampToEdge => "clamp",
    };
    if t.wrap_s != t.wrap_t {
        warnings.push(format!(
            "texture {}: Mitsuba has one wrap mode for both axes; used the s axis's",
            t.name
        ));
    }
    format!(
        "<texture type=\"bitmap\" name=\"{name}\">\
         <string name=\"filename\" value=\"{file}\"/>\
         <string name=\"filter_type\" value=\"{}\"/>\
         <string name=\"wrap_mode\" value=\"{}\"/>\
         <boolean name=\"raw\" value=\"true\"/></texture>",
        if t.nearest { "nearest" } else { "bilinear" },
        wrap(t.wrap_s)
    )
}

/// Writes `dir/scene.xml`, `dir/meshes/*.ply` and `dir/textures/*.exr`.
pub fn export(scene: &Scene, dir: &Path, opts: &ExportOptions) -> anyhow::Result<ExportSummary> {
    std::fs::create_dir_all(dir.join("meshes"))?;
    let mut warnings = Vec::new();
    let bounds = scene.bounds();
    let extent = bounds.diagonal().length();
    let scale = export_scale(extent);
    // Sizes and points below are in the exported (scaled) units.
    let size = (extent * scale).max(1e-6);
    let center = bounds.center() * scale;
    let cam = &scene.camera;
    let cam_origin = cam.origin * scale;
    let mut xml = String::new();
    let _ = writeln!(
        xml,
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n\
         <!-- {} exported by hemi {} (hemi export-mitsuba), coordinates scaled by {:e}; see src/bench/mitsuba.rs for the conventions. -->\n\
         <scene version=\"3.0.0\">\n\
         \x20 <default name=\"spp\" value=\"{}\"/>\n\
         \x20 <default name=\"resx\" value=\"{}\"/>\n\
         \x20 <default name=\"resy\" value=\"{}\"/>\n\
         \x20 <default name=\"max_depth\" value=\"{}\"/>\n\
         \x20 <integrator type=\"path\">\n\
         \x20   <integer name=\"max_depth\" value=\"$max_depth\"/>\n\
         \x20   <integer name=\"rr_depth\" value=\"{}\"/>\n\
         \x20 </integrator>",
        xml_escape(&scene.source),
        crate::render::VERSION,
        scale,
        opts.spp,
        opts.width,
        opts.height,
        opts.max_depth,
        RR_START_BOUNCE
    );
    let up = cam.world_from_camera.col(1);
    let forward = -cam.world_from_camera.col(2);
    // The farthest geometry from the camera bounds the far clip.
    let far = (center - cam_origin).length() + size;
    let _ = writeln!(
        xml,
        "  <sensor type=\"perspective\">\n\
         \x20   <string name=\"fov_axis\" value=\"y\"/>\n\
         \x20   <float name=\"fov\" value=\"{:e}\"/>\n\
         \x20   <float name=\"near_clip\" value=\"{:e}\"/>\n\
         \x20   <float name=\"far_clip\" value=\"{:e}\"/>\n\
         \x20   <transform name=\"to_world\">\n\
         \x20     <lookat origin=\"{}\" target=\"{}\" up=\"{}\"/>\n\
         \x20   </transform>\n\
         \x20   <sampler type=\"{}\"><integer name=\"sample_count\" value=\"$spp\"/></sampler>\n\
         \x20   <film type=\"hdrfilm\">\n\
         \x20     <integer name=\"width\" value=\"$resx\"/>\n\
         \x20     <integer name=\"height\" value=\"$resy\"/>\n\
         \x20     <string name=\"pixel_format\" value=\"rgb\"/>\n\
         \x20     <string name=\"component_format\" value=\"float32\"/>\n\
         \x20     <rfilter type=\"box\"/>\n\
         \x20   </film>\n\
         \x20 </sensor>",
        cam.yfov.to_degrees(),
        1e-6 * size,
        far * 2.0,
        v3s(cam_origin),
        v3s(cam_origin + forward),
        v3s(up),
        opts.sampler.name()
    );
    if let Some(sky) = opts.sky {
        if sky.iter().any(|&c| c > 0.0) {
            let _ = writeln!(
                xml,
                "  <emitter type=\"constant\"><rgb name=\"radiance\" value=\"{}\"/></emitter>",
                rgb(sky)
            );
        }
    }
    if scene.features.vertex_colors && scene.colors.iter().any(|c| c[..3] != [1.0; 3]) {
        warnings.push("vertex colours (COLOR_0) are not exported".into());
    }

    let mut by_material: Vec<Vec<usize>> = vec![Vec::new(); scene.materials.len()];
    for (t, &m) in scene.tri_material.iter().enumerate() {
        by_material[m as usize].push(t);
    }
    let (mut meshes, mut textures, mut emitters) = (0, 0, 0);
    for (mi, tris) in by_material.iter().enumerate() {
        if tris.is_empty() {
            continue;
        }
        let mat = &scene.materials[mi];
        // The UV set and transform of the mesh: the base colour texture's, else the emissive one's.
        let uv_ref: Option<&TextureRef> = mat
            .base_color_texture
            .as_ref()
            .or(mat.emissive_texture.as_ref().filter(|_| mat.is_emissive()));
        if let (Some(b), Some(e)) = (&mat.base_color_texture, &mat.emissive_texture) {
            if mat.is_emissive() && (b.texcoord != e.texcoord || b.uv_transform != e.uv_transform) {
                warnings.push(format!(
                    "material {}: its emissive texture uses other UVs than its base colour texture; exported with the base colour's",
                    mat.name
                ));
            }
        }
        // Reindex the vertices this material uses.
        let mut remap = std::collections::HashMap::new();
        let (mut pos, mut uvs, mut faces) = (Vec::new(), Vec::new(), Vec::new());
        for &t in tris {
            let f = scene.indices[t].map(|v| {
                *remap.entry(v).or_insert_with(|| {
                    pos.push(scene.positions[v as usize].map(|c| c * scale));
                    let uv = match uv_ref {
                        Some(r) => {
                            let src = if r.texcoord == 1 {
                                &scene.uv1
                            } else {
                                &scene.uv0
                            };
                            r.transform(Vec2::from(src[v as usize])).to_array()
                        }
                        None => scene.uv0[v as usize],
                    };
                    uvs.push(uv);
                    (pos.len() - 1) as u32
                })
            });
            faces.push(f);
        }
        let mesh_file = format!("meshes/m{mi}.ply");
        write_ply(&dir.join(&mesh_file), &pos, &uvs, &faces)?;
        meshes += 1;

        let base = [mat.base_color[0], mat.base_color[1], mat.base_color[2]];
        let reflectance = match &mat.base_color_texture {
            Some(r) => {
                std::fs::create_dir_all(dir.join("textures"))?;
                let t = &scene.textures[r.texture as usize];
                let file = format!("textures/base{mi}.exr");
                write_texture(&dir.join(&file), t, base, true)?;
                textures += 1;
                bitmap_xml("reflectance", &file, t, &mut warnings)
            }
            None => format!(
                "<rgb name=\"reflectance\" value=\"{}\"/>",
                rgb(base.map(|c| c.clamp(0.0, 1.0)))
            ),
        };
        let _ = writeln!(
            xml,
            "  <bsdf type=\"twosided\" id=\"bsdf{mi}\"><bsdf type=\"diffuse\">{reflectance}</bsdf></bsdf>"
        );
        let emitter = if mat.is_emissive() {
            let radiance = match &mat.emissive_texture {
                Some(r) => {
                    std::fs::create_dir_all(dir.join("textures"))?;
                    let t = &scene.textures[r.texture as usize];
                    let file = format!("textures/emission{mi}.exr");
                    write_texture(&dir.join(&file), t, mat.emission, false)?;
                    textures += 1;
                    bitmap_xml("radiance", &file, t, &mut warnings)
                }
                None => format!("<rgb name=\"radiance\" value=\"{}\"/>", rgb(mat.emission)),
            };
            emitters += 1;
            format!("<emitter type=\"area\">{radiance}</emitter>")
        } else {
            String::new()
        };
        let name = xml_escape(&mat.name);
        let _ = writeln!(
            xml,
            "  <shape type=\"ply\" id=\"m{mi}\"><!-- {name} -->\
             <string name=\"filename\" value=\"{mesh_file}\"/>\
             <boolean name=\"face_normals\" value=\"true\"/>\
             <ref id=\"bsdf{mi}\"/>{emitter}</shape>"
        );
        if mat.is_emissive() && mat.double_sided {
            // The back-facing twin: reversed winding, moved behind the front face.
            let eps = 1e-5 * size;
            let mut back_pos = Vec::with_capacity(faces.len() * 3);
            let mut back_uv = Vec::with_capacity(faces.len() * 3);
            let mut back_faces = Vec::with_capacity(faces.len());
            for f in &faces {
                let [a, b, c] = f.map(|i| glam::Vec3::from(pos[i as usize]));
                let n = (b - a).cross(c - a).normalize_or_zero();
                let base_i = back_pos.len() as u32;
                for &i in &[f[0], f[2], f[1]] {
                    back_pos.push((glam::Vec3::from(pos[i as usize]) - n * eps).to_array());
                    back_uv.push(uvs[i as usize]);
                }
                back_faces.push([base_i, base_i + 1, base_i + 2]);
            }
            let back_file = format!("meshes/m{mi}_back.ply");
            write_ply(&dir.join(&back_file), &back_pos, &back_uv, &back_faces)?;
            meshes += 1;
            emitters += 1;
            let _ = writeln!(
                xml,
                "  <shape type=\"ply\" id=\"m{mi}_back\"><!-- {name}, back face -->\
                 <string name=\"filename\" value=\"{back_file}\"/>\
                 <boolean name=\"face_normals\" value=\"true\"/>\
                 <ref id=\"bsdf{mi}\"/>{emitter}</shape>"
            );
        }
    }
    xml.push_str("</scene>\n");
    let xml_path = dir.join("scene.xml");
    std::fs::write(&xml_path, xml)?;
    Ok(ExportSummary {
        xml: xml_path,
        scale,
        meshes,
        textures,
        emitters,
        triangles: scene.triangle_count(),
        warnings,
    })
}

/// Where the Mitsuba driver and its Python are: `HEMI_MITSUBA_PYTHON` and
/// `HEMI_MITSUBA_SCRIPT`, else `.venv-mitsuba/bin/python` and
/// `scripts/mitsuba_render.py` in the repository hemi was built from.
pub fn locate(python: Option<&Path>) -> anyhow::Result<(PathBuf, PathBuf)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = python
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("HEMI_MITSUBA_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| root.join(".venv-mitsuba/bin/python"));
    let script = std::env::var_os("HEMI_MITSUBA_SCRIPT")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("scripts/mitsuba_render.py"));
    anyhow::ensure!(
        python.exists(),
        "no Mitsuba Python at {} (run scripts/setup-mitsuba.sh, or set HEMI_MITSUBA_PYTHON)",
        python.display()
    );
    anyhow::ensure!(script.exists(), "no Mitsuba driver at {}", script.display());
    Ok((python, script))
}

/// Timings and image of one Mitsuba render.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
pub struct PeerTimes {
    pub spp: u32,
    pub seed: u32,
    pub passes: u32,
    /// `mi.render` until the image is evaluated.
    pub wall: f64,
    /// Dr.Jit code generation + LLVM compilation inside `wall`.
    pub jit: f64,
    /// `wall − jit`.
    pub render: f64,
    pub readback: f64,
    pub kernels: u32,
    pub cache_hits: u32,
}

/// What the driver reports when it has loaded the scene.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
pub struct PeerInfo {
    pub variant: String,
    pub mitsuba: String,
    pub drjit: String,
    pub threads: u32,
    /// Seconds to import Mitsuba and Dr.Jit.
    pub import: f64,
    /// Seconds of `mi.load_file` (parsing, meshes, Mitsuba's BVH).
    pub load: f64,
}

/// A running `mitsuba_render.py --serve` with the exported scene loaded.
pub struct MitsubaPeer {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: std::io::BufReader<std::process::ChildStdout>,
    pub info: PeerInfo,
    scratch: tempfile::TempDir,
}

impl MitsubaPeer {
    /// Starts the driver on `xml` with `variant` on `threads` Dr.Jit threads (0: all cores).
    pub fn start(
        python: &Path,
        script: &Path,
        xml: &Path,
        variant: &str,
        threads: usize,
    ) -> anyhow::Result<MitsubaPeer> {
        use std::io::BufRead;
        use std::process::{Command, Stdio};
        let mut child = Command::new(python)
            .arg(script)
            .arg(xml)
            .args([
                "--serve",
                "--variant",
                variant,
                "--threads",
                &threads.to_string(),
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start {}: {e}", python.display()))?;
        let stdin = child.stdin.take().expect("piped stdin");
        let mut stdout = std::io::BufReader::new(child.stdout.take().expect("piped stdout"));
        let mut line = String::new();
        stdout.read_line(&mut line)?;
        let info: PeerInfo = serde_json::from_str(&line).map_err(|e| {
            anyhow::anyhow!("the Mitsuba driver did not start (said {line:?}: {e})")
        })?;
        Ok(MitsubaPeer {
            child,
            stdin,
            stdout,
            info,
            scratch: tempfile::tempdir()?,
        })
    }

    /// Renders `spp` samples per pixel with `seed`; returns the image and its timings.
    pub fn render(
        &mut self,
        spp: u32,
        seed: u32,
    ) -> anyhow::Result<(u32, u32, Vec<[f32; 3]>, PeerTimes)> {
        use std::io::BufRead;
        let out = self.scratch.path().join("peer.exr");
        let req = serde_json::json!({"spp": spp, "seed": seed, "out": out});
        writeln!(self.stdin, "{req}")?;
        self.stdin.flush()?;
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        let v: serde_json::Value = serde_json::from_str(&line)
            .map_err(|e| anyhow::anyhow!("the Mitsuba driver stopped (said {line:?}: {e})"))?;
        if let Some(e) = v.get("error") {
            anyhow::bail!("Mitsuba: {e}");
        }
        let times: PeerTimes = serde_json::from_value(v)?;
        let (w, h, px) = crate::image_io::read_exr(&out)?;
        Ok((w, h, px, times))
    }
}

impl Drop for MitsubaPeer {
    fn drop(&mut self) {
        // Our own child: stop it and reap it, so no process is left behind.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
