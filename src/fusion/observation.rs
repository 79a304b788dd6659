//! One frame's reconstructed planes as world-frame observations for the map: the plane oriented
//! towards the camera, and the 3D points where its mask's pixels meet it (the evidence of extent).

use super::{Moments, quadratic_form};
use crate::classes::PlaneClass;
use crate::frame::PosedFrame;
use crate::geometry::WorldPlane;
use crate::geometry::plane::{depth_from_plane_ray, symmetric_eigen3};
use crate::raster::DepthMap;
use crate::reconstruct::Reconstruction;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// |cos| within which a normal counts as held to the world up (level) or to its horizontal plane
/// (upright) by reconstruction, which sets such normals exactly.
const HELD_TOLERANCE: f64 = 1e-6;

/// What turns a reconstructed plane into an observation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserveConfig {
    /// Mask pixels farther than this are not used (stereo depth error grows with depth²), m.
    /// By default 7: once uncertain sightings could no longer confirm unusual orientations and
    /// depth floored the normal standard error, four 300-frame rooms gave map precision / recall /
    /// F-score 0.958 / 0.503 / 0.789 at 6 and 1.000 / 0.533 / 0.811 at 7 (seed 7's far wall and
    /// its door come within 5 cm: 4.5 and 4.8 cm, from 6.5 and 6.3); 8 gave the same as 7.
    /// Before those rules 8 measured worse than 6 (planes reaching out of the room), and
    /// precision / recall / F-score were 0.851 / 0.361 / 0.660 at 5, 0.687 /
    /// 0.390 / 0.683 at 5.5 and 0.760 / 0.420 / 0.699 at 6 (seed-7 recall 0.18 → 0.41: its walls
    /// lie at 4.9–6 m; the false planes: a far wall 17° off the wall directions, a wall 9 cm off);
    /// with upright planes off the wall directions needing twice the evidence
    /// (`FusionConfig::confirm_slanted_factor`), 0.875 / 0.361 / 0.665 at 5 and 0.833 / 0.420 /
    /// 0.714 at 6.
    pub max_depth_m: f64,
    /// Mask pixels whose ray meets the plane at less than this angle are not used (at grazing
    /// incidence a small normal error moves the point far), degrees.
    pub min_incidence_deg: f64,
    /// Observations with fewer usable points are dropped.
    pub min_points: usize,
    /// A mask pixel is used only where the plane's depth agrees with the pixel-planar MVS depth
    /// within this relative difference: the extent grows only where the frame's own depth supports
    /// the plane. By default 0.05; on four 300-frame rooms (seeds 5 / 1 / 3 / 7, 2026-12-22) map
    /// recall 0.611 / 0.545 / 0.500 / 0.706 and F-score 0.838 / 0.840 / 0.809 / 0.861; at 0.10
    /// recall 0.500 / 0.545 / 0.500 / 0.706, F-score 0.691 / 0.835 / 0.749 / 0.862; at 0.20 recall
    /// 0.500 / 0.545 / 0.500 / 0.353, F-score 0.667 / 0.831 / 0.826 / 0.678 (blank walls placed by
    /// their floor line gain support there, but recall does not).
    pub support_rel: f64,
    /// A point's weight is its plane's score over depth to this power (depth floored at 0.5 m):
    /// stereo depth error grows with depth², so near views fix a plane best. By default 3. On four
    /// 300-frame rooms, map precision / recall / F-score at 2: 0.879 / 0.489 / 0.771; at 3: 0.908 /
    /// 0.489 / 0.787; at 4 (inverse variance of independent points): 0.908 / 0.489 / 0.781. An
    /// integer: `powi` per point (`powf` made fusion in `eval --stage map` on seed 1 2.74 ms per
    /// frame against 2.02–2.26 ms, single runs).
    pub depth_weight_exponent: i32,
    /// The depth scatter behind an observation's normal standard error is at least this fraction
    /// of its median depth. The frame's MVS errors are correlated across a region, so the scatter
    /// about the plane understates them; on a thin strip (seed 1's striped wallpaper splits into
    /// regions a few pixels wide) that made azimuths 25° off look certain. By default 0.005. On
    /// four 300-frame rooms, map precision / recall / F-score at 0: 0.908 / 0.489 / 0.787; at
    /// 0.005: 0.958 / 0.489 / 0.788; at 0.0075: 0.929 / 0.489 / 0.761; at 0.01: 0.929 / 0.489 /
    /// 0.760 (seed 1's F-score 0.83 → 0.71 beyond 0.005, a seed-7 false plane returns).
    pub min_depth_scatter_rel: f64,
}

