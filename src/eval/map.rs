//! Evaluation of the fused plane map against the synthetic scene's world planes (their polygons).
//!
//! - **Matching**: a fused (confirmed) plane matches a GT plane when the normals are within 10°, the
//!   fused plane's cells over the GT polygon lie within 5 cm of the GT plane on average, and the two
//!   overlap (the intersection is at least 10 % of the smaller area). Each GT plane takes its best
//!   match by polygon IoU. **Recall** is over the GT planes larger than 0.25 m² seen in at least 10
//!   evaluated frames; **precision** is the fraction of fused planes that match any GT plane. Normal
//!   and offset errors are the means over the matched GT planes of recall.
//! - **Polygon IoU**: on a 2.5 cm grid on the GT plane, between the GT polygon and the fused plane's
//!   extent; also against the part of the GT polygon that the evaluated frames actually saw
//!   (`polygon_iou_observed`), since no map can know what no camera saw.
//! - **Chamfer and F-score (5 cm)**: between points on the fused extents (4 per cell) and points on
//!   the GT polygons (2.5 cm grid): accuracy is fused → all GT points, completeness is observed GT
//!   points → fused; chamfer is their mean, F-score the harmonic mean of the two fractions under 5 cm.
//!   A GT point is observed when some evaluated frame sees it unoccluded (its GT instance label at
//!   the projected pixel is its plane and the GT depth agrees within 3 %).
//! - **Per GT plane** (`planes`): its match, or, for a miss, the nearest plane left in the map
//!   (tentative ones included), so a miss reads as never confirmed, fused too far off, or nothing
//!   there at all; and how the per-frame observations fed to fusion saw it (`sightings`), so a miss
//!   reads as "the frames never found it" or "the frames found it and fusion lost it".
//! - **Per unmatched fused plane** (`unmatched`): what each false plane is (class, sightings, area,
//!   viewing depth, normal uncertainty, the angle from its normal to the nearest GT normal) and
//!   the GT plane nearest to it within the angle gate, so a false plane reads as "a wall fused 8 cm
//!   off" or "no GT plane under it at all".

use crate::classes::PlaneClass;
use crate::dataset::recording::GtPlane;
use crate::frame::PosedFrame;
use crate::fusion::{PlaneBasis, PlaneMap, Shape};
use crate::raster::Raster;
use glam::{DVec2, DVec3};
use serde::Serialize;
use std::collections::HashMap;

/// Normal-angle gate of a match, degrees.
pub const MATCH_ANGLE_DEG: f64 = 10.0;
/// Offset gate of a match, metres.
pub const MATCH_OFFSET_M: f64 = 0.05;
/// GT planes in recall: larger than this, m² …
pub const RECALL_MIN_AREA_M2: f64 = 0.25;
/// … and seen in at least this many frames.
pub const RECALL_MIN_FRAMES: usize = 10;
/// F-score distance threshold, metres.
pub const FSCORE_M: f64 = 0.05;
/// GT sampling step, metres.
const GT_STEP_M: f64 = 0.025;
/// A GT plane counts as seen in a frame when it covers at least this many pixels.
const SEEN_MIN_PIXELS: usize = 300;
/// An observation's point counts as over a GT plane within this distance of it, m (the slab keeps
/// a table top from sighting the floor below it).
pub const SIGHTING_SLAB_M: f64 = 0.25;
/// Points of an observation tested for sighting (evenly strided).
const SIGHTING_SAMPLES: usize = 256;
/// Distances are capped here (a fused plane with no GT anywhere near is off by "a lot", not ∞).
const DISTANCE_CAP_M: f64 = 1.0;

/// How one GT plane fared in the map: its best match, or else the map plane (tentative ones
/// included) that came nearest, so that a miss reads as "never confirmed", "fused 9 cm off" or
/// "nothing there".
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GtPlaneOutcome {
    /// GT plane id (as in the instance maps).
    pub id: u16,
    /// Its class.
    pub class: PlaneClass,
    /// Polygon area, m².
    pub area_m2: f64,
    /// Area that some evaluated frame saw unoccluded, m².
    pub observed_m2: f64,
    /// Evaluated frames in which it covered enough pixels to count as seen.
    pub frames_seen: usize,
    /// Whether it counts in recall (large enough, seen often enough).
    pub in_recall: bool,
    /// Its best confirmed match.
    pub matched: Option<PlaneMatch>,
    /// Where unmatched: of the planes still in the map at the end (confirmed or tentative; expired
    /// and removed ones are gone), the one within the angle gate over its polygon with the
    /// smallest offset.
    pub nearest: Option<PlaneMatch>,
    /// How the per-frame observations saw it.
    pub sightings: Sightings,
}

