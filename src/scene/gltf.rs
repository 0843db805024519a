//! glTF 2.0 loader: `.gltf` (external or `data:` buffers and images) and `.glb`,
//! flattened into one world-space [`Scene`].
//!
//! Use [`load`] with a path and [`LoadOptions`]; [`super::load`] calls it for every
//! path that is not `builtin:`. The default scene's node hierarchy is walked with
//! its transforms (and `EXT_mesh_gpu_instancing`), every triangle primitive is
//! emitted once per node that uses it, and every material becomes a Lambertian
//! [`Material`] with emission. What hemi cannot render exactly (metal-rough,
//! alpha modes, most `KHR_materials_*`, points and lines, morph targets, skins)
//! is approximated or skipped, with one warning per kind in [`Scene::warnings`].
//!
//! The JSON is deserialised into `gltf::json::Root` and read directly, without
//! the `gltf` crate's validation or its `Document` wrappers: the wrappers index
//! arrays unchecked (they panic on a dangling index once validation is skipped),
//! validation rejects files that are fine to render (a dangling, unused texture in
//! CornellBox, integer positions under KHR_mesh_quantization) and even panics on
//! some malformed inputs. Instead every index, offset, length and count from the
//! file is checked here, lazily, only where the scene actually uses it, and every
//! failure is a short [`SceneError`] naming the object at fault.

use super::texture::{srgb_to_linear, Texels};
use super::{Camera, LoadOptions, Material, Scene, SceneError, Texture, TextureRef, WrapMode};
use base64::engine::general_purpose::{GeneralPurpose, GeneralPurposeConfig};
use base64::engine::DecodePaddingMode;
use base64::Engine as _;
use glam::{Mat3, Mat4, Quat, Vec3};
use gltf::json;
use json::accessor::{ComponentType, Type};
use json::mesh::{Mode, Semantic};
use json::validation::Checked;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// Extensions hemi implements, so a file may list them in `extensionsRequired`.
const IMPLEMENTED: &[&str] = &[
    "KHR_mesh_quantization",
    "KHR_texture_transform",
    "KHR_materials_emissive_strength",
    "EXT_mesh_gpu_instancing",
];

/// Refuse scenes whose flattened size would exhaust memory long before rendering:
/// at 288 bytes each ([`crate::limits::SCENE_BYTES_PER_TRIANGLE`] and
/// [`crate::limits::PREPARE_BYTES_PER_TRIANGLE`]), 2·10⁸ triangles need 54 GiB, more than any machine this project runs on, and the count stays
/// far below the 2³² vertex indices and 2³¹ BVH node indices. With a memory
/// budget the budget usually refuses a scene long before this.
const MAX_TRIANGLES: usize = 200_000_000;
/// The largest extent of a scene's bounds. Squared distances and BVH surface
/// areas (up to 6·extent²) must stay finite in f32 (3.4·10³⁸): 10¹⁸ keeps them
/// below 10³⁷. In metres that is a hundred light-years; anything larger is a
/// corrupt vertex, which would otherwise frame the camera at infinity.
const MAX_EXTENT: f32 = 1e18;
/// An accessor without a bufferView is all zeros; nothing in the file bounds its
/// count, so cap what a tiny file can make us allocate.
const MAX_ZERO_FILLED: usize = 1 << 24;

/// Data URIs in the wild sometimes drop the `=` padding.
const BASE64: GeneralPurpose = GeneralPurpose::new(
    &base64::alphabet::STANDARD,
    GeneralPurposeConfig::new().with_decode_padding_mode(DecodePaddingMode::Indifferent),
);

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

fn gltf_err(msg: impl Into<String>) -> SceneError {
    SceneError::Gltf(msg.into())
}

/// Loads a `.gltf` or `.glb` file into a world-space [`Scene`].
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Scene, SceneError> {
    let bytes =
        std::fs::read(path).map_err(|e| SceneError::Io(format!("cannot read the file: {e}")))?;
    load_bytes(&bytes, path, opts)
}

/// Loads the contents of a `.gltf` or `.glb` file; `path` names it (its folder
/// resolves relative URIs; a `.glb` extension asks for the GLB magic). The fuzz
/// tests call this directly, without writing files.
pub fn load_bytes(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Scene, SceneError> {
    let glb_ext = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let (json_bytes, bin) = if bytes.starts_with(GLB_MAGIC) {
        parse_glb(bytes)?
    } else if glb_ext {
        let head = bytes.get(..4).unwrap_or(bytes);
        return Err(gltf_err(format!(
            "not a GLB file: bad magic {head:02x?} (expected \"glTF\")"
        )));
    } else {
        (bytes, None)
    };
    // The spec lets readers ignore a UTF-8 byte order mark; serde_json would reject it.
    let json_bytes = json_bytes
        .strip_prefix(b"\xEF\xBB\xBF")
        .unwrap_or(json_bytes);
    let root = json::Root::from_slice(json_bytes)
        .map_err(|e| gltf_err(format!("cannot parse the JSON: {e}")))?;
    if let Some(ext) = root
        .extensions_required
        .iter()
        .find(|e| !IMPLEMENTED.contains(&e.as_str()))
    {
        return Err(SceneError::UnsupportedExtension(ext.clone()));
    }
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut scene = Loader::new(&root, base_dir, opts, bin)?.build()?;
    scene.source = path.display().to_string();
    Ok(scene)
}

fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk.
fn parse_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), SceneError> {
    let truncated = || gltf_err("GLB header is truncated");
    let version = read_u32(bytes, 4).ok_or_else(truncated)?;
    if version != 2 {
        return Err(gltf_err(format!(
            "GLB version {version} is not supported (expected 2)"
        )));
    }
    let length = read_u32(bytes, 8).ok_or_else(truncated)? as usize;
    let data = bytes.get(..length).ok_or_else(|| {
        gltf_err(format!(
            "GLB is truncated: its header says {length} bytes, the file has {}",
            bytes.len()
        ))
    })?;
    let mut at = 12usize;
    let mut json_chunk = None;
    let mut bin = None;
    while at < data.len() {
        let chunk_len = read_u32(data, at)
            .ok_or_else(|| gltf_err(format!("GLB chunk header at byte {at} is truncated")))?;
        let kind = read_u32(data, at + 4)
            .ok_or_else(|| gltf_err(format!("GLB chunk header at byte {at} is truncated")))?;
        let start = at + 8;
        let chunk = start
            .checked_add(chunk_len as usize)
            .and_then(|end| data.get(start..end))
            .ok_or_else(|| {
                gltf_err(format!(
                    "GLB chunk at byte {at} ({chunk_len} bytes) runs past the end of the file"
                ))
            })?;
        if json_chunk.is_none() {
            if kind != CHUNK_JSON {
                return Err(gltf_err("the first GLB chunk is not JSON"));
            }
            json_chunk = Some(chunk);
        } else if kind == CHUNK_BIN && bin.is_none() {
            bin = Some(chunk);
        }
        // Unknown chunk types are to be skipped, per the GLB spec.
        at = start + chunk.len();
    }
    let json_chunk = json_chunk.ok_or_else(|| gltf_err("the GLB has no JSON chunk"))?;
    Ok((json_chunk, bin))
}