impl Default for ObserveConfig {
    fn default() -> Self {
        Self {
            max_depth_m: 7.0,
            min_incidence_deg: 12.0,
            min_points: 20,
            support_rel: 0.05,
            depth_weight_exponent: 3,
            min_depth_scatter_rel: 0.005,
        }
    }
}

/// A plane seen in one frame, in world coordinates.
#[derive(Debug, Clone)]
pub struct PlaneObservation {
    /// Frame id.
    pub frame_id: u64,
    /// Frame capture time, ns.
    pub timestamp_ns: i64,
    /// The plane, normal towards the camera.
    pub plane: WorldPlane,
    /// Semantic class from reconstruction.
    pub class: PlaneClass,
    /// Reconstruction score.
    pub score: f32,
    /// Mean colour of its pixels (0–255).
    pub colour: [f32; 3],
    /// World points on the plane, one per usable mask pixel (detector grid).
    pub points: Vec<DVec3>,
    /// Per-point weight: score / depth^`depth_weight_exponent` (depth error of stereo grows with
    /// depth²).
    pub weights: Vec<f64>,
    /// Median depth of its points, m (gates scale with it: far planes tolerate more).
    pub median_depth_m: f64,
    /// Standard error of the plane's normal from this one view, radians: the RMS of the frame's own
    /// MVS depth about the plane (perpendicular to it; at least
    /// `ObserveConfig::min_depth_scatter_rel` of the median depth), over the points' spread along their
    /// narrowest in-plane direction. A thin stripe cannot fix its tilt across itself; the per-pixel
    /// errors of MVS are correlated, so this is not divided by √n.
    pub normal_sigma_rad: f64,
    /// Camera centre of the frame, world.
    pub camera: DVec3,
    /// World up (unit) as the frame's reconstruction knew it, `None` where unknown.
    pub up: Option<DVec3>,
    /// The stream's dominant wall direction as the frame's reconstruction knew it.
    pub wall_axis: Option<DVec3>,
}

