//! Upright planes that stand on the floor, refitted from where they meet it.
//!
//! A blank wall gives plane MVS little to match, and its pooled plane is often several percent
//! off in distance and some degrees off in azimuth; the floor, textured and seen at every depth,
//! is the best-fitted plane in the frame, and its height is fused over the stream
//! ([`crate::geometry::FloorEstimator`]). Where an upright plane's mask adjoins the floor's in the
//! image, the ray between the two pixels meets the floor on the plane's bottom edge, so these
//! contact points fix the plane: its distance (the median along its normal) and, where they spread
//! along the plane, its azimuth (a total-least-squares line in the horizontal plane). An occlusion
//! edge (the floor seen below a table's front edge lies far behind it) would move the plane far,
//! so larger changes than [`MAX_CHANGE`] are not taken. Where the pooled plane is slanted (plane
//! MVS failed outright: a far wall 30–65° off), there is nothing to refit from, and the contact
//! line alone gives the upright plane ([`upright_plane_on_floor_line`]).

use crate::geometry::Intrinsics;
use crate::raster::Raster;
use glam::{DVec2, DVec3};

/// Planes within this of upright are refitted, degrees.
pub const UPRIGHT_DEG: f64 = 5.0;
/// Fewest contact points for a refit.
const MIN_POINTS: usize = 6;
/// Largest relative change of the plane's distance.
const MAX_CHANGE: f64 = 0.2;
/// Contact points farther than this (relative) from the median distance are outliers of the
/// azimuth fit.
const INLIER_BAND: f64 = 0.05;
/// At least this fraction of the contact points must be inliers: a region spanning two faces of a
/// box (one colour) meets the floor along two lines, and their median lies on neither (on the
/// seed-7 room, box faces within 0.2 m of GT depth went from 128 to 111 of 136 without this).
const MIN_INLIER_FRACTION: f64 = 0.5;
/// The azimuth is refitted only where the inlier points spread this far along the plane
/// (standard deviation), metres …
const MIN_SPREAD_M: f64 = 0.3;
/// … and turned by at most this, degrees.
const MAX_TURN_DEG: f64 = 10.0;
/// A contact line alone gives a plane ([`upright_plane_on_floor_line`]) where its points spread
/// this far along it (standard deviation; a straight run of about 0.7 m), metres. Shorter than
/// the refit's [`MIN_SPREAD_M`]: the plane is mostly held to the wall directions, so the line
/// gives its distance more than its azimuth. In the seed-3 room a blank wall met the floor along
/// a clean 1 m diagonal (spread 0.29 m) and was dropped at 0.3. Measured on four 300-frame rooms
/// (full sequences) at 0.15 / 0.2 / 0.3: mean plane AP 0.636 / 0.634 / 0.626, stitched AbsRel
/// 0.0477 / 0.0483 / 0.0539, map recall 0.577 / 0.591 / 0.591 (at 0.15 seed 5 lost a box face).
/// Each line of a corner ([`corner_on_floor_lines`]) needs the same: from 0.3, full-sequence AP
/// 0.634 → 0.635 (seed 5 0.737 → 0.741), map F-score 0.783 → 0.787.
const LINE_MIN_SPREAD_M: f64 = 0.2;

/// The camera-frame points where the region `mask` (on a grid with intrinsics `k_grid`, box
/// `bbox` = `[x0, y0, x1, y1)`) meets neighbours of known plane: for each mask pixel with a
/// 4-neighbour outside the mask in a direction `accept_step(x, y, (dx, dy))` accepts, the first
/// pixel in that direction, at most `max_gap` pixels past
/// the neighbour and before the mask resumes, for which `plane_at` gives a plane (`qᵀX = 1`); the
/// ray through the midpoint of the two pixels intersected with that plane, where it lies ahead.
pub fn boundary_contacts(
    mask: &Raster<bool>,
    bbox: [u32; 4],
    k_grid: &Intrinsics,
    max_gap: u32,
    plane_at: impl Fn(u32, u32) -> Option<DVec3>,
    accept_step: impl Fn(u32, u32, (i32, i32)) -> bool,
) -> Vec<DVec3> {
    let (w, h) = mask.size();
    let [x0, y0, x1, y1] = bbox;
    let mut out = Vec::new();
    for y in y0..y1.min(h) {
        for x in x0..x1.min(w) {
            if !*mask.get(x, y) {
                continue;
            }
            for (dx, dy) in [(1i32, 0i32), (-1, 0), (0, 1), (0, -1)] {
                // An interior step (or one off the grid) finds nothing: skip it before the
                // caller's test, which may be costlier (`floor_contacts_below` normalises two
                // rays).
                let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                let inside = nx >= 0 && ny >= 0 && nx < w as i32 && ny < h as i32;
                if !inside || *mask.get(nx as u32, ny as u32) || !accept_step(x, y, (dx, dy)) {
                    continue;
                }
                for step in 1..=1 + max_gap as i32 {
                    let (xx, yy) = (x as i32 + dx * step, y as i32 + dy * step);
                    if xx < 0 || yy < 0 || xx >= w as i32 || yy >= h as i32 {
                        break;
                    }
                    let (xx, yy) = (xx as u32, yy as u32);
                    if *mask.get(xx, yy) {
                        break;
                    }
                    let Some(q) = plane_at(xx, yy) else {
                        continue;
                    };
                    let half = 0.5 * f64::from(step);
                    let r = k_grid.ray(
                        f64::from(x) + half * f64::from(dx),
                        f64::from(y) + half * f64::from(dy),
                    );
                    let s = q.dot(r);
                    if s > 0.0 {
                        out.push(r / s);
                    }
                    break;
                }
            }
        }
    }
    out
}

