//! Plane instance detection from the target image alone, so it runs concurrently with plane MVS on
//! the same frame (paper §3.1; the reference's Mask R-CNN branch, §5).
//!
//! The default [`RegionDetector`] is training-free: a graph-based over-segmentation of the colour
//! image at working resolution into candidate regions, each with a binary mask, a soft mask σ (the
//! fraction of its 3×3 neighbourhood inside the region, so σ ≈ 0.5 on the boundary) and a score from
//! its size and compactness. Over-segmentation is deliberate: regions that lie on one plane are
//! merged by the reconstruction stage once MVS planes exist, and candidates that are not planar are
//! rejected there; classes are assigned there from geometry (gravity, height) too.

pub mod segment;

use crate::classes::PlaneClass;
use crate::frame::PosedFrame;
use crate::raster::Raster;
use serde::{Deserialize, Serialize};

/// One detected plane instance. Masks live on the detector's grid (`1/scale` of the image).
#[derive(Debug, Clone)]
pub struct PlaneInstance {
    /// Box `[x0, y0, x1, y1)` in full-resolution pixels; the mask lies inside it (consumers scan
    /// only the box).
    pub bbox: [u32; 4],
    /// Detection score in (0, 1).
    pub score: f32,
    /// Binary mask on the detector grid.
    pub mask: Raster<bool>,
    /// Soft mask σ ∈ [0, 1] on the detector grid.
    pub soft: Raster<f32>,
    /// Semantic class, once known.
    pub class: Option<PlaneClass>,
}

impl PlaneInstance {
    /// The instance of a region with binary `mask` on a grid of `1/scale` of the image, the mask
    /// lying inside `within` (`[x0, y0, x1, y1)` on the grid, scanned alone): its tight box, its
    /// soft mask σ (the fraction of each pixel's 3×3 neighbourhood inside the region, so
    /// σ ≈ 0.5 on the boundary) and a score from its size and compactness (large, compact regions
    /// are likelier planes; final scores come from reconstruction).
    pub fn from_mask(mask: Raster<bool>, within: [u32; 4], scale: u32) -> Self {
        let (w, h) = mask.size();
        let mut b = [u32::MAX, u32::MAX, 0u32, 0u32];
        let mut area = 0usize;
        for y in within[1]..within[3].min(h) {
            for x in within[0]..within[2].min(w) {
                if *mask.get(x, y) {
                    b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
                    area += 1;
                }
            }
        }
        if area == 0 {
            b = [0; 4];
        }
        // Only the box (for σ, the box grown by one pixel) can be non-zero.
        let mut soft = Raster::filled(w, h, 0.0f32);
        for y in b[1].saturating_sub(1)..(b[3] + 1).min(h) {
            for x in b[0].saturating_sub(1)..(b[2] + 1).min(w) {
                let (mut inside, mut total) = (0u32, 0u32);
                for dy in -1i32..=1 {
                    for dx in -1i32..=1 {
                        let (xx, yy) = (x as i32 + dx, y as i32 + dy);
                        if xx >= 0 && yy >= 0 && xx < w as i32 && yy < h as i32 {
                            total += 1;
                            inside += u32::from(*mask.get(xx as u32, yy as u32));
                        }
                    }
                }
                *soft.get_mut(x, y) = inside as f32 / total.max(1) as f32;
            }
        }
        let box_area = ((b[2] - b[0]) * (b[3] - b[1])).max(1) as f32;
        let fill = area as f32 / box_area;
        let size = (area as f32 / (0.02 * (w * h) as f32)).min(1.0);
        let s = scale.max(1);
        Self {
            bbox: [b[0] * s, b[1] * s, b[2] * s, b[3] * s],
            score: (0.2 + 0.4 * fill + 0.4 * size).clamp(0.01, 0.99),
            mask,
            soft,
            class: None,
        }
    }

    /// Pixels in the binary mask.
    pub fn area(&self) -> usize {
        self.mask.as_slice().iter().filter(|m| **m).count()
    }

    /// The box on the detector grid of `1/scale` (columns, rows), clamped to the mask's size.
    pub fn grid_box(&self, scale: u32) -> (std::ops::Range<u32>, std::ops::Range<u32>) {
        let s = scale.max(1);
        let (w, h) = self.mask.size();
        let [x0, y0, x1, y1] = self.bbox;
        (
            (x0 / s).min(w)..x1.div_ceil(s).min(w),
            (y0 / s).min(h)..y1.div_ceil(s).min(h),
        )
    }
}

