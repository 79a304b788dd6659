//! File helpers shared by the readers: listing, text parsing with line/field context, image decoding.

use super::DatasetError;
use crate::raster::{DepthMap, Raster};
use image::{DynamicImage, RgbImage};
use std::path::Path;

/// File names (not paths) in `dir`, sorted.
pub fn list_dir(dir: &Path) -> Result<Vec<String>, DatasetError> {
    let entries = std::fs::read_dir(dir).map_err(|source| DatasetError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| DatasetError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        if let Some(name) = entry.file_name().to_str() {
            names.push(name.to_string());
        }
    }
    names.sort();
    Ok(names)
}

/// Reads a whole text file.
pub fn read_text(path: &Path) -> Result<String, DatasetError> {
    std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses whitespace-separated numbers of one line, requiring exactly `expected` of them
/// (`expected = 0` accepts any count).
pub fn parse_numbers(
    path: &Path,
    line: usize,
    field: &str,
    text: &str,
    expected: usize,
) -> Result<Vec<f64>, DatasetError> {
    let mut out = Vec::with_capacity(expected);
    for (i, tok) in text.split_whitespace().enumerate() {
        let v: f64 = tok.parse().map_err(|_| DatasetError::Parse {
            path: path.to_path_buf(),
            line,
            field: field.to_string(),
            message: format!("value {} `{tok}` is not a number", i + 1),
        })?;
        out.push(v);
    }
    if expected != 0 && out.len() != expected {
        return Err(DatasetError::Parse {
            path: path.to_path_buf(),
            line,
            field: field.to_string(),
            message: format!("expected {expected} numbers, found {}", out.len()),
        });
    }
    Ok(out)
}

/// Parses a whole file of numbers (any line layout) and requires exactly `expected` of them.
pub fn parse_number_file(
    path: &Path,
    field: &str,
    expected: usize,
) -> Result<Vec<f64>, DatasetError> {
    let text = read_text(path)?;
    parse_numbers(path, 0, field, &text, expected)
}

/// Parses a 4×4 row-major matrix from a file (whitespace separated).
pub fn parse_matrix4_file(path: &Path, field: &str) -> Result<[f64; 16], DatasetError> {
    let v = parse_number_file(path, field, 16)?;
    let mut m = [0.0; 16];
    m.copy_from_slice(&v);
    Ok(m)
}

fn open_image(path: &Path) -> Result<DynamicImage, DatasetError> {
    let reader = image::ImageReader::open(path)
        .map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    reader.decode().map_err(|source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// Decodes a colour image as RGB8 (grey and RGBA are converted).
pub fn read_rgb(path: &Path) -> Result<RgbImage, DatasetError> {
    Ok(open_image(path)?.into_rgb8())
}

/// Size of an image from its header, without decoding the pixels.
pub fn image_size(path: &Path) -> Result<(u32, u32), DatasetError> {
    image::image_dimensions(path).map_err(|source| DatasetError::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// How a 16-bit depth PNG encodes metres.
#[derive(Debug, Clone, Copy)]
pub struct DepthEncoding {
    /// Stored units per metre (1000 for millimetres, 5000 for TUM).
    pub units_per_metre: f64,
    /// Raw values that also mean "invalid" besides 0 (7-Scenes uses 65535).
    pub invalid: Option<u16>,
}

/// Decodes a single-channel 16-bit depth PNG into metres (0 = invalid), requiring `expected` size
/// when given.
pub fn read_depth(
    path: &Path,
    enc: DepthEncoding,
    expected: Option<(u32, u32)>,
) -> Result<DepthMap, DatasetError> {
    let img = open_image(path)?;
    let DynamicImage::ImageLuma16(buf) = img else {
        return Err(DatasetError::PixelFormat {
            path: path.to_path_buf(),
            what: "depth",
            expected: "16-bit",
            found: format!("{:?}", img.color()),
        });
    };
    let (w, h) = buf.dimensions();
    if let Some(expected) = expected
        && expected != (w, h)
    {
        return Err(DatasetError::ImageSize {
            path: path.to_path_buf(),
            expected,
            got: (w, h),
        });
    }
    let scale = 1.0 / enc.units_per_metre;
    let data = buf
        .into_raw()
        .into_iter()
        .map(|raw| {
            if raw == 0 || Some(raw) == enc.invalid {
                0.0
            } else {
                (f64::from(raw) * scale) as f32
            }
        })
        .collect();
    Raster::from_vec(w, h, data).map_err(|e| DatasetError::Parse {
        path: path.to_path_buf(),
        line: 0,
        field: "depth".into(),
        message: e.to_string(),
    })
}

/// Resizes a colour image (triangle filter) when its size differs from `(w, h)`.
pub fn resize_rgb(img: RgbImage, w: u32, h: u32) -> RgbImage {
    if img.dimensions() == (w, h) {
        return img;
    }
    image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle)
}

/// The numeric stem of a file name (`"frame-000012.color.png"` with prefix `"frame-"` → 12).
pub fn numeric_stem(name: &str, prefix: &str) -> Option<u64> {
    let rest = name.strip_prefix(prefix)?;
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok()
}