/// A region meets the floor across at most this many grid pixels of neither (a thin strip of
/// blended edge colour segmented on its own). Seed-7 frame 250: a blank wall met the floor along a
/// clean diagonal, all of it across a one-pixel strip, and found its contacts only beside a table
/// (stitched AbsRel of that frame 0.182 → 0.011). Full 300-frame rooms, seeds 5 / 1 / 3 / 7, with
/// slanted corner regions split first (`reconstruct`): stitched AbsRel 0.0226 / 0.0688 / 0.0579 / 0.0350 →
/// 0.0213 / 0.0688 / 0.0570 / 0.0307, AP@0.2 m 0.654 / 0.514 / 0.572 / 0.494 → 0.656 / 0.514 /
/// 0.576 / 0.503; on 100-frame subsets a gap of 2 scored within 0.003 of 1 (AP, AP@0.2 m, stitched
/// AbsRel).
pub const FLOOR_CONTACT_MAX_GAP: u32 = 1;

/// The [`boundary_contacts`] of the region `mask` with the floor (`floor` marks floor pixels, of
/// plane `floor_q`), across gaps of up to [`FLOOR_CONTACT_MAX_GAP`] pixels.
pub fn floor_contacts(
    mask: &Raster<bool>,
    bbox: [u32; 4],
    floor: &Raster<bool>,
    k_grid: &Intrinsics,
    floor_q: DVec3,
) -> Vec<DVec3> {
    floor_contacts_where(mask, bbox, floor, k_grid, floor_q, |_, _, _| true)
}

/// [`floor_contacts`] in the directions `accept_step` accepts (see [`boundary_contacts`]).
fn floor_contacts_where(
    mask: &Raster<bool>,
    bbox: [u32; 4],
    floor: &Raster<bool>,
    k_grid: &Intrinsics,
    floor_q: DVec3,
    accept_step: impl Fn(u32, u32, (i32, i32)) -> bool,
) -> Vec<DVec3> {
    boundary_contacts(
        mask,
        bbox,
        k_grid,
        FLOOR_CONTACT_MAX_GAP,
        |x, y| (*floor.get(x, y)).then_some(floor_q),
        accept_step,
    )
}

/// A step to a neighbouring grid pixel goes "below" when its viewing direction turns within 60° of
/// the world down (the cosine).
const BELOW_MIN_COS: f64 = 0.5;

/// The [`floor_contacts`] where the floor lies below the region in the image (the step to it
/// turns the viewing ray towards the world down, `up` the camera-frame world up): where a wall
/// stands on the floor. The floor seen beside a region is not where it stands: in seed-3 frame 239
/// a blank wall held the lamp's pole, and the floor either side of the pole gave a line of contacts
/// running away from the camera, so that no floor line held half of them and the wall was
/// dropped. On 100-frame subsets (seeds 5 / 1 / 3 / 7) plane AP 0.744 / 0.636 / 0.724 / 0.610 →
/// 0.749 / 0.636 / 0.738 / 0.611, AP@0.2 m 0.661 / 0.576 / 0.615 / 0.497 → 0.671 / 0.576 / 0.639 /
/// 0.507, stitched AbsRel 0.0204 / 0.0749 / 0.0538 / 0.0371 → 0.0189 / 0.0749 / 0.0490 / 0.0368;
/// within 30° or 72° of down, the same. Used for the floor lines and refits only: counting only
/// these for standing on the floor (`FACE_MIN_FLOOR_CONTACTS`) cost semantic mAP (seed 3 0.593 →
/// 0.551), and for the merge veto (`CONTACTS_APART_FRACTION`) seed-7 AP@0.2 m (0.507 → 0.500).
pub fn floor_contacts_below(
    mask: &Raster<bool>,
    bbox: [u32; 4],
    floor: &Raster<bool>,
    k_grid: &Intrinsics,
    floor_q: DVec3,
    up: DVec3,
) -> Vec<DVec3> {
    floor_contacts_where(mask, bbox, floor, k_grid, floor_q, |x, y, (dx, dy)| {
        let from = k_grid.ray(f64::from(x), f64::from(y)).normalize_or_zero();
        let to = k_grid
            .ray(f64::from(x) + f64::from(dx), f64::from(y) + f64::from(dy))
            .normalize_or_zero();
        let step = to - from;
        step.dot(-up) > BELOW_MIN_COS * step.length()
    })
}

