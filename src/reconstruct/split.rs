//! Candidate regions that lie on two planes, split along the line where the planes meet.
//!
//! The detector sees colour alone, and the faces of a box or a sofa (one material, shaded alike)
//! come out as one region. Pooled into one plane, such a region fits neither face (its plane is
//! some 45° off both) and yet passes the planarity gate, since the depths of a convex corner stay
//! within a few percent of one plane. Plane MVS depth tells the faces apart: a region whose
//! reliable pixels fit two planes clearly better than one is cut along the image line where the
//! two planes meet (`(q_a − q_b)ᵀr = 0`), which for two faces of a solid is their common edge.

use super::{PlaneFit, median, relative_residual};
use crate::detect::{Detections, PlaneInstance};
use crate::raster::Raster;
use glam::DVec3;

/// A point of a region: the pixel's ray `r` (`K⁻¹x̃`) and its MVS inverse depth `s`, so that a
/// plane `q` (`qᵀX = 1`) through it has `qᵀr = s`.
#[derive(Debug, Clone, Copy)]
pub struct RayPoint {
    /// Grid pixel column.
    pub x: u32,
    /// Grid pixel row.
    pub y: u32,
    /// `K⁻¹ (x, y, 1)` on the grid.
    pub r: DVec3,
    /// Inverse depth.
    pub s: f64,
}

/// Regions whose one-plane median residual (relative, in inverse depth) is below this are left
/// whole. This and the inlier band below were first choices; on four synthetic rooms (100 frames
/// each) an inlier band of 0.01 or 0.02, or 0.025 here, moved mean plane AP / AP@0.2 m from
/// 0.620 / 0.507 to 0.618 / 0.502, 0.619 / 0.503 and 0.619 / 0.506.
const MIN_ONE_PLANE_RESIDUAL: f64 = 0.015;
/// A point is an inlier of a plane within this relative inverse-depth residual.
const INLIER_RESIDUAL: f64 = 0.015;
/// Smallest angle between the two planes' normals, degrees: two visible faces of a box meet at
/// 90°, and 18 of the 19 cuts made at a 25° minimum on the seed-5 room (100 frames) were 53–132°
/// apart, while four on the seed-3 room were 37–48° apart, one of them (frame 104) a large blank
/// wall whose MVS depth bends, cut in two.
const MIN_DIHEDRAL_DEG: f64 = 50.0;
/// Each side keeps at least this fraction of the region's points and of its pixels.
const MIN_SIDE_FRACTION: f64 = 0.15;
/// What a cut must satisfy besides the angle and the balance of its sides.
#[derive(Debug, Clone, Copy)]
struct CutGates {
    /// At least this fraction of the first plane's inliers lies on its side of the cut.
    min_a_agreement: f64,
    /// At least this fraction of the second plane's inliers lies on its side.
    min_b_agreement: f64,
    /// The residual median over the two planes is at most this fraction of the one-plane median.
    max_residual_ratio: f64,
    /// The share of reliable pixels on the second plane's side is at least this fraction of the
    /// first side's share (0 = no such gate).
    min_b_reliable_ratio: f64,
}

/// Gates of a cut between two free planes.
const FREE_CUT: CutGates = CutGates {
    min_a_agreement: 0.8,
    min_b_agreement: 0.8,
    max_residual_ratio: 0.5,
    min_b_reliable_ratio: 0.0,
};

/// Gates of a cut between a level face and another: looser, since the level plane has one unknown
/// where a free plane has three, and its grazing view leaves its points' relative inverse-depth
/// residuals large (seed-5 sofa seat, frames 121–137: 68–73 % of the height band on the level
/// side, and a residual ratio of 0.76 in the one frame that reached that test).
const LEVEL_CUT: CutGates = CutGates {
    min_a_agreement: 0.65,
    min_b_agreement: 0.8,
    max_residual_ratio: 0.8,
    min_b_reliable_ratio: 0.5,
};
/// Fewest reliable points for a split to be tried.
const MIN_POINTS: usize = 60;
/// Random minimal samples per plane.
const SAMPLES: usize = 48;
/// Half-width of the height band of a level face, m (see [`level_and_other`]).
const LEVEL_BAND_M: f64 = 0.04;
/// A level face is looked for this far below the camera or more, m: nearer eye level a top is
/// seen edge-on.
const LEVEL_MIN_DROP_M: f64 = 0.3;

