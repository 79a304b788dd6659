//! Cleaning of per-frame GT plane masks as the reference's test set was cleaned
//! (`planemvs_reference.md` §9.2, `clean_seg.py`), so that AP and the segmentation metrics score
//! the same targets the paper's numbers were scored on:
//!
//! 1. A pixel of plane k is *consistent* when the plane's depth there is within 0.1 m of the GT
//!    depth, or the GT depth is invalid.
//! 2. Plane k is kept only if its consistent pixels that are also bright (‖RGB‖ > 20) with valid GT
//!    depth cover at least half of its original area.
//! 3. The consistent mask is dilated 3×3 and split into 8-connected components; components under
//!    200 pixels, or whose area over their box diagonal is under 10 pixels (slivers thinner than
//!    about 10 pixels), are dropped. The plane keeps its consistent pixels inside the kept
//!    components.
//!
//! Without a tiny-fragment rule, a one-pixel-wide strip of a wall at the image border would count
//! as a target that no detector could be expected to find.

use crate::frame::PosedFrame;
use crate::geometry::WorldPlane;
use crate::raster::Raster;
use std::collections::HashMap;

/// Plane depth and GT depth agree within this, metres.
const CONSISTENT_DEPTH_M: f64 = 0.1;
/// Pixels darker than this (‖RGB‖) do not count as good support.
const MIN_BRIGHTNESS: f64 = 20.0;
/// A plane needs this fraction of its area consistent, bright and with valid depth.
const MIN_GOOD_FRACTION: f64 = 0.5;
/// Components smaller than this are dropped, pixels.
const MIN_COMPONENT_PIXELS: usize = 200;
/// Components whose area / box diagonal is below this are dropped, pixels.
const MIN_AREA_PER_DIAGONAL: f64 = 10.0;