/// A plane refitted to its floor contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorRefit {
    /// The plane with its normal kept and its distance from the contact (`qᵀX = 1`, camera
    /// frame).
    pub distance_only: DVec3,
    /// The plane of the contact line, azimuth included, where the line is long enough.
    pub line: Option<DVec3>,
}

/// The upright plane `q` (camera frame, `qᵀX = 1`; `up` the camera-frame world up) refitted to its
/// floor `contacts`; `None` where there are too few, or the refit would move it more than
/// [`MAX_CHANGE`] (an occlusion edge, not a contact).
pub fn refit_on_floor(q: DVec3, up: DVec3, contacts: &[DVec3]) -> Option<FloorRefit> {
    let n = q.try_normalize()?;
    let dist = 1.0 / q.length();
    if contacts.len() < MIN_POINTS {
        return None;
    }
    let median = median_along(n, contacts)?;
    let near = |d: f64| d > 0.0 && (d / dist - 1.0).abs() < MAX_CHANGE;
    if !near(median) {
        return None;
    }
    // Azimuth: coordinates (a along n, b along the plane) of the inliers; their line's normal is
    // n turned by −θ, θ the angle of the major axis from the b axis.
    let e2 = up.cross(n).try_normalize()?;
    let inliers: Vec<DVec2> = contacts
        .iter()
        .map(|x| DVec2::new(n.dot(*x), e2.dot(*x)))
        .filter(|p| (p.x - median).abs() < INLIER_BAND * median)
        .collect();
    if (inliers.len() as f64) < MIN_INLIER_FRACTION * contacts.len() as f64 {
        return None;
    }
    Some(FloorRefit {
        distance_only: n / median,
        line: line_plane(n, e2, &inliers, &near),
    })
}

/// The plane through the contact line of `inliers` (coordinates along `n` and along the plane
/// `e2`), where they spread far enough, turn `n` little enough and keep the distance `near`.
fn line_plane(
    n: DVec3,
    e2: DVec3,
    inliers: &[DVec2],
    near: &impl Fn(f64) -> bool,
) -> Option<DVec3> {
    if inliers.len() < MIN_POINTS {
        return None;
    }
    let (DVec2 { x: ma, y: mb }, saa, sbb, sab) = moments_2d(inliers);
    let theta = 0.5 * (2.0 * sab).atan2(sbb - saa);
    if sbb.sqrt() <= MIN_SPREAD_M || theta.abs() >= MAX_TURN_DEG.to_radians() {
        return None;
    }
    let n2 = (n * theta.cos() - e2 * theta.sin()).try_normalize()?;
    let d2 = n2.dot(n * ma + e2 * mb);
    near(d2).then(|| n2 / d2)
}

/// A line-fit contact point lies on the line within this fraction of its distance …
const LINE_BAND: f64 = 0.02;
/// … or within this, metres (near planes).
const LINE_BAND_M: f64 = 0.03;
/// Candidate lines (through pairs of contact points) tried for the one most points lie on.
const LINE_CANDIDATES: usize = 32;

/// A line along which contact points meet the floor, in the floor's 2D coordinates.
#[derive(Debug, Clone)]
struct FloorLine {
    /// Unit normal of the line.
    normal: DVec2,
    /// Centroid of its points.
    centre: DVec2,
    /// Standard deviation of its points along it, metres.
    spread: f64,
    /// Indices of its points.
    inliers: Vec<usize>,
}

/// The line through a pair of `flat` points that most points lie on (within [`LINE_BAND`]),
/// refitted by total least squares to its points twice; `None` with fewer than [`MIN_POINTS`] on
/// it. The pairs are [`LINE_CANDIDATES`] points spread over the list, each with the point
/// `len / d` further on for each divisor `d` of `pair_divisors`.
fn dominant_line(flat: &[DVec2], pair_divisors: &[usize]) -> Option<FloorLine> {
    // Points within the band of the line with unit `normal` through `centre`.
    let on_line = |normal: DVec2, centre: DVec2| -> Vec<usize> {
        let band = (LINE_BAND * normal.dot(centre).abs()).max(LINE_BAND_M);
        (0..flat.len())
            .filter(|&i| normal.dot(flat[i] - centre).abs() < band)
            .collect()
    };
    let m = flat.len();
    let mut best: Vec<usize> = Vec::new();
    let tries = LINE_CANDIDATES.min(m);
    for i in 0..tries {
        for d in pair_divisors {
            let (a, b) = (flat[i * m / tries], flat[(i * m / tries + m / d) % m]);
            let Some(dir) = (b - a).try_normalize() else {
                continue;
            };
            let inliers = on_line(dir.perp(), a);
            if inliers.len() > best.len() {
                best = inliers;
            }
        }
    }
    let points = |idx: &[usize]| -> Vec<DVec2> { idx.iter().map(|&i| flat[i]).collect() };
    if best.len() < MIN_POINTS {
        return None;
    }
    let (normal, centre, _) = tls_line(&points(&best));
    let inliers = on_line(normal, centre);
    if inliers.len() < MIN_POINTS {
        return None;
    }
    let (normal, centre, spread) = tls_line(&points(&inliers));
    Some(FloorLine {
        normal,
        centre,
        spread,
        inliers,
    })
}