/// The per-frame observations of one GT plane: an observation sights it when at least half of its
/// points lie over the GT polygon within [`SIGHTING_SLAB_M`] of the plane and its normal is within
/// the match angle; a frame counts once, with its best (smallest-offset) sighting.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Sightings {
    /// Frames with a sighting.
    pub frames: usize,
    /// Frames whose best sighting is also within the match offset (mean point distance).
    pub frames_in_gate: usize,
    /// Median over the frames with a sighting of the best one's mean point distance to the GT
    /// plane, m (`None` without any).
    pub median_offset_m: Option<f64>,
    /// Median over the same frames of the best sighting's normal angle, degrees.
    pub median_angle_deg: Option<f64>,
}

/// A map plane against one GT plane.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PlaneMatch {
    /// Map plane id.
    pub map_id: u64,
    /// The map's class of it ([`PlaneMap::class_of`]).
    pub class: PlaneClass,
    /// Whether it is confirmed (tentative planes are not in the published map).
    pub confirmed: bool,
    /// Its sightings.
    pub observations: u32,
    /// Of those, the certain ones (the ones that confirm an unusual orientation).
    pub certain_observations: u32,
    /// Largest distance between the cameras that saw it, m (confirmation needs enough of it).
    pub view_span_m: f64,
    /// Mean viewing depth of its sightings, m.
    pub mean_depth_m: f64,
    /// Normal angle, degrees.
    pub angle_deg: f64,
    /// Mean distance of its cells over the GT polygon to the GT plane, m.
    pub offset_m: f64,
    /// Polygon IoU.
    pub iou: f64,
}

/// A confirmed fused plane that matches no GT plane.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct UnmatchedPlane {
    /// Map plane id.
    pub map_id: u64,
    /// Its voted class.
    pub class: PlaneClass,
    /// Its sightings.
    pub observations: u32,
    /// Area of its extent, m².
    pub area_m2: f64,
    /// Mean viewing depth of its sightings, m.
    pub mean_depth_m: f64,
    /// Largest distance between the cameras that saw it, m.
    pub view_span_m: f64,
    /// Standard error of its normal, degrees.
    pub normal_sigma_deg: f64,
    /// Its world normal.
    pub normal: [f64; 3],
    /// Centroid of its extent, world, m.
    pub centre: [f64; 3],
    /// Angle from its normal to the nearest normal of any GT plane (either sign), degrees: a far
    /// wall MVS turned reads as a few degrees off every GT direction.
    pub gt_direction_deg: f64,
    /// Of the GT planes within the angle gate that overlap it, the one with the smallest offset
    /// (`map_id` in the match is this plane's); `None` where no GT plane is within 10° under it.
    pub nearest_gt: Option<GtNearest>,
}

/// A GT plane as the nearest to a false fused plane.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct GtNearest {
    /// GT plane id.
    pub id: u16,
    /// Its class.
    pub class: PlaneClass,
    /// Normal angle, degrees.
    pub angle_deg: f64,
    /// Mean distance of the fused plane's cells over the GT polygon to the GT plane, m.
    pub offset_m: f64,
    /// Polygon IoU.
    pub iou: f64,
}

