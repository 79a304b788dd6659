//! The join of plane MVS and detection (paper §3.3, `planemvs_reference.md` §6.1): instance-aware
//! soft pooling of the per-pixel planes, merging of candidate regions that lie on one plane,
//! rejection of non-planar regions, a calibrated score and a semantic class per plane, and the
//! stitched piece-wise planar depth.
//!
//! Pooling is σ-weighted over the pixels with σ > 0.5 as at the reference's test time, with `q = −p`
//! (so `qᵀX = 1` and `D = 1 / (qᵀ r)`). The reference averages q; our training-free MVS gives each
//! pixel an accurate depth but a noisy orientation (≈ 10–20°), and the mean of such q's left union
//! residuals of 4–17 % on coplanar regions, so the pooled plane is the σ-weighted least-squares
//! plane through the pixels' inverse depths (`qᵀr = s`), whose normal equations add up when regions
//! merge; the mean of q remains the fallback for degenerate regions. Pixels whose own cost curve was
//! flat (textureless: MVS carried their plane in from neighbours, often from the far side of an
//! edge) weigh little in the pooling and are left out of the planarity and merge residuals, so a
//! blank wall or ceiling takes the plane of its matched border instead of being rejected as
//! non-planar. Gravity and the stream constrain the planes further: normals near level or upright
//! are snapped to it, upright planes near the stream's wall directions are held to them, and
//! upright planes that stand on the floor take their distance (and, where the contact is long,
//! their azimuth) from where they meet the stream's floor (`floor`, with the geometry in
//! `contact`), and slanted or non-planar regions that stand on it (plane MVS failing on a blank or
//! far wall) the upright plane of that contact line. Neighbouring regions on one plane merge
//! (`merge`); every plane gets one of the 11 classes (`class`). Before pooling, regions whose MVS depth fits two planes far better than one (two
//! faces of a box, one colour to the detector) are cut where the planes meet (`split`).
//! Ceilings (none of the 11 classes, so never reported as planes) are placed where they meet the
//! walls (`ceiling`) and serve the stitched depth. Stitching: where instance
//! masks overlap the nearest positive plane depth wins; pixels outside every mask keep the
//! pixel-planar depth.

mod ceiling;
mod class;
mod contact;
mod floor;
mod grid;
mod merge;
mod split;

use crate::classes::{FLOOR_HEIGHT_M, PlaneClass};
use crate::detect::{Detections, PlaneInstance};
use crate::frame::PosedFrame;
use crate::geometry::{
    CamPlane, FloorEstimator, Intrinsics, ManhattanEstimator, UpEstimator, WorldPlane, manhattan,
};
use crate::mvs::MvsOutput;
use crate::raster::{DepthMap, Raster};
use crate::stats::{median, weighted_median};
use glam::{DVec3, Vec3};
use grid::{FrameGrid, Residuals, relative_residual};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Reconstruction settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReconstructConfig {
    /// World up direction, when it is known. `None` (the default) estimates it from the camera
    /// trajectory ([`UpEstimator`]: the mean camera up, snapped to a world axis within 30°, or 50°
    /// where the cameras' right axes stay level on it) — over
    /// the stream so far in a [`Reconstructor`], from the frame's own pose in [`reconstruct`]. On the
    /// synthetic rooms this gives their +z, on the HoloLens sample its +y.
    pub world_up: Option<[f64; 3]>,
    /// A region is planar when the median relative inverse-depth residual of its pixels to its pooled
    /// plane is below this. By default 0.06.
    pub planarity_gate: f32,
    /// Largest angle between the pooled normals of two regions merged into one plane, degrees (the
    /// pooled normals of small regions are noisy; the planarity test of both sides against the
    /// union decides). By default 45 (measured on four synthetic rooms, 100 frames each: mean plane
    /// AP 0.441 at 45, 0.439 at 90). The normal of a thin stripe of a striped wall can be 45–100°
    /// off in azimuth: a thin upright pair may merge over this gate under stricter colour and depth
    /// tests (`merge::THIN_FOOTPRINT_WIDTH`).
    pub merge_angle_deg: f32,
    /// Two regions merge when the median relative inverse-depth residual of each region's pixels to
    /// their union's pooled plane is below this. By default 0.05.
    pub merge_depth: f32,
    /// Largest mean-colour difference (0–255 per channel, L2) for a merge. By default 50: wall-hung
    /// objects lie within millimetres of their wall, so colour is what keeps them apart. On
    /// 100-frame subsets of four 300-frame rooms (seeds 5 / 1 / 3 / 7), mean plane AP at 40 / 45 /
    /// 50 / 55 / 60: 0.644 / 0.648 / 0.651 / 0.649 / 0.644, AP@0.2 m 0.547 / 0.551 / 0.555 / 0.556 /
    /// 0.555 (seed 1 gains 0.035 at 50, seed 3 loses 0.012); full sequences at 50 against 60: AP
    /// 0.642 against 0.635, stitched AbsRel 0.0477 against 0.0481, map precision / recall equal.
    pub merge_colour: f32,
    /// Two regions whose union is upright do not merge where the mean fine texture
    /// ([`Detections::texture`]) of one exceeds this many times the other's (and
    /// `merge::FLAT_TEXTURE`): a flat picture, window or door on a striped or grained wall of the same
    /// mean colour, which lies on the wall's plane, was merged into it (seed-1 picture 7, 35 000
    /// pixels per image, found in none of its 24 images of a 100-frame subset). By default 1.6;
    /// 0 turns it off. On 100-frame subsets of four 300-frame rooms (seeds 5 / 1 / 3 / 7), plane
    /// AP 0.760 / 0.635 / 0.738 / 0.611 without it, 0.786 / 0.719 / 0.747 / 0.611 at 1.6 (seed-5
    /// window 7 found in 30 → 85 % of its images, seed-1 picture 7 in 0 → 88 %), 0.786 / 0.701 /
    /// 0.746 / 0.611 at 1.8, 0.786 / 0.670 / 0.745 / 0.611 at 2.0. For level unions too (texture
    /// over 8×8 pixels, 1.8), the seed-3 floor split where its far part's texture, finer than the
    /// pixels, averaged away (found in 82 → 59 % of its images). Over 4×4 and 8×8 pixels instead
    /// of 12×12, the pieces of one striped wall measured 1.8–7.7 and 6.3–10.9 (the stripes beat
    /// with the grid); over 20×20, AP 0.777 / 0.712 / 0.746 / 0.613 at 1.8.
    pub merge_texture_ratio: f32,
    /// Smallest kept plane, fraction of the detector grid. By default 0.004.
    pub min_area: f32,
    /// Mask NMS: drop a mask whose overlap with a higher-scored kept mask, normalised by the kept
    /// mask's area, reaches this (reference §5.4: 0.3).
    pub mask_nms: f32,
    /// With a known `world_up`, pooled normals within this many degrees of vertical or horizontal
    /// are snapped to it (indoor surfaces are mostly level or upright, and the per-pixel normals of
    /// small regions are noisy), unless the pixels fit the snapped plane clearly worse. 0 turns
    /// it off. By default 20.
    pub gravity_snap_deg: f32,
    /// Upright planes within this many degrees of the wall directions the stream has seen (the
    /// Manhattan frame: [`ManhattanEstimator`], fed with the frames' floor-contact lines) are held
    /// to them: the azimuth of a blank or oblique wall is what one frame's plane MVS gets most
    /// wrong. Needs the world up and `gravity_snap_deg` > 0; 0 turns it off. By default 15. An
    /// object turned less than this from the walls is held too; on four 300-frame synthetic rooms
    /// (boxes and chairs at random yaw) holding every such plane instead of only those whose
    /// pixels fit about as well moved plane AP 0.590 → 0.589 and AP@0.2 m 0.443 → 0.452
    /// (100-frame subsets), map precision 0.718 → 0.843 and recall 0.284 → 0.325.
    pub manhattan_snap_deg: f32,
    /// Pixels whose own MVS cost curve dips less than this below its mean
    /// ([`MvsOutput::matchability_work`]: textureless, their plane was carried in from neighbours)
    /// weigh [`UNRELIABLE_WEIGHT`] in pooling and are left out of the residual medians while at
    /// least [`MIN_RELIABLE`] reliable pixels remain, so a textureless wall or ceiling takes the
    /// plane of its matched border and texture. 0 turns it off. By default 0.2.
    pub min_matchability: f32,
    /// … but only in regions where at least this fraction of the pixels is reliable: a textureless
    /// object (a lamp globe) is matched only along a few pixels of its outline, which fit some
    /// plane whatever its shape, so such a region keeps the residuals of all its pixels. The
    /// globe of the seed-1 room has 1 % reliable pixels, blank walls and ceilings more (measured:
    /// 0.1 and 0.25 lose most of the plane-AP gain of the weighting). By default 0.03.
    pub min_reliable_fraction: f32,
}

/// Pooling weight of an unreliable pixel relative to a reliable one (not 0, so that a region
/// without any reliable pixel still pools its own planes).
pub const UNRELIABLE_WEIGHT: f64 = 0.02;
/// Fewest reliable pixels for a residual median over them alone.
pub const MIN_RELIABLE: usize = 12;
/// Planes within this of level are level surfaces (classes, and no floor-contact refit), degrees.
const LEVEL_DEG: f64 = 25.0;
/// A plane is framed by another (see `onto_framing_planes`) that owns at least this share of its
/// outline …
const FRAMED_MIN_OUTLINE: f64 = 0.5;
/// … within this angle, degrees; it lies on its frame (up to this fraction of the frame's depth
/// before it: a small plane's own depth is a few per cent off at 6 m) or behind it (up to the
/// second). Four 100-frame subsets (seeds 5 / 1 / 3 / 7), with 3 % before: seed-7 AP@0.2 m 0.462
/// → 0.472, semantic mAP 0.510 → 0.520 (an angle of 60° or 30 % behind gave the same within
/// 0.002); with 5 % seed 7 0.481, seed 5 0.659 → 0.656; 8 % as 5 %.
const FRAMED_MAX_ANGLE_DEG: f64 = 45.0;
const FRAMED_MAX_BEFORE: f64 = 0.05;
const FRAMED_MAX_BEHIND: f64 = 0.15;
/// Upright planes covering at least this fraction of the image vote for the stream's wall
/// directions …
const MANHATTAN_VOTE_AREA: f64 = 0.03;
/// … each with this weight, whatever its area (on the synthetic rooms the area-weighted mean of the
/// votes lay 0.2–1.0° from their median, pulled by a few large far walls); ten votes make the
/// estimate ([`ManhattanEstimator`] needs a weight of 1).
const MANHATTAN_VOTE_WEIGHT: f64 = 0.1;
/// A small upright plane whose mask adjoins the floor's in at least this many pixels stands on it
/// and is classed as furniture by its extent (`class::furniture_face_class`).
const FACE_MIN_FLOOR_CONTACTS: usize = 6;

impl Default for ReconstructConfig {
    fn default() -> Self {
        Self {
            world_up: None,
            planarity_gate: 0.06,
            merge_angle_deg: 45.0,
            merge_depth: 0.05,
            merge_colour: 50.0,
            merge_texture_ratio: 1.6,
            min_area: 0.004,
            mask_nms: 0.3,
            gravity_snap_deg: 20.0,
            manhattan_snap_deg: 15.0,
            min_matchability: 0.2,
            min_reliable_fraction: 0.03,
        }
    }
}

/// One reconstructed plane.
#[derive(Debug, Clone)]
pub struct ReconstructedPlane {
    /// Semantic class.
    pub class: PlaneClass,
    /// Calibrated score in (0, 1).
    pub score: f32,
    /// Pooled plane in the target camera (`p = −q`).
    pub plane: CamPlane,
    /// The same plane in the world frame.
    pub world: Option<WorldPlane>,
    /// Binary mask on the detector grid.
    pub mask: Raster<bool>,
    /// Median relative inverse-depth residual of its pixels to the plane they fit (before any
    /// hold to the wall directions).
    pub residual: f32,
}

/// Everything reconstruction produces for one frame.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// Kept planes, by score (descending).
    pub planes: Vec<ReconstructedPlane>,
    /// Detector grid is `1/scale` of the image.
    pub scale: u32,
    /// Stitched planar depth at full resolution, metres (0 = invalid).
    pub depth: DepthMap,
    /// Candidate regions rejected as non-planar.
    pub rejected_nonplanar: usize,
    /// The world up (unit) that classes and snapping used, `None` where it was unknown.
    pub world_up: Option<DVec3>,
    /// The dominant wall direction of the stream so far (world, horizontal unit vector; the others
    /// are it turned by multiples of 90°), `None` before it is known.
    pub wall_axis: Option<DVec3>,
}

impl Reconstruction {
    /// The world planes of its planes (where the frame's pose gave one): the plane MVS priors of
    /// a later frame (`MvsConfig::plane_priors`).
    pub fn world_planes(&self) -> Vec<WorldPlane> {
        self.planes.iter().filter_map(|p| p.world).collect()
    }
}

/// Normal equations `Σ w r rᵀ q = Σ w s r` of the weighted least-squares plane `qᵀr = s` through
/// pixels' rays `r` and inverse depths `s` (mergeable by addition).
#[derive(Debug, Clone, Copy)]
struct PlaneFit {
    ata: glam::DMat3,
    atb: DVec3,
}

impl PlaneFit {
    const EMPTY: Self = Self {
        ata: glam::DMat3::ZERO,
        atb: DVec3::ZERO,
    };

    /// Adds a pixel with ray `r` and inverse depth `s`, weighing `w`.
    fn add(&mut self, r: DVec3, s: f64, w: f64) {
        self.ata += glam::DMat3::from_cols(r * r.x, r * r.y, r * r.z) * w;
        self.atb += r * (s * w);
    }

    /// Both pixel sets together.
    fn merged(self, other: Self) -> Self {
        Self {
            ata: self.ata + other.ata,
            atb: self.atb + other.atb,
        }
    }

    /// The plane `q`, `None` where the pixels are degenerate.
    fn solve(&self) -> Option<DVec3> {
        if self.ata.determinant().abs() <= 1e-18 {
            return None;
        }
        let q = self.ata.inverse() * self.atb;
        q.is_finite().then_some(q)
    }

