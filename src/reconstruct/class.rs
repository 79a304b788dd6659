//! The semantic class of a reconstructed plane (one of the paper's 11) from its geometry and
//! appearance: level planes by their height above the floor, upright ones by size, colour, shape,
//! whether they hang on a wall and, for small faces standing on the floor, their extent.

use super::grid::FrameGrid;
use super::{FACE_MIN_FLOOR_CONTACTS, Kept, LEVEL_DEG, outline_owners};
use crate::classes::PlaneClass;
use crate::geometry::Intrinsics;
use glam::DVec3;

/// A small bright upright plane is a window only where its mean colour is pale (HSV saturation
/// below this), as white light and a bright sky are; a bright part of a poster is a picture. The
/// synthetic rooms' GT windows have mean-colour saturations of 0.002–0.10 and their pictures
/// 0.125–0.42 (every 15th frame); the detected bright poster parts that were called windows are
/// more saturated (seed-5 semantic mAP the same at 0.15, 0.2 and 0.3), and a bright blue sky is
/// about 0.3.
const WINDOW_MAX_SATURATION: f64 = 0.3;
/// A plane hangs on the wall it adjoins (see `hung_on_a_wall`) within this angle, degrees …
const HUNG_MAX_ANGLE_DEG: f64 = 5.0;
/// … and this relative difference of their distances.
const HUNG_MAX_OFFSET: f64 = 0.03;
/// A small upright face standing on the floor ([`furniture_face_class`]) is a wall where its top
/// is more than this above the floor, m …
const FACE_WALL_TOP_M: f64 = 2.0;
/// … a bed or sofa where its top is less than this, m, …
const FACE_SOFA_TOP_M: f64 = 0.95;
/// … and it is wider than this, m; else a box where its top is less than this …
const FACE_SOFA_WIDTH_M: f64 = 1.0;
/// … m, else a cabinet.
const FACE_LOW_TOP_M: f64 = 0.65;
/// Planes within this of upright are classed as upright surfaces, degrees (and within
/// [`LEVEL_DEG`] of level as level ones).
const UPRIGHT_CLASS_DEG: f64 = 25.0;

/// The class of kept plane `k`, `None` for a ceiling (a level plane above the camera, which is
/// none of the 11 classes). `hung`: it hangs on a wall ([`hung_on_a_wall`]); `up` the camera-frame
/// world up and `camera_height` the camera's height above the floor, where known.
pub fn plane_class(
    k: &Kept,
    hung: bool,
    up: Option<DVec3>,
    camera_height: Option<f64>,
    grid: &FrameGrid,
) -> Option<PlaneClass> {
    let n = k.q.normalize_or_zero();
    let dist = 1.0 / k.q.length().max(1e-9);
    let area_frac = k.area as f64 / grid.len() as f64;
    let level_cos = LEVEL_DEG.to_radians().cos();
    match up {
        Some(up) if n.dot(up) > level_cos => None,
        Some(up) if n.dot(-up) > level_cos => {
            let height = camera_height.map_or(0.0, |h| h - dist);
            Some(PlaneClass::of_level_surface(height, area_frac > 0.04))
        }
        Some(up) if n.dot(up).abs() < UPRIGHT_CLASS_DEG.to_radians().sin() => {
            let bright = k.colour.x + k.colour.y + k.colour.z;
            let (bw, bh) = (
                f64::from(k.bbox[2] - k.bbox[0]),
                f64::from(k.bbox[3] - k.bbox[1]),
            );
            Some(if area_frac > 0.06 && !hung {
                PlaneClass::Wall
            } else if bright > 3.0 * 200.0 && saturation(k.colour) < WINDOW_MAX_SATURATION {
                PlaneClass::Window
            } else if bright < 3.0 * 45.0 {
                PlaneClass::Monitor
            } else if bh > 1.8 * bw && bh > 0.4 * f64::from(grid.size.1) {
                PlaneClass::Door
            } else if let Some(class) = camera_height
                // A small upright plane that stands on the floor is furniture, not a picture
                // or window on a wall: 100-frame subsets of four 300-frame rooms, semantic
                // mAP 0.413 → 0.436 ("box & bin" AP 0.01–0.09 → 0.14–0.29 on seeds 3, 5, 7).
                .filter(|_| k.on_floor)
                .and_then(|h| furniture_face_class(k, up, h, &grid.k))
            {
                class
            } else {
                PlaneClass::Picture
            })
        }
        Some(_) => Some(PlaneClass::Box),
        None => Some(if area_frac > 0.06 {
            PlaneClass::Wall
        } else {
            PlaneClass::Picture
        }),
    }
}

/// Whether each kept plane hangs on a wall: it adjoins a larger plane on nearly the same plane
/// (normals within [`HUNG_MAX_ANGLE_DEG`], distances within [`HUNG_MAX_OFFSET`]), which it did not
/// merge with for its colour. Pictures, doors and windows lie millimetres before their wall; a
/// near door fills more of the view than a wall-sized share.
pub fn hung_on_a_wall(kept: &[Kept], owner: &[usize], grid: (u32, u32)) -> Vec<bool> {
    let cos_gate = HUNG_MAX_ANGLE_DEG.to_radians().cos();
    let coplanar = |a: DVec3, b: DVec3| {
        let (da, db) = (1.0 / a.length(), 1.0 / b.length());
        a.normalize_or_zero().dot(b.normalize_or_zero()) > cos_gate
            && (da - db).abs() < HUNG_MAX_OFFSET * da.max(db)
    };
    kept.iter()
        .enumerate()
        .map(|(i, k)| {
            outline_owners(k, i, owner, grid)
                .any(|j| j != usize::MAX && kept[j].area > k.area && coplanar(k.q, kept[j].q))
        })
        .collect()
}

/// The saturation (HSV: (max − min) / max, 0 for black) of an RGB colour.
fn saturation(rgb: DVec3) -> f64 {
    let max = rgb.max_element();
    if max > 0.0 {
        (max - rgb.min_element()) / max
    } else {
        0.0
    }
}

/// The class of a small upright plane `k` that stands on the floor, by its extent: the height of
/// its top above the floor (95th percentile of its pixels' heights on the plane; the camera
/// `camera_height` above the floor, `up` the camera-frame world up) and its width (5th to 95th
/// percentile along the plane's horizontal; `k_grid` the grid camera). `None` where its pixels do
/// not meet the plane.
pub fn furniture_face_class(
    k: &Kept,
    up: DVec3,
    camera_height: f64,
    k_grid: &Intrinsics,
) -> Option<PlaneClass> {
    let along = up.cross(k.q).try_normalize()?;
    let (mut heights, mut offsets): (Vec<f64>, Vec<f64>) = k
        .points_on_plane(k_grid)
        .map(|point| (camera_height + up.dot(point), along.dot(point)))
        .unzip();
    if heights.len() < FACE_MIN_FLOOR_CONTACTS {
        return None;
    }
    let quantile = |v: &mut Vec<f64>, q: f64| {
        let i = ((v.len() - 1) as f64 * q) as usize;
        *v.select_nth_unstable_by(i, f64::total_cmp).1
    };
    let top = quantile(&mut heights, 0.95);
    let width = quantile(&mut offsets, 0.95) - quantile(&mut offsets, 0.05);
    Some(if top > FACE_WALL_TOP_M {
        PlaneClass::Wall
    } else if top < FACE_SOFA_TOP_M && width > FACE_SOFA_WIDTH_M {
        PlaneClass::BedSofa
    } else if top < FACE_LOW_TOP_M {
        PlaneClass::Box
    } else {
        PlaneClass::Cabinet
    })
}
