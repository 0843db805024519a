//! Image output: PNG (sRGB, 8-bit, with exposure), OpenEXR and Radiance HDR
//! (linear float), PFM (linear float, written here: a ten-line format).
//!
//! Every writer goes through [`write_atomic`]: the image is written to a temp
//! file in the destination folder and renamed over the target only when
//! complete, so a crash, a full disk or an interrupt never leaves half a file.
//! [`check_output`] finds unwritable paths and unknown extensions before a
//! render starts.

use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Exr,
    Hdr,
    Pfm,
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: {msg}")]
pub struct OutputError {
    pub path: PathBuf,
    pub msg: String,
}

fn err(path: &Path, msg: impl Into<String>) -> OutputError {
    OutputError {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Format, OutputError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("exr") => Ok(Format::Exr),
            Some("hdr") => Ok(Format::Hdr),
            Some("pfm") => Ok(Format::Pfm),
            _ => Err(err(
                path,
                "unknown image extension (use .png, .exr, .hdr or .pfm)",
            )),
        }
    }
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Checks, before rendering, that `path` has a known extension and that its
/// folder exists and accepts a new file.
pub fn check_output(path: &Path) -> Result<Format, OutputError> {
    let format = Format::from_path(path)?;
    let dir = parent_dir(path);
    if !dir.is_dir() {
        let why = if dir.exists() {
            format!("{} is not a folder", dir.display())
        } else {
            format!("folder {} does not exist", dir.display())
        };
        return Err(err(path, why));
    }
    if path.is_dir() {
        return Err(err(path, "is a folder"));
    }
    tempfile::Builder::new()
        .prefix(".hemi-check-")
        .tempfile_in(dir)
        .map_err(|e| err(path, format!("cannot write in {}: {e}", dir.display())))?;
    Ok(format)
}

/// Writes `bytes` to `path` through a temp file in the same folder and a rename.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let dir = parent_dir(path);
    let mut tmp = tempfile::Builder::new()
        .prefix(".hemi-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| {
            err(
                path,
                format!("cannot create a temp file in {}: {e}", dir.display()),
            )
        })?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file_mut());
        write(&mut w).map_err(|e| err(path, format!("write failed: {e}")))?;
        w.flush()
            .map_err(|e| err(path, format!("write failed: {e}")))?;
    }
    tmp.as_file()
        .sync_all()
        .map_err(|e| err(path, format!("write failed: {e}")))?;
    // Temp files are created private (0600); a finished image is an ordinary file.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| err(path, format!("cannot set permissions: {e}")))?;
    }
    tmp.persist(path)
        .map_err(|e| err(path, format!("cannot rename into place: {}", e.error)))?;
    Ok(())
}

/// sRGB opto-electronic transfer function, linear to display value.
#[inline]
pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The 8-bit sRGB image of linear `pixels` scaled by `2^exposure`; NaN becomes 0.
pub fn to_srgb8(pixels: &[[f32; 3]], exposure: f32) -> Vec<u8> {
    let scale = exposure.exp2();
    pixels
        .iter()
        .flat_map(|p| {
            p.map(|c| {
                let v = linear_to_srgb((c * scale).max(0.0)).clamp(0.0, 1.0);
                if v.is_nan() {
                    0
                } else {
                    (v * 255.0 + 0.5) as u8
                }
            })
        })
        .collect()
}

