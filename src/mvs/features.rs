//! Per-frame matching descriptors at the working resolution, computed once per frame and cached so
//! that a frame reused as a source later costs nothing more.
//!
//! The descriptor is the locally standardised intensity `z = (g − μ) / (σ + ε)` over a 5×5 window of
//! the box-downsampled grey image: invariant to local gain and offset (so exposure changes between
//! views do not matter), and smooth, so it can be sampled bilinearly. Summed absolute differences of
//! z over a window approximate zero-mean normalised cross-correlation.

use crate::frame::PosedFrame;
use crate::geometry::Intrinsics;
use crate::raster::Raster;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

/// Default noise floor ε of the standardisation, grey levels (0–255): keeps nearly textureless
/// regions from amplifying sensor noise.
pub const STD_EPSILON: f32 = 3.0;
/// Half size of the standardisation window (5×5).
const STD_RADIUS: usize = 2;

/// Features of one frame.
#[derive(Debug, Clone)]
pub struct FrameFeatures {
    /// Frame id.
    pub frame_id: u64,
    /// Working-resolution intrinsics.
    pub intrinsics: Intrinsics,
    /// Box-downsampled grey image (0–255) at working resolution: the guide for edge-aware steps.
    pub grey: Raster<f32>,
    /// Standardised intensity at working resolution (the matching descriptor).
    pub descriptor: Raster<f32>,
}

/// Grey value (0–255) of an RGB pixel (Rec. 601 luma).
pub fn luma(p: &image::Rgb<u8>) -> f32 {
    0.299 * f32::from(p.0[0]) + 0.587 * f32::from(p.0[1]) + 0.114 * f32::from(p.0[2])
}

/// Full-resolution grey image.
pub fn grey_full(frame: &PosedFrame) -> Raster<f32> {
    let (w, h) = frame.rgb.dimensions();
    Raster::from_vec(w, h, frame.rgb.pixels().map(luma).collect())
        .unwrap_or_else(|_| Raster::filled(w, h, 0.0))
}

/// Averages `factor × factor` blocks (the size rounded down).
pub fn box_downsample(src: &Raster<f32>, factor: u32) -> Raster<f32> {
    let f = factor.max(1) as usize;
    let (w, h) = (
        (src.width() as usize / f).max(1),
        (src.height() as usize / f).max(1),
    );
    let sw = src.width() as usize;
    let s = src.as_slice();
    let norm = 1.0 / (f * f) as f32;
    let mut out = vec![0.0f32; w * h];
    for (y, row) in out.chunks_mut(w).enumerate() {
        for (x, o) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for dy in 0..f {
                let base = (y * f + dy) * sw + x * f;
                acc += s[base..base + f].iter().sum::<f32>();
            }
            *o = acc * norm;
        }
    }
    Raster::from_vec(w as u32, h as u32, out)
        .unwrap_or_else(|_| Raster::filled(w as u32, h as u32, 0.0))
}

/// Locally standardised intensity over a (2r+1)² window, borders clamped.
pub fn standardise(grey: &Raster<f32>, epsilon: f32) -> Raster<f32> {
    let (w, h) = (grey.width() as usize, grey.height() as usize);
    let g = grey.as_slice();
    let r = STD_RADIUS as isize;
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut s, mut s2, mut n) = (0.0f32, 0.0f32, 0.0f32);
            for dy in -r..=r {
                let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                for dx in -r..=r {
                    let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                    let v = g[yy * w + xx];
                    s += v;
                    s2 += v * v;
                    n += 1.0;
                }
            }
            let mean = s / n;
            let var = (s2 / n - mean * mean).max(0.0);
            out[y * w + x] = (g[y * w + x] - mean) / (var.sqrt() + epsilon);
        }
    }
    Raster::from_vec(w as u32, h as u32, out)
        .unwrap_or_else(|_| Raster::filled(w as u32, h as u32, 0.0))
}