/// What a detector returns for one frame.
#[derive(Debug, Clone)]
pub struct Detections {
    /// Frame id.
    pub frame_id: u64,
    /// Detector grid is `1/scale` of the image.
    pub scale: u32,
    /// Region label per detector-grid pixel (`u32::MAX` where no instance).
    pub labels: Raster<u32>,
    /// Instances; `labels` value k refers to `instances[k]`.
    pub instances: Vec<PlaneInstance>,
    /// Fine texture per detector-grid pixel, where the detector measures it: the colour standard
    /// deviation (0–255 per channel, L2 over RGB) of the image pixels of the 3×3 grid pixels
    /// around it (12×12 image pixels at scale 4). The grid's mean colours alias fine periodic
    /// texture (wallpaper stripes beating with the grid), while this stays high over all of it and
    /// low over a flat picture, window or door (seed-1 frames 80 and 110, region means: pieces of
    /// the striped wall 6.9–14.6, the picture on it 5.5–5.6), so reconstruction can keep such a
    /// surface apart from a coplanar wall of the same mean colour.
    pub texture: Option<Raster<f32>>,
}

/// A plane-instance detector.
pub trait Detector: Send + Sync {
    /// Short name.
    fn name(&self) -> &'static str;
    /// Detects plane instance candidates in the target image.
    fn detect(&self, frame: &PosedFrame) -> Detections;
}

/// Settings of the region detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegionConfig {
    /// Detector grid is `1/scale` of the image. By default 4 (the MVS working resolution).
    pub scale: u32,
    /// Segmentation scale k (colour units): larger gives larger regions. By default 400: on
    /// 100-frame subsets of four 300-frame synthetic rooms (seeds 5 / 1 / 3 / 7), k = 200 / 300 /
    /// 400 / 500 / 600 / 900 gave mean plane AP 0.633 / 0.643 / 0.642 / 0.641 / 0.637 / 0.617,
    /// AP@0.2 m 0.522 / 0.541 / 0.545 / 0.543 / 0.539 / 0.519 and semantic mAP 0.429 / 0.436 /
    /// 0.469 / 0.466 / 0.436 / 0.445 (2026-12-19). Regions that merge back when coplanar cost
    /// little; a window or a box face merged into the wall behind it is lost.
    pub k: f32,
    /// Smallest region, detector-grid pixels. By default 60 (≈ 0.3 % of a 160×120 grid): on the
    /// 100-frame subsets (seeds 5 / 1 / 3 / 7, 2026-12-23) plane AP 0.760 / 0.635 / 0.738 / 0.611,
    /// where 40 gave 0.761 / 0.632 / 0.735 / 0.613 (seed-7 semantic mAP 0.477 → 0.443) and 80 gave
    /// 0.757 / 0.634 / 0.710 / 0.589. Smoothing the colour with a [1 2 1] tent on the grid before
    /// segmenting (against the beat of fine stripes with the 4-pixel boxes) lost AP everywhere at
    /// k = 400: 0.749 / 0.636 / 0.738 / 0.611 → 0.697 / 0.608 / 0.604 / 0.437, `synth_room1`
    /// 0.296 → 0.233.
    pub min_size: u32,
}

impl Default for RegionConfig {
    fn default() -> Self {
        Self {
            scale: 4,
            k: 400.0,
            min_size: 60,
        }
    }
}

/// The training-free default detector.
#[derive(Debug, Clone, Default)]
pub struct RegionDetector {
    /// Settings.
    pub config: RegionConfig,
}

/// Grid pixels on each side of a grid pixel over which [`Detections::texture`] is measured.
const TEXTURE_RADIUS: usize = 1;

