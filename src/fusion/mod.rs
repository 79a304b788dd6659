//! The global plane map: per-frame plane observations fused into persistent planes with stable ids.
//!
//! Each [`GlobalPlane`] accumulates the weighted first and second moments of the world points of its
//! observations; its plane is their total-least-squares fit, so the fit of two merged planes is
//! exactly the fit of all their points, and its spread along the normal is the uncertainty. Where
//! the observations carry the world up, a fit within `gravity_snap_deg` of level or upright keeps
//! its normal exactly so (the depth errors of single frames are correlated along a wall and tilt a
//! free fit by several degrees). An upright plane within `manhattan_snap_deg` of the dominant wall
//! directions is held to them too: the azimuth of a far wall is what one frame's depth errors spoil
//! most. The directions are the stream's as reconstruction fitted them to floor-contact lines
//! ([`PlaneObservation::wall_axis`]), or, without those, the map's own estimate from its confirmed
//! upright planes' fits (azimuths modulo 90°). Its
//! extent is an occupancy grid on the plane ([`extent`]).
//!
//! Per frame ([`PlaneMap::integrate`]): every observation looks up the planes whose cells share a
//! voxel of a spatial hash with its points (so the cost does not grow with the map), and goes to
//! the best one that passes three gates: normal angle, mean point-to-plane distance and overlap of
//! its points with the plane's extent. The angle and offset gates widen with the plane's standard
//! error and with the observation's depth (far planes tolerate more); they do not widen with the
//! plane's spread, which would let one inconsistent plane absorb ever more observations.
//! Observations that match nothing start a tentative plane. Planes touched in the frame are then
//! tested against their neighbours with the same gates and merged when they are one plane (the
//! older, confirmed id survives). A tentative plane becomes confirmed (event `Added`) after a few
//! observations from cameras some way apart (twice the evidence for a plane neither level nor
//! upright, where the world up is known); one never confirmed within a number of frames of its
//! last sighting is removed (`Removed`), and so is any plane that later frames keep seeing through
//! ([`PlaneMap::check_visibility`]: their measured depth lies well beyond it where it should block
//! the view). Memory is bounded by the area seen: merging keeps one plane per surface, every
//! extent is capped, and tentative planes expire.

pub mod extent;
pub mod observation;

pub use extent::{Extent, PlaneBasis, Polygon2, Shape};
pub use observation::{ObserveConfig, PlaneObservation, observe};

use crate::classes::{FLOOR_HEIGHT_M, NUM_CLASSES, PlaneClass};
use crate::geometry::plane::symmetric_eigen3;
use crate::geometry::{WorldPlane, manhattan};
use extent::FxMap;
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// Fusion settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Side of an extent cell, m.
    pub cell_m: f64,
    /// Normal-angle gate for association and merging, degrees (widened by twice the plane's
    /// standard error).
    pub angle_gate_deg: f64,
    /// Offset gate: mean point-to-plane distance, m, plus `offset_gate_per_m` × the observation's
    /// median depth, plus twice the plane's standard error.
    pub offset_gate_m: f64,
    /// Depth-proportional part of the offset gate (relative depth error of one frame).
    pub offset_gate_per_m: f64,
    /// Smallest fraction of an observation's points that must fall on (or within
    /// `overlap_radius_cells` of) the plane's extent.
    pub min_overlap: f64,
    /// Neighbourhood of the overlap test, cells.
    pub overlap_radius_cells: i32,
    /// Two planes touching in at least this many sampled cells (or `min_overlap` of them) are
    /// merged when their geometry agrees.
    pub merge_min_cells: usize,
    /// … or, passing the same angle and offset gates, lie side by side: at least
    /// `merge_min_cells` sampled cells within this many cells of the other's extent. By default 8
    /// (40 cm): from frame 177 on, the seed-3 camera saw a part of wall 3 that its confirmed
    /// plane's extent did not reach; a second, tentative plane a few cm nearer took the next 200
    /// sightings, never overlapped the first and never merged (four 300-frame rooms, seeds 5 / 1 /
    /// 3 / 7: map F-score 0.835 / 0.846 / 0.739 / 0.868 → 0.835 / 0.846 / 0.808 / 0.868, seed-3
    /// offset error 2.47 → 1.82 cm; 20 cm (4) gave the same). The pair is found through the voxel
    /// index, so only pieces reaching into a common voxel (`index_voxel_m`) are tried. 0 turns it
    /// off.
    pub merge_adjacent_radius_cells: i32,
    /// Observations before a plane is confirmed.
    pub confirm_observations: u32,
    /// … and the cameras that saw it must lie at least this far apart, m: an MVS error repeats
    /// in neighbouring views of one spot, a real surface stays put as the camera moves. By
    /// default 0.5: at 0.6 a seed-3 wall seen in 114 observations (normal standard error 0.2°)
    /// from cameras 0.60 m apart expired unconfirmed; on four 300-frame rooms map recall
    /// 0.340 → 0.361 at precision 0.851 either way, while 0.4 confirmed false planes (precision
    /// 0.705).
    pub confirm_view_span_m: f64,
    /// … or, if less, this fraction of the plane's mean viewing depth (the cameras' parallax
    /// across a near plane): a box top seen from 1.9 m by cameras 0.53 m apart was never
    /// confirmed. By default 0.2 (0.25 and 0.15 measured too: on four 300-frame rooms recall
    /// 0.268 → 0.305 with 0.2 or 0.15, 0.282 with 0.25; precision 0.804 → 0.783). 0 turns it off.
    pub confirm_parallax: f64,
    /// A plane that is neither level nor upright (beyond `gravity_snap_deg`, where the world up
    /// is known) needs this many times the observations and the view span: indoors such planes
    /// are rare, and far-wall MVS errors produce them. An upright plane beyond
    /// `manhattan_snap_deg` of the wall directions, where they are known, needs this many times
    /// the observations (on four 300-frame rooms map precision 0.851 → 0.875 at equal recall,
    /// 0.760 → 0.833 with observations out to 6 m) but no more camera travel: a seed-5 box face
    /// turned 21° from the walls expired unconfirmed with 30 sightings from cameras 0.61 m apart
    /// (four rooms: recall 0.489 → 0.503 at precision 0.958; without the doubled travel for
    /// slanted planes too, a false 11 m² plane 16° off level came in). Of such a plane's observations only
    /// the certain ones (normal standard error at most `found_max_sigma_deg`) count: on seed 1 two
    /// false planes, a cabinet front 20° and a picture 30° off the walls, were confirmed by
    /// dozens of uncertain per-frame planes that shared the error (map precision on four rooms
    /// 0.810 → 0.879 at recall 0.489; counting only certain observations for every plane gave
    /// 0.929 but lost a seed-5 sofa face, recall 0.475). 1 turns it off.
    pub confirm_slanted_factor: f64,
    /// … and of those certain observations only the ones whose normal lies within this many
    /// degrees of the plane's when they join count. A plane MVS fits across a room corner (the
    /// chord of the two walls, upright, 28° off them on seed 1, 5–7 m² in the map) was confirmed
    /// by 10 certain sightings whose normals lay a median 10° and up to 20° from their mean
    /// (several tilted 11–19° off upright), since each view sees the corner at another angle; for
    /// the planes of seeds 1 and 5 that match a GT plane the median is 0–3°, but for a seed-5 box
    /// face 21° off the walls (5°) and a seed-1 far wall with 6 % GT support (11°). On the four
    /// 300-frame rooms (seeds 5 / 1 / 3 / 7) by default 10: map precision 1.0 / 0.667 / 1.0 / 1.0
    /// → 1.0 / 0.727 / 1.0 / 1.0 at the same recall; at 6 the box face was lost (seed-5 recall
    /// 0.667 → 0.611). The HoloLens maps (100 frames, and the bundled 40) and `synth_room1` are
    /// unchanged. 90 turns it off.
    pub confirm_agree_deg: f64,
    /// A tentative plane unseen for this many frames is removed …
    pub tentative_ttl_frames: u64,
    /// … unless it has `confirm_observations` sightings and a usual orientation (level, or
    /// upright along the wall directions: it waits only for the camera travel): then it is
    /// removed after this many frames unseen. A surface seen often from one spot is confirmed
    /// when the camera comes back from elsewhere: on the seed-7 300-frame room a sofa back fed 26
    /// observations in frames 2–26 from cameras too close together expired at frame 59; waiting,
    /// it takes observations again from frame 218 on, 5 m away, and is confirmed then. By default 300 (four 300-frame rooms: map
    /// precision / recall / F-score 0.938 / 0.533 / 0.813 → 0.938 / 0.547 / 0.813; without the
    /// orientation condition a false "floor" 16° off level was confirmed on the in-memory seed-5
    /// room of `tests/map.rs`). Bounds the memory of such planes as `tentative_ttl_frames` does
    /// for the rest.
    pub dormant_ttl_frames: u64,
    /// Visibility check: a plane cell counts as seen through when a frame's measured depth at its
    /// pixel is beyond the plane by more than this relative difference.
    pub see_through_rel: f64,
    /// … within this relative difference it counts as seen (support).
    pub see_support_rel: f64,
    /// A plane seen through (70 % of its in-view cells beyond it) in this many frames more than it
    /// was seen (most cells agreeing) is removed.
    pub see_through_frames: u32,
    /// Visibility is checked out to this depth, m.
    pub see_max_depth_m: f64,
    /// Voxel of the spatial index, m.
    pub index_voxel_m: f64,
    /// Points (and cells) sampled per gate test.
    pub gate_samples: usize,
    /// Most cells per plane extent (beyond it only geometry and counts are updated).
    pub max_cells_per_plane: usize,
    /// Cells with fewer hits are left out of polygons and meshes.
    pub min_hits: u32,
    /// Extent components smaller than this many cells are dropped as speckle.
    pub min_component_cells: usize,
    /// Polygon simplification tolerance, cells.
    pub simplify_cells: f64,
    /// Where the observations know the world up, a plane whose fitted normal lies within this many
    /// degrees of vertical or horizontal is fitted with its normal held level or upright (indoor
    /// surfaces mostly are, and the depth errors of single frames, correlated along a wall, tilt an
    /// unconstrained fit by several degrees). 0 turns it off.
    pub gravity_snap_deg: f64,
    /// An upright plane whose normal lies within this many degrees of one of the map's dominant
    /// wall directions (the "Manhattan" frame: the weighted median of the confirmed upright
    /// planes' azimuths modulo 90°) is fitted with its normal held to it. The azimuth of a far
    /// wall is what one frame's depth errors spoil most, and indoor walls mostly meet at right
    /// angles. Needs the world up and `gravity_snap_deg` > 0 (only planes held upright vote or
    /// are held); 0 turns it off.
    pub manhattan_snap_deg: f64,
    /// An observation whose normal standard error (`PlaneObservation::normal_sigma_rad`) exceeds
    /// this many degrees may join a plane but never starts one (unless its normal lies on an
    /// indoor axis: `uncertain_found_factor`): on 300-frame synthetic rooms
    /// (seeds 1, 5, 7), per-frame planes with a standard error of 5–10° are more than 10° off in
    /// 10–54 % of cases, beyond 10° in 56–95 %, under 5° in at most 3 %. By default 8: at first 7
    /// (mean map precision on four rooms 0.804; 10 gave 0.685, 15 gave 0.560); later, with the cap
    /// on the gate widening and the floor-below contacts, 8 let a seed-7 sofa front start its
    /// plane from two sightings of 7.3° and 7.8° at frames 34 and 36, which the sightings of
    /// frames 209–232 then joined from cameras about 2 m away (four 300-frame rooms, seeds 5 / 1 /
    /// 3 / 7: map recall 0.667 / 0.545 / 0.500 / 0.706 → 0.667 / 0.545 / 0.500 / 0.765, precision
    /// 1.0 / 1.0 / 1.0 / 0.909 → 1.0 / 1.0 / 1.0 / 0.917), and 9 brought in seed-3 cabinet 23
    /// (recall 0.583) but a false seed-1 wall 30° off the walls (precision 0.800). 90 turns it off.
    pub found_max_sigma_deg: f64,
    /// The angle gate of an association is widened by this many times the observation's normal
    /// standard error, so an uncertain sighting can still join the plane its points lie on …
    pub obs_sigma_gate: f64,
    /// … by at most this many degrees. By default 10: uncapped, sightings with a standard error
    /// of 20° widened the gate to 50°, and per-frame planes of a neighbouring face 25–40° off
    /// joined a seed-5 box face (GT azimuth 21° off the walls), whose fit then turned 17° away and
    /// was never confirmed (or, once the reconstruction's floor lines took only the floor below a
    /// region, confirmed 15° off as a false plane). On the four 300-frame rooms (seeds 5 / 1 / 3 /
    /// 7), map precision 0.875 / 1.0 / 1.0 / 0.909 → 1.0 on all four, recall 0.556 / 0.545 /
    /// 0.500 / 0.706 → 0.611 / 0.545 / 0.500 / 0.706 (the box face matches). Before that
    /// reconstruction change the cap cost seed 5 a sofa face whose few sightings from one spot
    /// were confirmed only with the uncertain ones that joined from elsewhere, and 5° gave the
    /// same map as 10°.
    pub obs_sigma_gate_max_deg: f64,
    /// An observation's point weights are scaled by `1 / (1 + (σ / this)²)` (σ its normal
    /// standard error, degrees): uncertain sightings add extent but barely move the fit.
    /// 0 turns the scaling off.
    pub obs_sigma_weight_deg: f64,
    /// An uncertain observation (beyond `found_max_sigma_deg`) whose normal lies on an indoor axis
    /// (within `uncertain_found_axis_deg` of level, or upright and within that of the wall
    /// directions: reconstruction held it there) may start a plane after all, but such a plane is
    /// confirmed only with this many times the usual sightings (`confirm_observations`) while
    /// none of its sightings is certain. A far cabinet front or wall is seen well but never
    /// certainly: seed-3 cabinet 23 (4.4 m away, frames 0–100) has 67 sightings within 5 cm of it,
    /// on the wall direction, all with normal standard errors of 12–23°. On the four 300-frame
    /// rooms (seeds 5 / 1 / 3 / 7; map precision 1.0 / 0.636 / 1.0 / 1.0, recall 0.667 / 0.353 /
    /// 0.889 / 0.765 with it off) by default 8: precision 1.0 / 0.667 / 1.0 / 1.0, recall 0.667 /
    /// 0.412 / 1.0 / 0.765 (cabinet 23 with 89 sightings, a seed-1 wall with 78); at 4 the same
    /// recall but three false planes with 17–25 sightings (a 0.22 m² "box" at the seed-3 floor, a
    /// seed-7 wall 14 cm before a far wall, a seed-1 plane 6 cm off a cabinet front) and seed-3 /
    /// seed-7 precision 0.875 / 0.923; 16 as 8. Against the GT depth alone (`eval`'s
    /// `map_depth`), at 8 the rule adds three planes on the GT surface (two on seed 3, cabinet 23
    /// one of them; the seed-1 wall), swaps a seed-1 false plane for another, and adds a seed-7
    /// 2.5 m² "window" with 7 % of its extent on the GT surface, which the plane-GT precision
    /// counts as matched (a monitor, 1.3 cm off). 0 turns it off.
    pub uncertain_found_factor: f64,
    /// See `uncertain_found_factor`, degrees. By default 1; 0.25 gives the same four maps (the
    /// normals reconstruction held to an axis lie on it to rounding).
    pub uncertain_found_axis_deg: f64,
}