    /// The width of the fitted pixels' footprint across its narrowest direction: the smaller
    /// principal standard deviation of their weighted ray coordinates (normalised image units,
    /// `r.z = 1`). The normal of a thin footprint is barely constrained across it.
    fn footprint_width(&self) -> f64 {
        let w = self.ata.z_axis.z;
        if w <= 0.0 {
            return 0.0;
        }
        let (mx, my) = (self.ata.z_axis.x / w, self.ata.z_axis.y / w);
        let cxx = self.ata.x_axis.x / w - mx * mx;
        let cyy = self.ata.y_axis.y / w - my * my;
        let cxy = self.ata.x_axis.y / w - mx * my;
        let half_trace = 0.5 * (cxx + cyy);
        let smaller = half_trace - (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
        smaller.max(0.0).sqrt()
    }

    /// The plane with its normal held to the unit `normal`: q = λ·normal minimising
    /// Σ w (qᵀr − s)², λ = normalᵀ atb / normalᵀ ata normal; `None` where that is not in front.
    fn along(&self, normal: DVec3) -> Option<DVec3> {
        let lambda = normal.dot(self.atb) / normal.dot(self.ata * normal);
        (lambda.is_finite() && lambda > 0.0).then(|| normal * lambda)
    }
}

/// The camera's height above a level region from its own reliable MVS points: their weighted
/// median height, each weighted by depth⁻² (the inverse variance of a point's height where the MVS
/// error is constant in inverse depth), the near floor fixing the height best. The depth of the
/// weight is the pooled plane's at the pixel, not the point's own: a point matched too near would
/// weigh more and read the floor higher (with its own depth⁻³ the frames' floors of the seed-7
/// room were 0.7 cm high at the median, 0.1 cm low with this; `planemvs eval --stage final`, full
/// sequence). `None` without such points.
fn near_height(k: &Kept, up_cam: DVec3, grid: &FrameGrid) -> Option<f64> {
    let mut samples: Vec<(f64, f64)> = Vec::new();
    for y in k.bbox[1]..k.bbox[3] {
        for x in k.bbox[0]..k.bbox[2] {
            if !*k.mask.get(x, y) || !grid.reliable(x, y) {
                continue;
            }
            let r = grid.ray(x, y);
            let s = grid.inverse_depth(x, y);
            if !(s.is_finite() && s > 0.0) {
                continue;
            }
            let pooled_s = k.q.dot(r);
            if pooled_s <= 0.0 {
                continue;
            }
            samples.push((-up_cam.dot(r / s), pooled_s.powi(2)));
        }
    }
    weighted_median(samples)
}

struct Candidate {
    /// Σ σ q and Σ σ over σ > 0.5 (the reference's mean pooling, the fallback).
    sq: DVec3,
    s: f64,
    /// The σ-weighted least-squares plane through the inverse depths of the pixels with σ > 0.5.
    fit: PlaneFit,
    colour: DVec3,
    /// Sum of its pixels' fine texture ([`Detections::texture`]; 0 where the detector gives none).
    texture: f64,
    /// Its pixels on the detector grid (`colour` and `texture` sum over them).
    pixels: f64,
    members: Vec<usize>,
    /// Where its pixels meet the stream's floor (camera frame), for the merge gate of
    /// `merge::CONTACTS_APART_FRACTION`; empty before the stream has a floor.
    floor_contacts: Vec<DVec3>,
}

impl Candidate {
    fn empty() -> Self {
        Self {
            sq: DVec3::ZERO,
            s: 0.0,
            fit: PlaneFit::EMPTY,
            colour: DVec3::ZERO,
            texture: 0.0,
            pixels: 0.0,
            members: Vec::new(),
            floor_contacts: Vec::new(),
        }
    }

    /// The pooled plane `q` (`qᵀX = 1`): σ-weighted least squares of `qᵀr = s` over the pixels'
    /// inverse depths, falling back to the σ-weighted mean of q when the pixels are degenerate.
    fn q(&self) -> DVec3 {
        self.fit
            .solve()
            .unwrap_or_else(|| self.sq / self.s.max(1e-12))
    }

    /// The pooled plane with its normal snapped to gravity: to ±up when within `snap` of it
    /// (horizontal surfaces), or into the horizontal plane when within `snap` of it (vertical
    /// surfaces), the scale refitted by least squares; other planes are returned as they are.
    fn q_snapped(&self, up: DVec3, snap: f64) -> DVec3 {
        let q = self.q();
        let Some(n) = q.try_normalize() else { return q };
        let c = n.dot(up);
        let target = if c.abs() > snap.cos() {
            up * c.signum()
        } else if c.abs() < snap.sin() {
            match (n - up * c).try_normalize() {
                Some(t) => t,
                None => return q,
            }
        } else {
            return q;
        };
        self.fit.along(target).unwrap_or(q)
    }

    /// The pooled plane data of this region and `other` together (no pixels or members): what
    /// their union's plane would be.
    fn pooled_with(&self, other: &Candidate) -> Candidate {
        Candidate {
            sq: self.sq + other.sq,
            s: self.s + other.s,
            fit: self.fit.merged(other.fit),
            ..Candidate::empty()
        }
    }

    fn absorb(&mut self, other: Candidate) {
        self.sq += other.sq;
        self.s += other.s;
        self.fit = self.fit.merged(other.fit);
        self.colour += other.colour;
        self.texture += other.texture;
        self.pixels += other.pixels;
        self.members.extend(other.members);
        self.floor_contacts.extend(other.floor_contacts);
    }
}

/// Reconstruction of a stream: the settings and, where the world up is not given, its running
/// estimate from the poses of the frames reconstructed so far.
#[derive(Debug, Clone)]
pub struct Reconstructor {
    config: ReconstructConfig,
    up: UpEstimator,
    floor: FloorEstimator,
    floor_colour: floor::FloorColour,
    manhattan: ManhattanEstimator,
}

impl Reconstructor {
    /// A reconstructor that has seen no frame.
    pub fn new(config: ReconstructConfig) -> Self {
        Self {
            config,
            up: UpEstimator::new(),
            floor: FloorEstimator::new(),
            floor_colour: floor::FloorColour::default(),
            manhattan: ManhattanEstimator::new(),
        }
    }

    /// The world up used for the last frame (the configured one, or the estimate).
    pub fn world_up(&self) -> Option<DVec3> {
        known_up(&self.config).or_else(|| self.up.up())
    }

    /// Reconstructs the planes of the next frame of the stream.
    pub fn reconstruct(
        &mut self,
        frame: &PosedFrame,
        det: &Detections,
        mvs: &MvsOutput,
    ) -> Reconstruction {
        if known_up(&self.config).is_none() {
            self.up.observe(&frame.world_from_cam);
        }
        let up = self.world_up();
        let stream = StreamState {
            floor: &mut self.floor,
            floor_colour: &mut self.floor_colour,
            manhattan: &mut self.manhattan,
        };
        reconstruct_with_up(frame, det, mvs, &self.config, up, stream)
    }
}

fn known_up(config: &ReconstructConfig) -> Option<DVec3> {
    config
        .world_up
        .and_then(|u| DVec3::from_array(u).try_normalize())
}

/// Reconstructs the planes of one frame from its detections and MVS output: a [`Reconstructor`] that
/// sees only this frame (without a known world up, the frame's own camera up is the estimate; a
/// stream should keep one `Reconstructor`).
pub fn reconstruct(
    frame: &PosedFrame,
    det: &Detections,
    mvs: &MvsOutput,
    config: &ReconstructConfig,
) -> Reconstruction {
    Reconstructor::new(*config).reconstruct(frame, det, mvs)
}

/// What reconstruction remembers of the stream so far (updated with each frame).
struct StreamState<'a> {
    /// The floor's height.
    floor: &'a mut FloorEstimator,
    /// The floor's colour where its depth fitted it.
    floor_colour: &'a mut floor::FloorColour,
    /// The dominant wall direction.
    manhattan: &'a mut ManhattanEstimator,
}

/// [`reconstruct`] with the world up (unit) given, `None` = unknown (no gravity classes or snapping),
/// and what the stream has seen so far.
fn reconstruct_with_up(
    frame: &PosedFrame,
    det: &Detections,
    mvs: &MvsOutput,
    config: &ReconstructConfig,
    world_up: Option<DVec3>,
    stream: StreamState,
) -> Reconstruction {
    let StreamState {
        floor: floor_estimator,
        floor_colour,
        manhattan,
    } = stream;
    let (gw, gh) = det.labels.size();
    let grid = FrameGrid::new(
        frame.intrinsics.downscaled(det.scale),
        (gw, gh),
        mvs,
        config.min_matchability,
    );

    // --- Regions on two planes (faces of one colour) are cut where the planes meet ---
    let pose = frame.world_from_cam;
    let up_cam: Option<DVec3> = world_up.map(|u| pose.rotation.transpose() * u);
    let split_det = split::split_two_plane_regions(
        det,
        |inst| {
            let (xs, ys) = inst.grid_box(det.scale);
            let mut points = Vec::new();
            for y in ys {
                for x in xs.clone() {
                    if *inst.mask.get(x, y) && *inst.soft.get(x, y) > 0.5 && grid.reliable(x, y) {
                        let r = grid.ray(x, y);
                        let s = grid.inverse_depth(x, y);
                        if s.is_finite() && s > 0.0 {
                            points.push(split::RayPoint { x, y, r, s });
                        }
                    }
                }
            }
            points
        },
        |x, y| grid.ray(x, y),
        up_cam,
    );
    let det = split_det.as_ref().unwrap_or(det);

    // --- Soft pooling per candidate region ---
    let mut cands: Vec<Candidate> = det.instances.iter().map(|_| Candidate::empty()).collect();
    for (k, inst) in det.instances.iter().enumerate() {
        cands[k].members.push(k);
        let (xs, ys) = inst.grid_box(det.scale);
        for y in ys {
            for x in xs.clone() {
                if !*inst.mask.get(x, y) {
                    continue;
                }
                let sigma = f64::from(*inst.soft.get(x, y));
                let c = &mut cands[k];
                c.pixels += 1.0;
                let p = frame.rgb.get_pixel(
                    (x * det.scale).min(frame.rgb.width() - 1),
                    (y * det.scale).min(frame.rgb.height() - 1),
                );
                c.colour += DVec3::new(f64::from(p.0[0]), f64::from(p.0[1]), f64::from(p.0[2]));
                c.texture += det
                    .texture
                    .as_ref()
                    .map_or(0.0, |t| f64::from(*t.get(x, y)));
                if sigma > 0.5 {
                    let sigma = if grid.reliable(x, y) {
                        sigma
                    } else {
                        sigma * UNRELIABLE_WEIGHT
                    };
                    let q = grid.q(x, y).as_dvec3();
                    let r = grid.ray(x, y);
                    let s_pixel = q.dot(r);
                    if q.is_finite() && s_pixel > 0.0 {
                        c.sq += q * sigma;
                        c.s += sigma;
                        c.fit.add(r, s_pixel, sigma);
                    }
                }
            }
        }
    }

    // --- Merge neighbouring candidates on one plane (`merge`) ---
    // The camera's height above the floor the stream has seen before this frame.
    let stream_height =
        world_up.and_then(|up| Some(pose.translation.dot(up) - floor_estimator.floor(up)?));
    let floor_q = up_cam
        .zip(stream_height.filter(|h| *h > 0.0))
        .map(|(up, h)| -up / h);
    let regions = merge::RegionPixels::new(&grid, &det.labels, cands.len(), config);
    let partners = merge::merge_candidates(&mut cands, det, &regions, config, up_cam, floor_q);

    // --- Each merged region's plane (gravity-snapped, held to the wall directions), planarity ---
    let manhattan_snap = f64::from(config.manhattan_snap_deg).to_radians();
    let manhattan_cam = match world_up {
        Some(up) if config.manhattan_snap_deg > 0.0 && config.gravity_snap_deg > 0.0 => {
            manhattan.axis(up).map(|a| pose.rotation.transpose() * a)
        }
        _ => None,
    };
    // The plane the pixels of `c` fit (gravity-snapped where they agree), and the same held to
    // the wall directions where it is upright and near them. Planarity is judged on the first:
    // a wall held to the wall directions fits its own tilted MVS depth worse, and was rejected
    // as non-planar (100-frame seed-3 subset: plane AP 0.638 → 0.615).
    let plane_of = |c: &Candidate| -> (DVec3, Option<DVec3>) {
        let fitted = match up_cam {
            Some(up) if config.gravity_snap_deg > 0.0 => {
                let snapped = c.q_snapped(up, f64::from(config.gravity_snap_deg).to_radians());
                // Keep the snapped plane only where the pixels agree with it about as well.
                let (rs, ru) = (
                    regions.residual(snapped, &c.members, true),
                    regions.residual(c.q(), &c.members, true),
                );
                if rs <= (ru * 1.25).max(ru + 0.005) {
                    snapped
                } else {
                    c.q()
                }
            }
            _ => c.q(),
        };
        // Upright planes near the stream's wall directions are held to them whatever their pixels
        // prefer: the MVS depth of a blank or far wall is tilted by degrees, so its pixels favour
        // the tilt. With a residual test as for gravity, 85 % of the wall observations of the
        // seed-5 300-frame room were unheld (frames before the directions were known included),
        // and the map fused fewer walls; see `manhattan_snap_deg`.
        let held = match (up_cam, manhattan_cam) {
            (Some(up), Some(axis)) => fitted
                .try_normalize()
                .and_then(|n| manhattan::nearest_axis(n, up, axis, manhattan_snap))
                .and_then(|m| c.fit.along(m)),
            _ => None,
        };
        (fitted, held)
    };
    let mut kept: Vec<Kept> = Vec::new();
    for (i, c) in cands.iter().enumerate() {
        // A candidate merged into another is left without members.
        if c.members.is_empty() || c.s <= 0.0 {
            continue;
        }
        let (mut fitted, mut held) = plane_of(c);
        // The median residual of the union's plane over all of this region's pixels, where it
        // takes that plane.
        let mut union_residual: Option<f32> = None;
        // A region kept apart from a neighbour only by texture (their union passes the merge's
        // depth test) that does not fit its own plane takes their union's: a blank wall whose
        // matched pixels lie along its edges, where other surfaces meet it, had been planar
        // through the window on it, whose matched pixels fit.
        if !partners[i].is_empty()
            && regions.residual(fitted, &c.members, true) > config.planarity_gate
        {
            let best = partners[i]
                .iter()
                .map(|&p| {
                    let other = &cands[p];
                    let union = Candidate {
                        members: [c.members.as_slice(), other.members.as_slice()].concat(),
                        ..c.pooled_with(other)
                    };
                    let depth_test = regions.sides_off_plane(union.q(), c, other);
                    let (f, h) = plane_of(&union);
                    (depth_test, regions.residual(f, &c.members, false), f, h)
                })
                .filter(|b| b.0 < config.merge_depth)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((_, r, f, h)) = best {
                union_residual = Some(r);
                fitted = f;
                held = h;
            }
        }
        let q = held.unwrap_or(fitted);
        let mut mask = Raster::filled(gw, gh, false);
        let mut residuals = Residuals::default();
        let mut bbox = [u32::MAX, u32::MAX, 0, 0];
        for &m in &c.members {
            let inst: &PlaneInstance = &det.instances[m];
            let (xs, ys) = inst.grid_box(det.scale);
            for y in ys {
                for x in xs.clone() {
                    if *inst.mask.get(x, y) {
                        *mask.get_mut(x, y) = true;
                        bbox = [
                            bbox[0].min(x),
                            bbox[1].min(y),
                            bbox[2].max(x + 1),
                            bbox[3].max(y + 1),
                        ];
                        if let Some(res) = grid.residual(fitted, x, y) {
                            residuals.push(res, grid.reliable(x, y));
                        }
                    }
                }
            }
        }
        let area = mask.as_slice().iter().filter(|m| **m).count();
        if (area as f32) < config.min_area * grid.len() as f32 || residuals.all.len() < area / 2 {
            continue;
        }
        let Some(residual) =
            union_residual.or_else(|| residuals.median(config.min_reliable_fraction))
        else {
            continue;
        };
        kept.push(Kept {
            planar: residual <= config.planarity_gate,
            q,
            held: held.is_some(),
            contact_normal: None,
            on_floor: false,
            mask,
            residual,
            area,
            colour: c.colour / c.pixels.max(1.0),
            bbox,
        });
    }

    // --- The floor, and the regions standing on it (`floor`) ---
    let heights = floor::frame_floor(
        &kept,
        &grid,
        up_cam,
        world_up,
        pose.translation,
        floor_estimator,
        stream_height,
    );
    let camera_height = heights.camera;
    if let (Some(up), Some(camera_height), Some(floor_height)) = (
        up_cam,
        camera_height,
        stream_height.or(heights.own).filter(|h| *h > 0.0),
    ) {
        let scene = floor::FloorScene {
            up,
            camera_height,
            floor_height,
            floor_of_stream: stream_height.is_some(),
            wall_axis: manhattan_cam,
            floor_colour: floor_colour.get(),
        };
        if let Some(colour) = floor::settle_on_floor(&mut kept, &scene, &grid, config) {
            floor_colour.observe(colour);
        }
    }

    // --- Ceilings, where they meet the walls (`ceiling`) ---
    if let Some(up) = up_cam {
        ceiling::place_ceilings(&mut kept, up, camera_height, &grid);
    }

    let before = kept.len();
    kept.retain(|k| k.planar);
    let rejected_nonplanar = before - kept.len();

    // Upright planes vote for the stream's wall directions with the normals of their floor-contact
    // lines, one vote each: the pooled normals of blank walls are biased by degrees, and a held
    // normal would only vote for the direction it was held to.
    if let (Some(up), Some(up_c)) = (world_up, up_cam) {
        for k in &kept {
            let area_frac = k.area as f64 / grid.len() as f64;
            if let Some(n) = k.contact_normal
                && area_frac >= MANHATTAN_VOTE_AREA
            {
                // Exactly upright for the estimator (the fit is, up to rounding).
                if let Some(n) = (n - up_c * n.dot(up_c)).try_normalize() {
                    manhattan.observe(up, pose.rotation * n, MANHATTAN_VOTE_WEIGHT);
                }
            }
        }
    }

    // --- Framing, class and score per plane (`class`), mask NMS, stitched depth ---
    // Framing changes planes, not masks: one owner raster serves both.
    let owner = owners(&kept, gw, gh);
    onto_framing_planes(&mut kept, &owner, (gw, gh), &grid.k);
    let hung = class::hung_on_a_wall(&kept, &owner, (gw, gh));
    let mut planes: Vec<ReconstructedPlane> = Vec::new();
    // Ceilings (no class among the 11) serve the stitched depth only.
    let mut ceilings: Vec<(Raster<bool>, Vec3)> = Vec::new();
    for (k, hung) in kept.into_iter().zip(hung) {
        let area_frac = k.area as f64 / grid.len() as f64;
        let Some(class) = class::plane_class(&k, hung, up_cam, camera_height, &grid) else {
            ceilings.push((k.mask, k.q.as_vec3()));
            continue;
        };
        let score = calibrated_score(area_frac);
        let plane = CamPlane { p: -k.q };
        planes.push(ReconstructedPlane {
            class,
            score,
            world: plane.to_world(&pose),
            plane,
            mask: k.mask,
            residual: k.residual,
        });
    }
    planes.sort_by(|a, b| b.score.total_cmp(&a.score));
    let planes = mask_nms(planes, config.mask_nms);
    let instances: Vec<(&Raster<bool>, Vec3)> = planes
        .iter()
        .map(|p| (&p.mask, (-p.plane.p).as_vec3()))
        .chain(ceilings.iter().map(|(mask, q)| (mask, *q)))
        .collect();
    let depth = stitch_depth(frame, &mvs.depth, det.scale, &instances);
    Reconstruction {
        planes,
        scale: det.scale,
        depth,
        rejected_nonplanar,
        world_up,
        wall_axis: world_up.and_then(|u| manhattan.axis(u)),
    }
}