/// The observations of one frame's reconstruction; `pixel_depth` is the frame's pixel-planar MVS
/// depth (full resolution), which must support each point.
pub fn observe(
    frame: &PosedFrame,
    rec: &Reconstruction,
    pixel_depth: &DepthMap,
    config: &ObserveConfig,
) -> Vec<PlaneObservation> {
    let k = frame.intrinsics.downscaled(rec.scale.max(1));
    let pose = &frame.world_from_cam;
    let camera = pose.translation;
    let min_sin = config.min_incidence_deg.to_radians().sin();
    let (iw, ih) = frame.size();
    let mut out = Vec::new();
    for p in &rec.planes {
        let Some(world) = p.world else { continue };
        let Some((n_cam, _)) = p.plane.normal_offset() else {
            continue;
        };
        let (gw, gh) = p.mask.size();
        let mut points = Vec::new();
        let mut weights = Vec::new();
        let mut depths = Vec::new();
        let mut residual_sq = 0.0;
        let mut colour = DVec3::ZERO;
        for y in 0..gh {
            for x in 0..gw {
                if !*p.mask.get(x, y) {
                    continue;
                }
                let ray = k.ray(f64::from(x), f64::from(y));
                let Some(d) = depth_from_plane_ray(p.plane.p, ray) else {
                    continue;
                };
                if d > config.max_depth_m || n_cam.dot(ray).abs() / ray.length() < min_sin {
                    continue;
                }
                let (px, py) = (
                    (x * rec.scale).min(iw.saturating_sub(1)),
                    (y * rec.scale).min(ih.saturating_sub(1)),
                );
                let measured = pixel_depth.get(
                    px.min(pixel_depth.width().saturating_sub(1)),
                    py.min(pixel_depth.height().saturating_sub(1)),
                );
                let residual = f64::from(*measured) - d;
                if residual.abs() > config.support_rel * d {
                    continue;
                }
                residual_sq += (residual * n_cam.dot(ray) / ray.length()).powi(2);
                points.push(pose.transform_point(ray * d));
                weights.push(f64::from(p.score) / d.max(0.5).powi(config.depth_weight_exponent));
                depths.push(d);
                let c = frame.rgb.get_pixel(px, py);
                colour += DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
            }
        }
        if points.len() < config.min_points.max(3) {
            continue;
        }
        let mid = depths.len() / 2;
        let median_depth_m = *depths.select_nth_unstable_by(mid, f64::total_cmp).1;
        // Orient the normal towards the camera: both faces of a thin object stay distinct planes.
        let towards_camera = camera - points[0];
        colour /= points.len() as f64;
        let normal_sigma_rad = normal_sigma(
            &points,
            world.normal,
            rec.world_up,
            (residual_sq / points.len() as f64)
                .sqrt()
                .max(config.min_depth_scatter_rel * median_depth_m),
        );
        out.push(PlaneObservation {
            frame_id: frame.id,
            timestamp_ns: frame.timestamp_ns,
            plane: world.oriented_like(towards_camera),
            class: p.class,
            score: p.score,
            colour: colour.as_vec3().to_array(),
            points,
            weights,
            median_depth_m,
            normal_sigma_rad,
            camera,
            up: rec.world_up,
            wall_axis: rec.wall_axis,
        });
    }
    out
}

