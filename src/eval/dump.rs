//! Pictures of what a stage computed, for looking at: colour | predicted depth | GT depth | error.

use crate::frame::PosedFrame;
use crate::raster::DepthMap;
use image::{Rgb, RgbImage};
use std::path::Path;

/// Turbo-like colour map of t ∈ [0, 1] (blue → green → red), black for invalid.
pub fn colour_map(t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let r = (1.5 - (4.0 * t - 3.0).abs()).clamp(0.0, 1.0);
    let g = (1.5 - (4.0 * t - 2.0).abs()).clamp(0.0, 1.0);
    let b = (1.5 - (4.0 * t - 1.0).abs()).clamp(0.0, 1.0);
    Rgb([(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8])
}

/// A depth map coloured over [0, `max_m`] (black = invalid).
pub fn depth_image(depth: &DepthMap, max_m: f32) -> RgbImage {
    let (w, h) = depth.size();
    RgbImage::from_fn(w, h, |x, y| {
        let d = *depth.get(x, y);
        if d > 0.0 {
            colour_map(d / max_m)
        } else {
            Rgb([0, 0, 0])
        }
    })
}

/// Writes `<prefix>_<id>.png`: colour, prediction, GT and |relative error| (0–30 %) side by side.
pub fn write_depth_panel(
    dir: &Path,
    prefix: &str,
    frame: &PosedFrame,
    pred: &DepthMap,
) -> Result<(), image::ImageError> {
    std::fs::create_dir_all(dir).map_err(image::ImageError::IoError)?;
    let (w, h) = frame.size();
    let max = frame
        .depth
        .as_ref()
        .map(|d| d.as_slice().iter().fold(0.0f32, |m, v| m.max(*v)))
        .unwrap_or(5.0)
        .max(1.0);
    let mut panel = RgbImage::new(4 * w, h);
    image::imageops::replace(&mut panel, &frame.rgb, 0, 0);
    image::imageops::replace(&mut panel, &depth_image(pred, max), i64::from(w), 0);
    if let Some(gt) = &frame.depth {
        image::imageops::replace(&mut panel, &depth_image(gt, max), 2 * i64::from(w), 0);
        let err = RgbImage::from_fn(w, h, |x, y| {
            let (g, p) = (*gt.get(x, y), *pred.get(x, y));
            if g <= 0.0 {
                Rgb([0, 0, 0])
            } else if p <= 0.0 {
                Rgb([255, 255, 255])
            } else {
                colour_map(((p - g).abs() / g) / 0.3)
            }
        });
        image::imageops::replace(&mut panel, &err, 3 * i64::from(w), 0);
    }
    panel.save(dir.join(format!("{prefix}_{:06}.png", frame.id)))
}

/// A stable pseudo-random colour per label.
fn label_colour(label: u64) -> Rgb<u8> {
    let h = crate::synth::rng::mix64(label.wrapping_add(0x51));
    Rgb([
        (h & 0xFF) as u8 | 0x30,
        ((h >> 8) & 0xFF) as u8 | 0x30,
        ((h >> 16) & 0xFF) as u8 | 0x30,
    ])
}

/// Writes `instances_<id>.png`: colour | candidate regions | reconstructed planes (by class colour,
/// black = none) | GT plane instances.
pub fn write_instance_panel(
    dir: &Path,
    frame: &PosedFrame,
    det: &crate::detect::Detections,
    rec: &crate::reconstruct::Reconstruction,
    gt_labels: &[u16],
) -> Result<(), image::ImageError> {
    std::fs::create_dir_all(dir).map_err(image::ImageError::IoError)?;
    let (w, h) = frame.size();
    let s = det.scale.max(1);
    let (gw, gh) = det.labels.size();
    let grid = |x: u32, y: u32| ((x / s).min(gw - 1), (y / s).min(gh - 1));
    let regions = RgbImage::from_fn(w, h, |x, y| {
        let (gx, gy) = grid(x, y);
        label_colour(u64::from(*det.labels.get(gx, gy)))
    });
    let planes = RgbImage::from_fn(w, h, |x, y| {
        let (gx, gy) = grid(x, y);
        rec.planes
            .iter()
            .enumerate()
            .find(|(_, p)| *p.mask.get(gx, gy))
            .map_or(Rgb([0, 0, 0]), |(i, p)| {
                let c = p.class.colour();
                let shade = 0.6 + 0.4 * ((i * 37 % 11) as f32 / 10.0);
                Rgb(c.map(|v| (f32::from(v) * shade) as u8))
            })
    });
    let gt = RgbImage::from_fn(w, h, |x, y| {
        let l = gt_labels[(y * w + x) as usize];
        if l == 0 {
            Rgb([0, 0, 0])
        } else {
            label_colour(u64::from(l) * 7)
        }
    });
    let mut panel = RgbImage::new(4 * w, h);
    image::imageops::replace(&mut panel, &frame.rgb, 0, 0);
    image::imageops::replace(&mut panel, &regions, i64::from(w), 0);
    image::imageops::replace(&mut panel, &planes, 2 * i64::from(w), 0);
    image::imageops::replace(&mut panel, &gt, 3 * i64::from(w), 0);
    panel.save(dir.join(format!("instances_{:06}.png", frame.id)))
}