/// The index of the kept plane over each grid pixel (`usize::MAX` where none), row-major.
fn owners(kept: &[Kept], gw: u32, gh: u32) -> Vec<usize> {
    let mut owner = vec![usize::MAX; (gw * gh) as usize];
    for (i, k) in kept.iter().enumerate() {
        for (x, y) in k.pixels() {
            owner[(y * gw + x) as usize] = i;
        }
    }
    owner
}

/// The owner (see [`owners`]; `usize::MAX` for none) of each in-grid 4-neighbour of kept plane
/// `i`'s pixels that plane `i` does not own itself, once per pixel side.
fn outline_owners<'a>(
    k: &'a Kept,
    i: usize,
    owner: &'a [usize],
    (gw, gh): (u32, u32),
) -> impl Iterator<Item = usize> + 'a {
    k.pixels()
        .flat_map(|(x, y)| {
            [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
                .map(|(dx, dy)| (i64::from(x) + dx, i64::from(y) + dy))
        })
        .filter(move |&(xx, yy)| xx >= 0 && yy >= 0 && xx < i64::from(gw) && yy < i64::from(gh))
        .map(move |(xx, yy)| owner[(yy as u32 * gw + xx as u32) as usize])
        .filter(move |&j| j != i)
}

/// Moves each plane that lies on or behind the larger plane framing it onto that plane. The frame
/// is the plane owning the most grid pixels along its outline (image borders aside), at least
/// [`FRAMED_MIN_OUTLINE`] of them, within [`FRAMED_MAX_ANGLE_DEG`]; "on or behind" is the
/// median ratio of the two planes' depths over its pixels, from 1 − [`FRAMED_MAX_BEFORE`] to
/// 1 + [`FRAMED_MAX_BEHIND`]. A surface framed by a wall can lie behind it only through an
/// opening: what the frame surrounds is a door, picture or window on it whose own plane is off.
/// In traced frames seed 7's wooden door was pooled 14–66° off its wall, its median depth within
/// 1–4 % of the wall's where the rule measured it. `k_grid` is the camera of the grid.
fn onto_framing_planes(kept: &mut [Kept], owner: &[usize], grid: (u32, u32), k_grid: &Intrinsics) {
    let cos_gate = FRAMED_MAX_ANGLE_DEG.to_radians().cos();
    let frames: Vec<(usize, DVec3)> = kept
        .iter()
        .enumerate()
        .filter_map(|(i, k)| {
            let mut outline = 0usize;
            let mut counts: Vec<(usize, usize)> = Vec::new();
            for j in outline_owners(k, i, owner, grid) {
                outline += 1;
                if j == usize::MAX {
                    continue;
                }
                match counts.iter_mut().find(|(o, _)| *o == j) {
                    Some((_, c)) => *c += 1,
                    None => counts.push((j, 1)),
                }
            }
            let (j, count) = counts.into_iter().max_by_key(|&(_, c)| c)?;
            let frame = &kept[j];
            if frame.area <= k.area
                || (count as f64) < FRAMED_MIN_OUTLINE * outline as f64
                || k.q.normalize_or_zero().dot(frame.q.normalize_or_zero()) <= cos_gate
            {
                return None;
            }
            // Depth on k over depth on the frame, along each of k's rays.
            let ratios: Vec<f64> = k
                .pixels()
                .filter_map(|(x, y)| {
                    let r = k_grid.ray(f64::from(x), f64::from(y));
                    let (sk, sf) = (k.q.dot(r), frame.q.dot(r));
                    (sk > 0.0 && sf > 0.0).then_some(sf / sk)
                })
                .collect();
            let behind = median(ratios)?;
            (1.0 - FRAMED_MAX_BEFORE..=1.0 + FRAMED_MAX_BEHIND)
                .contains(&behind)
                .then_some((i, frame.q))
        })
        .collect();
    for (i, q) in frames {
        kept[i].q = q;
    }
}

/// The angle of plane `q`'s normal out of the horizontal (0 for an upright plane, π/2 for a level
/// one; `up` the world up in the same frame), `None` for a degenerate plane. Clamped: a plane
/// snapped level has |n·up| a rounding error above 1.
fn tilt(q: DVec3, up: DVec3) -> Option<f64> {
    q.try_normalize().map(|n| n.dot(up).abs().min(1.0).asin())
}

/// A region kept for a plane, while its plane is being settled.
struct Kept {
    /// Its pixels fit its plane (the planarity gate); a region that does not is kept only
    /// where it stands on the floor along a line (see below).
    planar: bool,
    q: DVec3,
    /// Held to the stream's wall directions.
    held: bool,
    /// The normal of its floor-contact line, where that was long enough to give one.
    contact_normal: Option<DVec3>,
    /// Its mask adjoins the floor's in at least [`FACE_MIN_FLOOR_CONTACTS`] pixels: it stands on
    /// the floor (or the floor is seen beside it).
    on_floor: bool,
    mask: Raster<bool>,
    residual: f32,
    area: usize,
    colour: DVec3,
    bbox: [u32; 4],
}

impl Kept {
    /// Its mask's grid pixels, row by row.
    fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let [x0, y0, x1, y1] = self.bbox;
        (y0..y1)
            .flat_map(move |y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| *self.mask.get(x, y))
    }

    /// The share of its pixels whose own cost curve matched ([`FrameGrid::reliable`]).
    fn reliable_share(&self, grid: &FrameGrid) -> f64 {
        let reliable = self.pixels().filter(|&(x, y)| grid.reliable(x, y)).count();
        reliable as f64 / self.area.max(1) as f64
    }

    /// The camera-frame points where its pixels' rays (of the grid camera `k_grid`) meet its plane,
    /// for the pixels whose ray meets it ahead.
    fn points_on_plane<'a>(&'a self, k_grid: &'a Intrinsics) -> impl Iterator<Item = DVec3> + 'a {
        self.pixels().filter_map(move |(x, y)| {
            let r = k_grid.ray(f64::from(x), f64::from(y));
            let s = self.q.dot(r);
            (s > 0.0).then(|| r / s)
        })
    }
}

/// Image-area fraction at which a reconstructed plane is as likely right as wrong, and how steeply
/// the odds grow with area: `odds = (area / SCORE_HALF_AREA)^SCORE_AREA_EXPONENT`. Fitted by
/// logistic regression (Newton) to 2 805 planes of four synthetic rooms (seeds 1, 3, 5, 7; 100
/// frames each), "right" being mask IoU > 0.5 with a GT plane. Predicted / measured share right:
/// area < 0.5 % 0.20 / 0.28, 1–2 % 0.38 / 0.38, 4–8 % 0.65 / 0.52, > 16 % 0.88 / 0.92. The planes'
/// residual to their pooled plane predicted nothing consistent once below the planarity gate (the
/// flattest regions were the least often right: textureless pieces carrying one plane), so it
/// only gates.
const SCORE_HALF_AREA: f64 = 0.026;
const SCORE_AREA_EXPONENT: f64 = 0.79;

/// The calibrated probability that a plane covering `area_frac` of the image is a right instance,
/// in [0.05, 0.99].
fn calibrated_score(area_frac: f64) -> f32 {
    let odds = (area_frac.max(0.0) / SCORE_HALF_AREA).powf(SCORE_AREA_EXPONENT);
    ((odds / (1.0 + odds)) as f32).clamp(0.05, 0.99)
}

/// Mask NMS of the reference (§5.4): in score order, drop every mask whose overlap with a kept mask,
/// divided by the kept mask's area, is at least `threshold`.
pub fn mask_nms(planes: Vec<ReconstructedPlane>, threshold: f32) -> Vec<ReconstructedPlane> {
    let mut kept: Vec<ReconstructedPlane> = Vec::new();
    for p in planes {
        let suppressed = kept.iter().any(|k| {
            let area = k.mask.as_slice().iter().filter(|m| **m).count().max(1);
            let inter = k
                .mask
                .as_slice()
                .iter()
                .zip(p.mask.as_slice())
                .filter(|(a, b)| **a && **b)
                .count();
            inter as f32 / area as f32 >= threshold
        });
        if !suppressed {
            kept.push(p);
        }
    }
    kept
}

/// A plane gives a stitched depth only where its inverse depth `qᵀr` is below this (the depth
/// beyond 0.1 mm: nearer is no surface) …
const STITCH_MAX_INVERSE_DEPTH: f32 = 1e4;
/// … and above this (the depth within 10³⁰ m, where `1 / qᵀr` would overflow towards infinity).
const STITCH_MIN_INVERSE_DEPTH: f32 = 1e-30;

/// Stitched depth at full resolution: each instance (mask on the `1/scale` grid, `q = −p`) gives
/// `D = 1/(qᵀ r)` inside its mask; where masks overlap the nearest positive depth wins; pixels
/// outside every mask (or where no instance gives a positive depth) keep `pixel_depth`, which is
/// the frame's size (a map of another size gives an all-invalid result).
pub fn stitch_depth(
    frame: &PosedFrame,
    pixel_depth: &DepthMap,
    scale: u32,
    instances: &[(&Raster<bool>, Vec3)],
) -> DepthMap {
    let (w, h) = frame.size();
    if pixel_depth.size() != (w, h) {
        return Raster::filled(w, h, 0.0);
    }
    let s = scale.max(1);
    let k = frame.intrinsics.k_inv_f32();
    // Which instances cover each detector cell, as offsets into one index list (CSR): a pixel then
    // tests only the one or two masks over it instead of every mask.
    let (gw, gh) = (w.div_ceil(s) as usize, h.div_ceil(s) as usize);
    let covered: Vec<Vec<usize>> = instances
        .iter()
        .map(|(mask, _)| {
            let (mw, mh) = (mask.width() as usize, mask.height() as usize);
            let mut cells = Vec::new();
            for gy in 0..gh.min(mh) {
                let row = &mask.as_slice()[gy * mw..gy * mw + gw.min(mw)];
                cells.extend(
                    row.iter()
                        .enumerate()
                        .filter(|&(_, &on)| on)
                        .map(|(gx, _)| gy * gw + gx),
                );
            }
            cells
        })
        .collect();
    let mut offsets = vec![0usize; gw * gh + 1];
    for &cell in covered.iter().flatten() {
        offsets[cell + 1] += 1;
    }
    for i in 1..offsets.len() {
        offsets[i] += offsets[i - 1];
    }
    let mut next = offsets.clone();
    let mut members = vec![0usize; offsets[gw * gh]];
    for (j, cells) in covered.iter().enumerate() {
        for &cell in cells {
            members[next[cell]] = j;
            next[cell] += 1;
        }
    }
    // Each plane's inverse depth as a linear function of the pixel: qᵀ(K⁻¹p) = (K⁻ᵀq)ᵀp.
    let per_pixel: Vec<Vec3> = instances.iter().map(|(_, q)| k.transpose() * *q).collect();
    let (wu, su) = (w as usize, s as usize);
    let mut out = pixel_depth.clone();
    out.as_mut_slice()
        .par_chunks_mut(wu)
        .enumerate()
        .for_each(|(y, row)| {
            let gy = y / su;
            for (gx, span) in row.chunks_mut(su).enumerate() {
                let cell = gy * gw + gx;
                let over = &members[offsets[cell]..offsets[cell + 1]];
                if over.is_empty() {
                    continue; // outside every mask: the pixel-planar depth stays
                }
                for (dx, o) in span.iter_mut().enumerate() {
                    let p = Vec3::new((gx * su + dx) as f32, y as f32, 1.0);
                    // The nearest depth in range is the largest inverse depth `qᵀr` in range.
                    let mut best = STITCH_MIN_INVERSE_DEPTH;
                    for &j in over {
                        let inverse = per_pixel[j].dot(p);
                        if inverse > best && inverse < STITCH_MAX_INVERSE_DEPTH {
                            best = inverse;
                        }
                    }
                    if best > STITCH_MIN_INVERSE_DEPTH {
                        *o = 1.0 / best;
                    }
                }
            }
        });
    out
}