/// The `"map"` object of the eval report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MapReport {
    /// Matched fused planes / fused planes.
    pub precision: f64,
    /// Matched GT planes / GT planes in recall.
    pub recall: f64,
    /// Mean normal error of the matched GT planes, degrees.
    pub normal_err_deg: f64,
    /// Mean offset error of the matched GT planes, metres.
    pub offset_err_m: f64,
    /// Mean polygon IoU of the matched GT planes (whole GT polygon).
    pub polygon_iou: f64,
    /// Mean polygon IoU against the observed part of the GT polygon.
    pub polygon_iou_observed: f64,
    /// Share of the matched GT planes whose map plane has the GT class.
    pub class_accuracy: f64,
    /// Chamfer distance (mean of accuracy and completeness), metres.
    pub chamfer_m: f64,
    /// F-score at 5 cm.
    pub fscore: f64,
    /// Mean fused → GT distance, metres.
    pub accuracy_m: f64,
    /// Mean observed GT → fused distance, metres.
    pub completeness_m: f64,
    /// Confirmed fused planes.
    pub fused_planes: usize,
    /// GT planes in recall.
    pub gt_planes: usize,
    /// Of those, matched.
    pub gt_matched: usize,
    /// Every GT plane with a polygon, in id order.
    pub planes: Vec<GtPlaneOutcome>,
    /// The confirmed fused planes that match no GT plane, in map id order.
    pub unmatched: Vec<UnmatchedPlane>,
}

struct GtSampled {
    plane: GtPlane,
    normal: DVec3,
    basis: PlaneBasis,
    ring: Vec<DVec2>,
    area_m2: f64,
    /// Sample points (2.5 cm grid inside the polygon) and whether a frame saw each.
    points: Vec<DVec3>,
    observed: Vec<bool>,
    frames_seen: usize,
    /// Per frame with a sighting: the best one's (offset m, angle degrees).
    sightings: Vec<(f64, f64)>,
}

impl GtSampled {
    /// Distance of a point to the GT plane, m.
    fn distance(&self, p: DVec3) -> f64 {
        (p - self.basis.origin).dot(self.normal).abs()
    }
}

/// Ground truth of the map evaluation, accumulated frame by frame.
pub struct MapGroundTruth {
    planes: Vec<GtSampled>,
    by_id: HashMap<u16, usize>,
}

impl MapGroundTruth {
    /// Samples the GT polygons (planes without a polygon are left out).
    pub fn new(planes: &[GtPlane]) -> Self {
        let mut out = Vec::new();
        let mut by_id = HashMap::new();
        for g in planes {
            let Some(wp) = g.world_plane() else { continue };
            if g.polygon.len() < 3 {
                continue;
            }
            let origin = DVec3::from_array(g.polygon[0]);
            let basis = PlaneBasis::new(wp.normal, origin);
            let ring: Vec<DVec2> = g
                .polygon
                .iter()
                .map(|v| basis.to_2d(DVec3::from_array(*v)))
                .collect();
            let area_m2 = crate::fusion::extent::ring_area(&ring).abs();
            let (lo, hi) = ring.iter().fold(
                (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(*p), hi.max(*p)),
            );
            let mut points = Vec::new();
            let (nx, ny) = (
                ((hi.x - lo.x) / GT_STEP_M).ceil() as usize,
                ((hi.y - lo.y) / GT_STEP_M).ceil() as usize,
            );
            for j in 0..ny {
                for i in 0..nx {
                    let p =
                        lo + DVec2::new((i as f64 + 0.5) * GT_STEP_M, (j as f64 + 0.5) * GT_STEP_M);
                    if crate::fusion::extent::point_in_ring(p, &ring) {
                        points.push(basis.to_3d(p));
                    }
                }
            }
            by_id.insert(g.id, out.len());
            out.push(GtSampled {
                plane: g.clone(),
                normal: wp.normal,
                basis,
                ring,
                area_m2,
                observed: vec![false; points.len()],
                points,
                frames_seen: 0,
                sightings: Vec::new(),
            });
        }
        Self { planes: out, by_id }
    }

    /// Marks what one evaluated frame saw: GT planes covering enough pixels count a frame, and GT
    /// sample points visible unoccluded become observed.
    pub fn observe_frame(
        &mut self,
        frame: &PosedFrame,
        instances: &Raster<u16>,
        depth: &Raster<f32>,
    ) {
        let mut pixels: HashMap<u16, usize> = HashMap::new();
        for &l in instances.as_slice() {
            if l != 0 {
                *pixels.entry(l).or_default() += 1;
            }
        }
        for (id, n) in &pixels {
            if *n >= SEEN_MIN_PIXELS
                && let Some(&i) = self.by_id.get(id)
            {
                self.planes[i].frames_seen += 1;
            }
        }
        let cam_from_world = frame.world_from_cam.inverse();
        let k = frame.intrinsics;
        let (w, h) = instances.size();
        for g in &mut self.planes {
            if !pixels.contains_key(&g.plane.id) {
                continue;
            }
            for (p, seen) in g.points.iter().zip(g.observed.iter_mut()) {
                if *seen {
                    continue;
                }
                let x = cam_from_world.transform_point(*p);
                let Some((u, v)) = k.project(x) else { continue };
                let (u, v) = (u.round(), v.round());
                if u < 0.0 || v < 0.0 || u >= f64::from(w) || v >= f64::from(h) {
                    continue;
                }
                let (u, v) = (u as u32, v as u32);
                let d = f64::from(*depth.get(u, v));
                if *instances.get(u, v) == g.plane.id && (d - x.z).abs() < 0.03 * x.z {
                    *seen = true;
                }
            }
        }
    }