/// A triangle primitive decoded in mesh-local space, shared by every node that uses it.
struct LocalPrim {
    geom: Rc<PrimGeom>,
    material: Option<usize>,
}

/// A primitive's decoded vertices and triangles, shared by every primitive
/// that reads the same accessors the same way ([`GeomKey`]).
struct PrimGeom {
    positions: Vec<[f32; 3]>,
    uv0: Vec<[f32; 2]>,
    uv1: Vec<[f32; 2]>,
    colors: Vec<[f32; 4]>,
    tris: Vec<[u32; 3]>,
}

/// What a [`PrimGeom`] is decoded from: the mode and the accessors of
/// POSITION, TEXCOORD_0, TEXCOORD_1, COLOR_0 and the indices. Meshes may
/// share accessors (MetalRoughSpheres: 102 meshes over 5 position and 5
/// index accessors), and then decode them once.
type GeomKey = (
    u32,
    usize,
    Option<usize>,
    Option<usize>,
    Option<usize>,
    Option<usize>,
);

/// An accessor's components as read from the buffer, before normalisation.
struct RawAccessor {
    values: Vec<f64>,
    ncomp: usize,
    comp: ComponentType,
    normalized: bool,
}

/// A decoded image, shared by the textures that use it.
struct DecodedImage {
    width: u32,
    height: u32,
    texels: Texels,
    label: String,
}

struct Loader<'a> {
    root: &'a json::Root,
    base_dir: PathBuf,
    opts: &'a LoadOptions,
    buffers: Vec<Vec<u8>>,
    meshes: Vec<Option<Rc<Vec<LocalPrim>>>>,
    geoms: std::collections::HashMap<GeomKey, Rc<PrimGeom>>,
    material_map: Vec<Option<u32>>,
    default_material: Option<u32>,
    texture_map: Vec<Option<u32>>,
    images: Vec<Option<Rc<DecodedImage>>>,
    scene: Scene,
    /// (what, how many materials) in first-seen order, for one warning.
    approximations: Vec<(String, usize)>,
    /// POINTS, LINES, LINE_LOOP, LINE_STRIP primitives skipped.
    skipped_modes: [usize; 4],
    morph_meshes: usize,
    skinned_nodes: usize,
    texcoord_clamped: usize,
    /// What was decoded or emitted so far, counted against the triangle limit
    /// and `opts.memory_budget` before it is allocated.
    reserved: crate::limits::SceneEstimate,
}

impl<'a> Loader<'a> {
    fn new(
        root: &'a json::Root,
        base_dir: PathBuf,
        opts: &'a LoadOptions,
        bin: Option<&[u8]>,
    ) -> Result<Self, SceneError> {
        let mut loader = Loader {
            root,
            base_dir,
            opts,
            buffers: Vec::with_capacity(root.buffers.len()),
            meshes: (0..root.meshes.len()).map(|_| None).collect(),
            geoms: std::collections::HashMap::new(),
            material_map: vec![None; root.materials.len()],
            default_material: None,
            texture_map: vec![None; root.textures.len()],
            images: (0..root.images.len()).map(|_| None).collect(),
            scene: Scene::default(),
            approximations: Vec::new(),
            skipped_modes: [0; 4],
            morph_meshes: 0,
            skinned_nodes: 0,
            texcoord_clamped: 0,
            reserved: crate::limits::SceneEstimate::default(),
        };
        for (i, buf) in root.buffers.iter().enumerate() {
            let what = format!("buffer {i}");
            let mut data = match &buf.uri {
                Some(uri) => loader.read_uri(uri, &what)?,
                None => bin
                    .ok_or_else(|| {
                        gltf_err(format!(
                            "{what} has no uri and the file has no GLB binary chunk"
                        ))
                    })?
                    .to_vec(),
            };
            let len = usize::try_from(buf.byte_length.0)
                .map_err(|_| gltf_err(format!("{what}: byteLength is too large")))?;
            if data.len() < len {
                return Err(gltf_err(format!(
                    "{what} has {} bytes but its byteLength is {len}",
                    data.len()
                )));
            }
            // Only the declared range is addressable; GLB chunks carry padding after it.
            data.truncate(len);
            loader.buffers.push(data);
        }
        Ok(loader)
    }

    // ---------------------------------------------------------------- URIs

    /// The bytes behind a buffer or image URI: a `data:` URI or a file next to the scene.
    fn read_uri(&self, uri: &str, what: &str) -> Result<Vec<u8>, SceneError> {
        if let Some(rest) = uri.strip_prefix("data:") {
            let (meta, data) = rest
                .split_once(',')
                .ok_or_else(|| gltf_err(format!("{what}: malformed data URI (no comma)")))?;
            return if meta.ends_with(";base64") {
                BASE64
                    .decode(data.trim())
                    .map_err(|e| gltf_err(format!("{what}: bad base64 in data URI: {e}")))
            } else {
                Ok(percent_encoding::percent_decode_str(data).collect())
            };
        }
        let path = self.resolve_uri(uri, what)?;
        std::fs::read(&path).map_err(|e| {
            let shown = percent_encoding::percent_decode_str(uri).decode_utf8_lossy();
            SceneError::Io(format!("{what}: cannot read '{shown}': {e}"))
        })
    }

    /// Percent-decodes a relative URI and resolves it against the scene's folder,
    /// refusing anything that reaches elsewhere unless the options allow it.
    fn resolve_uri(&self, uri: &str, what: &str) -> Result<PathBuf, SceneError> {
        let refuse = |why: &str| SceneError::Invalid(format!("{what}: URI '{uri}' refused: {why}"));
        let decoded = percent_encoding::percent_decode_str(uri)
            .decode_utf8()
            .map_err(|_| refuse("not valid UTF-8 after percent-decoding"))?
            .into_owned();
        let allow = self.opts.allow_external_uris;
        let mut rel: &str = &decoded;
        if let Some(scheme) = uri_scheme(uri) {
            if !scheme.eq_ignore_ascii_case("file") {
                return Err(refuse(&format!("hemi does not fetch {scheme}: URIs")));
            }
            if !allow {
                return Err(refuse(
                    "file: URIs are absolute (allow external URIs to load it)",
                ));
            }
            rel = decoded.get(scheme.len() + 1..).unwrap_or_default();
            if let Some(stripped) = rel.strip_prefix("//") {
                rel = stripped;
            }
        }
        let is_absolute = Path::new(rel).is_absolute()
            || rel.starts_with('/')
            || rel.starts_with('\\')
            || has_drive_letter(rel);
        if is_absolute {
            if !allow {
                return Err(refuse(
                    "absolute paths are not allowed (allow external URIs to load it)",
                ));
            }
            return Ok(PathBuf::from(rel));
        }
        let mut depth = 0usize;
        let mut escapes = false;
        for part in rel.split(['/', '\\']) {
            match part {
                "" | "." => {}
                ".." => match depth.checked_sub(1) {
                    Some(d) => depth = d,
                    None => escapes = true,
                },
                _ => depth += 1,
            }
        }
        if escapes && !allow {
            return Err(refuse(
                "it leaves the scene's folder (allow external URIs to load it)",
            ));
        }
        Ok(self.base_dir.join(rel))
    }