/// Box-downsampled colour (f32, 0–255, interleaved) of a frame, and the fine texture of each grid
/// pixel ([`Detections::texture`]).
fn colour_downsampled(frame: &PosedFrame, scale: u32) -> (Vec<f32>, Raster<f32>, u32, u32) {
    let (w, h) = frame.size();
    let f = scale.max(1) as usize;
    let (ww, wh) = ((w as usize / f).max(1), (h as usize / f).max(1));
    let (w, h) = (w as usize, h as usize);
    let raw = frame.rgb.as_raw();
    let mut out = Vec::with_capacity(ww * wh * 3);
    // Per grid pixel: the mean squared colour norm, for the texture.
    let mut squares = Vec::with_capacity(ww * wh);
    // Sums over each grid pixel of one grid row, in integers (exact): colour, and squared colour
    // norm. Read row by row from the raw buffer; with a float sum of squares added to the former
    // per-pixel `get_pixel` loop, detection took 0.8 ms more per 640×480 frame (criterion).
    let mut row_sums = vec![[0u64; 4]; ww];
    let norm = 1.0 / (f * f) as f32;
    for y in 0..wh {
        row_sums.iter_mut().for_each(|a| *a = [0; 4]);
        for dy in 0..f {
            let py = (y * f + dy).min(h - 1);
            let row = &raw[3 * w * py..3 * w * (py + 1)];
            for (x, acc) in row_sums.iter_mut().enumerate() {
                // Image columns of this grid pixel, the last repeated past the image's edge.
                let (x0, x1) = (x * f, (x * f + f).min(w));
                let (mut r, mut g, mut b, mut sq) = (0u32, 0u32, 0u32, 0u32);
                for p in row[3 * x0..3 * x1].chunks_exact(3) {
                    let [pr, pg, pb] = [p[0], p[1], p[2]].map(u32::from);
                    r += pr;
                    g += pg;
                    b += pb;
                    sq += pr * pr + pg * pg + pb * pb;
                }
                let missing = (x0 + f - x1) as u32;
                if missing > 0 {
                    let p = &row[3 * (w - 1)..3 * w];
                    let [pr, pg, pb] = [p[0], p[1], p[2]].map(u32::from);
                    r += missing * pr;
                    g += missing * pg;
                    b += missing * pb;
                    sq += missing * (pr * pr + pg * pg + pb * pb);
                }
                for (a, v) in acc.iter_mut().zip([r, g, b, sq]) {
                    *a += u64::from(v);
                }
            }
        }
        for a in &row_sums {
            out.extend(a[..3].iter().map(|s| *s as f32 * norm));
            squares.push(a[3] as f32 * norm);
        }
    }
    let texture = window_spread(&out, &squares, ww, wh);
    (out, texture, ww as u32, wh as u32)
}

/// The colour standard deviation over the [`TEXTURE_RADIUS`] window of every grid pixel (clipped
/// at the border), from the grid pixels' mean colours (interleaved) and mean squared colour
/// norms: separable box sums over planes of f32, which vectorise.
fn window_spread(means: &[f32], squares: &[f32], ww: usize, wh: usize) -> Raster<f32> {
    let r = TEXTURE_RADIUS;
    let window = |plane: Vec<f32>| box_cols(&box_rows(&plane, ww, r), ww, r);
    let channel = |c: usize| window(means.iter().skip(c).step_by(3).copied().collect());
    let (red, green, blue) = (channel(0), channel(1), channel(2));
    let squares = window(squares.to_vec());
    // Grid pixels in the clipped window along one axis of length `len`.
    let count = |i: usize, len: usize| ((i + r + 1).min(len) - i.saturating_sub(r)) as f32;
    let mut spread = Vec::with_capacity(ww * wh);
    for y in 0..wh {
        let cy = count(y, wh);
        for x in 0..ww {
            let i = y * ww + x;
            let inv_n = 1.0 / (count(x, ww) * cy);
            let (mr, mg, mb) = (red[i] * inv_n, green[i] * inv_n, blue[i] * inv_n);
            let var = squares[i] * inv_n - (mr * mr + mg * mg + mb * mb);
            spread.push(var.max(0.0).sqrt());
        }
    }
    Raster::from_vec(ww as u32, wh as u32, spread)
        .unwrap_or_else(|_| Raster::filled(ww as u32, wh as u32, 0.0))
}

/// Sums of a row-major plane of `ww`-sample rows over ±`r` samples along each row (clipped at
/// the border).
fn box_rows(src: &[f32], ww: usize, r: usize) -> Vec<f32> {
    let mut dst = src.to_vec();
    for (d_row, s_row) in dst.chunks_mut(ww).zip(src.chunks(ww)) {
        for d in 1..=r.min(ww.saturating_sub(1)) {
            add_into(&mut d_row[..ww - d], &s_row[d..]);
            add_into(&mut d_row[d..], &s_row[..ww - d]);
        }
    }
    dst
}