/// Writes a linear RGB image (`width × height`, top row first) in the format of `path`.
pub fn write_image(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[[f32; 3]],
    exposure: f32,
) -> Result<(), OutputError> {
    let format = Format::from_path(path)?;
    if pixels.len() != width as usize * height as usize {
        return Err(err(path, "pixel count does not match the image size"));
    }
    let encode_err = |e: image::ImageError| std::io::Error::other(e.to_string());
    match format {
        Format::Png => {
            let bytes = to_srgb8(pixels, exposure);
            write_atomic(path, |w| {
                image::codecs::png::PngEncoder::new(w)
                    .write_image(&bytes, width, height, image::ExtendedColorType::Rgb8)
                    .map_err(encode_err)
            })
        }
        Format::Exr => {
            let flat: Vec<f32> = pixels.iter().flatten().copied().collect();
            let img = image::Rgb32FImage::from_raw(width, height, flat)
                .ok_or_else(|| err(path, "pixel buffer does not match the image size"))?;
            write_atomic(path, |w| {
                let mut cursor = std::io::Cursor::new(Vec::new());
                img.write_to(&mut cursor, image::ImageFormat::OpenExr)
                    .map_err(encode_err)?;
                w.write_all(cursor.get_ref())
            })
        }
        Format::Hdr => {
            let rgb: Vec<image::Rgb<f32>> = pixels.iter().map(|&p| image::Rgb(p)).collect();
            write_atomic(path, |w| {
                image::codecs::hdr::HdrEncoder::new(w)
                    .encode(&rgb, width as usize, height as usize)
                    .map_err(encode_err)
            })
        }
        Format::Pfm => write_atomic(path, |w| {
            // PFM stores rows bottom to top; a negative scale means little-endian.
            write!(w, "PF\n{width} {height}\n-1.0\n")?;
            for row in pixels.chunks(width as usize).rev() {
                for p in row {
                    for c in p {
                        w.write_all(&c.to_le_bytes())?;
                    }
                }
            }
            Ok(())
        }),
    }
}

use image::ImageEncoder;

/// Reads a colour PFM into linear RGB, top row first (for tests and `bench --reference`).
pub fn read_pfm(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), OutputError> {
    let data = std::fs::read(path).map_err(|e| err(path, e.to_string()))?;
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < data.len() && data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < data.len() && !data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(err(path, "truncated PFM header"));
        }
        fields.push(String::from_utf8_lossy(&data[start..pos]).into_owned());
    }
    pos += 1;
    if fields[0] != "PF" {
        return Err(err(path, "not a colour PFM (PF) file"));
    }
    let parse = |s: &str| s.parse::<u32>().map_err(|_| err(path, "bad PFM size"));
    let (w, h) = (parse(&fields[1])?, parse(&fields[2])?);
    let scale: f32 = fields[3].parse().map_err(|_| err(path, "bad PFM scale"))?;
    let n = (w as usize)
        .checked_mul(h as usize)
        .ok_or_else(|| err(path, "PFM too large"))?;
    let body = data.get(pos..).unwrap_or(&[]);
    if body.len() < n * 12 {
        return Err(err(path, "truncated PFM data"));
    }
    let mut px = vec![[0f32; 3]; n];
    for (k, chunk) in body.chunks_exact(4).take(n * 3).enumerate() {
        let b = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let v = if scale < 0.0 {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        };
        let (i, c) = (k / 3, k % 3);
        let (x, y) = (i % w as usize, i / w as usize);
        px[(h as usize - 1 - y) * w as usize + x][c] = v;
    }
    Ok((w, h, px))
}

/// Reads a linear RGB OpenEXR file (alpha, if any, dropped), top row first.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), OutputError> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| err(path, e.to_string()))?
        .with_guessed_format()
        .map_err(|e| err(path, e.to_string()))?;
    if reader.format() != Some(image::ImageFormat::OpenExr) {
        return Err(err(path, "not an OpenEXR file"));
    }
    let img = reader
        .decode()
        .map_err(|e| err(path, format!("cannot decode: {e}")))?
        .into_rgb32f();
    let (w, h) = img.dimensions();
    let px = img.pixels().map(|p| p.0).collect();
    Ok((w, h, px))
}

/// Reads a linear float image: `.exr` or `.pfm`, by extension.
pub fn read_linear(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), OutputError> {
    match Format::from_path(path)? {
        Format::Exr => read_exr(path),
        Format::Pfm => read_pfm(path),
        _ => Err(err(path, "a linear reference must be .exr or .pfm")),
    }
}
