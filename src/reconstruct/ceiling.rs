//! Ceilings, placed by where they meet the walls.
//!
//! A painted ceiling gives plane MVS nothing to match: its flat cost curves take whatever depth
//! the edge-aware aggregation carries in, usually the far wall's or beyond (the seed-7 room's
//! ceiling, `docs/MVS.md`). The walls below it are fixed by the floor they stand on (`contact`),
//! so where a region above the horizon adjoins a wall in the image, the ray between the two
//! pixels meets the wall's plane on the ceiling's edge, and those points give the ceiling's height.
//! The ceiling is none of the paper's 11 classes, so it is not reported as a plane; it serves the
//! stitched depth only.

use super::grid::FrameGrid;
use super::{Kept, LEVEL_DEG, contact};
use crate::geometry::Intrinsics;
use crate::raster::Raster;
use glam::DVec3;

/// Fewest wall-top points for a ceiling.
const MIN_POINTS: usize = 8;
/// Points within this relative difference of the median height are inliers …
const INLIER_BAND: f64 = 0.05;
/// … and at least this fraction must be: one ceiling, not the tops of walls of several heights or
/// a boundary between two regions of one wall.
const MIN_INLIER_FRACTION: f64 = 0.7;
/// The ceiling lies at least this far above the camera, m …
const MIN_ABOVE_CAMERA_M: f64 = 0.3;
/// … and, where the camera's height is known, at least this far above the floor, m: a region
/// boundary across a wall lower down is not a ceiling edge.
const MIN_ABOVE_FLOOR_M: f64 = 1.9;

/// A region whose matched inverse depth is more than this many times the ceiling's …
const IN_FRONT_FACTOR: f64 = 2.0;
/// … in more than this fraction of its pixels lies in front of the ceiling, not on it.
const IN_FRONT_FRACTION: f64 = 0.5;

/// The [`contact::boundary_contacts`] of the region `mask` (grid box `bbox`) with the walls:
/// `walls` holds `j + 1` at the pixels of wall `j`, of plane `wall_q[j]`, and 0 elsewhere.
pub fn wall_contacts(
    mask: &Raster<bool>,
    bbox: [u32; 4],
    walls: &Raster<u16>,
    wall_q: &[DVec3],
    k_grid: &Intrinsics,
) -> Vec<DVec3> {
    contact::boundary_contacts(
        mask,
        bbox,
        k_grid,
        0,
        |x, y| {
            usize::from(*walls.get(x, y))
                .checked_sub(1)
                .and_then(|j| wall_q.get(j).copied())
        },
        |_, _, _| true,
    )
}

/// The level plane (`qᵀX = 1`, camera frame, `up` the camera-frame world up) through the wall-top
/// `contacts`: at their median height above the camera, where enough of them agree on it and it
/// is high enough (`floor_below`: the camera's height above the floor, where known).
pub fn ceiling_on_wall_tops(
    up: DVec3,
    contacts: &[DVec3],
    floor_below: Option<f64>,
) -> Option<DVec3> {
    if contacts.len() < MIN_POINTS {
        return None;
    }
    let heights: Vec<f64> = contacts.iter().map(|p| p.dot(up)).collect();
    let h = super::median(heights.clone())?;
    let min_height = floor_below.map_or(MIN_ABOVE_CAMERA_M, |f| {
        MIN_ABOVE_CAMERA_M.max(MIN_ABOVE_FLOOR_M - f)
    });
    if h < min_height {
        return None;
    }
    let inliers = heights
        .iter()
        .filter(|x| (*x - h).abs() <= INLIER_BAND * h)
        .count();
    (inliers as f64 >= MIN_INLIER_FRACTION * heights.len() as f64).then_some(up / h)
}