/// The contact points in 2D coordinates of the floor (axes `e1`, `e2` orthogonal to `up`).
fn flatten(up: DVec3, contacts: &[DVec3]) -> Option<(DVec3, DVec3, Vec<DVec2>)> {
    let (e1, e2) = up.try_normalize()?.any_orthonormal_pair();
    let flat = contacts
        .iter()
        .map(|x| DVec2::new(e1.dot(*x), e2.dot(*x)))
        .collect();
    Some((e1, e2, flat))
}

/// The upright plane (`qᵀX = 1`, normal away from the camera) standing on a floor line.
fn upright_plane(e1: DVec3, e2: DVec3, line: &FloorLine) -> Option<DVec3> {
    let n = e1 * line.normal.x + e2 * line.normal.y;
    let d = n.dot(e1 * line.centre.x + e2 * line.centre.y);
    (d.abs() > 1e-6).then(|| n / d)
}

/// The upright plane (camera frame, `qᵀX = 1`; `up` the camera-frame world up) through the line
/// along which `contacts` meet the floor, whatever the plane's own fit: for a region whose pooled
/// plane is slanted (neither level nor upright), which indoors is mostly plane MVS failing on a
/// blank or far wall. The line is the one through a pair of points that most points lie on (the
/// floor seen past an occluder lies behind it), refitted by total least squares to them; `None`
/// where fewer than [`MIN_INLIER_FRACTION`] of the points lie on it (a region meeting the floor
/// along two lines: see [`corner_on_floor_lines`]), or they spread less than
/// [`LINE_MIN_SPREAD_M`] along it.
pub fn upright_plane_on_floor_line(up: DVec3, contacts: &[DVec3]) -> Option<DVec3> {
    if contacts.len() < MIN_POINTS {
        return None;
    }
    let (e1, e2, flat) = flatten(up, contacts)?;
    // Pairs half the list apart: contacts come in raster order, so these lie far apart.
    let line = dominant_line(&flat, &[2])?;
    if (line.inliers.len() as f64) < MIN_INLIER_FRACTION * flat.len() as f64
        || line.spread <= LINE_MIN_SPREAD_M
    {
        return None;
    }
    upright_plane(e1, e2, &line)
}

/// Most of a corner region's contact points lie on its two lines: at least this fraction.
const CORNER_MIN_FRACTION: f64 = 0.6;
/// The two walls of a corner are at least this far from parallel, degrees.
const CORNER_MIN_ANGLE_DEG: f64 = 45.0;
/// Each wall's points lie on one side of the corner: at least this fraction of them.
const CORNER_ONE_SIDE: f64 = 0.9;
/// Pair spacings (as divisors of the number of points) of the corner's line search.
const CORNER_PAIR_DIVISORS: [usize; 4] = [2, 3, 5, 9];

/// A region standing on two upright planes that meet (two walls of a corner, or two faces of a
/// box, of one colour, which the colour segmentation cannot tell apart).
#[derive(Debug, Clone, PartialEq)]
pub struct FloorCorner {
    /// Where the two floor lines meet (camera frame, on the floor).
    pub corner: DVec3,
    /// The two walls.
    pub walls: [CornerWall; 2],
}

/// One wall of a [`FloorCorner`].
#[derive(Debug, Clone, PartialEq)]
pub struct CornerWall {
    /// Its upright plane (`qᵀX = 1`).
    pub plane: DVec3,
    /// The centroid of its contact points (camera frame, on the floor).
    pub centre: DVec3,
    /// The indices of its contact points.
    pub points: Vec<usize>,
}