    /// Records which GT planes one frame's observations sighted (see [`Sightings`]).
    pub fn observe_sightings(&mut self, observations: &[crate::fusion::PlaneObservation]) {
        for g in &mut self.planes {
            let best = observations
                .iter()
                .filter_map(|o| sighting(g, o))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some(b) = best {
                g.sightings.push(b);
            }
        }
    }
}

/// One observation against one GT plane: `(mean point distance m, normal angle degrees)` where it
/// sights the plane.
fn sighting(g: &GtSampled, o: &crate::fusion::PlaneObservation) -> Option<(f64, f64)> {
    let angle_deg = axis_angle_deg(g.normal, o.plane.normal);
    if angle_deg >= MATCH_ANGLE_DEG || o.points.is_empty() {
        return None;
    }
    let step = o.points.len().div_ceil(SIGHTING_SAMPLES);
    let (mut over, mut sum, mut n) = (0usize, 0.0, 0usize);
    for p in o.points.iter().step_by(step) {
        n += 1;
        let d = g.distance(*p);
        if d < SIGHTING_SLAB_M && crate::fusion::extent::point_in_ring(g.basis.to_2d(*p), &g.ring) {
            over += 1;
            sum += d;
        }
    }
    (2 * over >= n).then(|| (sum / over as f64, angle_deg))
}

/// A uniform hash grid over points for nearest-neighbour distances.
struct PointGrid {
    cell: f64,
    cells: HashMap<(i32, i32, i32), Vec<DVec3>>,
}

impl PointGrid {
    fn new(points: impl Iterator<Item = DVec3>, cell: f64) -> Self {
        let mut cells: HashMap<(i32, i32, i32), Vec<DVec3>> = HashMap::new();
        for p in points {
            cells.entry(Self::key(p, cell)).or_default().push(p);
        }
        Self { cell, cells }
    }

    fn key(p: DVec3, cell: f64) -> (i32, i32, i32) {
        let v = p / cell;
        (v.x.floor() as i32, v.y.floor() as i32, v.z.floor() as i32)
    }

    /// Distance to the nearest point, capped at [`DISTANCE_CAP_M`].
    fn nearest(&self, p: DVec3) -> f64 {
        let (cx, cy, cz) = Self::key(p, self.cell);
        let max_r = (DISTANCE_CAP_M / self.cell).ceil() as i32;
        let mut best = f64::INFINITY;
        for r in 0..=max_r {
            // Shell of Chebyshev radius r.
            for dz in -r..=r {
                for dy in -r..=r {
                    for dx in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        if let Some(list) = self.cells.get(&(cx + dx, cy + dy, cz + dz)) {
                            for q in list {
                                best = best.min(p.distance(*q));
                            }
                        }
                    }
                }
            }
            // Every point outside shell r is at least r·cell away.
            if best <= f64::from(r) * self.cell {
                break;
            }
        }
        best.min(DISTANCE_CAP_M)
    }
}

/// A confirmed fused plane as the metrics see it: its plane, its occupied region and that
/// region's area (used for every pair).
struct Fused {
    id: u64,
    confirmed: bool,
    observations: u32,
    certain_observations: u32,
    class: PlaneClass,
    mean_depth_m: f64,
    view_span_m: f64,
    normal_sigma_deg: f64,
    plane: crate::geometry::WorldPlane,
    shape: Shape,
    area_m2: f64,
}