/// Sums of a row-major plane of `ww`-sample rows over ±`r` rows (clipped at the border).
fn box_cols(src: &[f32], ww: usize, r: usize) -> Vec<f32> {
    let mut dst = src.to_vec();
    let wh = src.len() / ww.max(1);
    for d in 1..=r.min(wh.saturating_sub(1)) {
        for y in 0..wh - d {
            let (lo, hi) = (y * ww, (y + d) * ww);
            add_into(&mut dst[lo..lo + ww], &src[hi..hi + ww]);
            add_into(&mut dst[hi..hi + ww], &src[lo..lo + ww]);
        }
    }
    dst
}

/// `dst[i] += src[i]`.
fn add_into(dst: &mut [f32], src: &[f32]) {
    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
}

impl Detector for RegionDetector {
    fn name(&self) -> &'static str {
        "regions"
    }

    fn detect(&self, frame: &PosedFrame) -> Detections {
        let c = self.config;
        let (rgb, texture, w, h) = colour_downsampled(frame, c.scale);
        let (labels, n) = segment::segment(&rgb, w, h, c.k, c.min_size);
        let mut masks: Vec<Raster<bool>> = vec![Raster::filled(w, h, false); n];
        let mut boxes = vec![[u32::MAX, u32::MAX, 0u32, 0u32]; n];
        for (i, &l) in labels.as_slice().iter().enumerate() {
            let (x, y) = (i as u32 % w, i as u32 / w);
            let b = &mut boxes[l as usize];
            *b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
            masks[l as usize].as_mut_slice()[i] = true;
        }
        let instances = masks
            .into_iter()
            .zip(boxes)
            .map(|(mask, within)| PlaneInstance::from_mask(mask, within, c.scale))
            .collect();
        Detections {
            frame_id: frame.id,
            scale: c.scale,
            labels,
            instances,
            texture: Some(texture),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_box_covers_the_pixel_box_and_stays_on_the_grid() {
        let inst = PlaneInstance {
            bbox: [5, 8, 17, 40],
            score: 0.5,
            mask: Raster::filled(6, 9, false),
            soft: Raster::filled(6, 9, 0.0),
            class: None,
        };
        // Pixels 5..17 are grid columns 1..5 (17/4 rounded up); rows 8..40 → 2..10, clamped to 9.
        assert_eq!(inst.grid_box(4), (1..5, 2..9));
    }

    #[test]
    fn every_mask_pixel_lies_in_its_box() {
        let seq = crate::synth::SynthSequence::new(crate::synth::SynthConfig::new(5, 4));
        let frame = crate::dataset::FrameSource::read(&seq, 1).unwrap();
        let det = RegionDetector::default().detect(&frame);
        assert!(det.instances.len() > 3);
        for inst in &det.instances {
            let (xs, ys) = inst.grid_box(det.scale);
            let (w, h) = inst.mask.size();
            for y in 0..h {
                for x in 0..w {
                    if *inst.mask.get(x, y) || *inst.soft.get(x, y) > 0.5 {
                        assert!(xs.contains(&x) && ys.contains(&y), "({x}, {y}) outside");
                    }
                }
            }
        }
    }

    /// Stripes one pixel wide alternating black and grey 100 on the left half, flat grey on the
    /// right: over a 12×12 window of stripes each channel has mean 50 and standard deviation 50,
    /// so the texture is √3 · 50 ≈ 86.6; on the flat half it is 0, and a window over both lies
    /// between.
    #[test]
    fn texture_is_the_colour_spread_over_the_window_around_each_grid_pixel() {
        let k = crate::geometry::Intrinsics::new(40.0, 40.0, 23.5, 23.5, 48, 48).unwrap();
        let rgb = image::RgbImage::from_fn(48, 48, |x, _| match x {
            0..24 if x % 2 == 0 => image::Rgb([0, 0, 0]),
            0..24 => image::Rgb([100, 100, 100]),
            _ => image::Rgb([50, 50, 50]),
        });
        let frame = PosedFrame::new(0, 0, rgb, None, k, crate::geometry::Pose::IDENTITY).unwrap();
        let det = RegionDetector::default().detect(&frame);
        let texture = det.texture.expect("the region detector measures texture");
        assert_eq!(texture.size(), (12, 12));
        let striped = *texture.get(2, 5);
        assert!((striped - 50.0 * 3f32.sqrt()).abs() < 1e-3, "{striped}");
        assert_eq!(*texture.get(9, 5), 0.0);
        let across = *texture.get(6, 5);
        assert!(across > 0.0 && across < striped, "{across}");
    }
}