    // ---------------------------------------------------------------- limits

    /// Adds `more` to what the scene needs and checks the triangle limit and
    /// the memory budget, before the caller allocates it.
    fn reserve(&mut self, more: crate::limits::SceneEstimate) -> Result<(), SceneError> {
        let r = &mut self.reserved;
        r.triangles = r.triangles.saturating_add(more.triangles);
        r.vertices = r.vertices.saturating_add(more.vertices);
        r.decoded_triangles = r.decoded_triangles.saturating_add(more.decoded_triangles);
        r.decoded_vertices = r.decoded_vertices.saturating_add(more.decoded_vertices);
        r.texture_bytes = r.texture_bytes.saturating_add(more.texture_bytes);
        let r = *r;
        let tris = r.triangles.max(r.decoded_triangles);
        if tris > MAX_TRIANGLES as u64 {
            return Err(gltf_err(format!(
                "the scene has at least {tris} triangles, more than the {MAX_TRIANGLES} hemi accepts"
            )));
        }
        if let Some(budget) = self.opts.memory_budget {
            budget.check(
                || {
                    let mut what = format!(
                        "the scene (at least {tris} triangles over {} vertices",
                        r.vertices.max(r.decoded_vertices)
                    );
                    if r.texture_bytes > 0 {
                        what += &format!(
                            ", and {} to decode its textures",
                            crate::limits::human(r.texture_bytes)
                        );
                    }
                    what + ")"
                },
                r.bytes(),
            )?;
        }
        Ok(())
    }

    /// The `count` of accessor `index`, capped at what its data could hold
    /// (every element takes at least a byte), so that a count the data cannot
    /// back is reported by [`Loader::read_raw`] as such, not as a memory need.
    fn accessor_count(&self, index: usize) -> u64 {
        let Some(acc) = self.root.accessors.get(index) else {
            return 0;
        };
        let cap = match acc.buffer_view {
            Some(v) => self.root.buffer_views.get(v.value()).map_or(0, |view| {
                let buf = self.buffers.get(view.buffer.value()).map_or(0, Vec::len);
                view.byte_length.0.min(buf as u64)
            }),
            None => MAX_ZERO_FILLED as u64,
        };
        acc.count.0.min(cap)
    }

    // ---------------------------------------------------------------- accessors

    /// The bytes of bufferView `v` and its byteStride.
    fn view_bytes(&self, v: usize, what: &str) -> Result<(&[u8], Option<usize>), SceneError> {
        let view = self
            .root
            .buffer_views
            .get(v)
            .ok_or_else(|| gltf_err(format!("{what}: bufferView {v} does not exist")))?;
        let b = view.buffer.value();
        let buf = self
            .buffers
            .get(b)
            .ok_or_else(|| gltf_err(format!("bufferView {v}: buffer {b} does not exist")))?;
        let off = view.byte_offset.map_or(0, |o| o.0);
        let len = view.byte_length.0;
        let data = off
            .checked_add(len)
            .and_then(|end| {
                let start = usize::try_from(off).ok()?;
                buf.get(start..usize::try_from(end).ok()?)
            })
            .ok_or_else(|| {
                gltf_err(format!(
                    "bufferView {v} (offset {off}, length {len}) runs past the end of buffer {b} ({} bytes)",
                    buf.len()
                ))
            })?;
        let stride = view.byte_stride.map(|s| s.0);
        if stride == Some(0) {
            return Err(gltf_err(format!("bufferView {v}: byteStride is 0")));
        }
        Ok((data, stride))
    }

