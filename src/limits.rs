//! Resource limits, checked before allocating: what an image's sample buffers,
//! a scene's geometry and BVH, and a decoded texture take in host memory, and
//! how much the machine has free.
//!
//! The byte counts are upper estimates of the peak, so a check refuses work
//! that would not fit rather than letting the kernel's OOM killer end a long
//! render. They are per-element constants with their breakdown next to them;
//! when a data structure grows, its constant here must grow too.
//!
//! [`MemoryBudget::system`] is `MemAvailable` from `/proc/meminfo`, lowered by
//! the `HEMI_MEMORY_LIMIT` environment variable (bytes, or with a K/M/G/T
//! suffix, powers of 1024) where a farm wants to cap each job.

/// Peak bytes per pixel of a CPU render and its output:
/// the accumulator's f64 sum and sum of squares (2 × 3 × 8 = 48), the tile
/// results of one pass, which cover the whole image before they are merged
/// (another 48), then, while the accumulator is still alive, the f32 mean
/// image (12) and the encoder's buffers (EXR: a flat f32 copy and its encoded
/// bytes, at most 2 × 12). 48 + 48 = 96 is the larger of the two phases.
pub const BYTES_PER_PIXEL: u64 = 96;

/// Bytes per triangle of the scene itself, alive from loading to the end of
/// the render: indices and material (16), and the copy made when degenerate
/// triangles are dropped (16).
pub const SCENE_BYTES_PER_TRIANGLE: u64 = 32;

/// Bytes per vertex of the scene itself: position, two UV sets and colour in
/// f32 (12 + 8 + 8 + 16 = 44), rounded up to 48.
pub const SCENE_BYTES_PER_VERTEX: u64 = 48;

/// Bytes per triangle of the loader's decoded primitives, freed when loading
/// ends: the index accessor as f64 (3 × 8 = 24) and as u32 (12), and the
/// primitive's triangles (12).
pub const DECODE_BYTES_PER_TRIANGLE: u64 = 48;

/// Bytes per vertex of the loader's decoded primitives: the accessors as f64
/// (position 24, two UV sets 32, colour 32) and as f32 (12 + 16 + 16): 132,
/// rounded up to 144.
pub const DECODE_BYTES_PER_VERTEX: u64 = 144;

/// Bytes per triangle of preparing and rendering, after loading: the corner
/// copy (36), the BVH builder's primitive bounds (32), up to 2N nodes of
/// 32 bytes, built in per-subtree vectors and then flattened (2 × 64), the
/// leaf-ordered corners (36), the triangle order (4), the CPU's 8-wide copy
/// (wide nodes and 320-byte groups of up to eight triangles: 66–70 on the
/// sample models, ≤ 80 taken here) and normals (12): 328, rounded up to 336.
pub const PREPARE_BYTES_PER_TRIANGLE: u64 = 336;

/// The memory a scene takes, counted while it is loaded: the scene's arrays
/// and textures stay to the end, and on top of them comes the larger of the
/// loader's decoded primitives (freed when loading ends) and the BVH and
/// per-triangle data that preparing builds after that.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneEstimate {
    /// Triangles and vertices in the flattened scene (every instance counted).
    pub triangles: u64,
    pub vertices: u64,
    /// Triangles and vertices the loader decodes (each mesh once).
    pub decoded_triangles: u64,
    pub decoded_vertices: u64,
    /// Peak bytes of decoding the textures ([`texture_bytes`]).
    pub texture_bytes: u64,
}

impl SceneEstimate {
    pub fn bytes(&self) -> u64 {
        let m = |n: u64, per: u64| n.saturating_mul(per);
        let scene = m(self.triangles, SCENE_BYTES_PER_TRIANGLE)
            .saturating_add(m(self.vertices, SCENE_BYTES_PER_VERTEX))
            .saturating_add(self.texture_bytes);
        let decode = m(self.decoded_triangles, DECODE_BYTES_PER_TRIANGLE)
            .saturating_add(m(self.decoded_vertices, DECODE_BYTES_PER_VERTEX));
        let prepare = m(self.triangles, PREPARE_BYTES_PER_TRIANGLE);
        scene.saturating_add(decode.max(prepare))
    }
}