/// Separable [1 2 1]/4 blur (borders clamped). Bilinear sampling at a half-pixel offset attenuates
/// near-Nyquist detail that integer positions keep, which pulls matches toward integer disparities
/// ("pixel locking", 2 % depth bias on a fronto-parallel test plane); removing that band first
/// makes the cost shift-invariant.
pub fn blur121(src: &Raster<f32>) -> Raster<f32> {
    let (w, h) = (src.width() as usize, src.height() as usize);
    let s = src.as_slice();
    let mut tmp = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (l, r) = (x.saturating_sub(1), (x + 1).min(w - 1));
            tmp[y * w + x] = 0.25 * (s[y * w + l] + 2.0 * s[y * w + x] + s[y * w + r]);
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let (u, d) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            out[y * w + x] = 0.25 * (tmp[u * w + x] + 2.0 * tmp[y * w + x] + tmp[d * w + x]);
        }
    }
    Raster::from_vec(w as u32, h as u32, out)
        .unwrap_or_else(|_| Raster::filled(w as u32, h as u32, 0.0))
}

/// Computes the features of a frame at `1 / work_scale` resolution.
pub fn compute(frame: &PosedFrame, work_scale: u32, epsilon: f32) -> FrameFeatures {
    let grey = box_downsample(&grey_full(frame), work_scale);
    let descriptor = blur121(&standardise(&grey, epsilon));
    FrameFeatures {
        frame_id: frame.id,
        intrinsics: frame.intrinsics.downscaled(work_scale),
        grey,
        descriptor,
    }
}

/// A bounded cache of frame features by frame id (most recently used kept).
#[derive(Debug)]
pub struct FeatureCache {
    capacity: usize,
    entries: Mutex<VecDeque<Arc<FrameFeatures>>>,
}

impl FeatureCache {
    /// A cache holding at most `capacity` frames.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            entries: Mutex::new(VecDeque::new()),
        }
    }

    /// The cached features of `frame`, computing (and caching) them if needed. Returns whether they
    /// were computed now.
    pub fn get_or_compute(
        &self,
        frame: &PosedFrame,
        work_scale: u32,
        epsilon: f32,
    ) -> (Arc<FrameFeatures>, bool) {
        if let Ok(mut entries) = self.entries.lock()
            && let Some(pos) = entries.iter().position(|f| {
                f.frame_id == frame.id && f.intrinsics == frame.intrinsics.downscaled(work_scale)
            })
        {
            let f = entries
                .remove(pos)
                .unwrap_or_else(|| Arc::new(compute(frame, work_scale, epsilon)));
            entries.push_back(Arc::clone(&f));
            return (f, false);
        }
        let f = Arc::new(compute(frame, work_scale, epsilon));
        if let Ok(mut entries) = self.entries.lock() {
            entries.push_back(Arc::clone(&f));
            while entries.len() > self.capacity {
                entries.pop_front();
            }
        }
        (f, true)
    }

    /// Number of cached frames.
    pub fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_downsample_averages_blocks() {
        let r = Raster::from_fn(4, 2, |x, y| (x + 4 * y) as f32);
        let d = box_downsample(&r, 2);
        assert_eq!(d.size(), (2, 1));
        assert_eq!(
            d.as_slice(),
            &[(0.0 + 1.0 + 4.0 + 5.0) / 4.0, (2.0 + 3.0 + 6.0 + 7.0) / 4.0]
        );
    }

    #[test]
    fn standardised_intensity_ignores_gain_and_offset() {
        let a = Raster::from_fn(16, 16, |x, y| ((x * 7 + y * 13) % 23) as f32 * 5.0);
        let b = Raster::from_fn(16, 16, |x, y| 20.0 + 2.0 * *a.get(x, y));
        // With ε small relative to σ, z is nearly invariant (ε breaks exact invariance on purpose).
        let (za, zb) = (standardise(&a, STD_EPSILON), standardise(&b, STD_EPSILON));
        for (p, q) in za.as_slice().iter().zip(zb.as_slice()) {
            assert!((p - q).abs() < 0.1, "{p} vs {q}");
        }
    }
}