    /// Reads accessor `index` (SCALAR or VECn) including sparse substitution.
    fn read_raw(&self, index: usize, ctx: &str) -> Result<RawAccessor, SceneError> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| gltf_err(format!("{ctx}: accessor {index} does not exist")))?;
        let name = format!("{ctx}: accessor {index}");
        let comp = match acc.component_type {
            Checked::Valid(c) => c.0,
            Checked::Invalid => {
                return Err(gltf_err(format!("{name} has an invalid componentType")))
            }
        };
        let ncomp = match acc.type_ {
            Checked::Valid(Type::Scalar) => 1,
            Checked::Valid(Type::Vec2) => 2,
            Checked::Valid(Type::Vec3) => 3,
            Checked::Valid(Type::Vec4) => 4,
            Checked::Valid(t) => {
                return Err(gltf_err(format!("{name}: type {t:?} is not usable here")))
            }
            Checked::Invalid => return Err(gltf_err(format!("{name} has an invalid type"))),
        };
        let count = usize::try_from(acc.count.0)
            .map_err(|_| gltf_err(format!("{name}: count {} is too large", acc.count.0)))?;
        let csize = comp_size(comp);
        let elem = csize * ncomp;
        let total = count
            .checked_mul(ncomp)
            .ok_or_else(|| gltf_err(format!("{name}: count {count} overflows")))?;
        let mut values = match acc.buffer_view {
            Some(v) => {
                let v = v.value();
                let (data, stride) = self.view_bytes(v, &name)?;
                let stride = stride.unwrap_or(elem);
                if stride < elem {
                    return Err(gltf_err(format!(
                        "{name}: bufferView {v} byteStride {stride} is smaller than an element ({elem} bytes)"
                    )));
                }
                let offset = usize::try_from(acc.byte_offset.map_or(0, |o| o.0))
                    .map_err(|_| gltf_err(format!("{name}: byteOffset is too large")))?;
                let fits = match count.checked_sub(1) {
                    None => true,
                    Some(last) => last
                        .checked_mul(stride)
                        .and_then(|x| x.checked_add(offset))
                        .and_then(|x| x.checked_add(elem))
                        .is_some_and(|end| end <= data.len()),
                };
                if !fits {
                    return Err(gltf_err(format!(
                        "{name} ({count} elements of {elem} bytes, offset {offset}, stride {stride}) runs past the end of bufferView {v} ({} bytes)",
                        data.len()
                    )));
                }
                let mut values = Vec::with_capacity(total);
                for i in 0..count {
                    let at = offset + i * stride;
                    let bytes = data
                        .get(at..at + elem)
                        .ok_or_else(|| gltf_err(format!("{name}: element {i} out of bounds")))?;
                    values.extend(bytes.chunks_exact(csize).map(|c| decode(comp, c)));
                }
                values
            }
            None => {
                if total > MAX_ZERO_FILLED {
                    return Err(gltf_err(format!(
                        "{name}: count {count} is too large for an accessor without a bufferView"
                    )));
                }
                vec![0.0; total]
            }
        };
        if let Some(sparse) = &acc.sparse {
            let sname = format!("{name} sparse");
            let scount = usize::try_from(sparse.count.0)
                .ok()
                .filter(|&n| n <= count)
                .ok_or_else(|| {
                    gltf_err(format!(
                        "{sname}: count {} exceeds the accessor count {count}",
                        sparse.count.0
                    ))
                })?;
            let icomp = match sparse.indices.component_type {
                Checked::Valid(c)
                    if matches!(
                        c.0,
                        ComponentType::U8 | ComponentType::U16 | ComponentType::U32
                    ) =>
                {
                    c.0
                }
                _ => return Err(gltf_err(format!("{sname}: invalid indices componentType"))),
            };
            let isize = comp_size(icomp);
            let (idata, _) = self.view_bytes(sparse.indices.buffer_view.value(), &sname)?;
            let ioff = usize::try_from(sparse.indices.byte_offset.0).unwrap_or(usize::MAX);
            let idx_bytes = scount
                .checked_mul(isize)
                .and_then(|n| ioff.checked_add(n).map(|end| (ioff, end)))
                .and_then(|(s, e)| idata.get(s..e))
                .ok_or_else(|| gltf_err(format!("{sname}: indices run past their bufferView")))?;
            let (vdata, _) = self.view_bytes(sparse.values.buffer_view.value(), &sname)?;
            let voff = usize::try_from(sparse.values.byte_offset.0).unwrap_or(usize::MAX);
            let val_bytes = scount
                .checked_mul(elem)
                .and_then(|n| voff.checked_add(n).map(|end| (voff, end)))
                .and_then(|(s, e)| vdata.get(s..e))
                .ok_or_else(|| gltf_err(format!("{sname}: values run past their bufferView")))?;
            for (ib, vb) in idx_bytes
                .chunks_exact(isize)
                .zip(val_bytes.chunks_exact(elem))
            {
                let target = decode(icomp, ib) as usize;
                let slots = target
                    .checked_mul(ncomp)
                    .and_then(|s| values.get_mut(s..s.checked_add(ncomp)?))
                    .ok_or_else(|| {
                        gltf_err(format!(
                            "{sname}: index {target} is out of range ({count} elements)"
                        ))
                    })?;
                for (slot, c) in slots.iter_mut().zip(vb.chunks_exact(csize)) {
                    *slot = decode(comp, c);
                }
            }
        }
        Ok(RawAccessor {
            values,
            ncomp,
            comp,
            normalized: acc.normalized,
        })
    }

    /// A float attribute with exactly `N` components; integer data is dequantised
    /// per `normalized` (KHR_mesh_quantization), or always when `force_normalized`.
    fn read_attr<const N: usize>(
        &self,
        index: usize,
        ctx: &str,
        force_normalized: bool,
    ) -> Result<Vec<[f32; N]>, SceneError> {
        let raw = self.read_raw(index, ctx)?;
        if raw.ncomp != N {
            return Err(gltf_err(format!(
                "{ctx}: accessor {index} has {} components, expected {N}",
                raw.ncomp
            )));
        }
        Ok(to_float_elems(&raw, force_normalized))
    }

    fn read_indices(&self, index: usize, ctx: &str) -> Result<Vec<u32>, SceneError> {
        let raw = self.read_raw(index, ctx)?;
        let integral = matches!(
            raw.comp,
            ComponentType::U8 | ComponentType::U16 | ComponentType::U32
        );
        if raw.ncomp != 1 || !integral {
            return Err(gltf_err(format!(
                "{ctx}: index accessor {index} must be SCALAR unsigned integers"
            )));
        }
        Ok(raw.values.iter().map(|&v| v as u32).collect())
    }

    // ---------------------------------------------------------------- meshes

    /// Decodes mesh `mi`'s triangle primitives once; later instances reuse them.
    fn local_mesh(&mut self, mi: usize) -> Result<Rc<Vec<LocalPrim>>, SceneError> {
        if let Some(Some(m)) = self.meshes.get(mi) {
            return Ok(Rc::clone(m));
        }
        let root = self.root;
        let mesh = root
            .meshes
            .get(mi)
            .ok_or_else(|| gltf_err(format!("mesh {mi} does not exist")))?;
        let has_morph = mesh.weights.is_some()
            || mesh
                .primitives
                .iter()
                .any(|p| p.targets.as_ref().is_some_and(|t| !t.is_empty()));
        if has_morph {
            self.morph_meshes += 1;
        }
        let mut prims = Vec::new();
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            let ctx = format!("mesh {mi} primitive {pi}");
            let mode = match prim.mode {
                Checked::Valid(m) => m,
                Checked::Invalid => return Err(gltf_err(format!("{ctx}: unknown mode"))),
            };
            let skipped = match mode {
                Mode::Points => Some(0),
                Mode::Lines => Some(1),
                Mode::LineLoop => Some(2),
                Mode::LineStrip => Some(3),
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan => None,
            };
            if let Some(slot) = skipped.and_then(|s| self.skipped_modes.get_mut(s)) {
                *slot += 1;
                continue;
            }
            let attr = |s: Semantic| prim.attributes.get(&Checked::Valid(s)).map(|a| a.value());
            let pos = attr(Semantic::Positions)
                .ok_or_else(|| gltf_err(format!("{ctx} has no POSITION attribute")))?;
            let material = prim.material.map(|m| m.value());
            let key = (
                mode.as_gl_enum(),
                pos,
                attr(Semantic::TexCoords(0)),
                attr(Semantic::TexCoords(1)),
                attr(Semantic::Colors(0)),
                prim.indices.map(|i| i.value()),
            );
            if let Some(geom) = self.geoms.get(&key) {
                let geom = Rc::clone(geom);
                prims.push(LocalPrim { geom, material });
                continue;
            }
            // Count the primitive against the limits before decoding it: a small
            // file can make many primitives read the same large accessor.
            let verts = self.accessor_count(pos);
            let corners = prim
                .indices
                .map_or(verts, |ia| self.accessor_count(ia.value()));
            let tris = match mode {
                Mode::TriangleStrip | Mode::TriangleFan => corners.saturating_sub(2),
                _ => corners / 3,
            };
            self.reserve(crate::limits::SceneEstimate {
                decoded_triangles: tris,
                decoded_vertices: verts,
                ..Default::default()
            })?;
            let positions = self.read_attr::<3>(pos, &format!("{ctx} POSITION"), false)?;
            let n = positions.len();
            let n32 = u32::try_from(n)
                .map_err(|_| gltf_err(format!("{ctx}: too many vertices ({n})")))?;
            let check_len = |what: &str, len: usize| {
                if len == n {
                    Ok(())
                } else {
                    Err(gltf_err(format!(
                        "{ctx}: {what} has {len} elements but POSITION has {n}"
                    )))
                }
            };
            let mut read_uv = |set: u32| -> Result<Vec<[f32; 2]>, SceneError> {
                match attr(Semantic::TexCoords(set)) {
                    Some(a) => {
                        let what = format!("TEXCOORD_{set}");
                        let uv = self.read_attr::<2>(a, &format!("{ctx} {what}"), false)?;
                        check_len(&what, uv.len())?;
                        if set == 1 {
                            self.scene.features.uv1 = true;
                        }
                        Ok(uv)
                    }
                    None => Ok(vec![[0.0; 2]; n]),
                }
            };
            let uv0 = read_uv(0)?;
            let uv1 = read_uv(1)?;
            let colors = match attr(Semantic::Colors(0)) {
                Some(a) => {
                    let cctx = format!("{ctx} COLOR_0");
                    let raw = self.read_raw(a, &cctx)?;
                    // COLOR_0 integers are always normalised (the spec allows no other use).
                    let colors: Vec<[f32; 4]> = match raw.ncomp {
                        3 => to_float_elems::<3>(&raw, true)
                            .into_iter()
                            .map(|[r, g, b]| [r, g, b, 1.0])
                            .collect(),
                        4 => to_float_elems::<4>(&raw, true),
                        k => {
                            return Err(gltf_err(format!(
                                "{cctx}: accessor {a} has {k} components, expected 3 or 4"
                            )))
                        }
                    };
                    check_len("COLOR_0", colors.len())?;
                    self.scene.features.vertex_colors = true;
                    colors
                }
                None => vec![[1.0; 4]; n],
            };
            let indices = match prim.indices {
                Some(ia) => {
                    let idx = self.read_indices(ia.value(), &format!("{ctx} indices"))?;
                    if let Some(&bad) = idx.iter().find(|&&i| i >= n32) {
                        return Err(gltf_err(format!(
                            "{ctx}: index {bad} is out of range (the primitive has {n} vertices)"
                        )));
                    }
                    idx
                }
                None => (0..n32).collect(),
            };
            let geom = Rc::new(PrimGeom {
                positions,
                uv0,
                uv1,
                colors,
                tris: triangulate(mode, &indices),
            });
            self.geoms.insert(key, Rc::clone(&geom));
            prims.push(LocalPrim { geom, material });
        }
        let prims = Rc::new(prims);
        if let Some(slot) = self.meshes.get_mut(mi) {
            *slot = Some(Rc::clone(&prims));
        }
        Ok(prims)
    }

    /// Appends mesh `mi` transformed by `world` to the scene.
    fn emit_mesh(&mut self, mi: usize, world: Mat4) -> Result<(), SceneError> {
        let prims = self.local_mesh(mi)?;
        // A mirroring transform turns counter-clockwise triangles clockwise.
        let flip = Mat3::from_mat4(world).determinant() < 0.0;
        for p in prims.iter() {
            let (g, material) = (&*p.geom, p.material);
            self.reserve(crate::limits::SceneEstimate {
                triangles: g.tris.len() as u64,
                vertices: g.positions.len() as u64,
                ..Default::default()
            })?;
            let mat = self.material(material)?;
            let base = self.scene.positions.len();
            let base32 = base
                .checked_add(g.positions.len())
                .and_then(|end| u32::try_from(end).ok())
                .map(|_| base as u32)
                .ok_or_else(|| gltf_err("the scene has more than 2^32 vertices"))?;
            if self.scene.indices.len() + g.tris.len() > MAX_TRIANGLES {
                return Err(gltf_err(format!(
                    "the flattened scene has more than {MAX_TRIANGLES} triangles"
                )));
            }
            self.scene.positions.extend(
                g.positions
                    .iter()
                    .map(|&q| world.transform_point3(Vec3::from(q)).to_array()),
            );
            self.scene.uv0.extend_from_slice(&g.uv0);
            self.scene.uv1.extend_from_slice(&g.uv1);
            self.scene.colors.extend_from_slice(&g.colors);
            self.scene.indices.extend(g.tris.iter().map(|&[a, b, c]| {
                let (a, b, c) = (a + base32, b + base32, c + base32);
                if flip {
                    [a, c, b]
                } else {
                    [a, b, c]
                }
            }));
            self.scene
                .tri_material
                .extend(std::iter::repeat_n(mat, g.tris.len()));
        }
        Ok(())
    }

    /// Per-instance local transforms from EXT_mesh_gpu_instancing, if the node has them.
    fn instance_transforms(
        &self,
        ni: usize,
        node: &json::scene::Node,
    ) -> Result<Option<Vec<Mat4>>, SceneError> {
        let Some(ext) = node
            .extensions
            .as_ref()
            .and_then(|e| e.others.get("EXT_mesh_gpu_instancing"))
        else {
            return Ok(None);
        };
        let ctx = format!("node {ni} EXT_mesh_gpu_instancing");
        let attrs = ext
            .get("attributes")
            .and_then(|a| a.as_object())
            .ok_or_else(|| gltf_err(format!("{ctx} has no attributes")))?;
        let index_of = |name: &str| -> Result<Option<usize>, SceneError> {
            match attrs.get(name) {
                None => Ok(None),
                Some(v) => v
                    .as_u64()
                    .and_then(|u| usize::try_from(u).ok())
                    .map(Some)
                    .ok_or_else(|| gltf_err(format!("{ctx}: {name} is not an accessor index"))),
            }
        };
        let t = match index_of("TRANSLATION")? {
            Some(a) => Some(self.read_attr::<3>(a, &format!("{ctx} TRANSLATION"), false)?),
            None => None,
        };
        let r = match index_of("ROTATION")? {
            Some(a) => Some(self.read_attr::<4>(a, &format!("{ctx} ROTATION"), false)?),
            None => None,
        };
        let s = match index_of("SCALE")? {
            Some(a) => Some(self.read_attr::<3>(a, &format!("{ctx} SCALE"), false)?),
            None => None,
        };
        let lens = [
            t.as_ref().map(Vec::len),
            r.as_ref().map(Vec::len),
            s.as_ref().map(Vec::len),
        ];
        let mut present = lens.iter().flatten();
        let Some(&count) = present.next() else {
            return Ok(None);
        };
        if present.any(|&l| l != count) {
            return Err(gltf_err(format!(
                "{ctx}: the attributes have different counts"
            )));
        }
        let at3 = |v: &Option<Vec<[f32; 3]>>, i: usize, default: Vec3| {
            v.as_ref()
                .and_then(|v| v.get(i))
                .map_or(default, |&x| Vec3::from(x))
        };
        Ok(Some(
            (0..count)
                .map(|i| {
                    let q = r
                        .as_ref()
                        .and_then(|r| r.get(i))
                        .map_or(Quat::IDENTITY, |&q| unit_quat(q));
                    Mat4::from_scale_rotation_translation(
                        at3(&s, i, Vec3::ONE),
                        q,
                        at3(&t, i, Vec3::ZERO),
                    )
                })
                .collect(),
        ))
    }

    // ---------------------------------------------------------------- materials

    /// The scene material index for glTF material `m` (`None`: the default material).
    fn material(&mut self, m: Option<usize>) -> Result<u32, SceneError> {
        let Some(mi) = m else {
            if let Some(d) = self.default_material {
                return Ok(d);
            }
            let d = self.scene.materials.len() as u32;
            self.scene.materials.push(Material::default());
            self.default_material = Some(d);
            return Ok(d);
        };
        if let Some(Some(done)) = self.material_map.get(mi) {
            return Ok(*done);
        }
        let root = self.root;
        let mat = root
            .materials
            .get(mi)
            .ok_or_else(|| gltf_err(format!("material {mi} does not exist")))?;
        let ctx = format!("material {mi}");
        let pbr = &mat.pbr_metallic_roughness;
        let base_color_texture = match &pbr.base_color_texture {
            Some(info) => Some(self.texture_ref(info, &ctx)?),
            None => None,
        };
        let emissive_texture = match &mat.emissive_texture {
            Some(info) => Some(self.texture_ref(info, &ctx)?),
            None => None,
        };
        let strength = mat
            .extensions
            .as_ref()
            .and_then(|e| e.emissive_strength.as_ref())
            .map_or(1.0, |s| s.emissive_strength.0);
        let base_color = pbr.base_color_factor.0;
        let emission = mat.emissive_factor.0.map(|e| e * strength);
        if !base_color.iter().chain(&emission).all(|v| v.is_finite()) {
            return Err(gltf_err(format!(
                "{ctx}: baseColorFactor or emission is not finite"
            )));
        }
        // Negative factors are invalid glTF and would mean negative albedo or radiance.
        let base_color = base_color.map(|c| c.max(0.0));
        let emission = emission.map(|e| e.max(0.0));

        let mut approx: Vec<String> = Vec::new();
        if pbr.metallic_roughness_texture.is_some()
            || pbr.metallic_factor.0 > 0.0
            || pbr.roughness_factor.0 < 1.0
        {
            approx.push("metallic-roughness".into());
        }
        if mat.normal_texture.is_some() {
            approx.push("normal texture".into());
        }
        if mat.occlusion_texture.is_some() {
            approx.push("occlusion texture".into());
        }
        match mat.alpha_mode {
            Checked::Valid(json::material::AlphaMode::Mask) => approx.push("alphaMode MASK".into()),
            Checked::Valid(json::material::AlphaMode::Blend) => {
                approx.push("alphaMode BLEND".into())
            }
            _ => {}
        }
        if let Some(ext) = &mat.extensions {
            approx.extend(ext.others.keys().cloned());
        }
        for a in approx {
            match self.approximations.iter_mut().find(|(k, _)| *k == a) {
                Some((_, n)) => *n += 1,
                None => self.approximations.push((a, 1)),
            }
        }

        let idx = self.scene.materials.len() as u32;
        self.scene.materials.push(Material {
            name: mat.name.clone().unwrap_or_else(|| format!("material {mi}")),
            base_color,
            base_color_texture,
            emission,
            emissive_texture,
            double_sided: mat.double_sided,
        });
        if let Some(slot) = self.material_map.get_mut(mi) {
            *slot = Some(idx);
        }
        Ok(idx)
    }

    fn texture_ref(
        &mut self,
        info: &json::texture::Info,
        ctx: &str,
    ) -> Result<TextureRef, SceneError> {
        let texture = self.texture(info.index.value(), ctx)?;
        let transform = info
            .extensions
            .as_ref()
            .and_then(|e| e.texture_transform.as_ref());
        let mut texcoord = transform
            .and_then(|t| t.tex_coord)
            .unwrap_or(info.tex_coord);
        if texcoord > 1 {
            // The scene stores two UV sets; a third would need a new vertex stream.
            self.texcoord_clamped += 1;
            texcoord = 0;
        }
        Ok(match transform {
            Some(t) => {
                TextureRef::from_transform(texture, texcoord, t.offset.0, t.rotation.0, t.scale.0)
            }
            None => TextureRef {
                texcoord,
                ..TextureRef::new(texture)
            },
        })
    }

    /// The scene texture for glTF texture `ti`, decoding its image on first use.
    fn texture(&mut self, ti: usize, ctx: &str) -> Result<u32, SceneError> {
        if let Some(Some(done)) = self.texture_map.get(ti) {
            return Ok(*done);
        }
        let root = self.root;
        let tex = root
            .textures
            .get(ti)
            .ok_or_else(|| gltf_err(format!("{ctx}: texture {ti} does not exist")))?;
        let image = self.image(tex.source.value(), &format!("texture {ti}"))?;
        let (wrap_s, wrap_t, nearest) = match tex.sampler {
            Some(s) => {
                let s = s.value();
                let sampler = root
                    .samplers
                    .get(s)
                    .ok_or_else(|| gltf_err(format!("texture {ti}: sampler {s} does not exist")))?;
                (
                    wrap_mode(sampler.wrap_s),
                    wrap_mode(sampler.wrap_t),
                    sampler.mag_filter == Some(Checked::Valid(json::texture::MagFilter::Nearest)),
                )
            }
            None => (WrapMode::Repeat, WrapMode::Repeat, false),
        };
        let idx = self.scene.textures.len() as u32;
        self.scene.textures.push(Texture {
            width: image.width,
            height: image.height,
            texels: image.texels.clone(),
            wrap_s,
            wrap_t,
            nearest,
            name: tex.name.clone().unwrap_or_else(|| image.label.clone()),
        });
        if let Some(slot) = self.texture_map.get_mut(ti) {
            *slot = Some(idx);
        }
        Ok(idx)
    }

    /// Decodes image `ii` once, sRGB to linear (base colour and emissive are the
    /// only textures hemi samples, and both are sRGB-encoded).
    fn image(&mut self, ii: usize, ctx: &str) -> Result<Rc<DecodedImage>, SceneError> {
        if let Some(Some(done)) = self.images.get(ii) {
            return Ok(Rc::clone(done));
        }
        let img = self
            .root
            .images
            .get(ii)
            .ok_or_else(|| gltf_err(format!("{ctx}: image {ii} does not exist")))?;
        let label = img
            .name
            .clone()
            .or_else(|| {
                img.uri
                    .as_ref()
                    .filter(|u| !u.starts_with("data:"))
                    .map(|u| {
                        percent_encoding::percent_decode_str(u)
                            .decode_utf8_lossy()
                            .into_owned()
                    })
            })
            .unwrap_or_else(|| format!("image {ii}"));
        let what = format!("image {ii} ('{label}')");
        let bytes = match (&img.uri, img.buffer_view) {
            (Some(uri), _) => self.read_uri(uri, &what)?,
            (None, Some(v)) => self.view_bytes(v.value(), &what)?.0.to_vec(),
            (None, None) => return Err(gltf_err(format!("{what} has neither uri nor bufferView"))),
        };
        let not_image = |e: image::ImageError| match e {
            image::ImageError::Limits(l) => gltf_err(format!("{what} is too large to decode: {l}")),
            e => gltf_err(format!("{what} is not a readable image: {e}")),
        };
        let reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| gltf_err(format!("{what} is not a readable image: {e}")))?;
        // The header's size, checked against the budget before any texel is decoded.
        let (w, h) = reader.into_dimensions().map_err(not_image)?;
        let need = crate::limits::texture_bytes(w, h);
        if let Some(budget) = self.opts.memory_budget {
            let spent = self.reserved.bytes();
            budget.less(spent).check(
                || {
                    format!(
                        "{what} ({w}x{h}, {} bytes per texel decoded)",
                        crate::limits::BYTES_PER_TEXEL
                    )
                },
                need,
            )?;
        }
        self.reserve(crate::limits::SceneEstimate {
            texture_bytes: need,
            ..Default::default()
        })?;
        let decoded = image::ImageReader::new(std::io::Cursor::new(&bytes))
            .with_guessed_format()
            .map_err(|e| gltf_err(format!("{what} is not a readable image: {e}")))?
            .decode()
            .map_err(not_image)?;
        let (width, height) = (decoded.width(), decoded.height());
        if width == 0 || height == 0 {
            return Err(gltf_err(format!("{what} is empty")));
        }
        use image::ColorType;
        // 8-bit images keep their bytes (decoded per fetch, Texels::Srgb8).
        let texels = if matches!(
            decoded.color(),
            ColorType::L8 | ColorType::La8 | ColorType::Rgb8 | ColorType::Rgba8
        ) {
            Texels::Srgb8(decoded.to_rgba8().pixels().map(|p| p.0).collect())
        } else {
            Texels::Linear(
                decoded
                    .to_rgba32f()
                    .pixels()
                    .map(|p| {
                        let [r, g, b, a] = p.0;
                        [srgb_to_linear(r), srgb_to_linear(g), srgb_to_linear(b), a]
                    })
                    .collect(),
            )
        };
        let image = Rc::new(DecodedImage {
            width,
            height,
            texels,
            label,
        });
        if let Some(slot) = self.images.get_mut(ii) {
            *slot = Some(Rc::clone(&image));
        }
        Ok(image)
    }

    // ---------------------------------------------------------------- scene

    fn build(mut self) -> Result<Scene, SceneError> {
        let root = self.root;
        let scene_idx = match root.scene {
            Some(s) => s.value(),
            None if root.scenes.is_empty() => return Err(gltf_err("the file has no scenes")),
            None => 0,
        };
        let gscene = root.scenes.get(scene_idx).ok_or_else(|| {
            gltf_err(format!(
                "scene {scene_idx} does not exist (the file has {} scenes)",
                root.scenes.len()
            ))
        })?;

        let mut visited = vec![false; root.nodes.len()];
        let mut stack: Vec<(usize, Mat4)> = gscene
            .nodes
            .iter()
            .rev()
            .map(|n| (n.value(), Mat4::IDENTITY))
            .collect();
        let mut camera_nodes: Vec<(usize, Mat4)> = Vec::new();
        while let Some((ni, parent)) = stack.pop() {
            let node = root
                .nodes
                .get(ni)
                .ok_or_else(|| gltf_err(format!("node {ni} does not exist")))?;
            match visited.get_mut(ni) {
                Some(seen) if !*seen => *seen = true,
                _ => {
                    return Err(gltf_err(format!(
                        "node {ni} appears twice in the scene hierarchy (a cycle or a shared child)"
                    )))
                }
            }
            let world = parent * node_matrix(node);
            if let Some(c) = node.camera {
                if c.value() >= root.cameras.len() {
                    return Err(gltf_err(format!(
                        "node {ni}: camera {} does not exist",
                        c.value()
                    )));
                }
                camera_nodes.push((c.value(), world));
            }
            if node.skin.is_some() {
                self.skinned_nodes += 1;
            }
            if let Some(m) = node.mesh {
                match self.instance_transforms(ni, node)? {
                    Some(instances) => {
                        for inst in instances {
                            self.emit_mesh(m.value(), world * inst)?;
                        }
                    }
                    None => self.emit_mesh(m.value(), world)?,
                }
            }
            if let Some(children) = &node.children {
                stack.extend(children.iter().rev().map(|c| (c.value(), world)));
            }
        }

        self.push_warnings();
        self.scene.features.textured = !self.scene.textures.is_empty();
        let dropped = self.scene.drop_degenerate_triangles();
        // Validate before framing: an empty scene has no bounds to frame.
        self.scene.validate().map_err(|e| match e {
            SceneError::Empty { .. } => SceneError::Empty { dropped },
            e => e,
        })?;
        let b = self.scene.bounds();
        let extent = (b.max - b.min).max_element();
        if !(extent <= MAX_EXTENT && (b.min + b.max).is_finite()) {
            return Err(SceneError::Invalid(format!(
                "the scene's bounds ({:?} to {:?}) span more than {MAX_EXTENT:e} units, too far to trace in f32",
                b.min.to_array(),
                b.max.to_array()
            )));
        }
        self.scene.camera = match self.pick_camera(&camera_nodes)? {
            Some(cam) => cam,
            None => {
                let b = self.scene.bounds();
                Camera::framing(b.min, b.max)
            }
        };
        Ok(self.scene)
    }

    fn push_warnings(&mut self) {
        let names = ["POINTS", "LINES", "LINE_LOOP", "LINE_STRIP"];
        let skipped: usize = self.skipped_modes.iter().sum();
        if skipped > 0 {
            let detail: Vec<String> = names
                .iter()
                .zip(self.skipped_modes)
                .filter(|(_, n)| *n > 0)
                .map(|(name, n)| format!("{name} {n}"))
                .collect();
            self.scene.warnings.push(format!(
                "skipped {skipped} primitive(s) that are not triangles ({})",
                detail.join(", ")
            ));
        }
        let mut posed = Vec::new();
        if self.morph_meshes > 0 {
            posed.push(format!("morph targets on {} mesh(es)", self.morph_meshes));
        }
        if self.skinned_nodes > 0 {
            posed.push(format!("skins on {} node(s)", self.skinned_nodes));
        }
        if !posed.is_empty() {
            self.scene.warnings.push(format!(
                "rendered in the rest pose, ignoring {}",
                posed.join(" and ")
            ));
        }
        if !self.approximations.is_empty() {
            let items: Vec<String> = self
                .approximations
                .iter()
                .map(|(what, n)| format!("{what} ({n} material{})", if *n == 1 { "" } else { "s" }))
                .collect();
            self.scene
                .warnings
                .push(format!("approximated as diffuse: {}", items.join(", ")));
        }
        if self.texcoord_clamped > 0 {
            self.scene.warnings.push(format!(
                "{} texture reference(s) use TEXCOORD_2 or above; TEXCOORD_0 used instead",
                self.texcoord_clamped
            ));
        }
        let lights = self
            .root
            .extensions
            .as_ref()
            .is_some_and(|e| e.others.contains_key("KHR_lights_punctual"));
        if lights {
            self.scene.warnings.push(
                "KHR_lights_punctual lights are ignored (only emissive surfaces light the scene)"
                    .into(),
            );
        }
    }

    /// The camera `opts.camera` asks for, or the first perspective camera used by a
    /// node of the scene; `None` when there is none (the caller frames the bounds).
    fn pick_camera(&mut self, used: &[(usize, Mat4)]) -> Result<Option<Camera>, SceneError> {
        let root = self.root;
        let world_of = |ci: usize| used.iter().find(|(c, _)| *c == ci).map(|&(_, w)| w);
        let Some(spec) = &self.opts.camera else {
            let mut skipped = 0;
            let mut chosen = None;
            for (ci, cam) in root.cameras.iter().enumerate() {
                let Some(world) = world_of(ci) else { continue };
                if is_perspective(cam) {
                    chosen = Some(make_camera(ci, cam, world)?);
                    break;
                }
                skipped += 1;
            }
            if skipped > 0 {
                self.scene.warnings.push(format!(
                    "skipped {skipped} non-perspective camera(s): hemi renders perspective cameras only"
                ));
            }
            return Ok(chosen);
        };
        let n = root.cameras.len();
        let ci = match spec.trim().parse::<usize>() {
            Ok(i) if i < n => i,
            Ok(i) => {
                return Err(SceneError::Invalid(format!(
                    "camera {i} does not exist (the file has {n} cameras)"
                )))
            }
            Err(_) => root
                .cameras
                .iter()
                .position(|c| c.name.as_deref() == Some(spec.as_str()))
                .ok_or_else(|| {
                    SceneError::Invalid(format!(
                        "no camera named '{spec}' (the file has {n} cameras)"
                    ))
                })?,
        };
        let cam = root
            .cameras
            .get(ci)
            .ok_or_else(|| SceneError::Invalid(format!("camera {ci} does not exist")))?;
        if !is_perspective(cam) {
            return Err(SceneError::Invalid(format!(
                "camera '{spec}' is not a perspective camera; hemi renders perspective cameras only"
            )));
        }
        let world = world_of(ci).ok_or_else(|| {
            SceneError::Invalid(format!(
                "camera '{spec}' is not attached to any node of the scene"
            ))
        })?;
        make_camera(ci, cam, world).map(Some)
    }
}

