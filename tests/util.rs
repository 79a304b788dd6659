use image::{ImageBuffer, Luma, Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// A fresh temporary directory, removed when dropped.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// A deterministic colour test pattern.
pub fn rgb(w: u32, h: u32, seed: u8) -> RgbImage {
    ImageBuffer::from_fn(w, h, |x, y| {
        Rgb([
            (x * 17) as u8 ^ seed,
            (y * 31) as u8,
            (x + y) as u8 ^ seed.rotate_left(3),
        ])
    })
}

/// Writes a 16-bit depth PNG from raw values produced by `f(x, y)`.
pub fn write_depth(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> u16) {
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| Luma([f(x, y)]))
        .save(path)
        .expect("write depth");
}

/// Row-major 4×4 pose text of a pure translation.
pub fn pose_line(tx: f64, ty: f64, tz: f64) -> String {
    format!("1 0 0 {tx} 0 1 0 {ty} 0 0 1 {tz} 0 0 0 1")
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `shared/data/...` beside the repository, when present (developer machines and CI have it).
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = repo().join("..").join("shared").join("data").join(rel);
    p.is_dir().then_some(p)
}

/// The median of `v` (the upper one of an even count); `v` must not be empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