/// The normal's standard error, radians, of a plane through `points` (normal `normal`) when the
/// depth behind it scatters by `rms_m` perpendicular to it: `atan(rms / σ)`, with σ the points'
/// spread along the direction in which a tilt is free. That is the narrowest in-plane direction,
/// or, where reconstruction held the normal to the world `up`, the horizontal in-plane direction
/// for an upright plane (only its azimuth is free) and none for a level one (0).
fn normal_sigma(points: &[DVec3], normal: DVec3, up: Option<DVec3>, rms_m: f64) -> f64 {
    let moments = Moments::of(points, &vec![1.0; points.len()]);
    if moments.w <= 0.0 {
        return 0.0;
    }
    let covariance = moments.covariance();
    let free_spread_sq = match up.map(|u| u.dot(normal).abs()) {
        Some(c) if c > 1.0 - HELD_TOLERANCE => return 0.0,
        Some(c) if c < HELD_TOLERANCE => {
            let Some(h) = up.and_then(|u| u.cross(normal).try_normalize()) else {
                return 0.0;
            };
            quadratic_form(&covariance, h)
        }
        // Points lie on the plane: eigenvalue 0 is across it, 1 the narrowest in-plane one.
        _ => symmetric_eigen3(covariance).0[1],
    };
    rms_m.atan2(free_spread_sq.max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{CamPlane, Intrinsics, Pose};
    use crate::raster::Raster;
    use crate::reconstruct::ReconstructedPlane;

    /// A 64×48 frame (identity pose) whose left half sees a fronto-parallel plane at 4 m and whose
    /// right half one at 0.3 m, both reconstructed with score 0.8 and supported by the MVS depth.
    fn two_planes() -> (PosedFrame, Reconstruction, DepthMap) {
        let k = Intrinsics::new(50.0, 50.0, 31.5, 23.5, 64, 48).unwrap();
        let frame =
            PosedFrame::new(0, 0, image::RgbImage::new(64, 48), None, k, Pose::IDENTITY).unwrap();
        let depth = Raster::from_fn(64, 48, |x, _| if x < 32 { 4.0 } else { 0.3 });
        let plane = |z: f64, left: bool| {
            let plane = CamPlane::fronto_parallel(z);
            ReconstructedPlane {
                class: PlaneClass::Wall,
                score: 0.8,
                plane,
                world: plane.to_world(&Pose::IDENTITY),
                mask: Raster::from_fn(64, 48, |x, _| (x < 32) == left),
                residual: 0.0,
            }
        };
        let rec = Reconstruction {
            planes: vec![plane(4.0, true), plane(0.3, false)],
            scale: 1,
            depth: depth.clone(),
            rejected_nonplanar: 0,
            world_up: None,
            wall_axis: None,
        };
        (frame, rec, depth)
    }

    #[test]
    fn point_weights_fall_with_depth_to_the_configured_power() {
        let (frame, rec, depth) = two_planes();
        let config = ObserveConfig::default();
        let obs = observe(&frame, &rec, &depth, &config);
        assert_eq!(obs.len(), 2);
        // Score over depth³ (0.8 / 64), the near plane's depth floored at 0.5 m (0.8 / 0.125).
        for (o, weight) in obs.iter().zip([0.8 / 64.0, 0.8 / 0.125]) {
            assert_eq!(o.points.len(), 32 * 48);
            assert!(
                o.weights.iter().all(|w| (w - weight).abs() < 1e-6),
                "{:?}",
                &o.weights[..3]
            );
        }
        let squared = ObserveConfig {
            depth_weight_exponent: 2,
            ..config
        };
        let far = &observe(&frame, &rec, &depth, &squared)[0];
        assert!((far.weights[0] - 0.8 / 16.0).abs() < 1e-6);
    }

    #[test]
    fn a_smooth_region_still_claims_no_sharper_normal_than_the_depth_scatter_floor_allows() {
        let (frame, rec, depth) = two_planes();
        // The far half: 32 columns 0.08 m apart at 4 m, its narrowest in-plane direction; the MVS
        // depth lies exactly on the plane, so only the floor (0.5 % of 4 m) is left.
        let sd_x = 0.08 * ((32.0f64 * 32.0 - 1.0) / 12.0).sqrt();
        let far = &observe(&frame, &rec, &depth, &ObserveConfig::default())[0];
        let expected = (0.005f64 * 4.0).atan2(sd_x);
        assert!((far.normal_sigma_rad - expected).abs() < 1e-6, "{far:?}");
        let unfloored = ObserveConfig {
            min_depth_scatter_rel: 0.0,
            ..ObserveConfig::default()
        };
        assert!(observe(&frame, &rec, &depth, &unfloored)[0].normal_sigma_rad < 1e-9);
    }

    /// Points on the plane z = 0 at x ∈ {0, 0.1, …, 1}, y ∈ {0, 0.05, 0.1}.
    fn stripe() -> Vec<DVec3> {
        (0..=10)
            .flat_map(|i| (0..3).map(move |j| DVec3::new(0.1 * i as f64, 0.05 * j as f64, 0.0)))
            .collect()
    }

    #[test]
    fn the_normal_sigma_is_the_depth_scatter_over_the_spread_where_a_tilt_is_free() {
        // Across the stripe (y) the variance is (0 + 0.05² + 0.1²)/3 − 0.05² = 0.05²·2/3.
        let sd_y = 0.05 * (2.0f64 / 3.0).sqrt();
        let free = normal_sigma(&stripe(), DVec3::Z, None, 0.01);
        assert!((free - (0.01 / sd_y).atan()).abs() < 1e-9, "{free}");
        // Held level by reconstruction: nothing is free.
        assert_eq!(normal_sigma(&stripe(), DVec3::Z, Some(DVec3::Z), 0.01), 0.0);
        // The same points as an upright plane (up +y): only the azimuth is free, and the
        // horizontal in-plane direction is x, along which the stripe is long.
        let sd_x = (((0..=10)
            .map(|i| (0.1 * i as f64 - 0.5).powi(2))
            .sum::<f64>())
            / 11.0)
            .sqrt();
        let upright = normal_sigma(&stripe(), DVec3::Z, Some(DVec3::Y), 0.01);
        assert!((upright - (0.01 / sd_x).atan()).abs() < 1e-9, "{upright}");
        assert!(upright < free / 4.0);
    }
}