fn is_perspective(cam: &json::camera::Camera) -> bool {
    cam.perspective.is_some() && cam.type_ == Checked::Valid(json::camera::Type::Perspective)
}

/// A camera from its node's world transform, with scale and shear removed.
fn make_camera(ci: usize, cam: &json::camera::Camera, world: Mat4) -> Result<Camera, SceneError> {
    let name = cam.name.clone().unwrap_or_else(|| format!("camera {ci}"));
    let yfov = cam.perspective.as_ref().map_or(0.0, |p| p.yfov);
    if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
        return Err(gltf_err(format!(
            "camera {ci}: yfov {yfov} is out of range"
        )));
    }
    let origin = world.w_axis.truncate();
    let y = world.y_axis.truncate();
    let back = world.z_axis.truncate().normalize_or_zero();
    let up = (y - back * y.dot(back)).normalize_or_zero();
    if back == Vec3::ZERO || up == Vec3::ZERO || !origin.is_finite() {
        return Err(gltf_err(format!(
            "camera {ci}: its node transform is degenerate"
        )));
    }
    Ok(Camera::new(
        origin,
        Mat3::from_cols(up.cross(back), up, back),
        yfov,
        name,
    ))
}

fn node_matrix(node: &json::scene::Node) -> Mat4 {
    if let Some(m) = node.matrix {
        return Mat4::from_cols_array(&m);
    }
    let t = Vec3::from(node.translation.unwrap_or([0.0; 3]));
    let r = node.rotation.map_or(Quat::IDENTITY, |q| unit_quat(q.0));
    let s = Vec3::from(node.scale.unwrap_or([1.0; 3]));
    Mat4::from_scale_rotation_translation(s, r, t)
}