/// Relative inverse-depth residual of a point to the plane `q`, `None` where the plane is behind
/// the camera there.
fn residual(q: DVec3, p: &RayPoint) -> Option<f64> {
    relative_residual(q, p.r, p.s)
}

/// Whether a point lies on the plane `q` (within [`INLIER_RESIDUAL`]).
fn is_inlier(q: DVec3, p: &RayPoint) -> bool {
    // `residual(q, p) < INLIER_RESIDUAL` without its division: this runs for every point of a
    // region under every sampled plane.
    let s_plane = q.dot(p.r);
    s_plane > 0.0 && (p.s - s_plane).abs() < INLIER_RESIDUAL * s_plane
}

/// The least-squares plane `qᵀr = s` through the points.
fn fit(points: &[&RayPoint]) -> Option<DVec3> {
    let mut fit = PlaneFit::EMPTY;
    for p in points {
        fit.add(p.r, p.s, 1.0);
    }
    fit.solve()
}

/// A small deterministic generator (xorshift64*), so that a frame always splits the same way.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 33) as usize % n.max(1)
    }
}

/// The plane with the most inliers among `SAMPLES` planes through three random points, refitted to
/// its inliers; `None` where no sample gives a plane.
fn best_plane(points: &[&RayPoint], rng: &mut Rng) -> Option<DVec3> {
    let inliers = |q: DVec3| -> Vec<&RayPoint> {
        points.iter().copied().filter(|p| is_inlier(q, p)).collect()
    };
    let mut best: Option<(usize, DVec3)> = None;
    for _ in 0..SAMPLES {
        let sample = [0; 3].map(|_| points[rng.below(points.len())]);
        let Some(q) = fit(&sample) else { continue };
        let n = points.iter().filter(|p| is_inlier(q, p)).count();
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, q));
        }
    }
    let (_, q) = best?;
    let refit = fit(&inliers(q))?;
    fit(&inliers(refit)).or(Some(refit))
}

/// The two planes of a region and the cut between them: a pixel with ray `r` lies on plane `a`'s
/// side where `(a − b)ᵀr` has the sign `a_side`.
#[derive(Debug, Clone, Copy)]
pub struct TwoPlanes {
    /// First plane (`qᵀX = 1`).
    pub a: DVec3,
    /// Second plane.
    pub b: DVec3,
    /// The sign of `(a − b)ᵀr` on `a`'s side.
    pub a_side: f64,
}

impl TwoPlanes {
    /// Whether the pixel with ray `r` lies on `a`'s side of the cut.
    pub fn on_a(&self, r: DVec3) -> bool {
        (self.a - self.b).dot(r) * self.a_side > 0.0
    }
}

/// The median residual of the points to their one least-squares plane.
fn one_plane_residual(points: &[&RayPoint]) -> Option<f64> {
    let one = fit(points)?;
    median(points.iter().filter_map(|p| residual(one, p)).collect())
}