impl FusionConfig {
    /// Whether an observation's normal is certain enough to start a plane (and to count towards
    /// confirming an unusual orientation): its standard error is within `found_max_sigma_deg`.
    fn is_certain(&self, obs: &PlaneObservation) -> bool {
        obs.normal_sigma_rad <= self.found_max_sigma_deg.to_radians()
    }
}

/// A level plane above the map's floor is a bed or sofa seat rather than a chair's from this
/// extent, m² (a chair seat is about 0.2 m², a sofa's 1 m² or more).
pub const LARGE_SEAT_M2: f64 = 0.5;

/// The map's Manhattan frame is re-estimated every this many frames (it moves slowly, and the
/// estimate reads every confirmed plane).
const MANHATTAN_EVERY_FRAMES: u64 = 16;
/// The Manhattan frame is estimated from at most this many planes, the heaviest.
const MANHATTAN_MAX_PLANES: usize = 64;

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            cell_m: 0.05,
            angle_gate_deg: 10.0,
            offset_gate_m: 0.05,
            offset_gate_per_m: 0.02,
            min_overlap: 0.1,
            overlap_radius_cells: 2,
            merge_min_cells: 10,
            merge_adjacent_radius_cells: 8,
            confirm_observations: 5,
            confirm_view_span_m: 0.5,
            confirm_parallax: 0.2,
            confirm_slanted_factor: 2.0,
            confirm_agree_deg: 10.0,
            uncertain_found_factor: 8.0,
            uncertain_found_axis_deg: 1.0,
            tentative_ttl_frames: 30,
            dormant_ttl_frames: 300,
            see_through_rel: 0.25,
            see_support_rel: 0.05,
            see_through_frames: 5,
            see_max_depth_m: 5.0,
            index_voxel_m: 0.5,
            gate_samples: 200,
            max_cells_per_plane: 400_000,
            min_hits: 1,
            min_component_cells: 6,
            simplify_cells: 0.75,
            gravity_snap_deg: 15.0,
            manhattan_snap_deg: 12.0,
            found_max_sigma_deg: 8.0,
            obs_sigma_gate: 2.0,
            obs_sigma_gate_max_deg: 10.0,
            obs_sigma_weight_deg: 5.0,
        }
    }
}

/// When a plane was seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sighting {
    /// Frame id.
    pub frame_id: u64,
    /// Capture time, ns.
    pub timestamp_ns: i64,
}

/// A change of the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "lowercase")]
pub enum MapEvent {
    /// A plane was confirmed and is now part of the map.
    Added {
        /// Plane id.
        id: u64,
    },
    /// A confirmed plane took in new observations.
    Updated {
        /// Plane id.
        id: u64,
    },
    /// Confirmed plane `from` turned out to be part of `into` and is gone.
    Merged {
        /// The absorbed plane.
        from: u64,
        /// The surviving plane.
        into: u64,
    },
    /// A plane left the map: a tentative plane that expired, or a plane that later views saw
    /// through (free space where it should be).
    Removed {
        /// Plane id.
        id: u64,
        /// Whether it had been confirmed (published with `Added`).
        confirmed: bool,
    },
}

/// Weighted first and second moments of a point set (mergeable by the parallel-axis rule).
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    w: f64,
    mean: DVec3,
    /// Σ w (x − mean)(x − mean)ᵀ, row-major.
    scatter: [[f64; 3]; 3],
}

impl Moments {
    fn of(points: &[DVec3], weights: &[f64]) -> Self {
        let w: f64 = weights.iter().sum();
        if w <= 0.0 {
            return Self::default();
        }
        let mean = points
            .iter()
            .zip(weights)
            .map(|(p, w)| *p * *w)
            .sum::<DVec3>()
            / w;
        let mut scatter = [[0.0; 3]; 3];
        for (p, wi) in points.iter().zip(weights) {
            let d = (*p - mean).to_array();
            for i in 0..3 {
                for j in 0..3 {
                    scatter[i][j] += wi * d[i] * d[j];
                }
            }
        }
        Self { w, mean, scatter }
    }

    /// The same points with every weight multiplied by `k` (the mean does not move).
    fn scaled(mut self, k: f64) -> Self {
        self.w *= k;
        self.scatter = self.scatter.map(|row| row.map(|v| v * k));
        self
    }

    /// The weighted covariance `scatter / w` (only meaningful for `w` > 0).
    fn covariance(&self) -> [[f64; 3]; 3] {
        self.scatter.map(|row| row.map(|v| v / self.w))
    }

    fn merge(&mut self, o: &Moments) {
        let w = self.w + o.w;
        if w <= 0.0 {
            return;
        }
        let d = (o.mean - self.mean).to_array();
        let k = self.w * o.w / w;
        for i in 0..3 {
            for j in 0..3 {
                self.scatter[i][j] += o.scatter[i][j] + k * d[i] * d[j];
            }
        }
        self.mean = (self.mean * self.w + o.mean * o.w) / w;
        self.w = w;
    }

    /// The TLS plane (normal oriented like `like`) and the per-weight eigenvalues, ascending.
    /// With `gravity = Some((up, snap))`, a normal within `snap` (radians) of ±up is replaced by
    /// ±up, and one within `snap` of the horizontal plane by the best normal inside that plane;
    /// the smallest eigenvalue is then the variance along the constrained normal. With also
    /// `manhattan = Some((axis, snap))` (a horizontal unit direction), an upright normal within
    /// `snap` of ±axis or ±(up × axis) is replaced by it.
    fn fit(
        &self,
        like: DVec3,
        gravity: Option<(DVec3, f64)>,
        manhattan: Option<(DVec3, f64)>,
    ) -> Option<(WorldPlane, [f64; 3])> {
        if self.w <= 0.0 {
            return None;
        }
        let c = self.covariance();
        let (mut values, vectors) = symmetric_eigen3(c);
        if !(values[2].is_finite() && values[1] > 1e-10) {
            return None;
        }
        let mut n = vectors[0].try_normalize()?;
        if let Some((up, snap)) = gravity
            && let Some(m) = snapped_normal(&c, n, up, snap)
        {
            n = m;
            if let Some((axis, snap)) = manhattan
                && let Some(m) = manhattan::nearest_axis(n, up, axis, snap)
            {
                n = m;
            }
            values[0] = quadratic_form(&c, n).max(0.0);
        }
        let plane = WorldPlane::new(n, -n.dot(self.mean))?.oriented_like(like);
        Some((plane, values))
    }
}

/// `vᵀ C v`.
fn quadratic_form(c: &[[f64; 3]; 3], v: DVec3) -> f64 {
    let v = v.to_array();
    (0..3)
        .map(|i| (0..3).map(|j| v[i] * c[i][j] * v[j]).sum::<f64>())
        .sum()
}

/// How a normal whose cosine with the world up is `cos_up` stands to gravity, with a hold of
/// `snap` radians: level, upright, or neither (slanted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GravityHold {
    Level,
    Upright,
    Slanted,
}

fn gravity_hold(cos_up: f64, snap: f64) -> GravityHold {
    if cos_up.abs() > snap.cos() {
        GravityHold::Level
    } else if cos_up.abs() < snap.sin() {
        GravityHold::Upright
    } else {
        GravityHold::Slanted
    }
}

/// The gravity-constrained normal of a plane whose TLS normal `n` lies within `snap` radians of
/// ±`up` (then ±`up`) or of the horizontal plane (then the horizontal direction of least
/// variance of the scatter `c`); `None` for other planes.
fn snapped_normal(c: &[[f64; 3]; 3], n: DVec3, up: DVec3, snap: f64) -> Option<DVec3> {
    let cos_up = n.dot(up);
    match gravity_hold(cos_up, snap) {
        GravityHold::Level => return Some(up * cos_up.signum()),
        GravityHold::Slanted => return None,
        GravityHold::Upright => {}
    }
    // Least variance over the unit directions a·cos θ + b·sin θ in the horizontal plane: the
    // smaller eigenvector of the 2×2 restriction of C.
    let a = (n - up * cos_up).try_normalize()?;
    let b = up.cross(a);
    let (caa, cbb, cab) = (
        quadratic_form(c, a),
        quadratic_form(c, b),
        (quadratic_form(c, a + b) - quadratic_form(c, a - b)) / 4.0,
    );
    let theta = 0.5 * (2.0 * cab).atan2(caa - cbb) + std::f64::consts::FRAC_PI_2;
    Some(a * theta.cos() + b * theta.sin())
}