/// Bytes per texel of a texture: the decoder's output (at most RGBA f32, 16),
/// its 8-bit RGBA conversion (4), the linear RGBA f32 image (16) and the
/// scene's copy of it (16): 52, rounded up to 64.
pub const BYTES_PER_TEXEL: u64 = 64;

/// Where a [`MemoryBudget`] came from, for messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BudgetSource {
    /// `MemAvailable` in `/proc/meminfo`.
    MemAvailable,
    /// The `HEMI_MEMORY_LIMIT` environment variable.
    EnvLimit,
    /// Set by the caller (tests, library users).
    Given,
}

impl std::fmt::Display for BudgetSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BudgetSource::MemAvailable => "MemAvailable in /proc/meminfo",
            BudgetSource::EnvLimit => "HEMI_MEMORY_LIMIT",
            BudgetSource::Given => "the memory budget",
        })
    }
}

/// How many bytes of host memory a render may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBudget {
    pub bytes: u64,
    pub source: BudgetSource,
}

/// A resource check that failed: what was needed and what there was.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{what} needs about {} of memory, but only {} is available ({limit})", human(*.needed), human(*.available))]
pub struct MemoryError {
    pub what: String,
    pub needed: u64,
    pub available: u64,
    /// Where the available figure came from.
    pub limit: BudgetSource,
}

impl MemoryBudget {
    pub fn given(bytes: u64) -> MemoryBudget {
        MemoryBudget {
            bytes,
            source: BudgetSource::Given,
        }
    }

    /// The machine's free memory, capped by `HEMI_MEMORY_LIMIT`; `Ok(None)`
    /// where neither is known (no `/proc/meminfo`). A malformed variable is an error.
    pub fn system() -> Result<Option<MemoryBudget>, String> {
        let avail = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| parse_meminfo(&t))
            .map(|bytes| MemoryBudget {
                bytes,
                source: BudgetSource::MemAvailable,
            });
        let env = match std::env::var("HEMI_MEMORY_LIMIT") {
            Ok(v) => Some(MemoryBudget {
                bytes: parse_size(&v).ok_or_else(|| {
                    format!("HEMI_MEMORY_LIMIT='{v}' is not a size (e.g. 512M, 8G or bytes)")
                })?,
                source: BudgetSource::EnvLimit,
            }),
            Err(_) => None,
        };
        Ok(match (avail, env) {
            (Some(a), Some(e)) => Some(if e.bytes < a.bytes { e } else { a }),
            (a, e) => a.or(e),
        })
    }

    /// Refuses `needed` bytes for `what` when they exceed the budget.
    pub fn check(&self, what: impl FnOnce() -> String, needed: u64) -> Result<(), MemoryError> {
        if needed <= self.bytes {
            Ok(())
        } else {
            Err(MemoryError {
                what: what(),
                needed,
                available: self.bytes,
                limit: self.source,
            })
        }
    }

    /// The budget left after `bytes` are spent.
    pub fn less(&self, bytes: u64) -> MemoryBudget {
        MemoryBudget {
            bytes: self.bytes.saturating_sub(bytes),
            source: self.source,
        }
    }
}

/// Peak bytes of rendering a `width × height` image ([`BYTES_PER_PIXEL`]).
pub fn image_bytes(width: u32, height: u32) -> u64 {
    u64::from(width) * u64::from(height) * BYTES_PER_PIXEL
}

/// Peak bytes of decoding a `width × height` texture ([`BYTES_PER_TEXEL`]).
pub fn texture_bytes(width: u32, height: u32) -> u64 {
    u64::from(width) * u64::from(height) * BYTES_PER_TEXEL
}