impl Fused {
    fn of(p: &crate::fusion::GlobalPlane, map: &PlaneMap) -> Self {
        let shape = p.shape(map.config());
        Self {
            id: p.id,
            confirmed: p.confirmed,
            observations: p.observations,
            certain_observations: p.certain_observations,
            class: map.class_of(p),
            mean_depth_m: p.mean_depth_m(),
            view_span_m: p.view_span_m,
            normal_sigma_deg: p.normal_sigma_deg(),
            plane: p.plane,
            area_m2: shape.area_m2(),
            shape,
        }
    }

    /// Centroid of its occupied cells, on the plane.
    fn centre(&self) -> DVec3 {
        let (sum, n) = self
            .shape
            .occupied()
            .fold((DVec3::ZERO, 0usize), |(s, n), c| {
                (
                    s + self.plane.project(self.shape.point_in_cell(c, 0.5, 0.5)),
                    n + 1,
                )
            });
        sum / n.max(1) as f64
    }

    /// This plane against a GT plane, as the report shows it.
    fn as_match(&self, s: &PairScore) -> PlaneMatch {
        PlaneMatch {
            map_id: self.id,
            class: self.class,
            confirmed: self.confirmed,
            observations: self.observations,
            certain_observations: self.certain_observations,
            view_span_m: self.view_span_m,
            mean_depth_m: self.mean_depth_m,
            angle_deg: s.angle_deg,
            offset_m: s.offset_m,
            iou: s.iou,
        }
    }
}

#[derive(Clone, Copy)]
struct PairScore {
    angle_deg: f64,
    offset_m: f64,
    iou: f64,
    iou_observed: f64,
}

/// Angle between two unit normals taken as axes (either sign), degrees.
fn axis_angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.dot(b).abs().clamp(0.0, 1.0).acos().to_degrees()
}

/// The pair's score where the normals are within the match gate and the extents overlap; it
/// matches where its offset is also below [`MATCH_OFFSET_M`].
fn score_pair(g: &GtSampled, f: &Fused) -> Option<PairScore> {
    let angle_deg = axis_angle_deg(g.normal, f.plane.normal);
    if angle_deg >= MATCH_ANGLE_DEG {
        return None;
    }
    // Intersection on the GT grid: GT samples inside the fused extent (projected along the GT normal
    // onto the fused plane).
    let to_fused = |p: DVec3| -> Option<DVec3> {
        let denom = f.plane.normal.dot(g.normal);
        (denom.abs() > 1e-6).then(|| p - g.normal * (f.plane.signed_distance(p) / denom))
    };
    let cell_area = GT_STEP_M * GT_STEP_M;
    let (mut inter, mut inter_obs, mut n_obs) = (0usize, 0usize, 0usize);
    for (p, seen) in g.points.iter().zip(&g.observed) {
        n_obs += usize::from(*seen);
        if let Some(q) = to_fused(*p)
            && f.shape.contains_point(q)
        {
            inter += 1;
            inter_obs += usize::from(*seen);
        }
    }
    // GT samples are 2.5 cm apart and fused cells 5 cm: clamp the sampling noise.
    let inter_m2 = (inter as f64 * cell_area).min(g.area_m2).min(f.area_m2);
    if inter_m2 < 0.1 * g.area_m2.min(f.area_m2) || inter == 0 {
        return None;
    }
    // Offset: mean distance of the fused cells over the GT polygon to the GT plane.
    let (mut sum, mut n) = (0.0, 0usize);
    for c in f.shape.occupied() {
        let x = f.plane.project(f.shape.point_in_cell(c, 0.5, 0.5));
        if crate::fusion::extent::point_in_ring(g.basis.to_2d(x), &g.ring) {
            sum += g.distance(x);
            n += 1;
        }
    }
    if n == 0 {
        return None;
    }
    let offset_m = sum / n as f64;
    let iou = inter_m2 / (g.area_m2 + f.area_m2 - inter_m2).max(1e-12);
    let obs_m2 = n_obs as f64 * cell_area;
    let inter_obs_m2 = (inter_obs as f64 * cell_area).min(obs_m2).min(f.area_m2);
    let iou_observed = inter_obs_m2 / (obs_m2 + f.area_m2 - inter_obs_m2).max(1e-12);
    Some(PairScore {
        angle_deg,
        offset_m,
        iou,
        iou_observed,
    })
}