/// Whether a region is mostly seen well in front of the ceiling `q` (`qᵀX = 1`, camera frame):
/// `pixels` gives each of its pixels' ray and matched inverse depth along it (`s` with the
/// pixel's point at `ray / s`). A blank ceiling's matched depth is noise, mostly carried in from
/// the walls below, which lie beyond it along upward rays; a near object above the horizon (the
/// lamp globe of `recordings/synth_room1`: 90 % of its pixels under half the ceiling's depth,
/// the ceilings of that sequence 0–15 %) is matched in front of it.
pub fn mostly_in_front(q: DVec3, pixels: impl Iterator<Item = (DVec3, f64)>) -> bool {
    let (mut n, mut in_front) = (0usize, 0usize);
    for (ray, s) in pixels {
        n += 1;
        in_front += usize::from(s.is_finite() && s > IN_FRONT_FACTOR * q.dot(ray));
    }
    in_front as f64 > IN_FRONT_FRACTION * n as f64
}

/// A region is taken for a ceiling only where this fraction of its pixels look above the horizon.
const CEILING_MIN_UPWARD: f64 = 0.9;

/// Places the ceilings among `kept`: a region above the horizon whose plane is neither upright nor
/// level below the camera (a level one above, a slanted one, or none: plane MVS fails on a blank
/// ceiling) and that adjoins upright planes takes the level plane at the height where it meets
/// them, and is planar (`up` the camera-frame world up, `camera_height` the camera's height above
/// the floor where known). Four 300-frame rooms, 100 frames each: stitched AbsRel on seeds 3 / 7
/// 0.0660 / 0.0820 (level ceilings stitched as pooled) → 0.0581 / 0.0510, seeds 1 and 5
/// unchanged; mean plane AP 0.633 → 0.637 (slanted "box" ceilings no longer reported). Upright
/// planar regions are left alone: a wall seen above a tall cabinet would meet the cabinet's top.
pub fn place_ceilings(kept: &mut [Kept], up: DVec3, camera_height: Option<f64>, grid: &FrameGrid) {
    let upright_sin = contact::UPRIGHT_DEG.to_radians().sin();
    let (gw, gh) = grid.size;
    let mut walls = Raster::filled(gw, gh, 0u16);
    let mut wall_q = Vec::new();
    for k in kept.iter().filter(|k| {
        k.planar
            && k.q
                .try_normalize()
                .is_some_and(|n| n.dot(up).abs() < upright_sin)
    }) {
        let Ok(label) = u16::try_from(wall_q.len() + 1) else {
            break;
        };
        wall_q.push(k.q);
        for (w, m) in walls.as_mut_slice().iter_mut().zip(k.mask.as_slice()) {
            if *m && *w == 0 {
                *w = label;
            }
        }
    }
    let level_cos = LEVEL_DEG.to_radians().cos();
    for k in kept.iter_mut() {
        // Not upright and not level below the camera: a non-planar region, a level one above,
        // or a slanted one (plane MVS failed on it).
        let upright_or_below =
            k.q.try_normalize()
                .is_some_and(|n| n.dot(up).abs() < upright_sin || n.dot(-up) > level_cos);
        if wall_q.is_empty() || (k.planar && upright_or_below) {
            continue;
        }
        let (mut pixels, mut upward) = (0usize, 0usize);
        for (x, y) in k.pixels() {
            pixels += 1;
            upward += usize::from(grid.ray(x, y).dot(up) > 0.0);
        }
        if (upward as f64) < CEILING_MIN_UPWARD * pixels as f64 {
            continue;
        }
        let contacts = wall_contacts(&k.mask, k.bbox, &walls, &wall_q, &grid.k);
        if let Some(q) = ceiling_on_wall_tops(up, &contacts, camera_height) {
            // A near object above the horizon (a lamp globe) whose matched depth lies well
            // in front of the ceiling is not the ceiling: the ceiling is what lies farthest
            // along an upward ray.
            let pixels = k.pixels().map(|(x, y)| {
                let r = grid.ray(x, y);
                (r, grid.inverse_depth(x, y))
            });
            if mostly_in_front(q, pixels) {
                continue;
            }
            k.q = q;
            k.planar = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 40×30 grid with f = 20 at the centre: a wall at z = 4 (camera looking along +z, up = −y)
    /// fills rows 10..30, the region above it rows 0..10.
    fn scene() -> (Raster<bool>, Raster<u16>, Intrinsics) {
        let k = Intrinsics::new(20.0, 20.0, 19.5, 14.5, 40, 30).unwrap();
        let mask = Raster::from_fn(40, 30, |_, y| y < 10);
        let walls = Raster::from_fn(40, 30, |_, y| u16::from(y >= 10));
        (mask, walls, k)
    }

    #[test]
    fn wall_top_points_lie_on_the_wall_at_the_boundary_height() {
        let (mask, walls, k) = scene();
        let wall = DVec3::new(0.0, 0.0, 0.25);
        let points = wall_contacts(&mask, [0, 0, 40, 30], &walls, &[wall], &k);
        assert_eq!(points.len(), 40, "one per column along the boundary");
        for p in &points {
            assert!((p.z - 4.0).abs() < 1e-12, "{p}");
            // Row 9.5 is 5 rows above the centre row 14.5: y = −5 / 20 × 4 = −1.
            assert!((p.y + 1.0).abs() < 1e-12, "{p}");
        }
    }

    #[test]
    fn the_ceiling_is_the_level_plane_at_the_median_height() {
        let (mask, walls, k) = scene();
        let wall = DVec3::new(0.0, 0.0, 0.25);
        let points = wall_contacts(&mask, [0, 0, 40, 30], &walls, &[wall], &k);
        let up = DVec3::new(0.0, -1.0, 0.0);
        let q = ceiling_on_wall_tops(up, &points, None).unwrap();
        assert!((q - up / 1.0).length() < 1e-12, "{q}");
        // With the camera 1.5 m above the floor, a boundary 1 m above the camera (2.5 m above the
        // floor) is a ceiling; with it 0.5 m above the floor (1.5 m) it is not.
        assert!(ceiling_on_wall_tops(up, &points, Some(1.5)).is_some());
        assert!(ceiling_on_wall_tops(up, &points, Some(0.5)).is_none());
    }

    #[test]
    fn wall_tops_of_two_heights_give_no_ceiling() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        let at = |h: f64, i: usize| DVec3::new(i as f64 * 0.1, -h, 3.0);
        let split: Vec<DVec3> = (0..10)
            .map(|i| at(if i < 5 { 1.0 } else { 1.3 }, i))
            .collect();
        assert!(ceiling_on_wall_tops(up, &split, None).is_none());
        let mostly: Vec<DVec3> = (0..10)
            .map(|i| at(if i < 8 { 1.0 } else { 1.3 }, i))
            .collect();
        assert!(ceiling_on_wall_tops(up, &mostly, None).is_some());
        assert!(
            ceiling_on_wall_tops(up, &mostly[..7], None).is_none(),
            "too few points"
        );
        let low: Vec<DVec3> = (0..10).map(|i| at(0.2, i)).collect();
        assert!(
            ceiling_on_wall_tops(up, &low, None).is_none(),
            "below 0.3 m above the camera"
        );
    }

    #[test]
    fn a_region_matched_well_in_front_of_the_ceiling_is_not_the_ceiling() {
        // Ceiling 2 m above the camera (up = −y); rays 45° up meet it 2 m ahead (s = 0.5 at z).
        let q = DVec3::new(0.0, -0.5, 0.0);
        let ray = DVec3::new(0.0, -1.0, 1.0);
        assert!((q.dot(ray) - 0.5).abs() < 1e-12);
        let region = |near: usize, s_near: f64| {
            (0..10).map(move |i| (ray, if i < near { s_near } else { 0.4 }))
        };
        // Six of ten pixels at 0.4 m depth (s = 2.5 > 2 × 0.5): in front.
        assert!(mostly_in_front(q, region(6, 2.5)));
        // Five of ten is not more than half; six at 1.1 m (s = 0.9 < 2 × 0.5) are not far
        // enough in front.
        assert!(!mostly_in_front(q, region(5, 2.5)));
        assert!(!mostly_in_front(q, region(6, 0.9)));
        // Unmatched pixels (NaN) count as not in front.
        assert!(!mostly_in_front(q, region(6, f64::NAN)));
    }
}
