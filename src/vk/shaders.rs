//! The GLSL sources in `shaders/`, embedded in the binary and compiled by
//! shaderc (glslang) at run time with the ABI macros of [`crate::gpu_abi`].
//!
//! Compiling at run time lets each scene get its own variant (issue 8's
//! specialisation) and costs a few hundred milliseconds, reported in `--json`.
//! Every variant is compiled by `tests/vulkan.rs`, so a GLSL error shows up
//! there with its file and line, not first at a user's render.
//!
//! [`compile_cached`] keeps the optimised SPIR-V in `$XDG_CACHE_HOME/hemi`
//! (else `~/.cache/hemi`; `HEMI_SHADER_CACHE=0` turns it off): the path
//! kernel took 0.34–0.50 s to compile, most of it in SPIRV-Tools' optimiser,
//! on every Vulkan render. An entry is keyed by a hash of every shader
//! source, the variant and its macros, so a changed source or ABI never
//! reads a stale one, and carries a hash of its own words, so a damaged file
//! is compiled again rather than handed to the driver.

use super::VkError;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::{Path, PathBuf};

/// `(file name, source)` of every shader file.
pub const SOURCES: &[(&str, &str)] = &[
    ("common.glsl", include_str!("../../shaders/common.glsl")),
    ("rng.glsl", include_str!("../../shaders/rng.glsl")),
    ("sampling.glsl", include_str!("../../shaders/sampling.glsl")),
    ("geometry.glsl", include_str!("../../shaders/geometry.glsl")),
    ("texture.glsl", include_str!("../../shaders/texture.glsl")),
    ("lights.glsl", include_str!("../../shaders/lights.glsl")),
    (
        "trace_bvh.glsl",
        include_str!("../../shaders/trace_bvh.glsl"),
    ),
    ("trace_rq.glsl", include_str!("../../shaders/trace_rq.glsl")),
    ("kernel.glsl", include_str!("../../shaders/kernel.glsl")),
    (
        "pathtrace.comp",
        include_str!("../../shaders/pathtrace.comp"),
    ),
    (
        "conformance.comp",
        include_str!("../../shaders/conformance.comp"),
    ),
    ("raycast.comp", include_str!("../../shaders/raycast.comp")),
];

/// Which kernel and which optional code it is compiled with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    pub entry_file: &'static str,
    /// The exact-zero fallback of the triangle test in f64 (`shaderFloat64`).
    pub float64: bool,
    /// Traversal through `GL_EXT_ray_query` instead of the software BVH; every
    /// other line of the kernel is shared.
    pub ray_query: bool,
}

impl Variant {
    pub const PATHTRACE: &'static str = "pathtrace.comp";
    pub const CONFORMANCE: &'static str = "conformance.comp";
    /// Batches of rays through the path tracer's traversal (the stress checks).
    pub const RAYCAST: &'static str = "raycast.comp";
    /// Every entry point, as `tests/vulkan.rs` compiles them.
    pub const ENTRY_FILES: &'static [&'static str] =
        &[Self::PATHTRACE, Self::CONFORMANCE, Self::RAYCAST];

    pub fn defines(&self) -> Vec<(String, String)> {
        let mut d = crate::gpu_abi::glsl_defines();
        if self.float64 {
            d.push(("HEMI_FLOAT64".into(), "1".into()));
        }
        if self.ray_query {
            d.push(("HEMI_RAY_QUERY".into(), "1".into()));
        }
        d
    }
}

fn source(name: &str) -> Option<&'static str> {
    SOURCES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

/// Compiles `variant` to optimised SPIR-V words.
pub fn compile(variant: &Variant) -> Result<Vec<u32>, VkError> {
    compile_with(variant, true)
}

/// [`compile`] through the on-disk cache (see the module's comment): the
/// words, and whether they came from the cache.
pub fn compile_cached(variant: &Variant) -> Result<(Vec<u32>, bool), VkError> {
    compile_cached_in(cache_dir().as_deref(), variant)
}