/// Upsamples a detector-grid mask to full resolution (nearest).
pub fn full_res_mask(mask: &Raster<bool>, scale: u32, width: u32, height: u32) -> Vec<bool> {
    let (mw, mh) = mask.size();
    let mut out = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let (gx, gy) = (
                (x / scale.max(1)).min(mw - 1),
                (y / scale.max(1)).min(mh - 1),
            );
            out.push(*mask.get(gx, gy));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Intrinsics, Pose};

    #[test]
    fn overlapping_masks_stitch_to_the_nearest_plane_and_the_rest_keeps_pixel_depth() {
        let k = Intrinsics::new(10.0, 10.0, 3.5, 3.5, 8, 8).unwrap();
        let frame =
            PosedFrame::new(0, 0, image::RgbImage::new(8, 8), None, k, Pose::IDENTITY).unwrap();
        let pixel = Raster::filled(8, 8, 7.0f32);
        // Two fronto planes at 2 m and 3 m (q = (0, 0, 1/Z)), masks overlapping in columns 2..4.
        let a = Raster::from_fn(4, 4, |x, _| x < 2); // full-res columns 0..4
        let b = Raster::from_fn(4, 4, |x, _| (1..3).contains(&x)); // full-res columns 2..6
        let d = stitch_depth(
            &frame,
            &pixel,
            2,
            &[
                (&b, Vec3::new(0.0, 0.0, 1.0 / 3.0)),
                (&a, Vec3::new(0.0, 0.0, 0.5)),
            ],
        );
        assert!((d.get(0, 0) - 2.0).abs() < 1e-5);
        assert!(
            (d.get(3, 0) - 2.0).abs() < 1e-5,
            "overlap takes the nearer plane"
        );
        assert!((d.get(5, 0) - 3.0).abs() < 1e-5);
        assert_eq!(*d.get(7, 0), 7.0, "outside every mask: pixel-planar depth");
        // A plane behind the camera over a pixel gives no depth there: the pixel-planar depth
        // stays, and where its mask overlaps one of a plane ahead, that plane gives the depth.
        let behind = Vec3::new(0.0, 0.0, -0.5);
        let d = stitch_depth(
            &frame,
            &pixel,
            2,
            &[(&a, behind), (&b, Vec3::new(0.0, 0.0, 0.25))],
        );
        assert_eq!(*d.get(0, 0), 7.0);
        assert!((d.get(3, 0) - 4.0).abs() < 1e-5);
        // A pixel-planar map of another size than the frame: every pixel invalid.
        let small = Raster::filled(4, 4, 7.0f32);
        let d = stitch_depth(&frame, &small, 2, &[(&a, Vec3::new(0.0, 0.0, 0.5))]);
        assert_eq!(d.size(), (8, 8));
        assert!(d.as_slice().iter().all(|&v| v == 0.0));
    }

    /// Detections of one region covering the whole `gw × gh` grid (of 1/4 of the image).
    fn whole_grid_region(gw: u32, gh: u32) -> Detections {
        Detections {
            texture: None,
            frame_id: 0,
            scale: 4,
            labels: Raster::filled(gw, gh, 0),
            instances: vec![PlaneInstance {
                bbox: [0, 0, gw * 4, gh * 4],
                score: 0.9,
                mask: Raster::filled(gw, gh, true),
                soft: Raster::filled(gw, gh, 1.0),
                class: None,
            }],
        }
    }

    /// One region over a 16×12 grid whose border ring (2 px) matched the true plane and whose
    /// textureless interior carried in a far fronto-parallel plane, as MVS does on a blank wall.
    fn blank_wall(min_matchability: f32) -> (Vec3, Reconstruction) {
        let k = blank_wall_intrinsics();
        let frame =
            PosedFrame::new(0, 0, image::RgbImage::new(64, 48), None, k, Pose::IDENTITY).unwrap();
        let (gw, gh) = (16, 12);
        let truth = Vec3::new(0.1, 0.0, 0.5); // q: a wall at 2 m, turned ~11° about the up axis
        let far = Vec3::new(0.0, 0.0, 1.0 / 6.0);
        let border = |x: u32, y: u32| x < 2 || y < 2 || x >= gw - 2 || y >= gh - 2;
        let det = whole_grid_region(gw, gh);
        let mvs = MvsOutput {
            frame_id: 0,
            work_intrinsics: k.downscaled(4),
            planes_work: Raster::from_fn(gw, gh, |x, y| {
                (-if border(x, y) { truth } else { far }).to_array()
            }),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::from_fn(
                gw,
                gh,
                |x, y| {
                    if border(x, y) { 0.4 } else { 0.01 }
                },
            ),
            depth: Raster::filled(64, 48, 6.0),
            timings: Default::default(),
        };
        let config = ReconstructConfig {
            min_matchability,
            ..Default::default()
        };
        (truth, reconstruct(&frame, &det, &mvs, &config))
    }

    /// The full-resolution image of [`blank_wall`].
    fn blank_wall_intrinsics() -> Intrinsics {
        Intrinsics::new(60.0, 60.0, 31.5, 23.5, 64, 48).unwrap()
    }

    #[test]
    fn a_textureless_region_takes_the_plane_of_its_matched_border() {
        let (truth, rec) = blank_wall(0.2);
        assert_eq!(rec.planes.len(), 1, "kept as one planar region");
        let q = (-rec.planes[0].plane.p).as_vec3();
        let angle = q.angle_between(truth).to_degrees();
        let depth_ratio = truth.z / q.z; // depth along the optical axis, relative to the truth
        assert!(angle < 0.5, "normal off by {angle}°");
        assert!(
            (depth_ratio - 1.0).abs() < 0.02,
            "depth ratio {depth_ratio}"
        );
        // Stitched depth at the image centre follows the border's plane, not the carried-in 6 m.
        let centre = *rec.depth.get(32, 24);
        assert!(
            (centre - 1.0 / truth.dot(blank_wall_intrinsics().ray(32.0, 24.0).as_vec3())).abs()
                < 0.05,
            "{centre} m"
        );
        // Without the matchability weighting the same region is a mix of both planes and fails the
        // planarity test.
        let (_, unweighted) = blank_wall(0.0);
        assert!(unweighted.planes.is_empty());
        assert_eq!(unweighted.rejected_nonplanar, 1);
    }

    /// The 128 × 48 frame (a [`COLUMN_GRID`] detector grid) of the column-region tests, at the
    /// origin.
    fn column_test_frame() -> PosedFrame {
        column_test_frame_with(image::RgbImage::new(128, 48))
    }

    /// [`column_test_frame`] with the colour image `rgb` (128 × 48).
    fn column_test_frame_with(rgb: image::RgbImage) -> PosedFrame {
        let k = Intrinsics::new(60.0, 60.0, 63.5, 23.5, 128, 48).unwrap();
        PosedFrame::new(0, 0, rgb, None, k, Pose::IDENTITY).unwrap()
    }

    /// The detector grid of [`column_test_frame`].
    const COLUMN_GRID: (u32, u32) = (32, 12);

    /// Detections on [`COLUMN_GRID`] with one full-height region per label `region(x)` of the grid
    /// columns (labels `0..n`), each of score 0.5 and soft membership `soft(label)` inside, boxed
    /// to its columns.
    fn column_regions(
        n: u32,
        region: impl Fn(u32) -> u32,
        soft: impl Fn(u32) -> f32,
    ) -> Detections {
        let (gw, gh) = COLUMN_GRID;
        let instances = (0..n)
            .map(|i| {
                let columns: Vec<u32> = (0..gw).filter(|&x| region(x) == i).collect();
                let x0 = columns.first().copied().unwrap_or(0);
                let x1 = columns.last().map_or(0, |x| x + 1);
                PlaneInstance {
                    bbox: [x0 * 4, 0, x1 * 4, gh * 4],
                    score: 0.5,
                    soft: Raster::from_fn(
                        gw,
                        gh,
                        |x, _| if region(x) == i { soft(i) } else { 0.0 },
                    ),
                    mask: Raster::from_fn(gw, gh, |x, _| region(x) == i),
                    class: None,
                }
            })
            .collect();
        Detections {
            texture: None,
            frame_id: 0,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |x, _| region(x)),
            instances,
        }
    }

    /// The MVS output of [`column_test_frame`] whose grid column `x` lies on the plane `q(x)`
    /// (`qᵀX = 1`), every pixel confident and matched.
    fn column_mvs(frame: &PosedFrame, q: impl Fn(u32) -> DVec3) -> MvsOutput {
        let (gw, gh) = COLUMN_GRID;
        MvsOutput {
            frame_id: frame.id,
            work_intrinsics: frame.intrinsics.downscaled(4),
            planes_work: Raster::from_fn(gw, gh, |x, _| (-q(x)).as_vec3().to_array()),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::filled(gw, gh, 1.0),
            depth: Raster::filled(128, 48, 2.0),
            timings: Default::default(),
        }
    }

    /// A wall over-segmented into 16 thin vertical stripes (as the detector cuts striped wallpaper),
    /// each stripe's MVS planes right along its centre line but turned up to ±21° about it (a thin region
    /// does not pin its azimuth): the stripes merge back into one plane close to the truth.
    #[test]
    fn a_wall_cut_into_stripes_merges_back_into_one_plane() {
        let stripe = 2u32;
        let frame = column_test_frame();
        let truth = DVec3::new(0.05, 0.0, 0.5); // q of a wall at 2 m, turned ~6° about the up axis
        let n = COLUMN_GRID.0 / stripe;
        let det = column_regions(n, |x| x / stripe, |_| 1.0);
        let work = frame.intrinsics.downscaled(4);
        let plane_of_stripe = |i: u32| {
            // Turned about the stripe's centre line of rays (a, b, 1): q + ε (1, 0, −a) agrees with
            // q on every ray of that line.
            let a = (f64::from(i * stripe + stripe / 2) - work.cx) / work.fx;
            let eps = if i.is_multiple_of(2) { 0.2 } else { -0.2 };
            truth + DVec3::new(1.0, 0.0, -a) * eps
        };
        let mvs = column_mvs(&frame, |x| plane_of_stripe(x / stripe));
        let turned = plane_of_stripe(n / 2).angle_between(truth).to_degrees();
        assert!(turned > 15.0, "a central stripe is {turned}° off");
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        assert_eq!(rec.planes.len(), 1, "one plane, not {}", rec.planes.len());
        let q = -rec.planes[0].plane.p;
        let angle = q.angle_between(truth).to_degrees(); // measured 0.13°
        assert!(angle < 1.0, "merged normal off by {angle}°");
    }

    /// A wall parted by a dark line two grid pixels wide, as floor tiles are by grout: the two
    /// sides never touch and neither merges with the line (their colours are far apart), yet they
    /// are one plane.
    #[test]
    fn regions_parted_by_a_thin_line_of_another_colour_merge_across_it() {
        let line = |x: u32| (15..17).contains(&x);
        let frame = column_test_frame_with(image::RgbImage::from_fn(128, 48, |x, _| {
            image::Rgb(if line(x / 4) { [40; 3] } else { [200; 3] })
        }));
        let side = |x: u32| {
            if x < 15 {
                0
            } else if line(x) {
                1
            } else {
                2
            }
        };
        let det = column_regions(3, side, |_| 1.0);
        let mvs = column_mvs(&frame, |_| DVec3::new(0.0, 0.0, 0.5));
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        let left = rec.planes.iter().find(|p| *p.mask.get(0, 0));
        let left = left.expect("the left side is a plane");
        assert!(*left.mask.get(31, 0), "the right side is another plane");
        assert!(!*left.mask.get(15, 0), "the line merged into the wall");
    }

    /// Grid pixels of the rectangle that [`wall_with_rectangle`] sets on its wall.
    fn on_rectangle(x: u32, y: u32) -> bool {
        (12..20).contains(&x) && (3..9).contains(&y)
    }

    /// A frame of one grey `grey` over [`COLUMN_GRID`] and its detections: a wall region (label
    /// 0) around a rectangle region ([`on_rectangle`], label 1), of fine texture `wall_texture`
    /// and `rectangle_texture`.
    fn wall_with_rectangle(
        grey: u8,
        wall_texture: f32,
        rectangle_texture: f32,
    ) -> (PosedFrame, Detections) {
        let (gw, gh) = COLUMN_GRID;
        let frame =
            column_test_frame_with(image::RgbImage::from_pixel(128, 48, image::Rgb([grey; 3])));
        let region = |x: u32, y: u32| u32::from(on_rectangle(x, y));
        let instance = |label: u32| {
            let mask = Raster::from_fn(gw, gh, |x, y| region(x, y) == label);
            PlaneInstance::from_mask(mask, [0, 0, gw, gh], 4)
        };
        let det = Detections {
            frame_id: 0,
            scale: 4,
            labels: Raster::from_fn(gw, gh, region),
            instances: vec![instance(0), instance(1)],
            texture: Some(Raster::from_fn(gw, gh, |x, y| {
                if on_rectangle(x, y) {
                    rectangle_texture
                } else {
                    wall_texture
                }
            })),
        };
        (frame, det)
    }

    /// A flat picture on a textured wall (fine texture 2 against 12, as the detector measures
    /// it), of the wall's mean colour and on the wall's plane: it stays a plane of its own, and
    /// without the texture gate it merges into the wall.
    #[test]
    fn a_flat_picture_on_a_textured_wall_is_not_merged_into_it() {
        let (gw, gh) = COLUMN_GRID;
        let (frame, det) = wall_with_rectangle(130, 12.0, 2.0);
        // A fronto-parallel wall at 2 m.
        let mvs = column_mvs(&frame, |_| DVec3::new(0.0, 0.0, 0.5));
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        assert_eq!(
            rec.planes.len(),
            2,
            "wall and picture, not {}",
            rec.planes.len()
        );
        let picture = Raster::from_fn(gw, gh, on_rectangle);
        assert!(
            rec.planes.iter().any(|p| p.mask == picture),
            "the picture keeps its mask"
        );
        let ungated = ReconstructConfig {
            merge_texture_ratio: 0.0,
            ..ReconstructConfig::default()
        };
        let rec = reconstruct(&frame, &det, &mvs, &ungated);
        assert_eq!(
            rec.planes.len(),
            1,
            "without the gate, {} planes",
            rec.planes.len()
        );
    }

    /// A blank wall with a textured window on it, both on one fronto-parallel plane at 2 m: the
    /// wall's matched pixels lie along its left and right edges, at depths alternately 10 % near
    /// and far (other surfaces meeting it), so it fits no plane of its own there; its unmatched
    /// interior lies on the plane. Kept apart from the window by texture, it takes their union's
    /// plane instead of being rejected as non-planar.
    #[test]
    fn a_blank_wall_kept_apart_from_its_window_by_texture_takes_their_plane() {
        let (gw, gh) = COLUMN_GRID;
        let (frame, det) = wall_with_rectangle(200, 2.0, 12.0);
        let wall_edge = |x: u32| x < 2 || x >= gw - 2;
        let wall = DVec3::new(0.0, 0.0, 0.5);
        let mut mvs = column_mvs(&frame, |_| wall);
        mvs.planes_work = Raster::from_fn(gw, gh, |x, y| {
            let s = if !wall_edge(x) {
                1.0
            } else if y % 2 == 0 {
                1.1
            } else {
                0.9
            };
            (-wall * s).as_vec3().to_array()
        });
        mvs.matchability_work = Raster::from_fn(gw, gh, |x, y| {
            if on_rectangle(x, y) || wall_edge(x) {
                1.0
            } else {
                0.0
            }
        });
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        assert_eq!(
            rec.planes.len(),
            2,
            "wall and window, not {}",
            rec.planes.len()
        );
        for p in &rec.planes {
            let q = -p.plane.p;
            assert!(q.angle_between(wall).to_degrees() < 1.0, "{q}");
            assert!((q.length() - 0.5).abs() < 0.01, "{q}");
        }
    }

    /// A wall whose two halves the detector parted by a stripe one grid pixel wide with no
    /// pixel of σ > 0.5 (no pooled plane): the stripe joins them, and the wall is one plane.
    #[test]
    fn a_stripe_with_no_pooled_plane_does_not_part_the_wall_around_it() {
        let cut = 15u32;
        let frame = column_test_frame();
        let region = |x: u32| u32::from(x >= cut) + u32::from(x > cut);
        let det = column_regions(3, region, |i| if i == 1 { 0.5 } else { 1.0 });
        // A fronto-parallel wall at 2 m.
        let mvs = column_mvs(&frame, |_| DVec3::new(0.0, 0.0, 0.5));
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        assert_eq!(rec.planes.len(), 1, "one plane, not {}", rec.planes.len());
        let covered = rec.planes[0].mask.as_slice().iter().filter(|m| **m).count();
        let (gw, gh) = COLUMN_GRID;
        assert_eq!(
            covered,
            (gw * gh) as usize,
            "the wall covers the whole grid"
        );
    }

    #[test]
    fn mask_nms_uses_the_kept_masks_area() {
        let plane = |mask: Raster<bool>, score| ReconstructedPlane {
            class: PlaneClass::Wall,
            score,
            plane: CamPlane::fronto_parallel(2.0),
            world: None,
            mask,
            residual: 0.0,
        };
        // Kept A has 4 px; B overlaps 2 of them (50 % ≥ 30 %) → suppressed. C overlaps 1 (25 %) → kept.
        let a = Raster::from_vec(
            8,
            1,
            vec![true, true, true, true, false, false, false, false],
        )
        .unwrap();
        let b =
            Raster::from_vec(8, 1, vec![false, false, true, true, true, true, true, true]).unwrap();
        let c = Raster::from_vec(
            8,
            1,
            vec![false, false, false, true, true, true, true, true],
        )
        .unwrap();
        let out = mask_nms(vec![plane(a, 0.9), plane(b, 0.8)], 0.3);
        assert_eq!(out.len(), 1);
        let a = Raster::from_vec(
            8,
            1,
            vec![true, true, true, true, false, false, false, false],
        )
        .unwrap();
        let out = mask_nms(vec![plane(a, 0.9), plane(c, 0.7)], 0.3);
        assert_eq!(out.len(), 2);
    }

    /// A camera 1.5 m above the floor of a z-up world, looking level along +y.
    fn level_camera() -> Pose {
        Pose {
            rotation: glam::DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y),
            translation: DVec3::new(0.0, 0.0, 1.5),
        }
    }

    /// Frame 3 of the floor-line tests: 256 × 192 (a 64 × 48 detector grid, grid focal length
    /// 30) from [`level_camera`].
    fn floor_line_frame() -> PosedFrame {
        let k = Intrinsics::new(120.0, 120.0, 127.5, 95.5, 256, 192).unwrap();
        PosedFrame::new(
            3,
            0,
            image::RgbImage::new(256, 192),
            None,
            k,
            level_camera(),
        )
        .unwrap()
    }

    /// A detector instance with its soft mask equal to `mask`.
    fn instance_of(mask: Raster<bool>, bbox: [u32; 4]) -> PlaneInstance {
        let (w, h) = mask.size();
        PlaneInstance {
            bbox,
            score: 0.9,
            soft: Raster::from_fn(w, h, |x, y| if *mask.get(x, y) { 1.0 } else { 0.0 }),
            mask,
            class: None,
        }
    }

    /// The MVS output of [`floor_line_frame`] whose grid pixel (x, y) lies on the plane
    /// `q(x, y)` (`qᵀX = 1`), every pixel confident and matched.
    fn floor_line_mvs(frame: &PosedFrame, q: impl Fn(u32, u32) -> Vec3) -> MvsOutput {
        let (gw, gh) = (64, 48);
        MvsOutput {
            frame_id: frame.id,
            work_intrinsics: frame.intrinsics.downscaled(4),
            planes_work: Raster::from_fn(gw, gh, |x, y| (-q(x, y)).to_array()),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::filled(gw, gh, 0.4),
            depth: Raster::filled(256, 192, 2.0),
            timings: Default::default(),
        }
    }

    /// A frame of a camera 1.5 m above the floor of a z-up world, looking level along +y, whose
    /// lower image half (a 16 × 12 detector grid, rows 7–11) is one region on a horizontal
    /// surface `height` m above the floor, matched exactly.
    fn level_surface(id: u64, height: f64) -> (PosedFrame, Detections, MvsOutput) {
        level_surfaces(id, &[(height, 7..12)])
    }

    /// As [`level_surface`], with one region per `(height, grid rows)`.
    fn level_surfaces(
        id: u64,
        regions: &[(f64, std::ops::Range<u32>)],
    ) -> (PosedFrame, Detections, MvsOutput) {
        let k = blank_wall_intrinsics();
        let frame =
            PosedFrame::new(id, 0, image::RgbImage::new(64, 48), None, k, level_camera()).unwrap();
        let (gw, gh) = (16, 12);
        let region_of = |y: u32| regions.iter().position(|(_, rows)| rows.contains(&y));
        // Camera y points down.
        let q_of = |h: f64| Vec3::new(0.0, 1.0 / (1.5 - h as f32), 0.0);
        let det = Detections {
            texture: None,
            frame_id: id,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |_, y| region_of(y).unwrap_or(regions.len()) as u32),
            instances: regions
                .iter()
                .map(|(_, rows)| PlaneInstance {
                    bbox: [0, rows.start * 4, 64, rows.end * 4],
                    score: 0.9,
                    mask: Raster::from_fn(gw, gh, |_, y| rows.contains(&y)),
                    soft: Raster::from_fn(gw, gh, |_, y| if rows.contains(&y) { 1.0 } else { 0.0 }),
                    class: None,
                })
                .collect(),
        };
        let mvs = MvsOutput {
            frame_id: id,
            work_intrinsics: k.downscaled(4),
            planes_work: Raster::from_fn(gw, gh, |_, y| {
                let h = region_of(y).map_or(0.0, |i| regions[i].0);
                (-q_of(h)).to_array()
            }),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::filled(gw, gh, 0.4),
            depth: Raster::filled(64, 48, 2.0),
            timings: Default::default(),
        };
        (frame, det, mvs)
    }

    /// A z-up stream (and its config) that has seen the floor of [`level_surface`] in frames 0–2.
    fn stream_that_has_seen_the_floor() -> (Reconstructor, ReconstructConfig) {
        let config = ReconstructConfig {
            world_up: Some([0.0, 0.0, 1.0]),
            ..Default::default()
        };
        let mut stream = Reconstructor::new(config);
        for id in 0..3 {
            let (frame, det, mvs) = level_surface(id, 0.0);
            let rec = stream.reconstruct(&frame, &det, &mvs);
            assert_eq!(rec.planes.len(), 1);
            assert_eq!(rec.planes[0].class, PlaneClass::Floor);
        }
        (stream, config)
    }

    /// A level floor 1.5 m below the camera whose MVS inverse depths are, pixel by pixel, 20 % too
    /// high, right and 20 % too low (points 1.25, 1.5 and 1.8 m below): weighted by the pooled
    /// plane's depth, a third of the weight reads each, and the height is the middle one. Weighted
    /// by each point's own depth⁻³, the too-near third would hold 52 % of it and read 1.25 m.
    #[test]
    fn the_near_floor_height_weighs_points_by_the_pooled_depth_not_their_own() {
        let k = blank_wall_intrinsics();
        let floor_q = DVec3::new(0.0, 1.0 / 1.5, 0.0);
        let floor = block(0..63, 30..48, floor_q);
        let error = |x: u32| [1.2, 1.0, 1.0 / 1.2][(x % 3) as usize];
        let mvs = MvsOutput {
            frame_id: 0,
            work_intrinsics: k,
            planes_work: Raster::from_fn(64, 48, |x, _| (-floor_q * error(x)).as_vec3().to_array()),
            confidence_work: Raster::filled(64, 48, 1.0),
            matchability_work: Raster::filled(64, 48, 1.0),
            depth: Raster::filled(64, 48, 1.5),
            timings: Default::default(),
        };
        let grid = FrameGrid::new(k, (64, 48), &mvs, 0.2);
        let height = near_height(&floor, DVec3::new(0.0, -1.0, 0.0), &grid);
        assert!(height.is_some_and(|h| (h - 1.5).abs() < 1e-6), "{height:?}");
    }

    /// The floor of [`level_surface`] whose two far rows (grid rows 7–8, 15 and 9 m away) are
    /// matched 5 % too far: the pooled plane leans towards them, the stream's floor height comes
    /// from the near rows and stays exact.
    #[test]
    fn the_stream_floor_height_comes_from_the_near_floor() {
        let config = ReconstructConfig {
            world_up: Some([0.0, 0.0, 1.0]),
            ..Default::default()
        };
        let mut stream = Reconstructor::new(config);
        for id in 0..3 {
            let (frame, det, mut mvs) = level_surface(id, 0.0);
            mvs.planes_work = Raster::from_fn(16, 12, |x, y| {
                let p = *mvs.planes_work.get(x, y);
                let bias = if y < 9 { 0.95 } else { 1.0 };
                p.map(|v| v * bias)
            });
            let rec = stream.reconstruct(&frame, &det, &mvs);
            assert_eq!(rec.planes.len(), 1);
            let pooled_height = 1.0 / rec.planes[0].plane.p.length();
            assert!(
                (pooled_height - 1.5).abs() > 0.005,
                "the pooled plane is not biased: {pooled_height} m"
            );
        }
        let floor = stream.floor.floor(DVec3::Z).unwrap();
        assert!(floor.abs() < 1e-6, "stream floor at {floor} m");
    }

    /// A lone frame (no stream floor) whose floor's far row (grid row 9) is matched 18 % too far:
    /// the pooled floor plane leans away (1.545 m below the camera), but the camera's height
    /// comes from the near floor points (1.5 m), so a surface 0.93 m below the camera is 0.57 m
    /// high, a seat (0.35–0.6 m), not a table as by the pooled floor (0.615 m).
    #[test]
    fn a_frames_own_camera_height_comes_from_its_near_floor_points() {
        let config = ReconstructConfig {
            world_up: Some([0.0, 0.0, 1.0]),
            ..Default::default()
        };
        let (frame, det, mut mvs) = level_surfaces(0, &[(0.0, 9..12), (0.57, 7..9)]);
        mvs.planes_work = Raster::from_fn(16, 12, |x, y| {
            let p = *mvs.planes_work.get(x, y);
            p.map(|v| v * if y == 9 { 0.85 } else { 1.0 })
        });
        let rec = reconstruct(&frame, &det, &mvs, &config);
        let floor = rec.planes.iter().find(|p| p.class == PlaneClass::Floor);
        let pooled = floor.map(|p| 1.0 / p.plane.p.length());
        assert!(pooled.is_some_and(|d| d > 1.54), "floor at {pooled:?} m");
        let seat = rec.planes.iter().find(|p| p.class != PlaneClass::Floor);
        assert_eq!(seat.map(|p| p.class), Some(PlaneClass::BedSofa));
    }

    /// A table top filling the view is the frame's lowest surface; on its own it is taken for the
    /// floor, after a stream has seen the floor it is a table.
    #[test]
    fn a_surface_above_the_floor_the_stream_has_seen_is_not_floor() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let (frame, det, mvs) = level_surface(3, 0.75);
        let alone = reconstruct(&frame, &det, &mvs, &config);
        assert_eq!(alone.planes[0].class, PlaneClass::Floor);
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(rec.planes[0].class, PlaneClass::Table);
        // The floor itself is still floor, and so is a rug 5 cm above it.
        for (id, height) in [(4, 0.0), (5, 0.05)] {
            let (frame, det, mvs) = level_surface(id, height);
            assert_eq!(
                stream.reconstruct(&frame, &det, &mvs).planes[0].class,
                PlaneClass::Floor
            );
        }
    }

    /// A wrong level plane below the floor the stream has seen (a far wall snapped level) is not
    /// the frame's floor: the real floor above it stays floor instead of becoming a table.
    #[test]
    fn a_surface_below_the_floor_the_stream_has_seen_does_not_lift_the_floor() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let (frame, det, mvs) = level_surfaces(3, &[(0.0, 7..10), (-0.7, 10..12)]);
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(rec.planes.len(), 2);
        for p in &rec.planes {
            let dist = 1.0 / p.plane.p.length();
            let want_dist = if (dist - 1.5).abs() < 1e-3 { 1.5 } else { 2.2 };
            assert!((dist - want_dist).abs() < 1e-3, "plane at {dist} m");
            assert_eq!(p.class, PlaneClass::Floor, "plane at {dist} m");
        }
    }

    /// The two regions of the floor-line tests: a wall over grid rows 0–38, the floor below.
    /// Grid rows from 39 on are floor: the boundary ray at row 38.5 is 15 grid pixels below the
    /// centre row 23.5 (grid focal length 30), so it meets the floor 1.5·30/15 = 3 m away.
    const FLOOR_LINE_WALL_ROWS: std::ops::Range<u32> = 0..39;

    fn floor_line_wall_and_floor() -> Detections {
        row_bands(&[FLOOR_LINE_WALL_ROWS, 39..48])
    }

    /// Detections on the 64×48 grid of [`floor_line_frame`], one region per band of grid rows
    /// (full width); rows in no band are labelled past the last region.
    fn row_bands(bands: &[std::ops::Range<u32>]) -> Detections {
        let (gw, gh) = (64u32, 48u32);
        let band_of = |y: u32| {
            bands
                .iter()
                .position(|b| b.contains(&y))
                .unwrap_or(bands.len())
        };
        Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |_, y| band_of(y) as u32),
            instances: bands
                .iter()
                .map(|rows| {
                    let bbox = [0, rows.start * 4, 256, rows.end * 4];
                    instance_of(Raster::from_fn(gw, gh, |_, y| rows.contains(&y)), bbox)
                })
                .collect(),
        }
    }

    /// `rec` has exactly one wall, and it is the plane `wall` (within 0.5° and 5 cm).
    fn assert_the_one_wall_is(rec: &Reconstruction, wall: Vec3) {
        let walls: Vec<&ReconstructedPlane> = rec
            .planes
            .iter()
            .filter(|p| p.class == PlaneClass::Wall)
            .collect();
        assert_eq!(
            walls.len(),
            1,
            "{:?}",
            rec.planes.iter().map(|p| p.class).collect::<Vec<_>>()
        );
        let q = -walls[0].plane.p;
        let angle = q.angle_between(wall.as_dvec3()).to_degrees();
        assert!(angle < 0.5, "normal off by {angle}°");
        let dist = 1.0 / q.length();
        let want = 1.0 / f64::from(wall.length());
        assert!((dist - want).abs() < 0.05, "{dist} m");
    }

    /// A blank wall 3 m ahead whose MVS inverse depths scatter ±15 % (too far from any plane for
    /// the planarity gate), standing on a matched floor: on its own it is rejected as non-planar;
    /// in a stream that has seen the floor it takes the upright plane of its floor line.
    #[test]
    fn a_non_planar_region_standing_on_the_floor_takes_the_plane_of_its_floor_line() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let wall = Vec3::new(0.0, 0.0, 1.0 / 3.0);
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let det = floor_line_wall_and_floor();
        let mvs = floor_line_mvs(&frame, |x, y| {
            if FLOOR_LINE_WALL_ROWS.contains(&y) {
                wall * if (x * 7 + y * 3) % 4 < 2 { 1.15 } else { 0.85 }
            } else {
                floor
            }
        });
        let alone = reconstruct(&frame, &det, &mvs, &config);
        assert_eq!(alone.planes.len(), 1, "only the floor");
        assert_eq!(alone.rejected_nonplanar, 1);
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(rec.rejected_nonplanar, 0);
        assert_the_one_wall_is(&rec, wall);
    }

    /// A cabinet front (grid columns 20–39, rows 20–40) before the wall of the floor-line tests,
    /// of the wall's colour, whose plane MVS took the wall's plane: its pixels fit the wall, but it
    /// meets the floor 2.6–2.9 m away where the wall meets it 3 m away, so it stays apart and takes
    /// its own floor line; merged, it would lie on the wall.
    #[test]
    fn a_face_before_a_wall_that_meets_the_floor_nearer_does_not_merge_with_the_wall() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        let wall = Vec3::new(0.0, 0.0, 1.0 / 3.0);
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let region = |x: u32, y: u32| match ((20..40).contains(&x) && (20..41).contains(&y), y) {
            (true, _) => 1,
            (false, y) if FLOOR_LINE_WALL_ROWS.contains(&y) => 0,
            _ => 2,
        };
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, region),
            instances: (0..3)
                .map(|i| {
                    instance_of(
                        Raster::from_fn(gw, gh, |x, y| region(x, y) == i),
                        [0, 0, 256, 192],
                    )
                })
                .collect(),
        };
        let mvs = floor_line_mvs(&frame, |x, y| if region(x, y) == 2 { floor } else { wall });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        let distance = |p: &ReconstructedPlane| 1.0 / p.plane.p.length();
        let upright: Vec<&ReconstructedPlane> = rec
            .planes
            .iter()
            .filter(|p| p.plane.p.y.abs() < 1e-3)
            .collect();
        assert_eq!(
            upright.len(),
            2,
            "{:?}",
            upright.iter().map(|p| distance(p)).collect::<Vec<_>>()
        );
        let face = upright
            .iter()
            .find(|p| *p.mask.get(30, 30))
            .expect("a plane on the face");
        let d = distance(face);
        assert!((2.55..2.9).contains(&d), "the face at {d} m");
        let wall_plane = upright
            .iter()
            .find(|p| *p.mask.get(5, 30))
            .expect("a plane on the wall");
        assert!(
            (distance(wall_plane) - 3.0).abs() < 0.05,
            "the wall at {} m",
            distance(wall_plane)
        );
    }

    #[test]
    fn a_blank_region_standing_on_the_floor_takes_its_floor_line_whatever_its_outline_matched() {
        // The wall of the test above, now blank: its only reliable pixels are two columns (3 %)
        // where it meets a pole 1 m before the camera, and they carry the pole's depth.
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let outline = 31..33u32;
        let wall = Vec3::new(0.0, 0.0, 1.0 / 3.0);
        let pole = Vec3::new(0.0, 0.0, 1.0);
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let det = floor_line_wall_and_floor();
        let on_wall = |y: u32| FLOOR_LINE_WALL_ROWS.contains(&y);
        let mut mvs = floor_line_mvs(&frame, |x, y| {
            if !on_wall(y) {
                floor
            } else if outline.contains(&x) {
                pole
            } else {
                wall * if (x * 7 + y * 3) % 4 < 2 { 1.15 } else { 0.85 }
            }
        });
        mvs.matchability_work = Raster::from_fn(64, 48, |x, y| {
            if on_wall(y) && !outline.contains(&x) {
                0.0
            } else {
                0.4
            }
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_the_one_wall_is(&rec, wall);
    }

    /// Upright faces 3 m before the camera of [`floor_line_frame`] (1.5 m above the floor; grid
    /// focal length 30, centre (31.5, 23.5): grid row y lies (y − 23.5) / 10 m below the camera's
    /// height there, column x (x − 31.5) / 10 m to its right), down to the floor at row 38.5,
    /// classed by their top and width.
    #[test]
    fn a_face_standing_on_the_floor_is_classed_by_its_top_and_width() {
        let k_grid = floor_line_frame().intrinsics.downscaled(4);
        let up = DVec3::new(0.0, -1.0, 0.0);
        let face = |rows: std::ops::Range<u32>, cols: std::ops::Range<u32>| Kept {
            planar: true,
            q: DVec3::new(0.0, 0.0, 1.0 / 3.0),
            held: false,
            contact_normal: None,
            on_floor: true,
            mask: Raster::from_fn(64, 48, |x, y| rows.contains(&y) && cols.contains(&x)),
            residual: 0.0,
            area: (rows.len() * cols.len()),
            colour: DVec3::splat(128.0),
            bbox: [cols.start, rows.start, cols.end, rows.end],
        };
        let class = |k: &Kept| class::furniture_face_class(k, up, 1.5, &k_grid);
        // Rows 34–38: top 0.45 m; columns 27–36: 0.9 m wide.
        assert_eq!(class(&face(34..39, 27..37)), Some(PlaneClass::Box));
        // The same top, 3.1 m wide.
        assert_eq!(class(&face(34..39, 16..48)), Some(PlaneClass::BedSofa));
        // A sofa back's top (0.85 m, rows 30–38), wide.
        assert_eq!(class(&face(30..39, 16..48)), Some(PlaneClass::BedSofa));
        // Top 1.85 m, narrow or wide: a cabinet front.
        assert_eq!(class(&face(20..39, 27..37)), Some(PlaneClass::Cabinet));
        assert_eq!(class(&face(20..39, 16..48)), Some(PlaneClass::Cabinet));
        // Top 2.85 m: a wall seen in part.
        assert_eq!(class(&face(10..39, 27..37)), Some(PlaneClass::Wall));
        // Too few pixels to tell.
        assert_eq!(class(&face(38..39, 30..33)), None);
    }

    /// A planar kept plane `q` over a block of grid columns and rows of a 64×48 grid, mid-grey.
    fn block(cols: std::ops::Range<u32>, rows: std::ops::Range<u32>, q: DVec3) -> Kept {
        Kept {
            planar: true,
            q,
            held: false,
            contact_normal: None,
            on_floor: false,
            mask: Raster::from_fn(64, 48, |x, y| cols.contains(&x) && rows.contains(&y)),
            residual: 0.0,
            area: cols.len() * rows.len(),
            colour: DVec3::splat(128.0),
            bbox: [cols.start, rows.start, cols.end, rows.end],
        }
    }

    /// The fronto-parallel plane `depth` m ahead (`qᵀX = 1`).
    fn fronto(depth: f64) -> DVec3 {
        DVec3::new(0.0, 0.0, 1.0 / depth)
    }

    /// On a 64×48 grid: a wall 4 m away (columns 0–39) with a door 1.2 cm before it (columns
    /// 20–29, rows 10–47: 12 % of the grid), a box face 3 m away beside the wall (columns 40–44)
    /// and a far piece on the wall's plane that touches nothing (columns 50–59). Only the door
    /// hangs on the wall.
    #[test]
    fn a_plane_on_a_larger_adjoining_plane_hangs_on_it() {
        let region = |cols, rows, depth| block(cols, rows, fronto(depth));
        let mut wall = region(0..40, 0..48, 4.0);
        let door = region(20..30, 10..48, 3.988);
        for (x, y) in door.pixels() {
            *wall.mask.get_mut(x, y) = false;
        }
        wall.area -= door.area;
        let kept = [
            wall,
            door,
            region(40..45, 30..40, 3.0),
            region(50..60, 0..10, 4.0),
        ];
        let owner = owners(&kept, 64, 48);
        assert_eq!(
            class::hung_on_a_wall(&kept, &owner, (64, 48)),
            [false, true, false, false]
        );
    }

    /// On a 64×48 grid, a wall 4 m away framing seven pieces. A door pooled 30° off the wall about
    /// its centre (on the wall there), a piece parallel to the wall 10 % behind it and one 3.75 %
    /// before it move onto the wall. Faces 3 m and 3.7 m away (7.5 % before the wall), a piece 30 %
    /// behind (seen through an opening) and a piece 5 % behind in a hole of the wall (nothing
    /// frames it) keep their planes.
    #[test]
    fn a_plane_framed_by_a_wall_and_on_or_behind_it_moves_onto_the_wall() {
        let k_grid = floor_line_frame().intrinsics.downscaled(4);
        let ray = |x: u32, y: u32| k_grid.ray(f64::from(x), f64::from(y));
        let tilted = {
            let n = DVec3::new(30f64.to_radians().sin(), 0.0, 30f64.to_radians().cos());
            let centre = ray(12, 29) * 4.0;
            n / n.dot(centre)
        };
        let pieces = [
            block(8..16, 10..48, tilted),
            block(40..46, 20..30, fronto(4.4)),
            block(20..26, 20..30, fronto(3.0)),
            block(30..36, 20..30, fronto(5.2)),
            block(50..54, 20..30, fronto(4.2)),
            block(30..36, 35..45, fronto(3.85)),
            block(20..26, 35..45, fronto(3.7)),
        ];
        let hole = |x: u32, y: u32| (48..60).contains(&x) && (18..32).contains(&y);
        let mut wall = block(0..64, 0..48, fronto(4.0));
        for (x, y) in wall.pixels().collect::<Vec<_>>() {
            if hole(x, y) || pieces.iter().any(|p| *p.mask.get(x, y)) {
                *wall.mask.get_mut(x, y) = false;
                wall.area -= 1;
            }
        }
        let pooled: Vec<DVec3> = pieces.iter().map(|p| p.q).collect();
        let mut kept: Vec<Kept> = std::iter::once(wall).chain(pieces).collect();
        let owner = owners(&kept, 64, 48);
        onto_framing_planes(&mut kept, &owner, (64, 48), &k_grid);
        assert_eq!(kept[0].q, fronto(4.0));
        let moved: Vec<bool> = kept[1..].iter().map(|k| k.q == fronto(4.0)).collect();
        assert_eq!(moved, [true, true, false, false, false, true, false]);
        for i in [2, 3, 4, 6] {
            assert_eq!(kept[i + 1].q, pooled[i]);
        }
    }

    /// A fronto-parallel face `face_depth` m away (grid rows 34–38, columns 27–36: at 3 m 0.45 m
    /// high, 0.9 m wide, standing on the floor) before a wall 4 m away, mid-grey (neither bright,
    /// a window, nor dark, a screen) where `face_colour` is `None`: its frame, detections (wall,
    /// floor, face) and MVS output.
    fn face_before_a_wall(
        face_colour: Option<[u8; 3]>,
        face_depth: f32,
    ) -> (PosedFrame, Detections, MvsOutput) {
        let mut frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        let is_face = |x: u32, y: u32| (34..39).contains(&y) && (27..37).contains(&x);
        frame.rgb = image::RgbImage::from_fn(256, 192, |x, y| match face_colour {
            Some(c) if is_face(x / 4, y / 4) => image::Rgb(c),
            _ => image::Rgb([128; 3]),
        });
        // The wall meets the floor at row 23.5 + 1.5 · 30 / 4 = 34.75.
        let region = |x: u32, y: u32| {
            if is_face(x, y) {
                2
            } else if y < 35 {
                0
            } else {
                1
            }
        };
        let instance = |label: u32| {
            let mask = Raster::from_fn(gw, gh, |x, y| region(x, y) == label);
            instance_of(mask, [0, 0, 256, 192])
        };
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, region),
            instances: (0..3).map(instance).collect(),
        };
        let mvs = floor_line_mvs(&frame, |x, y| match region(x, y) {
            0 => Vec3::new(0.0, 0.0, 0.25),
            1 => Vec3::new(0.0, 1.0 / 1.5, 0.0),
            _ => Vec3::new(0.0, 0.0, 1.0 / face_depth),
        });
        (frame, det, mvs)
    }

    /// The class of the plane over the face of [`face_before_a_wall`].
    fn class_of_the_face(rec: &Reconstruction) -> Option<PlaneClass> {
        rec.planes
            .iter()
            .find(|p| *p.mask.get(30, 36))
            .map(|p| p.class)
    }

    /// In a stream that knows the floor, the face stands on it and is a box, where a lone frame
    /// (no stream floor, so no floor contact) can only call it a picture.
    #[test]
    fn a_small_face_standing_on_the_floor_is_a_box_not_a_picture() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let (frame, det, mvs) = face_before_a_wall(None, 3.0);
        let alone = reconstruct(&frame, &det, &mvs, &config);
        assert_eq!(class_of_the_face(&alone), Some(PlaneClass::Picture));
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(class_of_the_face(&rec), Some(PlaneClass::Box));
    }

    /// A poster on the wall (the face at the wall's 4 m) 51 colour levels from the wall's grey
    /// stays its own plane, a picture; at a colour gate of 60 it merges into the wall.
    #[test]
    fn a_poster_on_a_wall_stays_apart_by_its_colour() {
        let (_, config) = stream_that_has_seen_the_floor();
        let (frame, det, mvs) = face_before_a_wall(Some([168, 158, 118]), 4.0);
        let rec = reconstruct(&frame, &det, &mvs, &config);
        assert_eq!(class_of_the_face(&rec), Some(PlaneClass::Picture));
        let plane_at =
            |rec: &Reconstruction, x, y| rec.planes.iter().position(|p| *p.mask.get(x, y));
        assert_ne!(plane_at(&rec, 30, 36), plane_at(&rec, 30, 20));
        let looser = ReconstructConfig {
            merge_colour: 60.0,
            ..config
        };
        let merged = reconstruct(&frame, &det, &mvs, &looser);
        assert_eq!(class_of_the_face(&merged), Some(PlaneClass::Wall));
        assert_eq!(plane_at(&merged, 30, 36), plane_at(&merged, 30, 20));
    }

    /// A footprint's width is its smaller principal standard deviation: a strip of rays at
    /// x = ±0.01 spanning y ∈ [−1, 1] is 0.01 wide, whatever its length or weights.
    #[test]
    fn the_footprint_width_is_the_narrow_spread_of_the_rays() {
        let mut fit = PlaneFit::EMPTY;
        for y in [-1.0, 0.0, 1.0] {
            for x in [-0.01, 0.01] {
                fit.add(DVec3::new(x + 0.3, y, 1.0), 0.25, 2.0);
            }
        }
        assert!((fit.footprint_width() - 0.01).abs() < 1e-9);
        assert_eq!(PlaneFit::EMPTY.footprint_width(), 0.0);
    }

    /// A striped wall 4 m ahead, one detector region per stripe (4 of 160 grid columns: wider than
    /// `MERGE_NEIGHBOUR_REACH`, so a stripe's only merge neighbours are the two of the other
    /// tint), alternate stripes tinted by `colour_step` in red and half of it the other way in
    /// green. Each stripe's inverse depths lean 50° about the vertical, one way and the other in
    /// turn (a wallpaper's aliased MVS depth), so neighbouring stripes' pooled normals are 100°
    /// apart, over the 45° merge gate; their depths lie within 0.4 % of the wall.
    fn striped_wall(colour_step: u8) -> Reconstruction {
        let k = Intrinsics::new(577.0, 577.0, 319.5, 239.5, 640, 480).unwrap();
        let (gw, gh) = (160u32, 120u32);
        let k_grid = k.downscaled(4);
        let stripe_of = |x: u32| x / 4;
        let pale = |x: u32| stripe_of(x) % 2 == 0;
        let rgb = image::RgbImage::from_fn(640, 480, |x, _| {
            let tint = if pale(x / 4) { colour_step } else { 0 };
            image::Rgb([150 + tint, 180 - tint / 2, 160])
        });
        let frame = PosedFrame::new(3, 0, rgb, None, k, level_camera()).unwrap();
        let lean = 0.25 * 50f32.to_radians().tan();
        let q = |x: u32, _y: u32| {
            let centre = k_grid.ray(f64::from(stripe_of(x) * 4) + 1.5, 0.0).x as f32;
            let lean = if pale(x) { lean } else { -lean };
            Vec3::new(lean, 0.0, 0.25 - lean * centre)
        };
        let stripes = gw / 4;
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |x, _| stripe_of(x)),
            instances: (0..stripes)
                .map(|i| {
                    let mask = Raster::from_fn(gw, gh, |x, _| stripe_of(x) == i);
                    instance_of(mask, [i * 16, 0, i * 16 + 16, 480])
                })
                .collect(),
        };
        let mvs = MvsOutput {
            frame_id: 3,
            work_intrinsics: k_grid,
            planes_work: Raster::from_fn(gw, gh, |x, y| (-q(x, y)).to_array()),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::filled(gw, gh, 0.4),
            depth: Raster::filled(640, 480, 4.0),
            timings: Default::default(),
        };
        reconstruct(&frame, &det, &mvs, &ReconstructConfig::default())
    }

    /// Stripes 21 colour levels apart (a step of 19) merge into one wall; 45 apart (a step of 40,
    /// still under `merge_colour`) they stay apart.
    #[test]
    fn thin_stripes_of_one_wall_merge_across_their_noisy_normals() {
        let rec = striped_wall(19);
        let wall = rec
            .planes
            .iter()
            .find(|p| *p.mask.get(10, 60))
            .expect("a plane over the wall");
        assert!(*wall.mask.get(150, 60), "one plane from side to side");
        let covered = wall.mask.as_slice().iter().filter(|&&m| m).count();
        assert!(
            covered * 10 >= 160 * 120 * 9,
            "{covered} of 19200 grid pixels"
        );
        let normal = (-wall.plane.p).as_vec3().normalize_or_zero();
        assert!(normal.angle_between(Vec3::Z).to_degrees() < 3.0, "{normal}");

        let apart = striped_wall(40);
        let plane_at = |x, y| apart.planes.iter().position(|p| *p.mask.get(x, y));
        assert_ne!(plane_at(10, 60), plane_at(150, 60));
    }

    /// In a lone frame the face hangs on the wall: bright and pale it is a window, bright and
    /// coloured (a poster's cyan part) a picture, dark a screen.
    #[test]
    fn a_small_bright_upright_plane_is_a_window_only_where_pale() {
        let (_, config) = stream_that_has_seen_the_floor();
        for (colour, class) in [
            ([235, 245, 255], PlaneClass::Window),
            ([120, 240, 245], PlaneClass::Picture),
            ([20, 20, 25], PlaneClass::Monitor),
        ] {
            let (frame, det, mvs) = face_before_a_wall(Some(colour), 3.0);
            let rec = reconstruct(&frame, &det, &mvs, &config);
            assert_eq!(class_of_the_face(&rec), Some(class), "{colour:?}");
        }
    }

    /// Two blank walls of one colour meeting in a corner, one region: a back wall z = 4 and a side
    /// wall x = 1.1 (camera frame; the corner's vertical at grid column 39.75). Only a band of
    /// columns 38–40 by the corner is matched, so the region pools to one upright plane between
    /// the walls (x + z = 5.1) that its matched pixels fit.
    fn corner_of_blank_walls() -> (PosedFrame, Detections, MvsOutput) {
        let frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        let k_grid = frame.intrinsics.downscaled(4);
        let ray = |x: u32, y: u32| k_grid.ray(f64::from(x), f64::from(y));
        // The floor (y = 1.5) inside the room (x ≤ 1.1, z ≤ 4), the walls elsewhere.
        let on_floor = |x: u32, y: u32| {
            let r = ray(x, y);
            r.y > 0.0 && {
                let t = 1.5 / r.y;
                t * r.x <= 1.1 && t <= 4.0
            }
        };
        let floor = Raster::from_fn(gw, gh, on_floor);
        let walls = Raster::from_fn(gw, gh, |x, y| !on_floor(x, y));
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |x, y| u32::from(on_floor(x, y))),
            instances: vec![
                instance_of(walls, [0, 0, 256, 192]),
                instance_of(floor, [0, 0, 256, 192]),
            ],
        };
        let between = Vec3::splat(1.0 / 5.1).with_y(0.0);
        let mut mvs = floor_line_mvs(&frame, |x, y| {
            if on_floor(x, y) {
                Vec3::new(0.0, 1.0 / 1.5, 0.0)
            } else {
                between
            }
        });
        mvs.matchability_work = Raster::from_fn(gw, gh, |x, y| {
            if on_floor(x, y) || (38..41).contains(&x) {
                0.4
            } else {
                0.0
            }
        });
        (frame, det, mvs)
    }

    /// The walls of [`corner_of_blank_walls`] as reconstructed by `stream`: two, within the grid's
    /// discretisation of the floor lines (a grid row is 0.36 m of depth at the back wall) of the
    /// truth (normals within 2°, distances within `max_distance_error`). The side wall's floor
    /// line is steep in the image, and its contacts come only from where the floor lies below it
    /// (`contact::floor_contacts_below`), one per grid column: its distance comes out 5.7 % long
    /// (within 5 % when the floor beside it counted too, one contact per row). Returns the stitched
    /// depth at full-resolution (180, 40), on the side wall at z = 1.1 / ((180 − 127.5) / 120).
    fn the_corner_cut_into_its_walls(stream: &mut Reconstructor, max_distance_error: f64) -> f64 {
        let (frame, det, mvs) = corner_of_blank_walls();
        let rec = stream.reconstruct(&frame, &det, &mvs);
        let mut walls: Vec<DVec3> = rec
            .planes
            .iter()
            .filter(|p| p.class == PlaneClass::Wall)
            .map(|p| -p.plane.p)
            .collect();
        walls.sort_by(|a, b| a.x.total_cmp(&b.x));
        assert_eq!(walls.len(), 2, "{walls:?}");
        for (q, wall) in walls.iter().zip([DVec3::Z * 0.25, DVec3::X / 1.1]) {
            let angle = q
                .normalize_or_zero()
                .dot(wall.normalize_or_zero())
                .acos()
                .to_degrees();
            let distance = (q.length() / wall.length() - 1.0).abs();
            assert!(
                angle < 2.0 && distance < max_distance_error,
                "{q} for {wall}"
            );
        }
        f64::from(*rec.depth.get(180, 40))
    }

    /// The corner region stands on the two floor lines and is cut into its two walls, each at its
    /// floor line's distance.
    #[test]
    fn an_upright_plane_standing_on_a_corner_is_cut_into_its_two_walls() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let d = the_corner_cut_into_its_walls(&mut stream, 0.06);
        assert!((d - 1.1 * 120.0 / 52.5).abs() < 0.02, "{d}");
    }

    /// Before the stream knows the floor, the frame's own floor still finds the corner (its
    /// vertical's image line does not depend on the floor's height), and each wall takes its
    /// distance from its matched pixels rather than from a floor line that may be 10 % off. Here
    /// the side wall's matched pixels (grid column 40) lie on the pooled plane 2.4 % beyond the
    /// wall, and its floor line's normal is 1° off, so its distance comes out 8.6 % long.
    #[test]
    fn a_corner_seen_before_the_stream_knows_the_floor_is_cut_on_the_frames_own_floor() {
        let mut stream = Reconstructor::new(ReconstructConfig {
            world_up: Some([0.0, 0.0, 1.0]),
            ..Default::default()
        });
        let d = the_corner_cut_into_its_walls(&mut stream, 0.1);
        assert!((d / (1.1 * 120.0 / 52.5) - 1.0).abs() < 0.1, "{d}");
    }

    /// A patch of floor at the bottom of the view (grid rows 40–47, columns 16–47) matched as an
    /// upright plane 3 m ahead: its pixels meet that plane 0.15–0.85 m below the floor, so it is no
    /// surface and is not reported; the floor around it is.
    #[test]
    fn an_upright_plane_seen_below_the_floor_is_not_a_surface() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        let patch = |x: u32, y: u32| (40..48).contains(&y) && (16..48).contains(&x);
        let floor = Raster::from_fn(gw, gh, |x, y| y >= 24 && !patch(x, y));
        let wall = Raster::from_fn(gw, gh, |_, y| y < 24);
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(
                gw,
                gh,
                |x, y| {
                    if patch(x, y) { 2 } else { u32::from(y >= 24) }
                },
            ),
            instances: vec![
                instance_of(wall, [0, 0, 256, 96]),
                instance_of(floor, [0, 96, 256, 192]),
                instance_of(Raster::from_fn(gw, gh, patch), [64, 160, 192, 192]),
            ],
        };
        let mvs = floor_line_mvs(&frame, |x, y| {
            if patch(x, y) || y < 24 {
                Vec3::new(0.0, 0.0, 1.0 / 3.0)
            } else {
                Vec3::new(0.0, 1.0 / 1.5, 0.0)
            }
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        let patch_planes = rec
            .planes
            .iter()
            .filter(|p| *p.mask.get(30, 44) && !*p.mask.get(30, 30))
            .count();
        assert_eq!(
            patch_planes,
            0,
            "{:?}",
            rec.planes.iter().map(|p| p.class).collect::<Vec<_>>()
        );
        assert!(rec.planes.iter().any(|p| p.class == PlaneClass::Floor));
        assert!(rec.planes.iter().any(|p| p.class == PlaneClass::Wall));
    }

    /// A blank ceiling over a wall 3 m away that stands on the floor: the ceiling's MVS depth is
    /// noise about 12 m (flat cost curves), so it fits no plane; it meets the wall's top 1.6 m
    /// above the camera (grid row 7.5 is 16 rows above the centre row 23.5, grid focal length 30:
    /// 3 · 16 / 30), and the stitched depth there is that of the level ceiling. Not reported as a
    /// plane (none of the 11 classes). Without the wall beside it, it keeps the pixel depth.
    #[test]
    fn a_ceiling_that_fits_no_plane_takes_the_height_where_it_meets_the_walls() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        let rows = [0..8u32, 8..39, 39..48];
        let region = |y: u32| rows.iter().position(|r| r.contains(&y)).unwrap_or(0) as u32;
        let instance = |rows: &std::ops::Range<u32>| {
            let bbox = [0, rows.start * 4, 256, rows.end * 4];
            instance_of(Raster::from_fn(gw, gh, |_, y| rows.contains(&y)), bbox)
        };
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |_, y| region(y)),
            instances: rows.iter().map(instance).collect(),
        };
        let far = Vec3::new(0.0, 0.0, 1.0 / 12.0);
        let mvs = floor_line_mvs(&frame, |x, y| match region(y) {
            0 => far * if (x * 7 + y * 3) % 4 < 2 { 1.3 } else { 0.7 },
            1 => Vec3::new(0.0, 0.0, 1.0 / 3.0),
            _ => Vec3::new(0.0, 1.0 / 1.5, 0.0),
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        let mut classes: Vec<PlaneClass> = rec.planes.iter().map(|p| p.class).collect();
        classes.sort_by_key(|c| c.id());
        assert_eq!(classes, vec![PlaneClass::Wall, PlaneClass::Floor]);
        // Full-resolution row y: focal length 120, centre row 95.5.
        let ceiling_depth = |y: u32| 1.6 * 120.0 / (95.5 - f64::from(y));
        for (x, y) in [(0u32, 0u32), (100, 10), (255, 31)] {
            let d = f64::from(*rec.depth.get(x, y));
            assert!(
                (d - ceiling_depth(y)).abs() < 1e-3 * ceiling_depth(y),
                "({x}, {y}): {d} m, not {} m",
                ceiling_depth(y)
            );
        }
        // The same frame with the wall region made a blank ceiling too: nothing upright to meet.
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let mut det = det;
        det.labels = Raster::from_fn(gw, gh, |_, y| u32::from(y >= 39));
        det.instances = vec![instance(&(0..39)), instance(&(39..48))];
        let mvs = floor_line_mvs(&frame, |x, y| {
            if y < 39 {
                far * if (x * 7 + y * 3) % 4 < 2 { 1.3 } else { 0.7 }
            } else {
                Vec3::new(0.0, 1.0 / 1.5, 0.0)
            }
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(*rec.depth.get(100, 10), 2.0, "the pixel-planar depth");
        // The same wall with a near object above the horizon, matched (noisily) 0.5 m away: in
        // front of the 2.0–3.0 m ceiling, so it is no ceiling and keeps the pixel depth.
        let (mut stream, _) = stream_that_has_seen_the_floor();
        det.labels = Raster::from_fn(gw, gh, |_, y| region(y));
        det.instances = rows.iter().map(instance).collect();
        let near = Vec3::new(0.0, 0.0, 2.0);
        let mvs = floor_line_mvs(&frame, |x, y| match region(y) {
            0 => near * if (x * 7 + y * 3) % 4 < 2 { 1.3 } else { 0.7 },
            1 => Vec3::new(0.0, 0.0, 1.0 / 3.0),
            _ => Vec3::new(0.0, 1.0 / 1.5, 0.0),
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(*rec.depth.get(100, 10), 2.0, "the pixel-planar depth");
    }

    #[test]
    fn a_floor_region_holding_clutter_takes_the_floor_the_stream_has_seen() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        // Rows 30–47 are one region: two thirds of its pixels exactly on the floor, a third on a
        // fronto-parallel surface 1 m away (table legs, clutter), which pulls its pooled plane off.
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let clutter = |x: u32, y: u32| (x * 7 + y * 3).is_multiple_of(3);
        let det = row_bands(std::slice::from_ref(&(30..48)));
        let mvs = floor_line_mvs(&frame, |x, y| {
            if clutter(x, y) {
                Vec3::new(0.0, 0.0, 1.0)
            } else {
                floor
            }
        });
        let alone = reconstruct(&frame, &det, &mvs, &config);
        assert!(
            alone.planes.is_empty(),
            "without a stream floor it fits no plane"
        );
        assert_eq!(alone.rejected_nonplanar, 1);
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(rec.rejected_nonplanar, 0);
        assert_eq!(rec.planes.len(), 1);
        assert_eq!(rec.planes[0].class, PlaneClass::Floor);
        let q = -rec.planes[0].plane.p;
        assert!((q - floor.as_dvec3()).length() < 1e-6, "{q:?}");
        // Mostly clutter: not floor.
        let mvs = floor_line_mvs(&frame, |x, y| {
            if clutter(x, y) {
                floor
            } else {
                Vec3::new(0.0, 0.0, 1.0)
            }
        });
        assert!(
            stream
                .reconstruct(&frame, &det, &mvs)
                .planes
                .iter()
                .all(|p| p.class != PlaneClass::Floor)
        );
    }

    /// A blank region below the horizon (no pixel matched) whose MVS depth scatters ±25 % about
    /// the floor fits no plane. In a stream that has seen its floor fit in the same colour it is
    /// floor; in a colour of its own it is rejected (and a matched one stays so: see
    /// `a_floor_region_holding_clutter_takes_the_floor_the_stream_has_seen`).
    #[test]
    fn a_blank_region_of_the_floors_colour_is_floor_where_its_depth_misses_it() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        // One more frame now that the stream knows its floor: the floor fits, its colour is kept.
        let (frame, det, mvs) = level_surface(3, 0.0);
        assert_eq!(stream.reconstruct(&frame, &det, &mvs).planes.len(), 1);
        let det = row_bands(std::slice::from_ref(&(30..48)));
        let blank_off_floor = |frame: &PosedFrame| {
            let mut mvs = floor_line_mvs(frame, |x, y| {
                let k = if (x + y).is_multiple_of(2) {
                    1.25
                } else {
                    0.75
                };
                Vec3::new(0.0, k / 1.5, 0.0)
            });
            mvs.matchability_work = Raster::filled(64, 48, 0.0);
            mvs
        };
        let frame = floor_line_frame();
        let rec = stream.reconstruct(&frame, &det, &blank_off_floor(&frame));
        assert_eq!(rec.planes.len(), 1);
        assert_eq!(rec.planes[0].class, PlaneClass::Floor);
        let q = -rec.planes[0].plane.p;
        assert!(
            (q - DVec3::new(0.0, 1.0 / 1.5, 0.0)).length() < 1e-6,
            "{q:?}"
        );
        let mut red = floor_line_frame();
        red.rgb = image::RgbImage::from_pixel(256, 192, image::Rgb([200, 40, 40]));
        let rec = stream.reconstruct(&red, &det, &blank_off_floor(&red));
        assert!(rec.planes.is_empty(), "{:?}", rec.planes.len());
        assert_eq!(rec.rejected_nonplanar, 1);
    }

    /// A strip of floor (grid rows 33–38, the floor 3.2–4.9 m away) beyond the floor region
    /// (rows 39–47), shaded apart from it: half its MVS inverse depths scatter ±10 % about the
    /// floor's, half lie on a surface 2.5 m ahead, so it fits no plane, its pooled plane is some
    /// 30° off level, and it meets the floor along a line. The upright plane on that line fits its
    /// pixels (median residual about 0.19) worse than the floor does (0.10): it is floor, not a
    /// face standing on the floor.
    #[test]
    fn a_strip_of_floor_that_fits_the_floor_better_than_its_floor_line_is_floor() {
        let (mut stream, _) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let det = row_bands(&[33..39, 39..48]);
        let mvs = floor_line_mvs(&frame, |x, y| {
            if y >= 39 {
                floor
            } else if (x * 7 + y * 3) % 20 < 10 {
                floor * if (x + y) % 2 == 1 { 1.1 } else { 0.9 }
            } else {
                Vec3::new(0.0, 0.0, 1.0 / 2.5)
            }
        });
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert!(
            rec.planes.iter().all(|p| p.class == PlaneClass::Floor),
            "{:?}",
            rec.planes.iter().map(|p| p.class).collect::<Vec<_>>()
        );
        let strip = rec
            .planes
            .iter()
            .find(|p| *p.mask.get(30, 35))
            .expect("the strip is kept");
        let q = -strip.plane.p;
        assert!((q - floor.as_dvec3()).length() < 1e-6, "{q:?}");
    }

    #[test]
    fn a_floor_region_pulled_to_a_slanted_plane_takes_the_floor_the_stream_has_seen() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        // Rows 40–47 (the floor 1.8–2.8 m away): half the pixels on it, half on a
        // fronto-parallel surface 2.2 m away, which the short band fits with a slanted plane.
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let det = row_bands(std::slice::from_ref(&(40..48)));
        let mvs = floor_line_mvs(&frame, |x, y| {
            if (x * 7 + y * 3).is_multiple_of(2) {
                Vec3::new(0.0, 0.0, 1.0 / 2.2)
            } else {
                floor
            }
        });
        let alone = reconstruct(&frame, &det, &mvs, &config);
        assert_eq!(alone.planes.len(), 1);
        let off_level = (-alone.planes[0].plane.p)
            .angle_between(floor.as_dvec3())
            .to_degrees();
        assert!(off_level > 30.0, "{off_level}° off level");
        let rec = stream.reconstruct(&frame, &det, &mvs);
        assert_eq!(rec.planes.len(), 1);
        assert_eq!(rec.planes[0].class, PlaneClass::Floor);
        let q = -rec.planes[0].plane.p;
        assert!((q - floor.as_dvec3()).length() < 1e-6, "{q:?}");
    }

    /// A floor region (rows 36–47, the floor 1.9–3.7 m away) whose MVS planes are exact but for
    /// a plane 4° off level (through the floor 2.6 m ahead) or a level one 5 cm high: alone it
    /// keeps them (the tilt refuses the gravity snap); in a stream that has seen the floor it
    /// takes the stream's floor.
    #[test]
    fn a_floor_region_tilted_or_held_level_off_height_takes_the_floor_the_stream_has_seen() {
        let frame = floor_line_frame();
        let floor = DVec3::new(0.0, 1.0 / 1.5, 0.0);
        let a = 4f64.to_radians();
        let tilted = DVec3::new(0.0, a.cos(), a.sin()) / (1.5 * a.cos() + 2.6 * a.sin());
        let high = DVec3::new(0.0, 1.0 / 1.45, 0.0);
        let det = row_bands(std::slice::from_ref(&(36..48)));
        for (q, off_level_deg) in [(tilted, 4.0), (high, 0.0)] {
            let (mut stream, config) = stream_that_has_seen_the_floor();
            let mvs = floor_line_mvs(&frame, |_, _| q.as_vec3());
            let alone = reconstruct(&frame, &det, &mvs, &config);
            assert_eq!(alone.planes.len(), 1);
            let own = -alone.planes[0].plane.p;
            let angle = own.angle_between(floor).to_degrees();
            assert!((angle - off_level_deg).abs() < 0.1, "{angle}° off level");
            assert!((own - floor).length() > 0.01, "alone: {own:?}");
            let rec = stream.reconstruct(&frame, &det, &mvs);
            assert_eq!(rec.planes.len(), 1);
            assert_eq!(rec.planes[0].class, PlaneClass::Floor);
            let q = -rec.planes[0].plane.p;
            assert!((q - floor).length() < 1e-6, "{q:?}");
        }
    }

    /// A wall 3 m ahead (grid columns 24–39, ±0.75 m) whose MVS planes are exact but turned 30° in
    /// azimuth about its foot, standing on a matched floor: on its own it keeps the turned plane;
    /// in a stream that has seen the floor it takes the plane of its floor line, a turn beyond
    /// what a refit may make.
    #[test]
    fn an_upright_plane_turned_by_plane_mvs_takes_the_plane_of_its_floor_line() {
        let (mut stream, config) = stream_that_has_seen_the_floor();
        let frame = floor_line_frame();
        let (gw, gh) = (64u32, 48u32);
        // As in the non-planar test, the wall's bottom row (38) borders the floor 3 m away.
        let (wall_rows, wall_cols) = (0..39u32, 24..40u32);
        let on_wall = |x: u32, y: u32| wall_rows.contains(&y) && wall_cols.contains(&x);
        let turn = 30f64.to_radians();
        let turned = (DVec3::new(turn.sin(), 0.0, turn.cos()) / (3.0 * turn.cos())).as_vec3();
        let floor = Vec3::new(0.0, 1.0 / 1.5, 0.0);
        let det = Detections {
            texture: None,
            frame_id: 3,
            scale: 4,
            labels: Raster::from_fn(gw, gh, |x, y| {
                if on_wall(x, y) {
                    0
                } else if y >= 39 {
                    1
                } else {
                    2
                }
            }),
            instances: vec![
                instance_of(Raster::from_fn(gw, gh, on_wall), [96, 0, 160, 156]),
                instance_of(Raster::from_fn(gw, gh, |_, y| y >= 39), [0, 156, 256, 192]),
            ],
        };
        let mvs = floor_line_mvs(&frame, |_, y| if y < 39 { turned } else { floor });
        let wall_of = |rec: &Reconstruction| -> DVec3 {
            let walls: Vec<DVec3> = rec
                .planes
                .iter()
                .filter(|p| p.class != PlaneClass::Floor)
                .map(|p| -p.plane.p)
                .collect();
            assert_eq!(
                walls.len(),
                1,
                "{:?}",
                rec.planes.iter().map(|p| p.class).collect::<Vec<_>>()
            );
            walls[0]
        };
        let fronto = DVec3::Z;
        let alone = wall_of(&reconstruct(&frame, &det, &mvs, &config));
        let angle = alone.angle_between(fronto).to_degrees();
        assert!(
            (angle - 30.0).abs() < 0.5,
            "alone: normal {angle}° off the wall"
        );
        let q = wall_of(&stream.reconstruct(&frame, &det, &mvs));
        let angle = q.angle_between(fronto).to_degrees();
        assert!(angle < 0.5, "normal off by {angle}°");
        assert!(
            (1.0 / q.length() - 3.0).abs() < 0.05,
            "{} m",
            1.0 / q.length()
        );
    }

    /// One detector region over two faces of a box corner 2 m away (turned ±45°, meeting in the
    /// image between columns 19 and 20 of a 40 × 40 grid), matched with 0.5 % noise: reconstructed
    /// as two planes, one per face, each mask on its own face.
    #[test]
    fn a_region_over_two_faces_of_a_box_is_cut_into_its_faces() {
        let k = Intrinsics::new(400.0, 400.0, 79.5, 79.5, 160, 160).unwrap();
        let frame = PosedFrame::new(
            0,
            0,
            image::RgbImage::new(160, 160),
            None,
            k,
            Pose::IDENTITY,
        )
        .unwrap();
        let (gw, gh) = (40u32, 40u32);
        let work = k.downscaled(4);
        let c = std::f32::consts::FRAC_1_SQRT_2;
        let left = Vec3::new(-c, 0.0, c) / (2.0 * c);
        let right = Vec3::new(c, 0.0, c) / (2.0 * c);
        // The faces meet where left·r = right·r, i.e. in the column of ray x = 0.
        let edge = work.cx;
        let face = |x: u32| if f64::from(x) < edge { left } else { right };
        let det = whole_grid_region(gw, gh);
        let mvs = MvsOutput {
            frame_id: 0,
            work_intrinsics: work,
            planes_work: Raster::from_fn(gw, gh, |x, y| {
                let wobble = if (x * 7 + y * 13) % 5 < 2 {
                    1.005
                } else {
                    0.995
                };
                (-face(x) * wobble).to_array()
            }),
            confidence_work: Raster::filled(gw, gh, 1.0),
            matchability_work: Raster::filled(gw, gh, 0.4),
            depth: Raster::filled(160, 160, 2.0),
            timings: Default::default(),
        };
        let rec = reconstruct(&frame, &det, &mvs, &ReconstructConfig::default());
        assert_eq!(rec.planes.len(), 2, "one plane per face");
        for p in &rec.planes {
            let q = (-p.plane.p).as_vec3();
            let on_left = q.x < 0.0;
            let truth = if on_left { left } else { right };
            let angle = q.angle_between(truth).to_degrees();
            assert!(angle < 1.0, "face normal off by {angle}°");
            // Its mask lies on its own face.
            let (mut inside, mut total) = (0, 0);
            for y in 0..gh {
                for x in 0..gw {
                    if *p.mask.get(x, y) {
                        total += 1;
                        inside += usize::from((f64::from(x) < edge) == on_left);
                    }
                }
            }
            assert_eq!(inside, total, "{inside} of {total} pixels on its face");
            assert!(total >= 19 * 40, "{total} pixels");
        }
    }

    #[test]
    fn the_score_is_the_fitted_probability_of_a_right_plane_by_its_area() {
        // At the half-area the odds are even; ten times larger, odds 10^0.79 = 6.166.
        assert!((calibrated_score(0.026) - 0.5).abs() < 1e-6);
        let odds = 10f64.powf(0.79);
        assert!((f64::from(calibrated_score(0.26)) - odds / (1.0 + odds)).abs() < 1e-6);
        assert!((calibrated_score(0.26) - 0.8605).abs() < 1e-3);
        // The whole image: odds (1 / 0.026)^0.79 = 17.87 → 0.947; tiny and empty masks clamp.
        assert!((calibrated_score(1.0) - 0.947).abs() < 1e-3);
        assert_eq!(calibrated_score(1e-6), 0.05);
        assert_eq!(calibrated_score(0.0), 0.05);
    }
}