/// Exporters write slightly unnormalised quaternions; a zero or non-finite one is
/// treated as no rotation rather than poisoning every vertex with NaN.
fn unit_quat(q: [f32; 4]) -> Quat {
    let q = Quat::from_array(q);
    let len = q.length();
    if len.is_finite() && len > 0.0 {
        q / len
    } else {
        Quat::IDENTITY
    }
}

fn wrap_mode(w: Checked<json::texture::WrappingMode>) -> WrapMode {
    use json::texture::WrappingMode as W;
    match w {
        Checked::Valid(W::ClampToEdge) => WrapMode::ClampToEdge,
        Checked::Valid(W::MirroredRepeat) => WrapMode::MirroredRepeat,
        _ => WrapMode::Repeat,
    }
}

fn uri_scheme(uri: &str) -> Option<&str> {
    let (scheme, _) = uri.split_once(':')?;
    let mut chars = scheme.chars();
    let first_alpha = chars.next().is_some_and(|c| c.is_ascii_alphabetic());
    // A single letter is a Windows drive (`C:/…`), not a scheme.
    let valid = first_alpha
        && scheme.len() > 1
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'));
    valid.then_some(scheme)
}

fn has_drive_letter(p: &str) -> bool {
    let b = p.as_bytes();
    b.len() >= 2 && b.first().is_some_and(u8::is_ascii_alphabetic) && b.get(1) == Some(&b':')
}