/// [`compile_cached`] with the cache in `dir` (none: no cache). Reading or
/// writing the cache never fails a compile: it is only ever skipped.
pub fn compile_cached_in(
    dir: Option<&Path>,
    variant: &Variant,
) -> Result<(Vec<u32>, bool), VkError> {
    let Some(path) = dir.map(|d| d.join(cache_file_name(variant))) else {
        return Ok((compile(variant)?, false));
    };
    if let Some(words) = read_cached(&path) {
        return Ok((words, true));
    }
    let words = compile(variant)?;
    write_cached(&path, &words);
    Ok((words, false))
}

/// `$XDG_CACHE_HOME/hemi` (an absolute path, per the XDG spec), else
/// `$HOME/.cache/hemi`; none with `HEMI_SHADER_CACHE=0` or neither set.
fn cache_dir() -> Option<PathBuf> {
    if std::env::var_os("HEMI_SHADER_CACHE").is_some_and(|v| v == "0") {
        return None;
    }
    let absolute = |v: std::ffi::OsString| Some(PathBuf::from(v)).filter(|p| p.is_absolute());
    let base = std::env::var_os("XDG_CACHE_HOME")
        .and_then(absolute)
        .or_else(|| {
            std::env::var_os("HOME")
                .and_then(absolute)
                .map(|h| h.join(".cache"))
        })?;
    Some(base.join("hemi"))
}

fn hash_of(f: impl FnOnce(&mut DefaultHasher)) -> u64 {
    let mut h = DefaultHasher::new();
    f(&mut h);
    h.finish()
}

fn cache_file_name(variant: &Variant) -> String {
    let key = hash_of(|h| {
        env!("CARGO_PKG_VERSION").hash(h);
        SOURCES.hash(h);
        variant.hash(h);
        variant.defines().hash(h);
    });
    let stem = variant.entry_file.replace('.', "-");
    format!("{stem}-{key:016x}.spv")
}

const SPIRV_MAGIC: u32 = 0x0723_0203;

/// A cache entry's words, if the file is whole: SPIR-V (its magic number
/// first) followed by the two words of its hash.
fn read_cached(path: &Path) -> Option<Vec<u32>> {
    let bytes = std::fs::read(path).ok()?;
    if bytes.len() % 4 != 0 || bytes.len() < 4 * 7 {
        return None;
    }
    let mut words: Vec<u32> = bytemuck::pod_collect_to_vec(&bytes);
    let lo = words.pop()?;
    let hi = words.pop()?;
    let whole = words[0] == SPIRV_MAGIC
        && hash_of(|h| words.hash(h)) == (u64::from(hi) << 32 | u64::from(lo));
    whole.then_some(words)
}

/// Writes a cache entry, best effort: through a temporary file renamed into
/// place, so a reader never sees half of one.
fn write_cached(path: &Path, words: &[u32]) {
    let Some(dir) = path.parent() else {
        return;
    };
    let key = hash_of(|h| words.hash(h));
    let mut out: Vec<u32> = words.to_vec();
    out.extend([(key >> 32) as u32, key as u32]);
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    let written = std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(&tmp, bytemuck::cast_slice::<u32, u8>(&out)))
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return;
    }
    prune(dir);
}

/// The most entries kept: twelve variants are live at once (three entry
/// files, with and without f64 and ray query); the rest are older builds'.
const MAX_ENTRIES: usize = 32;

/// Removes the least recently written entries past [`MAX_ENTRIES`], best effort.
fn prune(dir: &Path) {
    let Ok(list) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<(std::time::SystemTime, PathBuf)> = list
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "spv"))
        .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
        .collect();
    if entries.len() <= MAX_ENTRIES {
        return;
    }
    entries.sort();
    for (_, p) in &entries[..entries.len() - MAX_ENTRIES] {
        let _ = std::fs::remove_file(p);
    }
}

/// Without optimisation, so the SPIR-V keeps its names: what the layout test reads.
pub fn compile_unoptimized(variant: &Variant) -> Result<Vec<u32>, VkError> {
    compile_with(variant, false)
}