/// The two upright planes a region meets the floor along, where its `contacts` do not lie on one
/// line: the dominant line, then the dominant line of the points off it; each line must spread
/// over [`LINE_MIN_SPREAD_M`], together they must hold [`CORNER_MIN_FRACTION`] of the points, be at
/// least [`CORNER_MIN_ANGLE_DEG`] apart, and each line's points must lie on one side of where the
/// lines cross (they meet there, rather than cross: a corner, not two unrelated edges).
pub fn corner_on_floor_lines(up: DVec3, contacts: &[DVec3]) -> Option<FloorCorner> {
    if contacts.len() < 2 * MIN_POINTS {
        return None;
    }
    let (e1, e2, flat) = flatten(up, contacts)?;
    // Pairs at several spacings, so that some lie on one wall whatever the order of the points.
    let first = dominant_line(&flat, &CORNER_PAIR_DIVISORS)?;
    let rest: Vec<usize> = (0..flat.len())
        .filter(|i| !first.inliers.contains(i))
        .collect();
    let rest_flat: Vec<DVec2> = rest.iter().map(|&i| flat[i]).collect();
    let mut second = dominant_line(&rest_flat, &CORNER_PAIR_DIVISORS)?;
    second.inliers = second.inliers.iter().map(|&j| rest[j]).collect();
    let lines = [first, second];
    let held = lines.iter().map(|l| l.inliers.len()).sum::<usize>();
    if (held as f64) < CORNER_MIN_FRACTION * flat.len() as f64
        || lines.iter().any(|l| l.spread <= LINE_MIN_SPREAD_M)
    {
        return None;
    }
    let [a, b] = &lines;
    let sin = a.normal.perp_dot(b.normal);
    if sin.abs() < CORNER_MIN_ANGLE_DEG.to_radians().sin() {
        return None;
    }
    // Where n_a·x = n_a·c_a and n_b·x = n_b·c_b.
    let (da, db) = (a.normal.dot(a.centre), b.normal.dot(b.centre));
    let x = DVec2::new(
        da * b.normal.y - db * a.normal.y,
        a.normal.x * db - b.normal.x * da,
    ) / sin;
    let one_sided = |l: &FloorLine| {
        let dir = l.normal.perp();
        let ahead = l
            .inliers
            .iter()
            .filter(|&&i| dir.dot(flat[i] - x) > 0.0)
            .count() as f64;
        let n = l.inliers.len() as f64;
        ahead.max(n - ahead) >= CORNER_ONE_SIDE * n
    };
    if !lines.iter().all(one_sided) {
        return None;
    }
    // Back onto the floor, at the contacts' height along the up axis.
    let up_unit = e1.cross(e2);
    let lift = |p: DVec2| e1 * p.x + e2 * p.y + up_unit * up_unit.dot(contacts[0]);
    let wall = |l: &FloorLine| -> Option<CornerWall> {
        Some(CornerWall {
            plane: upright_plane(e1, e2, l)?,
            centre: lift(l.centre),
            points: l.inliers.clone(),
        })
    };
    let [wa, wb] = [wall(a)?, wall(b)?];
    Some(FloorCorner {
        corner: lift(x),
        walls: [wa, wb],
    })
}

/// The median of the `points`' coordinates along `n`; `None` without points.
pub fn median_along(n: DVec3, points: &[DVec3]) -> Option<f64> {
    super::median(points.iter().map(|x| n.dot(*x)).collect())
}

/// Centroid and (co)variances `saa`, `sbb`, `sab` of non-empty 2D points.
fn moments_2d(points: &[DVec2]) -> (DVec2, f64, f64, f64) {
    let m = points.len() as f64;
    let c = points.iter().fold(DVec2::ZERO, |s, p| s + *p / m);
    let (mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0);
    for p in points {
        let d = *p - c;
        saa += d.x * d.x / m;
        sbb += d.y * d.y / m;
        sab += d.x * d.y / m;
    }
    (c, saa, sbb, sab)
}