/// The two planes of a region's reliable `points` where they fit clearly better than one (see the
/// constants), `None` otherwise. `rays()` gives the ray of each of the region's pixels (reliable
/// or not), so that both sides of the cut keep enough of the region; it is only walked for a
/// candidate cut. With the world up known (`up`, in the camera frame) a level face and another
/// face are tried first ([`level_and_other`]).
pub fn two_planes<R, I>(points: &[RayPoint], rays: R, up: Option<DVec3>) -> Option<TwoPlanes>
where
    R: Fn() -> I,
    I: Iterator<Item = DVec3>,
{
    if points.len() < MIN_POINTS {
        return None;
    }
    let all: Vec<&RayPoint> = points.iter().collect();
    let one_residual = one_plane_residual(&all)?;
    if one_residual < MIN_ONE_PLANE_RESIDUAL {
        return None;
    }
    // Seeded by the region's first point: deterministic, and different regions sample differently.
    let mut rng =
        Rng(0x9e37_79b9_7f4a_7c15 ^ (u64::from(points[0].x) << 32 | u64::from(points[0].y)));
    if let Some(split) = up.and_then(|up| level_and_other(&all, &rays, one_residual, up, &mut rng))
    {
        return Some(split);
    }
    let a = best_plane(&all, &mut rng)?;
    let rest: Vec<&RayPoint> = all.iter().copied().filter(|p| !is_inlier(a, p)).collect();
    if (rest.len() as f64) < MIN_SIDE_FRACTION * all.len() as f64 {
        return None;
    }
    let b = best_plane(&rest, &mut rng)?;
    accept(
        &all,
        &rays,
        one_residual,
        a,
        |p| is_inlier(a, p),
        b,
        FREE_CUT,
    )
}

/// A level face (a top below the camera) and another face: the level plane through the most
/// populated band of the points' heights, the best plane through the points outside that band.
///
/// A top seen from above at a few metres is a grazing view: its MVS inverse depth is too noisy
/// in slope for a free three-point fit (on the seed-5 sofa, frames 121–137, the free cut was
/// refused by its angle or side gates), yet the heights of its points cluster (within 4 cm of
/// their median for 55–79 % of them, seed-5 frames 120–140, seed-7 frames 20–33): one unknown,
/// the height, is measured well.
fn level_and_other<R, I>(
    all: &[&RayPoint],
    rays: &R,
    one_residual: f64,
    up: DVec3,
    rng: &mut Rng,
) -> Option<TwoPlanes>
where
    R: Fn() -> I,
    I: Iterator<Item = DVec3>,
{
    let height = |p: &RayPoint| up.dot(p.r) / p.s;
    let mut heights: Vec<f64> = all.iter().map(|p| height(p)).collect();
    heights.sort_by(f64::total_cmp);
    // The window of width 2·band holding the most heights (two pointers over the sorted list).
    let (mut best, mut lo) = ((0usize, 0usize), 0usize);
    for hi in 0..heights.len() {
        while heights[hi] - heights[lo] > 2.0 * LEVEL_BAND_M {
            lo += 1;
        }
        if hi + 1 - lo > best.1 - best.0 {
            best = (lo, hi + 1);
        }
    }
    let level_height = heights[(best.0 + best.1) / 2];
    if level_height > -LEVEL_MIN_DROP_M {
        return None;
    }
    let on_level = |p: &RayPoint| (height(p) - level_height).abs() <= LEVEL_BAND_M;
    let rest: Vec<&RayPoint> = all.iter().copied().filter(|p| !on_level(p)).collect();
    let banded = all.len() - rest.len();
    let enough = |n: usize| n as f64 >= MIN_SIDE_FRACTION * all.len() as f64;
    if !enough(banded) || !enough(rest.len()) {
        return None;
    }
    let a = up / level_height;
    let b = best_plane(&rest, rng)?;
    accept(all, rays, one_residual, a, on_level, b, LEVEL_CUT)
}