/// The cleaned GT instance labels of one frame (0 = no plane). `planes` are the world planes by id;
/// a label without a world plane is checked for area and shape only.
pub fn clean_gt_labels(
    frame: &PosedFrame,
    labels: &Raster<u16>,
    depth: &Raster<f32>,
    planes: &HashMap<u16, WorldPlane>,
) -> Raster<u16> {
    let (w, h) = labels.size();
    let cam_planes: HashMap<u16, _> = planes
        .iter()
        .filter_map(|(id, p)| Some((*id, p.to_cam(&frame.world_from_cam)?)))
        .collect();
    let k = frame.intrinsics;
    // Per plane: its consistent pixels (also as a raster), its area and its good-support count.
    let mut consistent = Raster::filled(w, h, false);
    let mut members: HashMap<u16, Vec<(u32, u32)>> = HashMap::new();
    let mut area: HashMap<u16, usize> = HashMap::new();
    let mut good: HashMap<u16, usize> = HashMap::new();
    for y in 0..h {
        for x in 0..w {
            let l = *labels.get(x, y);
            if l == 0 {
                continue;
            }
            *area.entry(l).or_default() += 1;
            let d = f64::from(*depth.get(x, y));
            let valid = d > f64::from(super::VALID_DEPTH_MIN);
            let agrees = !valid
                || cam_planes.get(&l).is_none_or(|p| {
                    p.depth_at(&k, f64::from(x), f64::from(y))
                        .is_some_and(|pd| (pd - d).abs() < CONSISTENT_DEPTH_M)
                });
            if !agrees {
                continue;
            }
            *consistent.get_mut(x, y) = true;
            members.entry(l).or_default().push((x, y));
            let bright = frame
                .rgb
                .get_pixel(x, y)
                .0
                .iter()
                .map(|c| f64::from(*c).powi(2))
                .sum::<f64>()
                .sqrt()
                > MIN_BRIGHTNESS;
            if valid && bright {
                *good.entry(l).or_default() += 1;
            }
        }
    }
    let mut out = Raster::filled(w, h, 0u16);
    let mut dilated = Raster::filled(w, h, false);
    let mut seen = Raster::filled(w, h, false);
    for (&l, &a) in &area {
        let pixels = members.get(&l).map(Vec::as_slice).unwrap_or_default();
        if (good.get(&l).copied().unwrap_or(0) as f64) < MIN_GOOD_FRACTION * a as f64 {
            continue;
        }
        let neighbours = |x: u32, y: u32| {
            (y.saturating_sub(1)..(y + 2).min(h))
                .flat_map(move |yy| (x.saturating_sub(1)..(x + 2).min(w)).map(move |xx| (xx, yy)))
        };
        // The consistent mask dilated 3×3 (cleared again below, so one raster serves every plane).
        for &(x, y) in pixels {
            for (xx, yy) in neighbours(x, y) {
                *dilated.get_mut(xx, yy) = true;
            }
        }
        // 8-connected components of the dilation; every one holds a member pixel, so seeding the
        // flood fill from the members finds them all.
        let mut touched = Vec::new();
        for &seed in pixels {
            if *seen.get(seed.0, seed.1) {
                continue;
            }
            *seen.get_mut(seed.0, seed.1) = true;
            let mut stack = vec![seed];
            let mut component = Vec::new();
            while let Some((x, y)) = stack.pop() {
                component.push((x, y));
                for (xx, yy) in neighbours(x, y) {
                    if *dilated.get(xx, yy) && !*seen.get(xx, yy) {
                        *seen.get_mut(xx, yy) = true;
                        stack.push((xx, yy));
                    }
                }
            }
            let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
            for &(x, y) in &component {
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            let diagonal = f64::from(x1 - x0 + 1).hypot(f64::from(y1 - y0 + 1));
            let n = component.len();
            if n >= MIN_COMPONENT_PIXELS && (n as f64) / diagonal >= MIN_AREA_PER_DIAGONAL {
                for &(x, y) in &component {
                    if *labels.get(x, y) == l && *consistent.get(x, y) {
                        *out.get_mut(x, y) = l;
                    }
                }
            }
            touched.extend(component);
        }
        for (x, y) in touched {
            *dilated.get_mut(x, y) = false;
            *seen.get_mut(x, y) = false;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Intrinsics, Pose};

    fn frame(w: u32, h: u32, grey: u8) -> PosedFrame {
        let k =
            Intrinsics::new(100.0, 100.0, f64::from(w) / 2.0, f64::from(h) / 2.0, w, h).unwrap();
        let rgb = image::RgbImage::from_pixel(w, h, image::Rgb([grey; 3]));
        PosedFrame::new(0, 0, rgb, None, k, Pose::IDENTITY).unwrap()
    }

    #[test]
    fn small_components_and_slivers_are_dropped_large_ones_kept() {
        let (w, h) = (60, 60);
        let mut labels = Raster::filled(w, h, 0u16);
        // Plane 1: a 20×20 block in the corner (dilated 21×21 = 441 px, 441 / 29.7 = 14.8) — kept.
        // Plane 2: a 3-px-wide strip 60 long (dilated 5×60 = 300 px > 200, but 300 / 60.2 = 5.0 < 10)
        //          — dropped as a sliver.
        // Plane 3: a 12×12 block (dilated 14×14 = 196 < 200) — dropped as small.
        for y in 0..20 {
            for x in 0..20 {
                *labels.get_mut(x, y) = 1;
            }
        }
        for y in 0..60 {
            for x in 40..43 {
                *labels.get_mut(x, y) = 2;
            }
        }
        for y in 40..52 {
            for x in 5..17 {
                *labels.get_mut(x, y) = 3;
            }
        }
        let depth = Raster::filled(w, h, 2.0f32);
        let out = clean_gt_labels(&frame(w, h, 128), &labels, &depth, &HashMap::new());
        let count = |l: u16| out.as_slice().iter().filter(|v| **v == l).count();
        assert_eq!((count(1), count(2), count(3)), (400, 0, 0));
    }

    #[test]
    fn a_plane_mostly_dark_or_off_its_depth_is_dropped() {
        let (w, h) = (40, 40);
        let labels = Raster::filled(w, h, 1u16);
        let depth = Raster::filled(w, h, 2.0f32);
        // Dark image: no pixel is good support.
        let dark = clean_gt_labels(&frame(w, h, 5), &labels, &depth, &HashMap::new());
        assert!(dark.as_slice().iter().all(|v| *v == 0));
        // Bright, and the fronto-parallel plane z = 2 agrees with the depth: kept whole.
        let planes = HashMap::from([(1u16, WorldPlane::new(glam::DVec3::Z, -2.0).unwrap())]);
        let kept = clean_gt_labels(&frame(w, h, 128), &labels, &depth, &planes);
        assert!(kept.as_slice().iter().all(|v| *v == 1));
        // The plane z = 2.5 is 0.5 m off everywhere: dropped.
        let off = HashMap::from([(1u16, WorldPlane::new(glam::DVec3::Z, -2.5).unwrap())]);
        let dropped = clean_gt_labels(&frame(w, h, 128), &labels, &depth, &off);
        assert!(dropped.as_slice().iter().all(|v| *v == 0));
    }
}