/// Total-least-squares line through 2D points: its unit normal, centroid and the standard
/// deviation of the points along it.
fn tls_line(points: &[DVec2]) -> (DVec2, DVec2, f64) {
    let (c, saa, sbb, sab) = moments_2d(points);
    // Major axis at angle φ from the first axis; the normal is it turned by 90°.
    let phi = 0.5 * (2.0 * sab).atan2(saa - sbb);
    let dir = DVec2::new(phi.cos(), phi.sin());
    let along = saa * dir.x * dir.x + 2.0 * sab * dir.x * dir.y + sbb * dir.y * dir.y;
    (dir.perp(), c, along.max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Camera 1.5 m above a floor (camera frame: x right, y down, z forward; up = −y), a wall with
    /// normal turned 5° from the optical axis at 4 m: `q = n / 4`.
    fn wall(turn_deg: f64, dist: f64) -> DVec3 {
        let t = turn_deg.to_radians();
        DVec3::new(t.sin(), 0.0, t.cos()) / dist
    }

    /// Points on the floor line y = 1.5 where the plane q meets it.
    fn contacts_of(q: DVec3) -> Vec<DVec3> {
        let n = q.normalize_or_zero();
        let d = 1.0 / q.length();
        let along = DVec3::new(n.z, 0.0, -n.x);
        (0..20)
            .map(|i| n * d + along * (-1.0 + 0.1 * f64::from(i)) + DVec3::new(0.0, 1.5, 0.0))
            .collect()
    }

    #[test]
    fn a_wall_off_in_distance_and_azimuth_takes_the_plane_of_its_floor_line() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        let truth = wall(5.0, 4.0);
        // The pooled plane: 0.3 m too near and 4° off.
        let pooled = wall(1.0, 3.7);
        let refit = refit_on_floor(pooled, up, &contacts_of(truth)).unwrap();
        let refit = refit.line.unwrap();
        let angle = refit
            .normalize_or_zero()
            .dot(truth.normalize_or_zero())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(angle < 0.01, "{angle}°");
        assert!((1.0 / refit.length() - 4.0).abs() < 1e-6);
    }

    #[test]
    fn contacts_along_a_short_stretch_fix_only_the_distance() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // Two points 10 cm apart, each three times: no azimuth to fit, the distance moves to 4 m.
        let pts: Vec<DVec3> = [-0.05, 0.05, -0.05, 0.05, -0.05, 0.05]
            .iter()
            .map(|x| DVec3::new(*x, 1.5, 4.0))
            .collect();
        let refit = refit_on_floor(wall(3.0, 3.8), up, &pts).unwrap();
        assert_eq!(refit.line, None);
        let refit = refit.distance_only;
        assert!(
            (refit
                .normalize_or_zero()
                .dot(wall(3.0, 1.0).normalize_or_zero())
                - 1.0)
                .abs()
                < 1e-12
        );
        // The median of the distances along the pooled normal (3° off: 4·cos 3° ± 0.05·sin 3°).
        let d = 1.0 / refit.length();
        assert!((d - 4.0 * 3f64.to_radians().cos()).abs() < 0.003, "{d}");
    }

    #[test]
    fn an_occlusion_edge_far_behind_the_plane_is_not_a_contact() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // A table front at 2 m whose "contacts" are floor seen 3.8 m away below its edge.
        let refit = refit_on_floor(wall(0.0, 2.0), up, &contacts_of(wall(0.0, 3.8)));
        assert_eq!(refit, None);
        // And too few points: nothing.
        assert_eq!(
            refit_on_floor(wall(0.0, 2.0), up, &contacts_of(wall(0.0, 2.1))[..3]),
            None
        );
    }

    #[test]
    fn a_region_meeting_the_floor_along_two_lines_is_left_alone() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // Two box faces at right angles, 40 cm along each: half the points on either line.
        let mut pts = contacts_of(wall(45.0, 2.0));
        pts.truncate(8);
        pts.extend(contacts_of(wall(-45.0, 2.0)).into_iter().take(8));
        assert_eq!(refit_on_floor(wall(0.0, 1.6), up, &pts), None);
        // A held normal keeps its direction: only the distance moves.
        let refit = refit_on_floor(wall(2.0, 3.8), up, &contacts_of(wall(5.0, 4.0))).unwrap();
        assert!(refit.line.is_some());
        assert!(refit.distance_only.normalize_or_zero().dot(wall(2.0, 1.0)) > 1.0 - 1e-12);
    }

    fn angle_deg(a: DVec3, b: DVec3) -> f64 {
        a.normalize_or_zero()
            .dot(b.normalize_or_zero())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    }

    #[test]
    fn a_slanted_region_takes_the_upright_plane_of_its_floor_line() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // A wall turned 30° at 3.5 m, whatever the region's own (slanted) plane.
        let truth = wall(30.0, 3.5);
        let q = upright_plane_on_floor_line(up, &contacts_of(truth)).unwrap();
        assert!(angle_deg(q, truth) < 1e-4, "{}°", angle_deg(q, truth));
        assert!((1.0 / q.length() - 3.5).abs() < 1e-9);
        // Upright, and facing away from the camera (positive distance along its normal).
        assert!(q.dot(up).abs() < 1e-12 && q.z > 0.0);
    }

    #[test]
    fn contact_points_off_the_line_are_trimmed() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        let truth = wall(-20.0, 3.0);
        // 20 points on the line, 8 outliers 0.4–0.75 m behind it (floor seen past an occluder).
        let mut pts = contacts_of(truth);
        let n = truth.normalize_or_zero();
        let behind: Vec<DVec3> = (0..8u32)
            .map(|i| pts[2 * i as usize] + n * (0.4 + 0.05 * f64::from(i)))
            .collect();
        pts.extend(behind);
        let q = upright_plane_on_floor_line(up, &pts).unwrap();
        assert!(angle_deg(q, truth) < 1e-4, "{}°", angle_deg(q, truth));
        assert!((1.0 / q.length() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn two_floor_lines_or_a_short_one_give_no_upright_plane() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // Two box faces at right angles, 1 m of floor line each.
        let mut pts: Vec<DVec3> = contacts_of(wall(45.0, 2.0)).into_iter().take(10).collect();
        pts.extend(contacts_of(wall(-45.0, 2.0)).into_iter().take(10));
        assert_eq!(upright_plane_on_floor_line(up, &pts), None);
        // A contact 20 cm long (spread 0.08 m < 0.2 m): no line to trust; 50 cm (6 points,
        // spread 0.17 m) neither; 90 cm (spread 0.29 m, too short for a refit) is one.
        let run = |skip: usize, take: usize| -> Vec<DVec3> {
            contacts_of(wall(10.0, 2.0))
                .into_iter()
                .skip(skip)
                .take(take)
                .collect()
        };
        let short: Vec<DVec3> = run(8, 3).into_iter().cycle().take(9).collect();
        assert_eq!(upright_plane_on_floor_line(up, &short), None);
        assert_eq!(upright_plane_on_floor_line(up, &run(5, 6)), None);
        let q = upright_plane_on_floor_line(up, &run(5, 10)).unwrap();
        assert!((q - wall(10.0, 2.0)).length() < 1e-9, "{q:?}");
        // Too few points.
        assert_eq!(
            upright_plane_on_floor_line(up, &contacts_of(wall(0.0, 2.0))[..4]),
            None
        );
    }

    #[test]
    fn contacts_are_where_the_rays_between_plane_and_floor_pixels_meet_the_floor() {
        let k = Intrinsics::new(100.0, 100.0, 4.5, 4.5, 10, 10).unwrap();
        let (mut mask, mut floor) = (Raster::filled(10, 10, false), Raster::filled(10, 10, false));
        for y in 0..10 {
            for x in 0..10 {
                *mask.get_mut(x, y) = y < 6;
                *floor.get_mut(x, y) = y >= 6;
            }
        }
        // Floor 1.5 m below the camera: qᵀX = 1 with q = (0, 1/1.5, 0).
        let floor_q = DVec3::new(0.0, 1.0 / 1.5, 0.0);
        let pts = floor_contacts(&mask, [0, 0, 10, 10], &floor, &k, floor_q);
        assert_eq!(pts.len(), 10);
        for p in &pts {
            // The boundary ray at row 5.5 is 1 pixel below the centre row 4.5: depth 1.5·100/1.
            assert!(
                (p.y - 1.5).abs() < 1e-9 && (p.z - 150.0).abs() < 1e-6,
                "{p}"
            );
        }
        // Across a strip of `gap` rows of neither: met where the strip is at most
        // FLOOR_CONTACT_MAX_GAP rows, at the ray through the strip's middle row.
        for gap in 1..=FLOOR_CONTACT_MAX_GAP + 1 {
            for y in 6..10 {
                for x in 0..10 {
                    *floor.get_mut(x, y) = y >= 6 + gap;
                }
            }
            let pts = floor_contacts(&mask, [0, 0, 10, 10], &floor, &k, floor_q);
            if gap > FLOOR_CONTACT_MAX_GAP {
                assert!(pts.is_empty(), "gap {gap}: {pts:?}");
                continue;
            }
            assert_eq!(pts.len(), 10, "gap {gap}");
            // The middle of the strip lies (1 + gap) / 2 pixels below the centre row.
            let depth = 1.5 * 100.0 / (0.5 + 0.5 * f64::from(1 + gap));
            assert!(
                pts.iter().all(|p| (p.z - depth).abs() < 1e-6),
                "gap {gap}: {pts:?}"
            );
        }
    }

    #[test]
    fn contacts_below_leave_out_the_floor_seen_beside_a_region() {
        // A pole (columns 4–5, rows 0–7) with floor below it (rows 8–9) and either side of it
        // (rows 5–9), camera upright (world up −y).
        let k = Intrinsics::new(100.0, 100.0, 4.5, 4.5, 10, 10).unwrap();
        let mask = Raster::from_fn(10, 10, |x, y| (4..6).contains(&x) && y < 8);
        let floor = Raster::from_fn(10, 10, |x, y| !(4..6).contains(&x) && y >= 5 || y >= 8);
        let floor_q = DVec3::new(0.0, 1.0 / 1.5, 0.0);
        let all = floor_contacts(&mask, [0, 0, 10, 10], &floor, &k, floor_q);
        let below = floor_contacts_below(&mask, [0, 0, 10, 10], &floor, &k, floor_q, -DVec3::Y);
        // Beside: rows 5–7 on both sides of both columns' outer edges (3 × 2); below: 2.
        assert_eq!(all.len(), 8, "{all:?}");
        assert_eq!(below.len(), 2, "{below:?}");
        // The ray through row 7.5 is 3 pixels below the centre row: depth 1.5·100/3 = 50.
        assert!(below.iter().all(|p| (p.z - 50.0).abs() < 1e-6), "{below:?}");
        // A camera rolled 90° (world up +x in the image): below is then to the right.
        let rolled = floor_contacts_below(&mask, [0, 0, 10, 10], &floor, &k, floor_q, -DVec3::X);
        assert_eq!(rolled.len(), 3, "{rolled:?}");
    }

    /// Floor points (y = 1.5) along the segment from `a` to `b` (x, z), `n` of them.
    fn segment(a: (f64, f64), b: (f64, f64), n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let t = (i as f64 + 0.5) / n as f64;
                DVec3::new(a.0 + t * (b.0 - a.0), 1.5, a.1 + t * (b.1 - a.1))
            })
            .collect()
    }

    #[test]
    fn a_region_on_two_walls_of_a_corner_gives_both_walls_and_the_corner() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // Back wall z = 4 from x = −2 to the corner at x = 0.5; side wall x = 0.5 from the
        // corner to z = 2.5; a few points off both (floor seen past a chair leg).
        let mut contacts = segment((-2.0, 4.0), (0.5, 4.0), 25);
        contacts.extend(segment((0.5, 4.0), (0.5, 2.5), 20));
        contacts.extend(segment((-1.0, 3.0), (-0.8, 3.2), 6));
        // Interleaved, as raster-order contacts of two walls are.
        contacts.sort_by(|a, b| a.z.total_cmp(&b.z));
        // Not one line: the single-line plane is refused.
        assert!(upright_plane_on_floor_line(up, &contacts).is_none());
        let corner = corner_on_floor_lines(up, &contacts).unwrap();
        // The back wall's line takes the side wall's point nearest the corner (within its band),
        // which tilts it by 0.2° and moves the corner 5 mm (measured).
        assert!((corner.corner - DVec3::new(0.5, 1.5, 4.0)).length() < 0.01);
        let mut planes: Vec<DVec3> = corner.walls.iter().map(|w| w.plane).collect();
        planes.sort_by(|a, b| a.x.total_cmp(&b.x));
        for (plane, truth) in planes.iter().zip([wall(0.0, 4.0), wall(90.0, 0.5)]) {
            let cos = plane.normalize_or_zero().dot(truth.normalize_or_zero());
            let angle = cos.clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle < 0.5, "{plane:?}: {angle}°");
            assert!((1.0 / plane.length() - 1.0 / truth.length()).abs() < 0.01);
        }
        assert_eq!(
            corner.walls.iter().map(|w| w.points.len()).sum::<usize>(),
            45,
            "the off points belong to neither wall"
        );
    }

    #[test]
    fn lines_that_cross_are_parallel_or_one_are_not_a_corner() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // Two edges crossing (each on both sides of the crossing): not where two walls meet.
        let mut crossing = segment((-2.0, 4.0), (2.0, 4.0), 30);
        crossing.extend(segment((0.5, 5.0), (0.5, 2.5), 20));
        assert!(corner_on_floor_lines(up, &crossing).is_none());
        // Two parallel edges (a step): no corner.
        let mut parallel = segment((-2.0, 4.0), (0.0, 4.0), 25);
        parallel.extend(segment((0.0, 3.5), (2.0, 3.5), 25));
        assert!(corner_on_floor_lines(up, &parallel).is_none());
        // Two edges that would meet at 40° (a wall bent by plane MVS, not a corner), both ending
        // 0.3 m before the bend.
        let (c, s) = (40f64.to_radians().cos(), 40f64.to_radians().sin());
        let mut shallow = segment((-2.0, 4.0), (0.2, 4.0), 22);
        shallow.extend(segment(
            (0.5 + 0.3 * c, 4.0 - 0.3 * s),
            (0.5 + 2.0 * c, 4.0 - 2.0 * s),
            22,
        ));
        shallow.sort_by(|a, b| a.x.total_cmp(&b.x));
        assert!(corner_on_floor_lines(up, &shallow).is_none());
        // One line: no second wall.
        assert!(corner_on_floor_lines(up, &segment((-2.0, 4.0), (2.0, 4.0), 40)).is_none());
        // A short second wall (0.4 m, spread 0.12 m, under LINE_MIN_SPREAD_M): too little to
        // place it; 0.8 m (spread 0.23 m) is enough.
        let with_second_wall_to = |z: f64| {
            let mut points = segment((-2.0, 4.0), (0.5, 4.0), 30);
            points.extend(segment((0.5, 4.0), (0.5, z), 20));
            points
        };
        assert!(corner_on_floor_lines(up, &with_second_wall_to(3.6)).is_none());
        assert!(corner_on_floor_lines(up, &with_second_wall_to(3.2)).is_some());
    }
}