/// The cut between planes `a` (whose inliers `on_a_plane` tells) and `b`, where the planes meet at
/// an angle, each side holds most of its own plane's inliers and enough of the points and pixels,
/// and the two planes fit the points clearly better than the one plane did.
fn accept<R, I>(
    all: &[&RayPoint],
    rays: &R,
    one_residual: f64,
    a: DVec3,
    on_a_plane: impl Fn(&RayPoint) -> bool,
    b: DVec3,
    gates: CutGates,
) -> Option<TwoPlanes>
where
    R: Fn() -> I,
    I: Iterator<Item = DVec3>,
{
    let (na, nb) = (a.try_normalize()?, b.try_normalize()?);
    if na.dot(nb) > MIN_DIHEDRAL_DEG.to_radians().cos() {
        return None;
    }
    // `a`'s side of the cut is where most of its inliers lie; most of each plane's inliers must
    // lie on its own side.
    let (a_positive, a_inliers) = all
        .iter()
        .filter(|p| on_a_plane(p))
        .fold((0, 0), |(pos, n), p| {
            (pos + usize::from((a - b).dot(p.r) > 0.0), n + 1)
        });
    let a_side = if 2 * a_positive >= a_inliers {
        1.0
    } else {
        -1.0
    };
    let split = TwoPlanes { a, b, a_side };
    let on_own_side = |inlier: &dyn Fn(&RayPoint) -> bool, side_a: bool, min_agreement: f64| {
        let (on, n) = all.iter().filter(|p| inlier(p)).fold((0, 0), |(on, n), p| {
            (on + usize::from(split.on_a(p.r) == side_a), n + 1)
        });
        on as f64 >= min_agreement * n.max(1) as f64
    };
    if !on_own_side(&on_a_plane, true, gates.min_a_agreement)
        || !on_own_side(&|p| is_inlier(b, p), false, gates.min_b_agreement)
    {
        return None;
    }
    // Both sides keep enough of the points and of the pixels.
    let a_points = all.iter().filter(|p| split.on_a(p.r)).count();
    let (a_pixels, pixels) = rays().fold((0usize, 0usize), |(on, n), r| {
        (on + usize::from(split.on_a(r)), n + 1)
    });
    let balanced = |on: usize, n: usize| {
        let f = on as f64 / n.max(1) as f64;
        (MIN_SIDE_FRACTION..=1.0 - MIN_SIDE_FRACTION).contains(&f)
    };
    if !balanced(a_points, all.len()) || !balanced(a_pixels, pixels) {
        return None;
    }
    let reliable_share = |points: usize, pixels: usize| points as f64 / pixels.max(1) as f64;
    if reliable_share(all.len() - a_points, pixels - a_pixels)
        < gates.min_b_reliable_ratio * reliable_share(a_points, a_pixels)
    {
        return None;
    }
    let two_residual = median(
        all.iter()
            .filter_map(|p| residual(if split.on_a(p.r) { a } else { b }, p))
            .collect(),
    )?;
    (two_residual <= gates.max_residual_ratio * one_residual).then_some(split)
}

/// Passes of [`split_two_plane_regions`]: the halves of a cut are tried again, so a region over
/// three faces (a sofa's back, seat and front) is cut twice. Against one pass, on 100-frame
/// subsets of four 300-frame rooms (seeds 5 / 1 / 3 / 7) plane AP 0.749 / 0.636 / 0.738 / 0.611 →
/// 0.760 / 0.635 / 0.738 / 0.611 and seed-5 semantic mAP 0.585 → 0.603; on the full rooms seed-5
/// map recall 0.611 → 0.667. Three passes gave the same as two.
const SPLIT_PASSES: usize = 2;

/// The detections with every region that lies on two planes cut in two (the new halves appended
/// to the instances, the labels updated, and the halves tried again, up to [`SPLIT_PASSES`]),
/// `None` where nothing was cut. `points(inst)` gives the reliable points of an instance,
/// `ray(x, y)` the ray of a grid pixel.
pub fn split_two_plane_regions(
    det: &Detections,
    points: impl Fn(&PlaneInstance) -> Vec<RayPoint>,
    ray: impl Fn(u32, u32) -> DVec3,
    up: Option<DVec3>,
) -> Option<Detections> {
    let mut out: Option<Detections> = None;
    let mut candidates: Vec<usize> = (0..det.instances.len()).collect();
    for _ in 0..SPLIT_PASSES {
        let current = out.as_ref().unwrap_or(det);
        let cuts: Vec<(usize, TwoPlanes)> = candidates
            .iter()
            .filter_map(|&k| {
                let inst = &current.instances[k];
                let (xs, ys) = inst.grid_box(current.scale);
                let rays = || {
                    ys.clone().flat_map(|y| {
                        let xs = xs.clone();
                        let ray = &ray;
                        xs.filter(move |&x| *inst.mask.get(x, y))
                            .map(move |x| ray(x, y))
                    })
                };
                two_planes(&points(inst), rays, up).map(|split| (k, split))
            })
            .collect();
        if cuts.is_empty() {
            break;
        }
        // Cut in place: the detections are copied once, at the first cut.
        let cut_det = out.get_or_insert_with(|| det.clone());
        candidates.clear();
        for (k, split) in cuts {
            let other = cut_in_two(cut_det, k, split, &ray);
            candidates.extend([k, other]);
        }
    }
    out
}