fn comp_size(c: ComponentType) -> usize {
    match c {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

/// One little-endian component; `bytes` is exactly `comp_size(c)` long.
fn decode(c: ComponentType, bytes: &[u8]) -> f64 {
    let b2 = || bytes.try_into().map_or([0; 2], |b: [u8; 2]| b);
    let b4 = || bytes.try_into().map_or([0; 4], |b: [u8; 4]| b);
    match c {
        ComponentType::I8 => f64::from(bytes.first().map_or(0, |&b| b as i8)),
        ComponentType::U8 => f64::from(bytes.first().copied().unwrap_or(0)),
        ComponentType::I16 => f64::from(i16::from_le_bytes(b2())),
        ComponentType::U16 => f64::from(u16::from_le_bytes(b2())),
        ComponentType::U32 => f64::from(u32::from_le_bytes(b4())),
        ComponentType::F32 => f64::from(f32::from_le_bytes(b4())),
    }
}

/// The glTF normalisation rules: signed types clamp at −1, unsigned map to [0, 1].
fn normalize(c: ComponentType, v: f64) -> f32 {
    let x = match c {
        ComponentType::I8 => (v / 127.0).max(-1.0),
        ComponentType::U8 => v / 255.0,
        ComponentType::I16 => (v / 32767.0).max(-1.0),
        ComponentType::U16 => v / 65535.0,
        ComponentType::U32 => v / 4_294_967_295.0,
        ComponentType::F32 => v,
    };
    x as f32
}

fn to_float_elems<const N: usize>(raw: &RawAccessor, force_normalized: bool) -> Vec<[f32; N]> {
    let norm = (raw.normalized || force_normalized) && raw.comp != ComponentType::F32;
    raw.values
        .chunks_exact(N)
        .map(|c| {
            let mut out = [0.0f32; N];
            for (o, &v) in out.iter_mut().zip(c) {
                *o = if norm {
                    normalize(raw.comp, v)
                } else {
                    v as f32
                };
            }
            out
        })
        .collect()
}

/// Triangles of a TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN index list, all with
/// the winding of the first triangle (the spec's strip/fan vertex orders).
fn triangulate(mode: Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        Mode::TriangleStrip => idx
            .windows(3)
            .enumerate()
            .map(|(i, w)| {
                if i % 2 == 0 {
                    [w[0], w[1], w[2]]
                } else {
                    [w[0], w[2], w[1]]
                }
            })
            .collect(),
        Mode::TriangleFan => match idx.split_first() {
            Some((&first, rest)) => rest.windows(2).map(|w| [first, w[0], w[1]]).collect(),
            None => Vec::new(),
        },
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}