fn compile_with(variant: &Variant, optimize: bool) -> Result<Vec<u32>, VkError> {
    let err = |message: String| VkError::Shader {
        file: variant.entry_file.to_string(),
        message,
    };
    let text = source(variant.entry_file).ok_or_else(|| err("no such shader".into()))?;
    let compiler =
        shaderc::Compiler::new().map_err(|e| err(format!("cannot start shaderc: {e}")))?;
    let mut opts =
        shaderc::CompileOptions::new().map_err(|e| err(format!("shaderc options: {e}")))?;
    opts.set_target_env(
        shaderc::TargetEnv::Vulkan,
        shaderc::EnvVersion::Vulkan1_2 as u32,
    );
    // SPIR-V 1.4+ is what VK_KHR_ray_query needs; Vulkan 1.2 accepts up to 1.5.
    opts.set_target_spirv(shaderc::SpirvVersion::V1_5);
    opts.set_optimization_level(if optimize {
        shaderc::OptimizationLevel::Performance
    } else {
        shaderc::OptimizationLevel::Zero
    });
    opts.set_warnings_as_errors();
    for (k, v) in variant.defines() {
        opts.add_macro_definition(&k, Some(&v));
    }
    opts.set_include_callback(|requested, _kind, _from, _depth| {
        source(requested)
            .map(|content| shaderc::ResolvedInclude {
                resolved_name: requested.to_string(),
                content: content.to_string(),
            })
            .ok_or_else(|| format!("shaders/{requested} does not exist"))
    });
    let out = compiler
        .compile_into_spirv(
            text,
            shaderc::ShaderKind::Compute,
            variant.entry_file,
            "main",
            Some(&opts),
        )
        .map_err(|e| err(e.to_string()))?;
    Ok(out.as_binary().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cache_returns_what_was_compiled_and_recompiles_a_damaged_entry() {
        let dir = tempfile::tempdir().unwrap();
        let v = Variant {
            entry_file: Variant::RAYCAST,
            float64: false,
            ray_query: false,
        };
        let fresh = compile(&v).unwrap();
        let (first, hit) = compile_cached_in(Some(dir.path()), &v).unwrap();
        assert!(!hit, "an empty cache had the entry");
        assert_eq!(first, fresh);
        let (second, hit) = compile_cached_in(Some(dir.path()), &v).unwrap();
        assert!(hit, "the entry just written was not read back");
        assert_eq!(second, fresh);
        // Another variant has its own entry.
        let other = Variant { float64: true, ..v };
        assert!(!compile_cached_in(Some(dir.path()), &other).unwrap().1);
        let entry = dir.path().join(cache_file_name(&v));
        let whole = std::fs::read(&entry).unwrap();
        // A flipped bit, a cut-off file, a file of another length: compiled again.
        let mut flipped = whole.clone();
        flipped[whole.len() / 2] ^= 4;
        for damaged in [
            flipped,
            whole[..whole.len() - 4].to_vec(),
            whole[..7].to_vec(),
        ] {
            std::fs::write(&entry, &damaged).unwrap();
            let (words, hit) = compile_cached_in(Some(dir.path()), &v).unwrap();
            assert!(!hit, "a damaged entry was read");
            assert_eq!(words, fresh);
            assert_eq!(
                std::fs::read(&entry).unwrap(),
                whole,
                "the entry was not rewritten"
            );
        }
        let names = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(names, 2, "temporary files left behind");
        // Older builds' entries are pruned, the newest kept.
        for i in 0..MAX_ENTRIES + 5 {
            std::fs::write(dir.path().join(format!("old-{i:02}.spv")), b"x").unwrap();
        }
        std::fs::remove_file(&entry).unwrap();
        assert!(!compile_cached_in(Some(dir.path()), &v).unwrap().1);
        let left = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(left, MAX_ENTRIES);
        assert!(entry.exists(), "the entry just written was pruned");
    }
}