/// Cuts instance `k` of `det` along `split`: `k` keeps plane `a`'s side, the other half is
/// appended (and labelled so); returns its index.
fn cut_in_two(
    det: &mut Detections,
    k: usize,
    split: TwoPlanes,
    ray: &impl Fn(u32, u32) -> DVec3,
) -> usize {
    let inst = &det.instances[k];
    let (w, h) = inst.mask.size();
    let (xs, ys) = inst.grid_box(det.scale);
    let within = [xs.start, ys.start, xs.end, ys.end];
    let mut a = Raster::filled(w, h, false);
    let mut b = Raster::filled(w, h, false);
    for y in ys {
        for x in xs.clone() {
            if *inst.mask.get(x, y) {
                let half = if split.on_a(ray(x, y)) {
                    &mut a
                } else {
                    &mut b
                };
                *half.get_mut(x, y) = true;
            }
        }
    }
    let other = det.instances.len();
    for (l, m) in det.labels.as_mut_slice().iter_mut().zip(b.as_slice()) {
        if *m {
            *l = other as u32;
        }
    }
    det.instances[k] = PlaneInstance::from_mask(a, within, det.scale);
    det.instances
        .push(PlaneInstance::from_mask(b, within, det.scale));
    other
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a 40×40-pixel region (grid focal length 100, centre (20, 20)) on two planes that
    /// meet in the column x = 20: the two faces of a box corner 2 m away, turned ±45°.
    fn corner(noise: f64) -> (Vec<RayPoint>, DVec3, DVec3) {
        // Normals (±sin 45°, 0, −cos 45°) towards the camera; both planes pass through (0, 0, 2).
        let c = std::f64::consts::FRAC_1_SQRT_2;
        let left = DVec3::new(-c, 0.0, c) / (2.0 * c);
        let right = DVec3::new(c, 0.0, c) / (2.0 * c);
        let mut points = Vec::new();
        for y in 0..40u32 {
            for x in 0..40u32 {
                let r = DVec3::new(
                    (f64::from(x) - 20.0) / 100.0,
                    (f64::from(y) - 20.0) / 100.0,
                    1.0,
                );
                let q = if x < 20 { left } else { right };
                // A deterministic ± noise pattern.
                let wobble = if (x * 7 + y * 13) % 5 < 2 {
                    noise
                } else {
                    -noise
                };
                points.push(RayPoint {
                    x,
                    y,
                    r,
                    s: q.dot(r) * (1.0 + wobble),
                });
            }
        }
        (points, left, right)
    }

    /// A 60×40 grid (focal length 100, centre (30, 20)) seeing one fold of three faces, 20
    /// columns each: a face 2 m away facing the camera between two faces turned 60° from it, which
    /// meet it in columns 20 and 40.
    fn three_faces(x: u32) -> DVec3 {
        let (sin, cos) = 60f64.to_radians().sin_cos();
        let side = |n: DVec3| n / n.dot(DVec3::new(0.2 * n.x.signum(), 0.0, 2.0));
        match x {
            0..20 => side(DVec3::new(-sin, 0.0, cos)),
            20..40 => DVec3::new(0.0, 0.0, 0.5),
            _ => side(DVec3::new(sin, 0.0, cos)),
        }
    }

    #[test]
    fn a_region_over_three_faces_is_cut_until_each_part_lies_on_one() {
        let ray = |x: u32, y: u32| {
            DVec3::new(
                (f64::from(x) - 30.0) / 100.0,
                (f64::from(y) - 20.0) / 100.0,
                1.0,
            )
        };
        let (w, h) = (60u32, 40u32);
        let det = Detections {
            texture: None,
            frame_id: 0,
            scale: 1,
            labels: Raster::filled(w, h, 0),
            instances: vec![PlaneInstance::from_mask(
                Raster::filled(w, h, true),
                [0, 0, w, h],
                1,
            )],
        };
        let points = |inst: &PlaneInstance| {
            let mut points = Vec::new();
            for y in 0..h {
                for x in 0..w {
                    if *inst.mask.get(x, y) {
                        let r = ray(x, y);
                        let s = three_faces(x).dot(r);
                        assert!(s > 0.0, "every face lies in front of the camera");
                        points.push(RayPoint { x, y, r, s });
                    }
                }
            }
            points
        };
        let out = split_two_plane_regions(&det, points, ray, None).expect("cut");
        let parts: Vec<&PlaneInstance> = out.instances.iter().filter(|i| i.area() > 0).collect();
        assert!(parts.len() >= 3, "{} parts", parts.len());
        // Each part lies on one face (the edge columns 20 and 40 belong to both).
        for part in parts {
            let mut on_face = [0usize; 3];
            for y in 0..h {
                for x in (0..w).filter(|x| *x != 20 && *x != 40) {
                    if *part.mask.get(x, y) {
                        on_face[(x / 20) as usize] += 1;
                    }
                }
            }
            let total: usize = on_face.iter().sum();
            let most = on_face.iter().max().copied().unwrap_or(0);
            assert!(
                most as f64 >= 0.95 * total as f64,
                "a part over {on_face:?}"
            );
        }
    }

    #[test]
    fn a_box_corner_is_cut_along_the_edge_where_its_faces_meet() {
        let (points, left, right) = corner(0.005);
        let split = two_planes(&points, || points.iter().map(|p| p.r), None).expect("two planes");
        let (a, b) = if split.a.x < 0.0 {
            (split.a, split.b)
        } else {
            (split.b, split.a)
        };
        assert!(a.angle_between(left).to_degrees() < 0.5);
        assert!(b.angle_between(right).to_degrees() < 0.5);
        // Every pixel lands on its own face's side (column 20 is the edge itself).
        for p in points.iter().filter(|p| p.x != 20) {
            let on_left = split.on_a(p.r) == (split.a.x < 0.0);
            assert_eq!(on_left, p.x < 20, "pixel ({}, {})", p.x, p.y);
        }
    }

    /// Camera up `(0, −1, 0)`; a level top 1 m below the camera from 2 m to 2.6 m away (grid rows
    /// 19–29, seen at a grazing angle) and the upright front face under it at 2 m (rows 30–52),
    /// with a ±`top_noise` relative inverse-depth pattern on the top and ±0.3 % on the front.
    fn top_over_front(top_noise: f64) -> Vec<RayPoint> {
        let (f, cx, cy) = (100.0, 20.0, -20.0);
        let mut points = Vec::new();
        for y in 19..=52u32 {
            for x in 0..40u32 {
                let r = DVec3::new((f64::from(x) - cx) / f, (f64::from(y) - cy) / f, 1.0);
                let on_top = r.y < 0.5;
                let s = if on_top { r.y } else { 0.5 };
                let amplitude = if on_top { top_noise } else { 0.003 };
                let wobble = if (x * 7 + y * 13) % 5 < 2 {
                    amplitude
                } else {
                    -amplitude
                };
                points.push(RayPoint {
                    x,
                    y,
                    r,
                    s: s * (1.0 + wobble),
                });
            }
        }
        points
    }

    #[test]
    fn a_level_top_over_a_front_face_is_cut_where_they_meet_with_the_world_up() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        let points = top_over_front(0.03);
        let split = two_planes(&points, || points.iter().map(|p| p.r), Some(up))
            .expect("level top and front");
        // `a` is the level plane 1 m below the camera, q = up / −1, exactly level.
        assert!(
            split.a.angle_between(-up).to_degrees() < 0.01,
            "{:?}",
            split.a
        );
        // Its height is the band's median: within the ±3 % (3 cm) scatter of the top's points.
        assert!(
            (1.0 / split.a.length() - 1.0).abs() <= 0.035,
            "{:?}",
            split.a
        );
        assert!(
            split.b.angle_between(DVec3::Z).to_degrees() < 2.0,
            "{:?}",
            split.b
        );
        // The edge is at row 29.5; a 3 % height error moves the cut by up to two rows.
        for p in points.iter().filter(|p| p.y <= 27 || p.y >= 32) {
            assert_eq!(
                split.on_a(p.r),
                p.y <= 27,
                "pixel ({}, {}) {split:?}",
                p.x,
                p.y
            );
        }
    }

    #[test]
    fn an_upright_face_below_the_camera_is_not_cut_as_a_top() {
        let up = DVec3::new(0.0, -1.0, 0.0);
        // The front face alone, rows 30–44 (1.0–1.28 m below the camera, so an 8 cm band holds
        // over a quarter of its points), with up to 4 % noise (median 2 %, above the one-plane
        // floor): only the level cut's own gates refuse it (with them disabled it is cut).
        let points: Vec<RayPoint> = top_over_front(0.0)
            .into_iter()
            .filter(|p| (30..=44).contains(&p.y))
            .map(|p| {
                let wobble = [-0.04, -0.02, 0.0, 0.02, 0.04][((p.x * 7 + p.y * 13) % 5) as usize];
                RayPoint {
                    s: 0.5 * (1.0 + wobble),
                    ..p
                }
            })
            .collect();
        let all: Vec<&RayPoint> = points.iter().collect();
        let one_residual = one_plane_residual(&all);
        assert!(
            one_residual.is_some_and(|r| r > MIN_ONE_PLANE_RESIDUAL),
            "{one_residual:?}"
        );
        assert!(two_planes(&points, || points.iter().map(|p| p.r), Some(up)).is_none());
    }

    #[test]
    fn one_noisy_plane_is_not_cut() {
        let (mut points, left, _) = corner(0.0);
        // All on the left face's plane, with 3 % noise.
        for p in &mut points {
            let wobble = if (p.x * 7 + p.y * 13) % 5 < 2 {
                0.03
            } else {
                -0.03
            };
            p.s = left.dot(p.r) * (1.0 + wobble);
        }
        assert!(two_planes(&points, || points.iter().map(|p| p.r), None).is_none());
    }

    #[test]
    fn faces_closer_than_the_smallest_angle_are_not_cut() {
        // Two faces 40° apart (below the 50° minimum), bent enough that one plane fits them worse
        // than the residual floor: it is the angle that refuses the cut.
        let (mut points, _, _) = corner(0.0);
        let t = 20f64.to_radians();
        let left = DVec3::new(-t.sin(), 0.0, t.cos()) / (2.0 * t.cos());
        let right = DVec3::new(t.sin(), 0.0, t.cos()) / (2.0 * t.cos());
        for p in &mut points {
            p.s = if p.x < 20 { left } else { right }.dot(p.r);
        }
        let all: Vec<&RayPoint> = points.iter().collect();
        let one_residual = one_plane_residual(&all);
        assert!(
            one_residual.is_some_and(|r| r > MIN_ONE_PLANE_RESIDUAL),
            "{one_residual:?}"
        );
        assert!(two_planes(&points, || points.iter().map(|p| p.r), None).is_none());
    }
}