/// `MemAvailable` in bytes from the text of `/proc/meminfo`.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut parts = line.split_whitespace().skip(1);
    let value: u64 = parts.next()?.parse().ok()?;
    match parts.next() {
        Some("kB") => value.checked_mul(1024),
        None => Some(value),
        Some(_) => None,
    }
}

/// `123`, `64K`, `512M`, `8G`, `1T` (powers of 1024; an optional trailing `B`
/// or `iB`). `None` for anything else, including zero-free garbage and overflow.
pub fn parse_size(s: &str) -> Option<u64> {
    let s = s.trim();
    let s = s
        .strip_suffix("iB")
        .or_else(|| s.strip_suffix('B'))
        .unwrap_or(s);
    let (digits, shift) = match s.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => {
            let shift = match c.to_ascii_uppercase() {
                'K' => 10,
                'M' => 20,
                'G' => 30,
                'T' => 40,
                _ => return None,
            };
            (&s[..i], shift)
        }
        _ => (s, 0),
    };
    let n: u64 = digits.trim().parse().ok()?;
    n.checked_mul(1u64 << shift)
}

/// `1.5 GiB`, `12.0 MiB`, `512 bytes`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["KiB", "MiB", "GiB", "TiB", "PiB"];
    if bytes < 1024 {
        return format!("{bytes} bytes");
    }
    let mut v = bytes as f64 / 1024.0;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    format!("{v:.1} {}", UNITS[unit])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_is_parsed_in_kib() {
        let text = "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   2048 kB\n";
        assert_eq!(parse_meminfo(text), Some(2048 * 1024));
        assert_eq!(parse_meminfo("MemTotal: 5 kB\n"), None);
        assert_eq!(parse_meminfo("MemAvailable: x kB\n"), None);
    }

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("123"), Some(123));
        assert_eq!(parse_size("64K"), Some(64 << 10));
        assert_eq!(parse_size("512m"), Some(512 << 20));
        assert_eq!(parse_size("8GiB"), Some(8 << 30));
        assert_eq!(parse_size("2 GB"), Some(2 << 30));
        assert_eq!(parse_size("1T"), Some(1 << 40));
        for bad in [
            "",
            "G",
            "-1",
            "1.5G",
            "12Q",
            "99999999999999999999",
            "16777216T",
        ] {
            assert_eq!(parse_size(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn check_names_what_was_needed_and_what_there_was() {
        let b = MemoryBudget::given(1 << 20);
        assert!(b.check(|| "x".into(), 1 << 20).is_ok());
        let e = b
            .check(|| "a 1000x1000 image".into(), image_bytes(1000, 1000))
            .unwrap_err();
        assert_eq!(e.needed, 96_000_000);
        let msg = e.to_string();
        assert!(msg.contains("a 1000x1000 image"), "{msg}");
        assert!(msg.contains("91.6 MiB") && msg.contains("1.0 MiB"), "{msg}");
        assert_eq!(b.less(2 << 20).bytes, 0);
    }

    #[test]
    fn scene_estimate_takes_the_larger_of_decoding_and_preparing() {
        let decoding = SceneEstimate {
            triangles: 10,
            vertices: 0,
            decoded_triangles: 100,
            decoded_vertices: 0,
            texture_bytes: 7,
        };
        assert_eq!(decoding.bytes(), 10 * 32 + 7 + 100 * 48);
        let preparing = SceneEstimate {
            decoded_triangles: 10,
            ..decoding
        };
        assert_eq!(preparing.bytes(), 10 * 32 + 7 + 10 * 336);
        let huge = SceneEstimate {
            triangles: u64::MAX,
            ..decoding
        };
        assert_eq!(huge.bytes(), u64::MAX, "saturates");
    }

    #[test]
    fn human_sizes() {
        assert_eq!(human(512), "512 bytes");
        assert_eq!(human(1536), "1.5 KiB");
        assert_eq!(human(3 << 30), "3.0 GiB");
    }
}