/// One persistent plane of the map.
#[derive(Debug, Clone)]
pub struct GlobalPlane {
    /// Stable id (never reused).
    pub id: u64,
    /// The plane (`normalᵀX + offset = 0`), normal towards the cameras that saw it.
    pub plane: WorldPlane,
    /// RMS distance of the fused points to the plane, m: how much the observations disagree.
    pub spread_m: f64,
    /// Tilt that the spread amounts to over the plane's in-plane extent, radians.
    pub tilt_spread_rad: f64,
    /// Sum of point weights fused.
    pub weight: f64,
    /// Per-frame observations fused (merges add up).
    pub observations: u32,
    /// Of those, the ones certain enough to start a plane (normal standard error at most
    /// `found_max_sigma_deg`).
    pub certain_observations: u32,
    /// Of those, the ones whose normal lay within `confirm_agree_deg` of the plane's when they
    /// joined (the founding one included): only these vouch for an unusual orientation.
    pub agreeing_observations: u32,
    /// Class votes (score × points), by class id − 1.
    pub votes: [f64; NUM_CLASSES],
    /// Mean colour of the observed pixels.
    pub colour: [f32; 3],
    /// First sighting.
    pub first_seen: Sighting,
    /// Last sighting.
    pub last_seen: Sighting,
    /// Whether the plane is confirmed (part of the published map).
    pub confirmed: bool,
    /// Camera centre of the first sighting.
    pub first_camera: DVec3,
    /// Largest distance of an observing camera from `first_camera`, m.
    pub view_span_m: f64,
    /// Sum over observations of their median depth, m (the mean viewing depth is this over
    /// `observations`).
    depth_sum_m: f64,
    /// Occupancy on the plane.
    pub extent: Extent,
    moments: Moments,
    /// Index voxels its cells lie in.
    voxels: Vec<Voxel>,
    /// Frame counter at the last sighting (for expiry).
    last_frame: u64,
    /// Frames whose depth saw through the plane, minus frames that saw it (floored at 0).
    see_through_balance: u32,
    /// World up of its latest observation that knew one.
    up: Option<DVec3>,
}

impl GlobalPlane {
    /// The class its observations voted for (the map's class of it is [`PlaneMap::class_of`]).
    pub fn voted_class(&self) -> PlaneClass {
        let best = (0..NUM_CLASSES)
            .max_by(|&a, &b| self.votes[a].total_cmp(&self.votes[b]))
            .unwrap_or(0);
        PlaneClass::ALL[best]
    }

    /// Standard error of the offset, m (spread over √observations).
    pub fn offset_sigma_m(&self) -> f64 {
        self.spread_m / f64::from(self.observations.max(1)).sqrt()
    }

    /// Mean over its observations of their median viewing depth, m.
    pub fn mean_depth_m(&self) -> f64 {
        self.depth_sum_m / f64::from(self.observations.max(1))
    }

    /// Standard error of the normal, degrees.
    pub fn normal_sigma_deg(&self) -> f64 {
        self.tilt_spread_rad.to_degrees() / f64::from(self.observations.max(1)).sqrt()
    }

    /// The occupied region (closed, despeckled).
    pub fn shape(&self, config: &FusionConfig) -> Shape {
        self.extent
            .shape(config.min_hits, config.min_component_cells)
    }

    /// Projects an in-plane point of the extent's frame onto the fitted plane.
    pub fn point_3d(&self, p: DVec2) -> DVec3 {
        self.plane.project(self.extent.basis().to_3d(p))
    }

    /// A full description of the plane for sinks and export (boundary and mesh computed here),
    /// of class `class` ([`PlaneMap::snapshot`] gives the map's).
    pub fn snapshot(&self, config: &FusionConfig, class: PlaneClass) -> PlaneSnapshot {
        let shape = self.shape(config);
        let to3 = |p: DVec2| self.point_3d(p).to_array();
        let polygons = shape
            .polygons(config.simplify_cells)
            .into_iter()
            .map(|p| Polygon3 {
                outer: p.outer.iter().map(|v| to3(*v)).collect(),
                holes: p
                    .holes
                    .iter()
                    .map(|h| h.iter().map(|v| to3(*v)).collect())
                    .collect(),
            })
            .collect();
        let mut mesh = PlaneMesh::default();
        for [a, b] in shape.rectangles() {
            let base = mesh.vertices.len() as u32;
            for corner in [a, DVec2::new(b.x, a.y), b, DVec2::new(a.x, b.y)] {
                mesh.vertices
                    .push(self.point_3d(corner).as_vec3().to_array());
            }
            mesh.triangles.push([base, base + 1, base + 2]);
            mesh.triangles.push([base, base + 2, base + 3]);
        }
        PlaneSnapshot {
            record: PlaneRecord {
                id: self.id,
                class,
                colour: self.colour.map(|c| c.round().clamp(0.0, 255.0) as u8),
                normal: self.plane.normal.to_array(),
                offset: self.plane.offset,
                offset_sigma_m: self.offset_sigma_m(),
                normal_sigma_deg: self.normal_sigma_deg(),
                area_m2: shape.area_m2(),
                observations: self.observations,
                first_seen: self.first_seen,
                last_seen: self.last_seen,
                polygons,
            },
            confirmed: self.confirmed,
            spread_m: self.spread_m,
            weight: self.weight,
            mesh,
        }
    }
}

/// A polygon in world coordinates: outer ring and holes (rings not closed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polygon3 {
    /// Outer ring (counter-clockwise seen from the normal's side).
    pub outer: Vec<[f64; 3]>,
    /// Holes (clockwise).
    pub holes: Vec<Vec<[f64; 3]>>,
}

/// A triangle mesh of a plane's extent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlaneMesh {
    /// Vertices, world metres.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise seen from the normal's side.
    pub triangles: Vec<[u32; 3]>,
}

/// What a plane is, as published: one entry of `map.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneRecord {
    /// Stable id.
    pub id: u64,
    /// Semantic class (by vote).
    pub class: PlaneClass,
    /// Mean observed colour.
    pub colour: [u8; 3],
    /// Plane equation `normalᵀX + offset = 0` (world frame, metres; normal towards the cameras).
    pub normal: [f64; 3],
    /// Offset, m.
    pub offset: f64,
    /// Standard error of the offset, m.
    pub offset_sigma_m: f64,
    /// Standard error of the normal, degrees.
    pub normal_sigma_deg: f64,
    /// Area of the observed extent, m².
    pub area_m2: f64,
    /// Per-frame observations fused.
    pub observations: u32,
    /// First sighting.
    pub first_seen: Sighting,
    /// Last sighting.
    pub last_seen: Sighting,
    /// Boundary: outer rings with holes.
    pub polygons: Vec<Polygon3>,
}

/// Everything about one plane at one moment, for sinks and export: its record, and what only
/// viewers and diagnostics need.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneSnapshot {
    /// The published description.
    pub record: PlaneRecord,
    /// Confirmed (published) or tentative.
    pub confirmed: bool,
    /// RMS disagreement of the fused observations, m.
    pub spread_m: f64,
    /// Sum of point weights.
    pub weight: f64,
    /// Triangulated extent.
    pub mesh: PlaneMesh,
}

/// A voxel of a grid over the world, by integer coordinates.
pub(crate) type Voxel = (i32, i32, i32);

/// The voxel (of side `voxel_m`) holding a point.
pub(crate) fn voxel_key(x: DVec3, voxel_m: f64) -> Voxel {
    let v = x / voxel_m;
    (v.x.floor() as i32, v.y.floor() as i32, v.z.floor() as i32)
}

/// Moves a running mean colour of weight `weight` towards `other` of weight `other_weight`.
fn blend_colour(colour: &mut [f32; 3], weight: f64, other: [f32; 3], other_weight: f64) {
    let total = weight + other_weight;
    if total > 0.0 {
        let a = (other_weight / total) as f32;
        for (c, o) in colour.iter_mut().zip(other) {
            *c += (o - *c) * a;
        }
    }
}

/// The extent is moved to a fresh basis when the fitted normal is more than 5° off the basis'.
const REBASE_COS: f64 = 0.996_194_698_091_745_5;

/// What one frame's integration changed.
#[derive(Debug, Clone, Default)]
pub struct IntegrateOutcome {
    /// Events, in order.
    pub events: Vec<MapEvent>,
    /// Ids of planes that took observations or absorbed another plane this frame (some may have
    /// been removed since by [`PlaneMap::check_visibility`]).
    pub touched: Vec<u64>,
    /// Observations fused.
    pub observations: usize,
}

/// One frame's measured depth, for the visibility check.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    /// Camera pose.
    pub world_from_cam: &'a crate::geometry::Pose,
    /// Intrinsics of `depth`.
    pub intrinsics: &'a crate::geometry::Intrinsics,
    /// Depth, metres, 0 = invalid.
    pub depth: &'a crate::raster::DepthMap,
}

/// The global plane map.
#[derive(Debug, Clone)]
pub struct PlaneMap {
    config: FusionConfig,
    planes: BTreeMap<u64, GlobalPlane>,
    index: FxMap<Voxel, Vec<u64>>,
    /// (frame counter at last check, id) of tentative planes, oldest first.
    expiry: VecDeque<(u64, u64)>,
    next_id: u64,
    frames: u64,
    /// Planes with `confirmed` set (kept up to date: read every frame).
    confirmed_len: usize,
    /// The dominant wall direction (horizontal unit vector) of the confirmed planes, re-estimated
    /// every [`MANHATTAN_EVERY_FRAMES`] frames.
    manhattan: Option<DVec3>,
    /// The map's floor: the confirmed plane voted floor of the largest extent among those the
    /// frames touched (see [`Self::class_of`]).
    floor_id: Option<u64>,
}

/// The gate quantities between an observation (or plane) and a plane.
#[derive(Debug, Clone, Copy)]
struct GateTest {
    angle_rad: f64,
    distance_m: f64,
    overlap: f64,
    near_samples: usize,
}

impl PlaneMap {
    /// An empty map.
    pub fn new(config: FusionConfig) -> Self {
        Self {
            config,
            planes: BTreeMap::new(),
            index: FxMap::default(),
            expiry: VecDeque::new(),
            next_id: 1,
            frames: 0,
            confirmed_len: 0,
            manhattan: None,
            floor_id: None,
        }
    }

    /// The settings.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// Every plane, tentative ones included, by id.
    pub fn planes(&self) -> impl Iterator<Item = &GlobalPlane> {
        self.planes.values()
    }

    /// Confirmed planes, by id.
    pub fn confirmed(&self) -> impl Iterator<Item = &GlobalPlane> {
        self.planes.values().filter(|p| p.confirmed)
    }

    /// A plane by id.
    pub fn get(&self, id: u64) -> Option<&GlobalPlane> {
        self.planes.get(&id)
    }

    /// The map's floor (see [`Self::class_of`]).
    pub fn floor(&self) -> Option<&GlobalPlane> {
        self.floor_id
            .and_then(|id| self.planes.get(&id))
            .filter(|p| p.confirmed && p.voted_class() == PlaneClass::Floor)
    }

    /// A plane's semantic class: its vote, except that a plane voted floor which lies
    /// [`FLOOR_HEIGHT_M`] or more above the map's floor (the confirmed plane voted floor of the
    /// largest extent: not the heaviest, as a near surface outweighs a far floor) is classed by
    /// that height ([`PlaneClass::of_level_surface`], a bed or sofa seat from
    /// [`LARGE_SEAT_M2`]). A frame that sees no floor takes its lowest level surface for the
    /// floor until the stream's floor is known: the HoloLens sample's cabinet top, 1.1 m above
    /// its floor, was voted floor in 22 such frames.
    pub fn class_of(&self, plane: &GlobalPlane) -> PlaneClass {
        let voted = plane.voted_class();
        let Some(floor) = self
            .floor()
            .filter(|f| voted == PlaneClass::Floor && f.id != plane.id)
        else {
            return voted;
        };
        let floor_plane = match floor.up {
            Some(up) => floor.plane.oriented_like(up),
            None => floor.plane,
        };
        let height = floor_plane.signed_distance(plane.point_3d(DVec2::ZERO));
        if height < FLOOR_HEIGHT_M {
            return voted;
        }
        let area_m2 = plane.extent.len() as f64 * plane.extent.cell_m().powi(2);
        PlaneClass::of_level_surface(height, area_m2 >= LARGE_SEAT_M2)
    }

    /// [`GlobalPlane::snapshot`] with the map's class of the plane ([`Self::class_of`]).
    pub fn snapshot(&self, plane: &GlobalPlane) -> PlaneSnapshot {
        plane.snapshot(&self.config, self.class_of(plane))
    }

    /// Number of confirmed planes.
    pub fn confirmed_len(&self) -> usize {
        self.confirmed_len
    }

    /// Number of planes (tentative included).
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// Whether the map has no plane.
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Frames integrated.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn voxel_of(&self, x: DVec3) -> Voxel {
        voxel_key(x, self.config.index_voxel_m)
    }