/// Scores the confirmed planes of `map` against the ground truth.
pub fn evaluate_map(gt: &MapGroundTruth, map: &PlaneMap) -> MapReport {
    let fused: Vec<Fused> = map.confirmed().map(|p| Fused::of(p, map)).collect();
    let tentative: Vec<Fused> = map
        .planes()
        .filter(|p| !p.confirmed)
        .map(|p| Fused::of(p, map))
        .collect();
    let mut outcomes = Vec::with_capacity(gt.planes.len());
    let mut fused_matched = vec![false; fused.len()];
    let mut fused_nearest: Vec<Option<GtNearest>> = vec![None; fused.len()];
    let (mut gt_planes, mut gt_matched, mut same_class) = (0usize, 0usize, 0usize);
    let (mut angle, mut offset, mut iou, mut iou_obs) = (0.0, 0.0, 0.0, 0.0);
    for g in &gt.planes {
        let in_recall = g.area_m2 > RECALL_MIN_AREA_M2 && g.frames_seen >= RECALL_MIN_FRAMES;
        gt_planes += usize::from(in_recall);
        let scored: Vec<(usize, PairScore)> = fused
            .iter()
            .enumerate()
            .filter_map(|(j, f)| Some((j, score_pair(g, f)?)))
            .collect();
        for &(j, s) in &scored {
            if fused_nearest[j].is_none_or(|n| s.offset_m < n.offset_m) {
                fused_nearest[j] = Some(GtNearest {
                    id: g.plane.id,
                    class: g.plane.class,
                    angle_deg: s.angle_deg,
                    offset_m: s.offset_m,
                    iou: s.iou,
                });
            }
        }
        let mut best: Option<(PairScore, usize)> = None;
        for &(j, s) in scored.iter().filter(|(_, s)| s.offset_m < MATCH_OFFSET_M) {
            fused_matched[j] = true;
            if best.is_none_or(|(b, _)| s.iou > b.iou) {
                best = Some((s, j));
            }
        }
        let matched = best.map(|(b, j)| fused[j].as_match(&b));
        let nearest = if matched.is_some() {
            None
        } else {
            let tentative_scored = tentative
                .iter()
                .filter_map(|f| Some(f.as_match(&score_pair(g, f)?)));
            scored
                .iter()
                .map(|(j, s)| fused[*j].as_match(s))
                .chain(tentative_scored)
                .min_by(|a, b| a.offset_m.total_cmp(&b.offset_m))
        };
        outcomes.push(GtPlaneOutcome {
            id: g.plane.id,
            class: g.plane.class,
            area_m2: g.area_m2,
            observed_m2: g.observed.iter().filter(|o| **o).count() as f64 * GT_STEP_M * GT_STEP_M,
            frames_seen: g.frames_seen,
            in_recall,
            matched,
            nearest,
            sightings: Sightings {
                frames: g.sightings.len(),
                frames_in_gate: g
                    .sightings
                    .iter()
                    .filter(|(d, _)| *d < MATCH_OFFSET_M)
                    .count(),
                median_offset_m: crate::stats::median(g.sightings.iter().map(|s| s.0).collect()),
                median_angle_deg: crate::stats::median(g.sightings.iter().map(|s| s.1).collect()),
            },
        });
        if let (true, Some((b, j))) = (in_recall, best) {
            gt_matched += 1;
            same_class += usize::from(fused[j].class == g.plane.class);
            angle += b.angle_deg;
            offset += b.offset_m;
            iou += b.iou;
            iou_obs += b.iou_observed;
        }
    }
    outcomes.sort_by_key(|o| o.id);
    let mut unmatched: Vec<UnmatchedPlane> = fused
        .iter()
        .zip(&fused_matched)
        .zip(&fused_nearest)
        .filter(|((_, m), _)| !**m)
        .map(|((f, _), nearest_gt)| UnmatchedPlane {
            map_id: f.id,
            class: f.class,
            observations: f.observations,
            area_m2: f.area_m2,
            mean_depth_m: f.mean_depth_m,
            view_span_m: f.view_span_m,
            normal_sigma_deg: f.normal_sigma_deg,
            normal: f.plane.normal.to_array(),
            centre: f.centre().to_array(),
            gt_direction_deg: gt
                .planes
                .iter()
                .map(|g| axis_angle_deg(g.normal, f.plane.normal))
                .fold(f64::INFINITY, f64::min),
            nearest_gt: *nearest_gt,
        })
        .collect();
    unmatched.sort_by_key(|u| u.map_id);
    // Chamfer / F-score.
    let mut fused_points = Vec::new();
    for f in &fused {
        for c in f.shape.occupied() {
            for (a, b) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                fused_points.push(f.plane.project(f.shape.point_in_cell(c, a, b)));
            }
        }
    }
    let gt_all = PointGrid::new(
        gt.planes.iter().flat_map(|g| g.points.iter().copied()),
        0.05,
    );
    let fused_grid = PointGrid::new(fused_points.iter().copied(), 0.05);
    let acc: Vec<f64> = fused_points.iter().map(|p| gt_all.nearest(*p)).collect();
    let comp: Vec<f64> = gt
        .planes
        .iter()
        .flat_map(|g| {
            g.points
                .iter()
                .zip(&g.observed)
                .filter(|(_, s)| **s)
                .map(|(p, _)| *p)
        })
        .map(|p| fused_grid.nearest(p))
        .collect();
    let mean = |v: &[f64]| {
        if v.is_empty() {
            DISTANCE_CAP_M
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let frac = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().filter(|d| **d < FSCORE_M).count() as f64 / v.len() as f64
        }
    };
    let (accuracy_m, completeness_m) = (mean(&acc), mean(&comp));
    let (p, r) = (frac(&acc), frac(&comp));
    let m = gt_matched.max(1) as f64;
    MapReport {
        precision: if fused.is_empty() {
            0.0
        } else {
            fused_matched.iter().filter(|m| **m).count() as f64 / fused.len() as f64
        },
        recall: if gt_planes == 0 {
            0.0
        } else {
            gt_matched as f64 / gt_planes as f64
        },
        normal_err_deg: angle / m,
        offset_err_m: offset / m,
        polygon_iou: iou / m,
        polygon_iou_observed: iou_obs / m,
        class_accuracy: same_class as f64 / m,
        chamfer_m: (accuracy_m + completeness_m) / 2.0,
        fscore: if p + r > 0.0 {
            2.0 * p * r / (p + r)
        } else {
            0.0
        },
        accuracy_m,
        completeness_m,
        fused_planes: fused.len(),
        gt_planes,
        gt_matched,
        planes: outcomes,
        unmatched,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::fusion::{FusionConfig, PlaneObservation};
    use crate::geometry::WorldPlane;

    /// Sightings of the 2 × 2 m square `x ∈ [0, 2]`, `z ∈ [0, 2]` of the wall `y = 2` (normal −y,
    /// towards the cameras at y = 0), turned by `turn_deg` about the vertical through (1, 2) and
    /// moved `shift` metres towards the cameras; `frame` moves the camera 0.2 m along x.
    pub(crate) fn sighting(frame: u64, turn_deg: f64, shift: f64) -> PlaneObservation {
        let t = turn_deg.to_radians();
        let normal = DVec3::new(t.sin(), -t.cos(), 0.0);
        let along = DVec3::new(t.cos(), t.sin(), 0.0);
        let centre = DVec3::new(1.0, 2.0, 1.0) + normal * shift;
        let mut points = Vec::new();
        for j in 0..=40 {
            for i in 0..=40 {
                let (a, b) = (f64::from(i) * 0.05 - 1.0, f64::from(j) * 0.05 - 1.0);
                points.push(centre + along * a + DVec3::Z * b);
            }
        }
        PlaneObservation {
            frame_id: frame,
            timestamp_ns: 0,
            plane: WorldPlane::new(normal, -normal.dot(centre)).unwrap(),
            class: PlaneClass::Wall,
            score: 0.9,
            colour: [128.0; 3],
            weights: vec![1.0; points.len()],
            points,
            median_depth_m: 2.0,
            normal_sigma_rad: 0.0,
            camera: DVec3::new(frame as f64 * 0.2, 0.0, 1.0),
            up: None,
            wall_axis: None,
        }
    }

    /// The GT wall the sightings above see: the 2 × 2 m square of `y = 2`.
    fn square_wall() -> GtPlane {
        GtPlane {
            id: 3,
            class: PlaneClass::Wall,
            normal: [0.0, -1.0, 0.0],
            offset: 2.0,
            polygon: vec![
                [0.0, 2.0, 0.0],
                [2.0, 2.0, 0.0],
                [2.0, 2.0, 2.0],
                [0.0, 2.0, 2.0],
            ],
        }
    }

    #[test]
    fn per_frame_sightings_count_frames_and_their_best_offset() {
        let mut gt = MapGroundTruth::new(&[square_wall()]);
        let beside = |frame: u64| {
            let mut o = sighting(frame, 0.0, 0.0);
            o.points.iter_mut().for_each(|p| p.x += 2.5);
            o
        };
        // Frame 0: on the wall and 3 cm off (the best counts); frame 1: 10 cm off; frame 2: turned
        // 15° (beyond the angle gate); frame 3: 40 cm off (beyond the slab); frame 4: beside the
        // polygon; frame 5: nothing.
        gt.observe_sightings(&[sighting(0, 0.0, 0.03), sighting(0, 0.0, 0.0)]);
        gt.observe_sightings(&[sighting(1, 0.0, 0.1)]);
        gt.observe_sightings(&[sighting(2, 15.0, 0.0)]);
        gt.observe_sightings(&[sighting(3, 0.0, 0.4)]);
        gt.observe_sightings(&[beside(4)]);
        gt.observe_sightings(&[]);
        let m = evaluate_map(&gt, &PlaneMap::new(FusionConfig::default()));
        let s = &m.planes[0].sightings;
        assert_eq!((s.frames, s.frames_in_gate), (2, 1), "{s:?}");
        // The median of {0, 0.1} is the upper one.
        let offset = s.median_offset_m.expect("sighted");
        assert!((offset - 0.1).abs() < 1e-9, "{offset}");
        assert!(s.median_angle_deg.is_some_and(|a| a < 1e-6), "{s:?}");
    }

    #[test]
    fn false_planes_are_reported_with_the_gt_plane_nearest_to_them() {
        let wall = square_wall();
        let mut gt = MapGroundTruth::new(std::slice::from_ref(&wall));
        gt.planes[0].frames_seen = 20;
        gt.planes[0].observed.iter_mut().for_each(|o| *o = true);
        // The wall itself, a parallel plane 20 cm in front of it and one turned 45°: each seen
        // 8 times from cameras 1.4 m apart, so all three are confirmed.
        let mut map = PlaneMap::new(FusionConfig::default());
        for f in 0..8 {
            map.integrate(&[sighting(f, 0.0, 0.0)]);
            map.integrate(&[sighting(f, 0.0, 0.2)]);
            map.integrate(&[sighting(f, 45.0, 0.3)]);
        }
        assert_eq!(map.confirmed_len(), 3);
        let m = evaluate_map(&gt, &map);
        assert_eq!((m.gt_planes, m.gt_matched, m.fused_planes), (1, 1, 3));
        assert!((m.precision - 1.0 / 3.0).abs() < 1e-12, "{m:?}");
        assert_eq!(m.unmatched.len(), 2, "{m:?}");
        let matched_id = m.planes[0].matched.map(|b| b.map_id);
        assert!(m.unmatched.iter().all(|u| Some(u.map_id) != matched_id));
        let by_turn = |deg: f64| {
            m.unmatched
                .iter()
                .find(|u| (u.gt_direction_deg - deg).abs() < 0.5)
                .unwrap_or_else(|| panic!("no false plane {deg}° off: {m:?}"))
        };
        // The parallel one: the wall is under it, 20 cm off; its centre is the square's.
        let parallel = by_turn(0.0);
        let near = parallel.nearest_gt.expect("the wall is under it");
        assert_eq!((near.id, near.class), (3, PlaneClass::Wall));
        assert!((near.offset_m - 0.2).abs() < 0.01, "{near:?}");
        assert!(near.angle_deg < 0.1 && near.iou > 0.5, "{near:?}");
        let c = DVec3::from_array(parallel.centre);
        assert!(c.distance(DVec3::new(1.0, 1.8, 1.0)) < 0.06, "{c}");
        assert_eq!(parallel.observations, 8);
        assert!((parallel.view_span_m - 1.4).abs() < 1e-9);
        assert!((parallel.mean_depth_m - 2.0).abs() < 1e-9);
        // The turned one is beyond the angle gate of every GT plane.
        assert!(by_turn(45.0).nearest_gt.is_none(), "{m:?}");
    }
}