    /// Planes with cells in the voxels of `points`, probed half a voxel either side along `normal`
    /// too (a plane off by a few centimetres may sit across a voxel boundary).
    fn candidates(&self, points: &[DVec3], normal: DVec3, exclude: Option<u64>) -> Vec<u64> {
        let mut ids: Vec<u64> = Vec::new();
        let mut last = [None; 3];
        let h = normal * (self.config.index_voxel_m / 2.0);
        for p in points {
            for (k, q) in [*p, *p + h, *p - h].into_iter().enumerate() {
                let v = self.voxel_of(q);
                if last[k] == Some(v) {
                    continue;
                }
                last[k] = Some(v);
                if let Some(list) = self.index.get(&v) {
                    ids.extend(list.iter().filter(|id| Some(**id) != exclude));
                }
            }
        }
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    fn test(&self, plane: &GlobalPlane, normal: DVec3, samples: &[DVec3]) -> GateTest {
        let angle_rad = normal.dot(plane.plane.normal).clamp(-1.0, 1.0).acos();
        let r = self.config.overlap_radius_cells;
        let mut dist = 0.0;
        let mut near = 0usize;
        for p in samples {
            dist += plane.plane.signed_distance(*p).abs();
            near += usize::from(plane.extent.near(plane.extent.cell_of(*p), r));
        }
        let n = samples.len().max(1) as f64;
        GateTest {
            angle_rad,
            distance_m: dist / n,
            overlap: near as f64 / n,
            near_samples: near,
        }
    }

    /// Whether a plane's orientation is unusual for indoors, as `(slanted, off_axis)`: neither
    /// level nor upright (world up known), or upright but off the wall directions `axis` (where
    /// known).
    fn unusual_orientation(
        config: &FusionConfig,
        plane: &GlobalPlane,
        axis: Option<DVec3>,
    ) -> (bool, bool) {
        let snap = config.gravity_snap_deg.to_radians();
        let n = plane.plane.normal;
        match plane.up.filter(|_| snap > 0.0) {
            None => (false, false),
            Some(up) => match gravity_hold(n.dot(up), snap) {
                GravityHold::Slanted => (true, false),
                // Off the wall directions: a far wall whose azimuth MVS spoilt, or furniture at
                // an odd angle.
                GravityHold::Upright => (
                    false,
                    axis.is_some_and(|a| {
                        let horizontal = (n - up * n.dot(up)).normalize_or_zero();
                        let snap = config.manhattan_snap_deg.to_radians();
                        manhattan::nearest_axis(horizontal, up, a, snap).is_none()
                    }),
                ),
                GravityHold::Level => (false, false),
            },
        }
    }

    /// Whether a tentative plane has been seen often enough from cameras far enough apart. A plane
    /// of an unusual orientation ([`Self::unusual_orientation`]) needs `confirm_slanted_factor`
    /// times the sightings, and a slanted one that many times the camera travel too. For both
    /// only the certain sightings count.
    fn has_confirming_evidence(
        config: &FusionConfig,
        plane: &GlobalPlane,
        axis: Option<DVec3>,
    ) -> bool {
        let (slanted, off_axis) = Self::unusual_orientation(config, plane, axis);
        let factor = |applies: bool| {
            if applies {
                config.confirm_slanted_factor
            } else {
                1.0
            }
        };
        let mean_depth_m = plane.mean_depth_m();
        let span_m = if config.confirm_parallax > 0.0 {
            config
                .confirm_view_span_m
                .min(config.confirm_parallax * mean_depth_m)
        } else {
            config.confirm_view_span_m
        };
        // Only certain sightings vouch for an unusual orientation: the uncertain ones that joined
        // such a plane share the bias that turned it (a cabinet front seen merged with its side,
        // one view after another).
        let unusual = slanted || off_axis;
        let count = if unusual {
            plane.agreeing_observations
        } else {
            plane.observations
        };
        // The camera travel is doubled for slanted planes only: a box turned from the walls, seen
        // from 2 m by cameras 0.6 m apart, is as well triangulated as a wall.
        // A plane only uncertain sightings vouch for (`uncertain_found_factor`) needs many more.
        let uncertain = if plane.certain_observations == 0 && config.uncertain_found_factor > 0.0 {
            config.uncertain_found_factor
        } else {
            1.0
        };
        f64::from(count) >= uncertain * factor(unusual) * f64::from(config.confirm_observations)
            && plane.view_span_m >= factor(slanted) * span_m
    }

    /// Whether an observation's normal lies on an indoor axis: within `uncertain_found_axis_deg`
    /// of level, or upright and within that of the wall directions (the stream's, else the
    /// map's). Needs the world up.
    fn on_axis(&self, obs: &PlaneObservation) -> bool {
        let Some(up) = obs.up else {
            return false;
        };
        let tolerance = self.config.uncertain_found_axis_deg.to_radians();
        let n = obs.plane.normal;
        let vertical = n.dot(up).abs();
        if vertical > tolerance.cos() {
            return true;
        }
        let Some(axis) = obs.wall_axis.or(self.manhattan) else {
            return false;
        };
        let horizontal = (n - up * n.dot(up)).normalize_or_zero();
        // Along the axis or across it (walls meet at right angles).
        let along = horizontal
            .dot(axis)
            .abs()
            .max(horizontal.cross(axis).dot(up).abs());
        vertical < tolerance.sin() && along > tolerance.cos()
    }

    fn angle_gate(&self, plane: &GlobalPlane) -> f64 {
        self.config.angle_gate_deg.to_radians() + 2.0 * plane.normal_sigma_deg().to_radians()
    }

    fn offset_gate(&self, plane: &GlobalPlane, depth_m: f64) -> f64 {
        self.config.offset_gate_m
            + self.config.offset_gate_per_m * depth_m
            + 2.0 * plane.offset_sigma_m()
    }

    /// Fuses one frame end to end: the observations of its reconstruction, then the visibility
    /// check against its pixel-planar depth. What the pipeline's fuse stage and `eval --stage map`
    /// both run.
    pub fn fuse_frame(
        &mut self,
        frame: &crate::frame::PosedFrame,
        rec: &crate::reconstruct::Reconstruction,
        pixel_depth: &crate::raster::DepthMap,
        observe_config: &ObserveConfig,
    ) -> IntegrateOutcome {
        let observations = observe(frame, rec, pixel_depth, observe_config);
        self.fuse_observed(frame, &observations, pixel_depth)
    }

    /// [`Self::fuse_frame`] from observations already made (by [`observe`] on the same frame), for
    /// a caller that also inspects them.
    pub fn fuse_observed(
        &mut self,
        frame: &crate::frame::PosedFrame,
        observations: &[PlaneObservation],
        pixel_depth: &crate::raster::DepthMap,
    ) -> IntegrateOutcome {
        let mut outcome = self.integrate(observations);
        outcome.events.extend(self.check_visibility(&DepthView {
            world_from_cam: &frame.world_from_cam,
            intrinsics: &frame.intrinsics,
            depth: pixel_depth,
        }));
        outcome
    }

    /// Fuses one frame's observations; returns what changed. Cost is bounded by the observations
    /// and their neighbourhoods, not by the map size.
    pub fn integrate(&mut self, observations: &[PlaneObservation]) -> IntegrateOutcome {
        self.frames += 1;
        // The stream's wall directions from reconstruction (fitted to floor-contact lines) where
        // it has them; else the map's own estimate from its planes' fits, which the per-frame
        // tilt of far walls biases (3.7° off on the seed-3 room, against 0.5° given).
        if self.config.manhattan_snap_deg > 0.0 {
            if let Some(axis) = observations.iter().find_map(|o| o.wall_axis) {
                self.manhattan = Some(axis);
            } else if self.frames.is_multiple_of(MANHATTAN_EVERY_FRAMES) {
                self.manhattan = self.estimate_manhattan();
            }
        }
        let mut out = IntegrateOutcome {
            observations: observations.len(),
            ..IntegrateOutcome::default()
        };
        let mut touched: Vec<(u64, Vec<DVec3>, f64)> = Vec::new();
        for obs in observations {
            let step = obs
                .points
                .len()
                .div_ceil(self.config.gate_samples.max(1))
                .max(1);
            let samples: Vec<DVec3> = obs.points.iter().step_by(step).copied().collect();
            let mut best: Option<(f64, u64)> = None;
            for id in self.candidates(&samples, obs.plane.normal, None) {
                let Some(plane) = self.planes.get(&id) else {
                    continue;
                };
                let g = self.test(plane, obs.plane.normal, &samples);
                let (ga, go) = (
                    self.angle_gate(plane)
                        + (self.config.obs_sigma_gate * obs.normal_sigma_rad)
                            .min(self.config.obs_sigma_gate_max_deg.to_radians()),
                    self.offset_gate(plane, obs.median_depth_m),
                );
                if g.angle_rad < ga && g.distance_m < go && g.overlap >= self.config.min_overlap {
                    let cost = g.angle_rad / ga + g.distance_m / go + (1.0 - g.overlap);
                    if best.is_none_or(|(c, _)| cost < c) {
                        best = Some((cost, id));
                    }
                }
            }
            let id = match best {
                Some((_, id)) => id,
                None if self.config.is_certain(obs) => self.create(obs),
                None if self.config.uncertain_found_factor > 0.0 && self.on_axis(obs) => {
                    self.create(obs)
                }
                None => continue,
            };
            self.absorb_observation(id, obs);
            match touched.iter_mut().find(|(t, _, _)| *t == id) {
                Some((_, s, d)) => {
                    s.extend(samples);
                    *d = d.max(obs.median_depth_m);
                }
                None => touched.push((id, samples, obs.median_depth_m)),
            }
        }
        // Merge touched planes with neighbours that turn out to be the same plane.
        let mut merged_into: FxMap<u64, u64> = FxMap::default();
        let survivor = |merged_into: &FxMap<u64, u64>, mut id: u64| {
            while let Some(&to) = merged_into.get(&id) {
                id = to;
            }
            id
        };
        for (id, samples, depth) in &touched {
            let mut id = survivor(&merged_into, *id);
            let Some(normal) = self.planes.get(&id).map(|p| p.plane.normal) else {
                continue;
            };
            for other in self.candidates(samples, normal, Some(id)) {
                let (Some(a), Some(b)) = (self.planes.get(&id), self.planes.get(&other)) else {
                    continue;
                };
                if !self.same_plane(a, b, *depth) {
                    continue;
                }
                let a_first =
                    (a.confirmed, std::cmp::Reverse(a.id)) > (b.confirmed, std::cmp::Reverse(b.id));
                let (keep, gone) = if a_first { (id, other) } else { (other, id) };
                let was_confirmed = self.merge(keep, gone);
                if was_confirmed {
                    out.events.push(MapEvent::Merged {
                        from: gone,
                        into: keep,
                    });
                }
                merged_into.insert(gone, keep);
                id = keep;
            }
        }
        // Confirmation and update events for what is still present.
        let mut seen: Vec<u64> = Vec::new();
        let axis = self.manhattan;
        for (id, _, _) in &touched {
            let id = survivor(&merged_into, *id);
            if seen.contains(&id) {
                continue;
            }
            seen.push(id);
            let Some(p) = self.planes.get_mut(&id) else {
                continue;
            };
            if !p.confirmed && Self::has_confirming_evidence(&self.config, p, axis) {
                p.confirmed = true;
                self.confirmed_len += 1;
                out.events.push(MapEvent::Added { id });
            } else if p.confirmed {
                out.events.push(MapEvent::Updated { id });
            }
            let (cells, floor_voted) = (p.extent.len(), p.voted_class() == PlaneClass::Floor);
            if p.confirmed && floor_voted && self.floor().is_none_or(|f| cells > f.extent.len()) {
                self.floor_id = Some(id);
            }
        }
        self.expire(&mut out.events);
        out.touched = seen;
        out
    }

    /// Free-space check against one frame's measured depth: every plane with cells in the frame's
    /// view frustum (found through the voxel index, so the cost does not grow with the map) is
    /// projected; if most of its in-view cells have measured depth well beyond them, the frame saw
    /// through it. A plane seen through in `see_through_frames` more frames than it was seen in is
    /// removed. Returns the `Removed` events.
    pub fn check_visibility(&mut self, view: &DepthView) -> Vec<MapEvent> {
        let Some(voxels) = self.frustum_voxels(view) else {
            return Vec::new();
        };
        let mut ids: Vec<u64> = voxels
            .iter()
            .filter_map(|v| self.index.get(v))
            .flatten()
            .copied()
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let cam_from_world = view.world_from_cam.inverse();
        let camera = view.world_from_cam.translation;
        let k = view.intrinsics;
        let (w, h) = view.depth.size();
        let mut gone = Vec::new();
        for id in ids {
            let Some(plane) = self.planes.get_mut(&id) else {
                continue;
            };
            let (mut in_view, mut through, mut seen) = (0usize, 0usize, 0usize);
            for (cell, _) in plane.extent.sample(self.config.gate_samples) {
                let x = plane.point_3d_of_cell(cell);
                if plane.plane.normal.dot(camera - x) <= 0.0 {
                    continue; // seen from behind: says nothing about this face
                }
                let xc = cam_from_world.transform_point(x);
                if xc.z < 0.3 || xc.z > self.config.see_max_depth_m {
                    continue;
                }
                let Some((u, v)) = k.project(xc) else {
                    continue;
                };
                let (u, v) = (u.round(), v.round());
                if u < 0.0 || v < 0.0 || u >= f64::from(w) || v >= f64::from(h) {
                    continue;
                }
                let measured = f64::from(*view.depth.get(u as u32, v as u32));
                if measured <= 0.0 {
                    continue;
                }
                in_view += 1;
                if measured > xc.z * (1.0 + self.config.see_through_rel) {
                    through += 1;
                } else if (measured - xc.z).abs() < xc.z * self.config.see_support_rel {
                    seen += 1;
                }
            }
            if in_view < 10 {
                continue;
            }
            if 10 * through > 7 * in_view {
                plane.see_through_balance += 1;
                if plane.see_through_balance >= self.config.see_through_frames {
                    gone.push((id, plane.confirmed));
                }
            } else if 2 * seen > in_view {
                plane.see_through_balance = plane.see_through_balance.saturating_sub(1);
            }
        }
        gone.into_iter()
            .map(|(id, confirmed)| {
                self.remove(id);
                MapEvent::Removed { id, confirmed }
            })
            .collect()
    }

    /// Index voxels that may hold cells inside the view frustum (up to `see_max_depth_m`).
    fn frustum_voxels(&self, view: &DepthView) -> Option<Vec<Voxel>> {
        let k = view.intrinsics;
        let far = self.config.see_max_depth_m;
        let pose = &view.world_from_cam;
        let (w, h) = (f64::from(k.width), f64::from(k.height));
        let corners = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
            .map(|(u, v)| pose.transform_point(k.ray(u, v) * far));
        let (lo, hi) = corners
            .iter()
            .fold((pose.translation, pose.translation), |(lo, hi), c| {
                (lo.min(*c), hi.max(*c))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        let (a, b) = (self.voxel_of(lo), self.voxel_of(hi));
        let cam_from_world = pose.inverse();
        let half = self.config.index_voxel_m * 0.87; // half the voxel diagonal
        let mut out = Vec::new();
        for z in a.2..=b.2 {
            for y in a.1..=b.1 {
                for x in a.0..=b.0 {
                    let key = (x, y, z);
                    if !self.index.contains_key(&key) {
                        continue;
                    }
                    let centre = (DVec3::new(f64::from(x), f64::from(y), f64::from(z)) + 0.5)
                        * self.config.index_voxel_m;
                    let c = cam_from_world.transform_point(centre);
                    if c.z > -half && c.z < far + half {
                        out.push(key);
                    }
                }
            }
        }
        Some(out)
    }

    /// Takes a plane out of the map and the index.
    fn remove(&mut self, id: u64) {
        if self.floor_id == Some(id) {
            self.floor_id = None;
        }
        if let Some(p) = self.planes.remove(&id) {
            Self::unindex(&mut self.index, id, &p.voxels);
            self.confirmed_len -= usize::from(p.confirmed);
        }
    }

    fn same_plane(&self, a: &GlobalPlane, b: &GlobalPlane, depth_m: f64) -> bool {
        // Test the smaller plane's cells against the larger plane.
        let (small, large) = if a.extent.len() <= b.extent.len() {
            (a, b)
        } else {
            (b, a)
        };
        let samples: Vec<DVec3> = small
            .extent
            .sample(self.config.gate_samples)
            .map(|(c, _)| small.point_3d_of_cell(c))
            .collect();
        if samples.is_empty() {
            return false;
        }
        let g = self.test(large, small.plane.normal, &samples);
        let angle_gate = self.config.angle_gate_deg.to_radians()
            + 2.0
                * small
                    .normal_sigma_deg()
                    .max(large.normal_sigma_deg())
                    .to_radians();
        let offset_gate = self.config.offset_gate_m
            + self.config.offset_gate_per_m * depth_m
            + 2.0 * small.offset_sigma_m().max(large.offset_sigma_m());
        // Coplanar pieces that do not overlap but lie side by side: one wall seen in two parts.
        let adjacent = || {
            let r = self.config.merge_adjacent_radius_cells;
            r > 0
                && samples
                    .iter()
                    .filter(|p| large.extent.near(large.extent.cell_of(**p), r))
                    .count()
                    >= self.config.merge_min_cells
        };
        g.angle_rad < angle_gate
            && g.distance_m < offset_gate
            && (g.overlap >= self.config.min_overlap
                || g.near_samples >= self.config.merge_min_cells
                || adjacent())
    }

    fn create(&mut self, obs: &PlaneObservation) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        let moments = Moments::of(&obs.points, &obs.weights);
        let origin = obs.plane.project(moments.mean);
        let seen = Sighting {
            frame_id: obs.frame_id,
            timestamp_ns: obs.timestamp_ns,
        };
        self.planes.insert(
            id,
            GlobalPlane {
                id,
                plane: obs.plane,
                spread_m: 0.0,
                tilt_spread_rad: 0.0,
                weight: 0.0,
                observations: 0,
                certain_observations: 0,
                agreeing_observations: 0,
                votes: [0.0; NUM_CLASSES],
                colour: obs.colour,
                first_seen: seen,
                last_seen: seen,
                confirmed: false,
                first_camera: obs.camera,
                view_span_m: 0.0,
                depth_sum_m: 0.0,
                extent: Extent::new(
                    PlaneBasis::new(obs.plane.normal, origin),
                    self.config.cell_m,
                ),
                moments: Moments::default(),
                voxels: Vec::new(),
                last_frame: self.frames,
                see_through_balance: 0,
                up: obs.up,
            },
        );
        self.expiry.push_back((self.frames, id));
        id
    }

    /// Adds `hits` to a cell of `plane`'s extent (a new cell only while the extent is under the
    /// cap) and registers a new cell's voxel in the index.
    fn add_cell(
        index: &mut FxMap<Voxel, Vec<u64>>,
        config: &FusionConfig,
        plane: &mut GlobalPlane,
        cell: extent::Cell,
        hits: u32,
    ) {
        if plane.extent.len() >= config.max_cells_per_plane && plane.extent.hits(cell) == 0 {
            return;
        }
        if plane.extent.add(cell, hits) {
            let voxel = voxel_key(plane.extent.cell_centre(cell), config.index_voxel_m);
            if !plane.voxels.contains(&voxel) {
                plane.voxels.push(voxel);
                index.entry(voxel).or_default().push(plane.id);
            }
        }
    }

    /// Takes `id` out of the voxel lists it is registered in.
    fn unindex(index: &mut FxMap<Voxel, Vec<u64>>, id: u64, voxels: &[Voxel]) {
        for v in voxels {
            if let Some(list) = index.get_mut(v) {
                list.retain(|x| *x != id);
                if list.is_empty() {
                    index.remove(v);
                }
            }
        }
    }

    /// The Manhattan axis of the [`MANHATTAN_MAX_PLANES`] heaviest confirmed planes (so its cost,
    /// one eigen-decomposition per plane, stays bounded as the map grows): their weighted median
    /// azimuth ([`manhattan::median_axis`]; their mean was 0.70° off on the seed-1 room, which
    /// reconstruction gives no wall directions, the median 0.17°). They vote with their
    /// normals fitted without the Manhattan hold: a held normal would vote for the frame it was
    /// held to, and a wrong first estimate would never move.
    fn estimate_manhattan(&self) -> Option<DVec3> {
        let up = self.confirmed().find_map(|p| p.up)?;
        let mut heaviest: Vec<&GlobalPlane> = self
            .confirmed()
            .filter(|p| p.up.is_some_and(|u| u.dot(up) > 0.999))
            .collect();
        if heaviest.len() > MANHATTAN_MAX_PLANES {
            heaviest
                .select_nth_unstable_by(MANHATTAN_MAX_PLANES, |a, b| b.weight.total_cmp(&a.weight));
            heaviest.truncate(MANHATTAN_MAX_PLANES);
        }
        let gravity = self.config.gravity_snap_deg.to_radians();
        manhattan::median_axis(
            up,
            heaviest.iter().filter_map(|p| {
                let (fit, _) = p.moments.fit(p.plane.normal, Some((up, gravity)), None)?;
                Some((fit.normal, p.weight))
            }),
        )
    }

    fn absorb_observation(&mut self, id: u64, obs: &PlaneObservation) {
        let frames = self.frames;
        let Some(plane) = self.planes.get_mut(&id) else {
            return;
        };
        let certainty = if self.config.obs_sigma_weight_deg > 0.0 {
            1.0 / (1.0
                + (obs.normal_sigma_rad / self.config.obs_sigma_weight_deg.to_radians()).powi(2))
        } else {
            1.0
        };
        let m = Moments::of(&obs.points, &obs.weights).scaled(certainty);
        let n_points = obs.points.len() as f64 * certainty;
        blend_colour(&mut plane.colour, plane.weight, obs.colour, m.w);
        plane.moments.merge(&m);
        plane.weight += m.w;
        plane.votes[usize::from(obs.class.id() - 1)] += f64::from(obs.score) * n_points;
        plane.observations += 1;
        let certain = self.config.is_certain(obs);
        let agrees = plane.plane.normal.dot(obs.plane.normal).abs()
            >= self.config.confirm_agree_deg.to_radians().cos();
        plane.certain_observations += u32::from(certain);
        plane.agreeing_observations += u32::from(certain && agrees);
        plane.depth_sum_m += obs.median_depth_m;
        plane.last_seen = Sighting {
            frame_id: obs.frame_id,
            timestamp_ns: obs.timestamp_ns,
        };
        plane.last_frame = frames;
        plane.view_span_m = plane
            .view_span_m
            .max(plane.first_camera.distance(obs.camera));
        plane.up = obs.up.or(plane.up);
        Self::refit(plane, &self.config, self.manhattan);
        let mut last_cell = None;
        for p in &obs.points {
            let cell = plane.extent.cell_of(*p);
            if last_cell == Some(cell) {
                plane.extent.add(cell, 1);
                continue;
            }
            last_cell = Some(cell);
            Self::add_cell(&mut self.index, &self.config, plane, cell, 1);
        }
    }

    /// Refits the plane to its moments (gravity-constrained where its up is known, held to the
    /// Manhattan `axis` where one is known) and keeps the extent's basis close to it.
    fn refit(plane: &mut GlobalPlane, config: &FusionConfig, axis: Option<DVec3>) {
        let gravity = plane
            .up
            .filter(|_| config.gravity_snap_deg > 0.0)
            .map(|up| (up, config.gravity_snap_deg.to_radians()));
        // `axis` is only ever estimated when `manhattan_snap_deg` > 0.
        let manhattan = axis.map(|a| (a, config.manhattan_snap_deg.to_radians()));
        if let Some((fit, values)) = plane.moments.fit(plane.plane.normal, gravity, manhattan) {
            plane.plane = fit;
            plane.spread_m = values[0].max(0.0).sqrt();
            plane.tilt_spread_rad = (values[0].max(0.0) / values[1]).sqrt().atan();
        }
        // Cells live on the basis of the first sighting; once the fitted plane has turned away from
        // it, orthogonal projection would shrink the extent: move the cells onto a fresh basis.
        let basis = *plane.extent.basis();
        if basis.normal().dot(plane.plane.normal) < REBASE_COS {
            let origin = plane.plane.project(basis.origin);
            let mut fresh = Extent::new(
                PlaneBasis::new(plane.plane.normal, origin),
                plane.extent.cell_m(),
            );
            for (cell, hits) in plane.extent.cells() {
                let x = plane.point_3d_of_cell(cell);
                fresh.add(fresh.cell_of(x), hits);
            }
            plane.extent = fresh;
        }
    }

    /// Moves `gone` into `keep`; returns whether `gone` was confirmed.
    fn merge(&mut self, keep: u64, gone: u64) -> bool {
        let Some(g) = self.planes.remove(&gone) else {
            return false;
        };
        if self.floor_id == Some(gone) {
            self.floor_id = Some(keep);
        }
        Self::unindex(&mut self.index, gone, &g.voxels);
        let Some(k) = self.planes.get_mut(&keep) else {
            return g.confirmed;
        };
        blend_colour(&mut k.colour, k.weight, g.colour, g.weight);
        k.moments.merge(&g.moments);
        k.weight += g.weight;
        for (v, o) in k.votes.iter_mut().zip(g.votes) {
            *v += o;
        }
        k.observations += g.observations;
        k.certain_observations += g.certain_observations;
        k.agreeing_observations += g.agreeing_observations;
        k.depth_sum_m += g.depth_sum_m;
        if g.first_seen.frame_id < k.first_seen.frame_id {
            k.first_seen = g.first_seen;
        }
        if g.last_seen.frame_id > k.last_seen.frame_id {
            k.last_seen = g.last_seen;
        }
        k.last_frame = k.last_frame.max(g.last_frame);
        if k.confirmed && g.confirmed {
            self.confirmed_len -= 1;
        }
        k.confirmed |= g.confirmed;
        k.see_through_balance = k.see_through_balance.min(g.see_through_balance);
        k.view_span_m = k
            .view_span_m
            .max(g.view_span_m + k.first_camera.distance(g.first_camera));
        k.up = k.up.or(g.up);
        Self::refit(k, &self.config, self.manhattan);
        for (cell, hits) in g.extent.cells() {
            let c = k.extent.cell_of(g.extent.cell_centre(cell));
            Self::add_cell(&mut self.index, &self.config, k, c, hits);
        }
        g.confirmed
    }

    fn expire(&mut self, events: &mut Vec<MapEvent>) {
        let ttl = self.config.tentative_ttl_frames;
        while let Some(&(checked, id)) = self.expiry.front() {
            if checked + ttl > self.frames {
                break;
            }
            self.expiry.pop_front();
            let Some(p) = self.planes.get(&id) else {
                continue; // merged away
            };
            if p.confirmed {
                continue;
            }
            if p.last_frame + ttl > self.frames {
                // Seen since: check again one ttl after its last sighting.
                self.expiry.push_back((p.last_frame, id));
                continue;
            }
            if p.observations >= self.config.confirm_observations
                && p.last_frame + self.config.dormant_ttl_frames > self.frames
                && Self::unusual_orientation(&self.config, p, self.manhattan) == (false, false)
            {
                // Dormant (seen often, waiting for a view from elsewhere): check again one ttl
                // from now, which keeps the queue in order.
                self.expiry.push_back((self.frames, id));
                continue;
            }
            self.remove(id);
            events.push(MapEvent::Removed {
                id,
                confirmed: false,
            });
        }
    }
}

impl GlobalPlane {
    fn point_3d_of_cell(&self, c: extent::Cell) -> DVec3 {
        self.plane.project(self.extent.cell_centre(c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults, confirming after 3 sightings from cameras 0.3 m apart (the test sightings
    /// step 0.2 m per frame).
    fn config() -> FusionConfig {
        FusionConfig {
            confirm_observations: 3,
            confirm_view_span_m: 0.3,
            ..FusionConfig::default()
        }
    }

    /// An observation of the rectangle `origin + a·u + b·v`, a ∈ [0, w], b ∈ [0, h], on a grid of
    /// `step` metres, with the plane shifted by `shift` along its normal; seen from `depth` metres.
    fn rect_obs(
        frame_id: u64,
        normal: DVec3,
        origin: DVec3,
        size: (f64, f64),
        shift: f64,
        depth: f64,
    ) -> PlaneObservation {
        let b = PlaneBasis::new(normal, origin);
        let step = 0.03;
        let mut points = Vec::new();
        let (nu, nv) = ((size.0 / step) as usize, (size.1 / step) as usize);
        for j in 0..=nv {
            for i in 0..=nu {
                let p = b.to_3d(DVec2::new(i as f64 * step, j as f64 * step));
                points.push(p + normal * shift);
            }
        }
        let x0 = points[0];
        PlaneObservation {
            frame_id,
            timestamp_ns: frame_id as i64 * 33_333_333,
            plane: WorldPlane::new(normal, -normal.dot(x0)).unwrap(),
            class: PlaneClass::Wall,
            score: 0.9,
            colour: [100.0, 120.0, 140.0],
            weights: vec![1.0; points.len()],
            points,
            median_depth_m: depth,
            normal_sigma_rad: 0.0,
            camera: DVec3::new(frame_id as f64 * 0.2, 0.0, 1.0),
            up: None,
            wall_axis: None,
        }
    }

    fn wall(frame_id: u64, x0: f64, width: f64, shift: f64) -> PlaneObservation {
        // The wall y = 2 facing −y (towards a camera at the origin).
        rect_obs(
            frame_id,
            DVec3::NEG_Y,
            DVec3::new(x0, 2.0, 0.0),
            (width, 2.0),
            shift,
            2.0,
        )
    }

    #[test]
    fn moments_merge_equals_the_moments_of_all_points() {
        let pts: Vec<DVec3> = (0..20)
            .map(|i| DVec3::new(i as f64 * 0.1, (i * i % 7) as f64 * 0.2, 0.01 * i as f64))
            .collect();
        let w: Vec<f64> = (0..20).map(|i| 1.0 + (i % 3) as f64).collect();
        let all = Moments::of(&pts, &w);
        let mut parts = Moments::of(&pts[..8], &w[..8]);
        parts.merge(&Moments::of(&pts[8..], &w[8..]));
        assert!((all.w - parts.w).abs() < 1e-12);
        assert!((all.mean - parts.mean).length() < 1e-12);
        for i in 0..3 {
            for j in 0..3 {
                assert!((all.scatter[i][j] - parts.scatter[i][j]).abs() < 1e-9);
            }
        }
    }

    /// Sighting `frame_id` of a `size` rectangle from `origin` whose normal is `tilt_deg` off the
    /// wall normal −y towards +z, seen from 2 m.
    fn tilted_rect(
        frame_id: u64,
        tilt_deg: f64,
        origin: DVec3,
        size: (f64, f64),
    ) -> PlaneObservation {
        let t = tilt_deg.to_radians();
        let normal = DVec3::new(0.0, -t.cos(), t.sin());
        rect_obs(frame_id, normal, origin, size, 0.0, 2.0)
    }

    /// Sighting `frame_id` of a 3 m × 2 m plane through (0, 2, 0) whose normal is `tilt_deg` off
    /// the wall normal −y towards +z, with the world up known or not.
    fn tilted_obs(frame_id: u64, tilt_deg: f64, up: Option<DVec3>) -> PlaneObservation {
        let mut o = tilted_rect(frame_id, tilt_deg, DVec3::new(0.0, 2.0, 0.0), (3.0, 2.0));
        o.up = up;
        o
    }

    #[test]
    fn the_gravity_constrained_fit_holds_near_level_and_upright_normals_and_leaves_slanted_ones() {
        // Three sightings, with the world up +z known (snap 15°) or not.
        let fused = |tilt_deg: f64, up: Option<DVec3>| {
            let mut map = PlaneMap::new(config());
            for f in 0..3 {
                map.integrate(&[tilted_obs(f, tilt_deg, up)]);
            }
            let planes: Vec<&GlobalPlane> = map.planes().collect();
            assert_eq!(planes.len(), 1);
            planes[0].plane.normal
        };
        // 5° off upright: held upright, azimuth kept (−y).
        let n = fused(5.0, Some(DVec3::Z));
        assert!(n.z.abs() < 1e-9 && (n.y.abs() - 1.0).abs() < 1e-9, "{n}");
        // Without an up the fit keeps the tilt.
        let n = fused(5.0, None);
        assert!((n.z.abs() - 5f64.to_radians().sin()).abs() < 1e-6, "{n}");
        // 80° off upright is 10° off level: held level.
        let n = fused(80.0, Some(DVec3::Z));
        assert!((n.z.abs() - 1.0).abs() < 1e-9, "{n}");
        // 40° is neither: unchanged.
        let n = fused(40.0, Some(DVec3::Z));
        assert!((n.z.abs() - 40f64.to_radians().sin()).abs() < 1e-6, "{n}");
    }

    /// The first of `frames` sightings (`sighting(frame)`) on which a fresh map confirms a plane.
    fn confirmation_frame(
        frames: u64,
        mut sighting: impl FnMut(u64) -> PlaneObservation,
    ) -> Option<u64> {
        let mut map = PlaneMap::new(config());
        (0..frames).find(|&f| {
            map.integrate(&[sighting(f)])
                .events
                .iter()
                .any(|e| matches!(e, MapEvent::Added { .. }))
        })
    }

    /// The normal −y turned `turn_deg` in azimuth (towards +x) and tilted `tilt_deg` towards +z.
    fn turned(turn_deg: f64, tilt_deg: f64) -> DVec3 {
        let (t, s) = (turn_deg.to_radians(), tilt_deg.to_radians());
        DVec3::new(t.sin() * s.cos(), -t.cos() * s.cos(), s.sin())
    }

    /// A sighting of a 3 × 2 m plane through (0, 2, 0) with the world up +z and the stream's wall
    /// direction `axis` known.
    fn gravity_obs(frame_id: u64, normal: DVec3, axis: Option<DVec3>) -> PlaneObservation {
        let mut o = rect_obs(
            frame_id,
            normal,
            DVec3::new(0.0, 2.0, 0.0),
            (3.0, 2.0),
            0.0,
            2.0,
        );
        o.up = Some(DVec3::Z);
        o.wall_axis = axis;
        o
    }

    #[test]
    fn a_slanted_plane_needs_twice_the_evidence_where_gravity_is_known() {
        // Sightings 0.2 m apart (config: 3 sightings, 0.3 m): the frame of confirmation, if any.
        let confirmed_at = |tilt_deg: f64, up: Option<DVec3>| {
            confirmation_frame(8, |f| tilted_obs(f, tilt_deg, up))
        };
        assert_eq!(
            confirmed_at(0.0, Some(DVec3::Z)),
            Some(2),
            "upright: 3rd sighting"
        );
        assert_eq!(
            confirmed_at(40.0, None),
            Some(2),
            "no up known: 3rd sighting"
        );
        // Slanted with the up known: 6 sightings and 0.6 m.
        assert_eq!(confirmed_at(40.0, Some(DVec3::Z)), Some(5));
    }

    #[test]
    fn an_upright_plane_off_the_wall_directions_needs_twice_the_evidence() {
        // Sightings 0.2 m apart (config: 3 sightings, 0.3 m), the world up +z known: the frame of
        // confirmation of a wall turned `turn_deg` from −y, with the stream's wall direction +x.
        let confirmed_at = |turn_deg: f64, axis: Option<DVec3>| {
            confirmation_frame(8, |f| gravity_obs(f, turned(turn_deg, 0.0), axis))
        };
        assert_eq!(confirmed_at(5.0, Some(DVec3::X)), Some(2), "near the axes");
        assert_eq!(confirmed_at(30.0, None), Some(2), "no axes known");
        // 30° off the nearest wall direction (12° hold): 6 sightings and 0.6 m.
        assert_eq!(confirmed_at(30.0, Some(DVec3::X)), Some(5));
    }

    #[test]
    fn an_upright_plane_off_the_wall_directions_needs_more_sightings_but_not_more_travel() {
        // Cameras 0.1 m apart per frame (config: 3 sightings, 0.3 m), the world up +z known and
        // the wall direction +x: the frame of confirmation of a plane `tilt_deg` off upright and
        // `turn_deg` off −y in azimuth.
        let confirmed_at = |turn_deg: f64, tilt_deg: f64| {
            confirmation_frame(12, |f| {
                let mut o = gravity_obs(f, turned(turn_deg, tilt_deg), Some(DVec3::X));
                o.camera = DVec3::new(f as f64 * 0.1, 0.0, 1.0);
                o
            })
        };
        // On the wall directions: 3 sightings and 0.3 m, at the 4th.
        assert_eq!(confirmed_at(0.0, 0.0), Some(3));
        // 30° off them: 6 sightings, still 0.3 m.
        assert_eq!(confirmed_at(30.0, 0.0), Some(5));
        // 40° off upright: 6 sightings and 0.6 m.
        assert_eq!(confirmed_at(0.0, 40.0), Some(6));
    }

    #[test]
    fn only_certain_sightings_confirm_an_unusual_orientation() {
        // Every other sighting has a normal standard error above `found_max_sigma_deg` (8°): it
        // joins the plane the first one started but does not vouch for its orientation.
        let confirmed_at = |turn_deg: f64| {
            confirmation_frame(16, |f| {
                let mut o = gravity_obs(f, turned(turn_deg, 0.0), Some(DVec3::X));
                o.normal_sigma_rad = if f % 2 == 1 { 10f64.to_radians() } else { 0.0 };
                o
            })
        };
        // On the wall directions all three sightings count.
        assert_eq!(confirmed_at(5.0), Some(2));
        // 30° off them: the 6th certain sighting is frame 10.
        assert_eq!(confirmed_at(30.0), Some(10));
    }

    #[test]
    fn only_sightings_that_agree_confirm_an_unusual_orientation() {
        // A plane 30° off the wall directions; every other sighting is certain (σ 4°) but tilted
        // 12° off it, a small patch whose points still lie on the plane: it joins (the angle gate
        // widens by 2σ) but does not vouch for the orientation, as the chord that plane MVS
        // fits across a room corner is seen at a new angle from each view.
        let centre = PlaneBasis::new(turned(30.0, 0.0), DVec3::new(0.0, 2.0, 0.0))
            .to_3d(DVec2::new(1.5, 1.0));
        let confirmed_at = |agree_deg: f64| {
            let mut map = PlaneMap::new(FusionConfig {
                confirm_agree_deg: agree_deg,
                ..config()
            });
            (0..16u64).find(|&f| {
                let o = if f % 2 == 1 {
                    let mut o = rect_obs(f, turned(30.0, 12.0), centre, (0.2, 0.2), 0.0, 2.0);
                    o.up = Some(DVec3::Z);
                    o.wall_axis = Some(DVec3::X);
                    o.normal_sigma_rad = 4f64.to_radians();
                    o
                } else {
                    gravity_obs(f, turned(30.0, 0.0), Some(DVec3::X))
                };
                let out = map.integrate(&[o]);
                assert_eq!(map.planes().count(), 1, "frame {f}: the tilted patch joins");
                out.events
                    .iter()
                    .any(|e| matches!(e, MapEvent::Added { .. }))
            })
        };
        // Every certain sighting counts: the 6th is frame 5.
        assert_eq!(confirmed_at(90.0), Some(5));
        // Only the agreeing ones (10°): the 6th is frame 10.
        assert_eq!(confirmed_at(10.0), Some(10));
    }

    #[test]
    fn uncertain_sightings_on_an_axis_start_a_plane_that_needs_many_more_to_confirm() {
        // Every sighting has a normal standard error of 15° (beyond `found_max_sigma_deg`) but
        // the one of frame `certain`.
        let confirmed_at = |turn_deg: f64, certain: Option<u64>| {
            confirmation_frame(40, |f| {
                let mut o = gravity_obs(f, turned(turn_deg, 0.0), Some(DVec3::X));
                o.normal_sigma_rad = if Some(f) == certain {
                    0.0
                } else {
                    15f64.to_radians()
                };
                o
            })
        };
        // On the wall directions: `uncertain_found_factor` (8) × 3 sightings.
        assert_eq!(confirmed_at(0.0, None), Some(23));
        // Once one of them is certain, the usual three.
        assert_eq!(confirmed_at(0.0, Some(2)), Some(2));
        // 5° off the wall directions none may start a plane.
        assert_eq!(confirmed_at(5.0, None), None);
    }

    #[test]
    fn the_wall_directions_reconstruction_gives_hold_an_upright_plane() {
        // A wall 5° off −y in azimuth, three sightings, the world up +z known.
        let t = 5f64.to_radians();
        let normal = DVec3::new(t.sin(), -t.cos(), 0.0);
        let fused = |axis: Option<DVec3>| {
            let mut map = PlaneMap::new(config());
            for f in 0..3 {
                let mut o = rect_obs(f, normal, DVec3::new(0.0, 2.0, 0.0), (3.0, 2.0), 0.0, 2.0);
                o.up = Some(DVec3::Z);
                o.wall_axis = axis;
                map.integrate(&[o]);
            }
            let planes: Vec<&GlobalPlane> = map.planes().collect();
            assert_eq!(planes.len(), 1);
            planes[0].plane.normal
        };
        // Given +x as the stream's wall direction: held to its side axis −y.
        let n = fused(Some(DVec3::X));
        assert!(n.dot(DVec3::NEG_Y) > 1.0 - 1e-12, "{n}");
        // Without it (and no estimate of the map's own yet): the fit keeps its azimuth.
        let n = fused(None);
        assert!((n.dot(normal) - 1.0).abs() < 1e-9, "{n}");
    }

    #[test]
    fn the_upright_normal_is_the_horizontal_direction_of_least_variance() {
        // Scatter of a wall rotated 30° about +z (normal (cos 30°, sin 30°, 0) has variance 0.01),
        // seen with a TLS normal tilted 8° up: the constrained normal is the wall's own.
        let a = 30f64.to_radians();
        let (n, t) = (
            DVec3::new(a.cos(), a.sin(), 0.0),
            DVec3::new(-a.sin(), a.cos(), 0.0),
        );
        let mut c = [[0.0; 3]; 3];
        for (v, var) in [(n, 0.01), (t, 2.0), (DVec3::Z, 1.0)] {
            let v = v.to_array();
            for i in 0..3 {
                for j in 0..3 {
                    c[i][j] += var * v[i] * v[j];
                }
            }
        }
        let tilted = (n + DVec3::Z * 8f64.to_radians().tan()).normalize_or_zero();
        let got = snapped_normal(&c, tilted, DVec3::Z, 15f64.to_radians()).unwrap();
        assert!(got.dot(n).abs() > 1.0 - 1e-12, "{got}");
        assert!((quadratic_form(&c, got) - 0.01).abs() < 1e-12);
        // Within 15° of level: +z; neither level nor upright: none.
        let level = DVec3::new(0.1, 0.0, 1.0).normalize_or_zero();
        assert_eq!(
            snapped_normal(&c, level, DVec3::Z, 15f64.to_radians()),
            Some(DVec3::Z)
        );
        let slanted = DVec3::new(1.0, 0.0, 1.0).normalize_or_zero();
        assert_eq!(
            snapped_normal(&c, slanted, DVec3::Z, 15f64.to_radians()),
            None
        );
    }

    #[test]
    fn an_uncertain_sighting_never_starts_a_plane_but_joins_the_one_its_points_lie_on() {
        // A 3 m × 0.12 m stripe on the wall y = 2 whose normal is `tilt_deg` off across it (a thin
        // stripe does not fix its tilt), with a standard error of 20°: its points stay within
        // 6 cm of the wall.
        let stripe = |frame_id, tilt_deg| {
            let mut o = tilted_rect(frame_id, tilt_deg, DVec3::new(0.0, 2.0, 0.5), (3.0, 0.12));
            o.normal_sigma_rad = 20f64.to_radians();
            o
        };
        let turn_after_stripes = |config: FusionConfig, tilt_deg: f64| {
            let mut map = PlaneMap::new(config);
            map.integrate(&[stripe(0, tilt_deg)]);
            assert!(map.is_empty(), "an uncertain sighting started a plane");
            for f in 1..3 {
                map.integrate(&[tilted_obs(f, 0.0, None)]);
            }
            for f in 3..6 {
                map.integrate(&[stripe(f, tilt_deg)]);
            }
            let planes: Vec<&GlobalPlane> = map.planes().collect();
            assert_eq!(planes.len(), 1);
            (
                planes[0].observations,
                planes[0].plane.normal.dot(DVec3::NEG_Y).acos().to_degrees(),
            )
        };
        let widened = FusionConfig {
            obs_sigma_gate: 2.0,
            ..config()
        };
        // The gate is 10° + min(2 × 20°, 10°), so stripes 15° off join the wall; each weighs
        // 1 / (1 + (20/5)²) of a certain sighting's points, so the wall barely turns.
        let (observations, weighted) = turn_after_stripes(widened, 15.0);
        assert_eq!(observations, 5);
        let (_, unweighted) = turn_after_stripes(
            FusionConfig {
                obs_sigma_weight_deg: 0.0,
                ..widened
            },
            15.0,
        );
        assert!(
            weighted < 0.05 && unweighted > 10.0 * weighted,
            "turned {weighted}° weighted, {unweighted}° not"
        );
        // Without the widening they are too far off in angle and are dropped …
        let (observations, _) = turn_after_stripes(
            FusionConfig {
                obs_sigma_gate: 0.0,
                ..widened
            },
            15.0,
        );
        assert_eq!(observations, 2);
        // … and so are stripes 30° off, beyond the widening's cap, which joined when uncapped.
        assert_eq!(turn_after_stripes(widened, 30.0).0, 2);
        let uncapped = FusionConfig {
            obs_sigma_gate_max_deg: 90.0,
            ..widened
        };
        assert_eq!(turn_after_stripes(uncapped, 30.0).0, 5);
    }

    #[test]
    fn two_parts_of_one_wall_seen_apart_merge_once_side_by_side() {
        // The wall y = 2 seen first over x ∈ [0, 1.2], then over x ∈ [1.35, 2.35] (a 15 cm gap,
        // beyond the association's overlap radius of 10 cm; both reach into the index voxel
        // x ∈ [1, 1.5), which is how the merge finds them), 2 cm nearer; and a parallel face 15 cm
        // nearer, beyond the offset gate.
        let planes_after = |config: FusionConfig, shift: f64| {
            let mut map = PlaneMap::new(config);
            for f in 0..3 {
                map.integrate(&[wall(f, 0.0, 1.2, 0.0)]);
            }
            for f in 3..6 {
                map.integrate(&[wall(f, 1.35, 1.0, shift)]);
            }
            map.len()
        };
        assert_eq!(planes_after(config(), -0.02), 1);
        let apart = FusionConfig {
            merge_adjacent_radius_cells: 0,
            ..config()
        };
        assert_eq!(planes_after(apart, -0.02), 2);
        assert_eq!(planes_after(config(), -0.15), 2);
    }

    #[test]
    fn repeated_sightings_fuse_into_one_plane_confirmed_on_the_third() {
        let mut map = PlaneMap::new(config());
        let shifts = [0.01, -0.01, 0.005];
        let mut events = Vec::new();
        for (f, s) in shifts.iter().enumerate() {
            events.push(map.integrate(&[wall(f as u64, 0.0, 3.0, *s)]).events);
        }
        assert_eq!(map.len(), 1);
        assert!(events[0].is_empty() && events[1].is_empty());
        assert_eq!(events[2], vec![MapEvent::Added { id: 1 }]);
        let p = map.get(1).unwrap();
        assert!(p.confirmed);
        assert_eq!(p.observations, 3);
        assert!(p.plane.normal.dot(DVec3::NEG_Y) > 0.9999);
        // y = 2 + mean shift along −y: offset −(−2 − 0.005/3·…) within 1 cm of the true wall.
        assert!((p.plane.signed_distance(DVec3::new(1.0, 2.0, 1.0))).abs() < 0.01);
        let area = p.shape(map.config()).area_m2();
        assert!((area - 3.0 * 2.0).abs() < 0.5, "{area}");
        let events = map.integrate(&[wall(3, 0.5, 1.0, 0.0)]).events;
        assert_eq!(events, vec![MapEvent::Updated { id: 1 }]);
    }

    #[test]
    fn a_near_plane_confirms_with_less_camera_travel_than_a_far_one() {
        // Cameras 0.2 m apart per sighting; 3 sightings needed. Seen from 1 m the span needed is
        // min(0.6, 0.2 × 1) = 0.2 m (reached at the 3rd sighting, 0.4 m); from 4 m it is
        // min(0.6, 0.8) = 0.6 m (the 4th).
        let confirmed_at = |depth: f64| {
            let mut map = PlaneMap::new(FusionConfig {
                confirm_observations: 3,
                ..FusionConfig::default()
            });
            (0..8u64)
                .find(|&f| {
                    let mut o = wall(f, 0.0, 3.0, 0.0);
                    o.median_depth_m = depth;
                    map.integrate(&[o])
                        .events
                        .contains(&MapEvent::Added { id: 1 })
                })
                .map(|f| f + 1)
        };
        assert_eq!(confirmed_at(1.0), Some(3));
        assert_eq!(confirmed_at(4.0), Some(4));
    }

    #[test]
    fn parallel_surfaces_and_opposite_faces_stay_apart() {
        let mut map = PlaneMap::new(config());
        for f in 0..3 {
            let back_face = rect_obs(f, DVec3::Y, DVec3::new(0.0, 2.0, 0.0), (3.0, 2.0), 0.0, 2.0);
            map.integrate(&[wall(f, 0.0, 3.0, 0.0), wall(f, 0.0, 3.0, 0.25), back_face]);
        }
        assert_eq!(map.len(), 3);
        assert_eq!(map.confirmed().count(), 3);
        assert_eq!(map.confirmed_len(), 3);
    }

    #[test]
    fn far_sightings_tolerate_more_offset_than_near_ones() {
        let far = |f, shift| {
            let mut o = wall(f, 0.0, 3.0, shift);
            o.median_depth_m = 6.0;
            o
        };
        let mut map = PlaneMap::new(config());
        map.integrate(&[far(0, 0.0)]);
        map.integrate(&[far(1, 0.12)]);
        assert_eq!(map.len(), 1, "12 cm at 6 m is within the gate");
        let mut map = PlaneMap::new(config());
        map.integrate(&[wall(0, 0.0, 3.0, 0.0)]);
        map.integrate(&[wall(1, 0.0, 3.0, 0.12)]);
        assert_eq!(map.len(), 2, "12 cm at 2 m is not");
    }

    #[test]
    fn two_halves_that_meet_merge_into_the_older_plane() {
        let mut map = PlaneMap::new(config());
        for f in 0..3 {
            map.integrate(&[wall(f, 0.0, 1.5, 0.0)]);
        }
        for f in 3..6 {
            map.integrate(&[wall(f, 4.0, 1.5, 0.0)]);
        }
        assert_eq!(map.confirmed().count(), 2);
        // The middle part overlaps the right half and touches... no: it overlaps both halves.
        let out = map.integrate(&[wall(6, 1.2, 3.0, 0.0)]);
        assert!(
            out.events.contains(&MapEvent::Merged { from: 2, into: 1 }),
            "{:?}",
            out.events
        );
        assert_eq!(map.len(), 1);
        assert_eq!(map.confirmed_len(), 1, "two confirmed planes became one");
        let p = map.get(1).unwrap();
        assert_eq!(p.observations, 7);
        let area = p.shape(map.config()).area_m2();
        assert!((area - 5.5 * 2.0).abs() < 0.6, "{area}");
        // The index no longer knows the merged plane: a sighting of the right half goes to 1.
        map.integrate(&[wall(7, 4.5, 0.5, 0.0)]);
        assert_eq!(map.len(), 1);
    }

    #[test]
    fn planes_never_confirmed_expire_and_the_index_forgets_them() {
        let config = FusionConfig {
            tentative_ttl_frames: 5,
            ..config()
        };
        let mut map = PlaneMap::new(config);
        map.integrate(&[wall(0, 0.0, 1.0, 0.0)]);
        let mut removed = Vec::new();
        for _ in 1..10 {
            removed.extend(map.integrate(&[]).events);
        }
        assert_eq!(
            removed,
            vec![MapEvent::Removed {
                id: 1,
                confirmed: false
            }]
        );
        assert!(map.is_empty());
        assert!(map.index.is_empty());
    }

    #[test]
    fn a_plane_seen_often_from_one_spot_waits_for_a_view_from_elsewhere() {
        let config = FusionConfig {
            tentative_ttl_frames: 5,
            dormant_ttl_frames: 40,
            ..config()
        };
        // Sightings from one camera: never the view span, so never confirmed; `tilt_deg` tilts
        // the wall (world up +z known).
        let from = |frame: u64, camera: DVec3, tilt_deg: f64| PlaneObservation {
            camera,
            ..tilted_obs(frame, tilt_deg, Some(DVec3::Z))
        };
        let run_tilted = |sightings: u64, back_at: u64, tilt_deg: f64| {
            let mut map = PlaneMap::new(config);
            let mut events = Vec::new();
            for f in 0..sightings {
                events.extend(map.integrate(&[from(f, DVec3::ZERO, tilt_deg)]).events);
            }
            for _ in sightings..back_at {
                events.extend(map.integrate(&[]).events);
            }
            events.extend(map.integrate(&[from(back_at, DVec3::X, tilt_deg)]).events);
            (events, map.confirmed_len())
        };
        let run = |sightings: u64, back_at: u64| run_tilted(sightings, back_at, 0.0);
        // Three sightings (`confirm_observations`): dormant, confirmed by a view 1 m away 30
        // frames later.
        let (events, confirmed) = run(3, 33);
        assert_eq!(confirmed, 1, "{events:?}");
        assert!(!events.iter().any(|e| matches!(e, MapEvent::Removed { .. })));
        // … but not after the dormant ttl: removed, and the late view starts a new plane.
        let (events, confirmed) = run(3, 60);
        assert_eq!(confirmed, 0);
        assert!(events.contains(&MapEvent::Removed {
            id: 1,
            confirmed: false
        }));
        // Two sightings are not enough to wait: removed one ttl after the last.
        let (events, _) = run(2, 33);
        assert!(events.contains(&MapEvent::Removed {
            id: 1,
            confirmed: false
        }));
        // Nor is a slanted plane, whatever its sightings (far-wall MVS errors make such planes).
        let (events, confirmed) = run_tilted(6, 33, 40.0);
        assert_eq!(confirmed, 0);
        assert!(events.contains(&MapEvent::Removed {
            id: 1,
            confirmed: false
        }));
    }

    /// A confirmed 3 m × 2 m wall at y = 2 and a 64×48 camera at (1.5, 0, 1) looking along +y.
    fn wall_and_camera() -> (PlaneMap, crate::geometry::Pose, crate::geometry::Intrinsics) {
        let mut map = PlaneMap::new(config());
        for f in 0..3 {
            map.integrate(&[wall(f, 0.0, 3.0, 0.0)]);
        }
        assert_eq!(map.confirmed().count(), 1);
        let rotation = glam::DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y);
        let pose = crate::geometry::Pose::new(rotation, DVec3::new(1.5, 0.0, 1.0)).unwrap();
        let k = crate::geometry::Intrinsics::new(40.0, 40.0, 31.5, 23.5, 64, 48).unwrap();
        (map, pose, k)
    }

    #[test]
    fn a_plane_that_views_keep_seeing_through_is_removed_and_seen_or_occluded_ones_stay() {
        for (measured, removed) in [(3.0f32, true), (2.0, false), (1.0, false)] {
            let (mut map, pose, k) = wall_and_camera();
            let depth = crate::raster::Raster::filled(64, 48, measured);
            let view = DepthView {
                world_from_cam: &pose,
                intrinsics: &k,
                depth: &depth,
            };
            let mut events = Vec::new();
            for _ in 0..6 {
                events.extend(map.check_visibility(&view));
            }
            let expected = if removed {
                vec![MapEvent::Removed {
                    id: 1,
                    confirmed: true,
                }]
            } else {
                vec![]
            };
            assert_eq!(events, expected, "measured depth {measured} m");
            assert_eq!(map.is_empty(), removed);
            assert_eq!(map.index.is_empty(), removed);
            assert_eq!(map.confirmed_len(), usize::from(!removed));
        }
    }

    #[test]
    fn seeing_a_plane_again_cancels_earlier_see_through_evidence() {
        let (mut map, pose, k) = wall_and_camera();
        let through = crate::raster::Raster::filled(64, 48, 3.0f32);
        let agree = crate::raster::Raster::filled(64, 48, 2.0f32);
        for i in 0..12 {
            let depth = if i % 2 == 0 { &through } else { &agree };
            let events = map.check_visibility(&DepthView {
                world_from_cam: &pose,
                intrinsics: &k,
                depth,
            });
            assert!(events.is_empty());
        }
        assert_eq!(map.len(), 1);
    }

    #[test]
    fn a_turning_plane_moves_its_extent_to_a_fresh_basis_and_keeps_its_area() {
        let mut map = PlaneMap::new(config());
        // Sightings of one 2 m × 2 m patch whose normal turns 3° per frame about z (well within the
        // angle gate each time): after a few frames the fit is > 5° off the first basis.
        for f in 0..6u64 {
            let a = (3.0 * f as f64).to_radians();
            let n = DVec3::new(a.sin(), -a.cos(), 0.0);
            let along = DVec3::new(a.cos(), a.sin(), 0.0);
            let mut o = wall(f, 0.0, 2.0, 0.0);
            o.points = (0..=66)
                .flat_map(|j| (0..=66).map(move |i| (i, j)))
                .map(|(i, j)| {
                    DVec3::new(0.0, 2.0, 0.0)
                        + along * (i as f64 * 0.03)
                        + DVec3::Z * (j as f64 * 0.03)
                })
                .collect();
            o.weights = vec![1.0; o.points.len()];
            o.plane = WorldPlane::new(n, -n.dot(DVec3::new(0.0, 2.0, 0.0))).unwrap();
            map.integrate(&[o]);
        }
        assert_eq!(map.len(), 1);
        let p = map.get(1).unwrap();
        assert!(p.extent.basis().normal().dot(p.plane.normal) > REBASE_COS);
        let area = p.shape(map.config()).area_m2();
        assert!((area - 4.0).abs() < 0.8, "{area}");
    }

    #[test]
    fn a_level_plane_voted_floor_above_the_maps_floor_is_classed_by_its_height() {
        let mut map = PlaneMap::new(config());
        let level = |f: u64, z: f64, size: (f64, f64)| {
            let mut o = rect_obs(f, DVec3::Z, DVec3::new(0.0, 0.0, z), size, 0.0, 2.0);
            o.class = PlaneClass::Floor;
            o.up = Some(DVec3::Z);
            o
        };
        for f in 0..3 {
            map.integrate(&[
                level(f, 0.0, (4.0, 4.0)),
                level(f, 1.1, (1.0, 0.6)),
                level(f, 0.45, (1.0, 0.3)),
            ]);
        }
        let class_at = |z: f64| {
            let p = map
                .confirmed()
                .find(|p| (p.plane.signed_distance(DVec3::new(0.1, 0.1, z))).abs() < 0.01);
            p.map(|p| (map.class_of(p), map.snapshot(p).record.class))
        };
        // Every plane voted floor; the largest is the map's floor, the others are classed by
        // their heights above it (a 0.3 m² seat is a chair's).
        assert_eq!(class_at(0.0), Some((PlaneClass::Floor, PlaneClass::Floor)));
        assert_eq!(
            class_at(1.1),
            Some((PlaneClass::Cabinet, PlaneClass::Cabinet))
        );
        assert_eq!(class_at(0.45), Some((PlaneClass::Chair, PlaneClass::Chair)));
        assert!(map.planes().all(|p| p.voted_class() == PlaneClass::Floor));
    }

    #[test]
    fn snapshot_has_polygon_mesh_and_voted_class() {
        let mut map = PlaneMap::new(config());
        for f in 0..3 {
            let mut o = wall(f, 0.0, 2.0, 0.0);
            if f == 2 {
                o.class = PlaneClass::Door;
            }
            map.integrate(&[o]);
        }
        let s = map.snapshot(map.get(1).unwrap());
        assert_eq!(s.record.class, PlaneClass::Wall);
        assert_eq!(s.record.polygons.len(), 1);
        assert_eq!(s.record.polygons[0].outer.len(), 4);
        for v in &s.record.polygons[0].outer {
            assert!((v[1] - 2.0).abs() < 1e-6, "vertex on the plane: {v:?}");
        }
        assert!(!s.mesh.triangles.is_empty());
        // Triangles face the normal's side (−y).
        let [a, b, c] =
            s.mesh.triangles[0].map(|i| glam::Vec3::from_array(s.mesh.vertices[i as usize]));
        assert!((b - a).cross(c - a).dot(glam::Vec3::NEG_Y) > 0.0);
    }
}
