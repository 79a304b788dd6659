//! The world's up direction when the data does not say: estimated from the camera trajectory.
//!
//! People hold phones, tablets and head-mounted displays roughly upright, so the camera's up axis
//! (`−y` in OpenCV axes) averaged over a stream points along gravity, with the pitch of the views
//! mostly cancelling as they look around. World frames of posed video are in practice gravity-aligned
//! along one axis (HoloLens and ARKit: +y, ScanNet and our synthetic rooms: +z), so a mean within
//! [`AXIS_SNAP_DEG`] of a world axis is taken to be that axis exactly; otherwise the mean itself is
//! used. Measured: on the HoloLens sample the mean camera up is 20° from +y (the wearer looks down;
//! single frames 5–35° off), on the synthetic rooms within 5° of +z (single frames up to 22° off).
//!
//! A stream that looks down for a while (`synth_room1`: 40° for its first second, a mean 30.4° off
//! +z over its 60 frames) pulls the mean beyond the snap, and the mean itself, 40° off, was taken
//! for up. People pitch a camera far more than they roll it, though, so its right axis (`x`) stays
//! nearly level whatever the pitch: a world axis within [`ROLL_AXIS_DEG`] of every camera's
//! horizontal plane (the mean of `|axis · x|`) that is also within [`ROLL_SNAP_DEG`] of the mean up
//! is taken instead. The same assumption as the snap, a gravity-aligned world, reaches further: a
//! world frame truly tilted by 30–50° (one camera's frame, say) whose cameras barely turn would be
//! snapped to the wrong axis (`ReconstructConfig::world_up` gives the up where the data knows it).

use super::Pose;
use glam::DVec3;

/// A mean camera-up direction within this angle of a world axis is snapped to it, degrees.
pub const AXIS_SNAP_DEG: f64 = 30.0;
/// Below this length of the mean of unit up vectors the cameras disagree too much (rolled, upside
/// down) for the mean to mean anything.
const MIN_AGREEMENT: f64 = 0.5;
/// Beyond [`AXIS_SNAP_DEG`], a world axis whose mean angle to the cameras' right axes is within this
/// many degrees of 90° (little roll about it) …
pub const ROLL_AXIS_DEG: f64 = 8.0;
/// … and within this many degrees of the mean camera up is the up.
pub const ROLL_SNAP_DEG: f64 = 50.0;

/// Running estimate of the world's up direction from the poses of a stream.
#[derive(Debug, Clone, Default)]
pub struct UpEstimator {
    sum: DVec3,
    /// Per world axis (x, y, z): the sum of `|axis · right|` over the cameras' unit right axes.
    roll_sum: DVec3,
    frames: usize,
}

impl UpEstimator {
    /// An estimator that has seen no frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one camera pose; non-finite poses are ignored.
    pub fn observe(&mut self, world_from_cam: &Pose) {
        let up = -world_from_cam.rotation.y_axis;
        let right = world_from_cam.rotation.x_axis;
        if let (Some(up), Some(right)) = (up.try_normalize(), right.try_normalize()) {
            self.sum += up;
            self.roll_sum += right.abs();
            self.frames += 1;
        }
    }

    /// Frames observed.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The estimated world up (unit), snapped to a world axis when within [`AXIS_SNAP_DEG`], or when
    /// within [`ROLL_SNAP_DEG`] and the cameras' right axes stay level on it (see the module docs);
    /// `None` before any frame or when the cameras' up vectors disagree.
    pub fn up(&self) -> Option<DVec3> {
        if self.frames == 0 {
            return None;
        }
        let mean = self.sum / self.frames as f64;
        if mean.length() < MIN_AGREEMENT {
            return None;
        }
        let mean = mean.try_normalize()?;
        if let Some(axis) = nearest_axis(mean, AXIS_SNAP_DEG, |_| true) {
            return Some(axis);
        }
        let level_right = self.roll_sum / self.frames as f64;
        let roll_held = nearest_axis(mean, ROLL_SNAP_DEG, |a| {
            a.dot(level_right) <= ROLL_AXIS_DEG.to_radians().sin()
        });
        Some(roll_held.unwrap_or(mean))
    }
}

/// The signed world axis nearest the unit `mean` among those `admit` lets in, where it lies within
/// `within_deg` of it.
fn nearest_axis(mean: DVec3, within_deg: f64, admit: impl Fn(DVec3) -> bool) -> Option<DVec3> {
    [DVec3::X, DVec3::Y, DVec3::Z]
        .into_iter()
        .filter(|a| admit(*a))
        .map(|a| a * mean.dot(a).signum())
        .max_by(|a, b| a.dot(mean).total_cmp(&b.dot(mean)))
        .filter(|a| a.dot(mean) >= within_deg.to_radians().cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    /// A camera looking along +x of a z-up world, pitched down by `pitch` and turned by `yaw`.
    fn upright_camera(yaw: f64, pitch: f64) -> Pose {
        // Camera axes in the world: x right, y down, z forward.
        let forward = DVec3::new(
            yaw.cos() * pitch.cos(),
            yaw.sin() * pitch.cos(),
            -pitch.sin(),
        );
        let right = forward.cross(DVec3::Z).normalize_or_zero();
        let down = forward.cross(right);
        Pose {
            rotation: DMat3::from_cols(right, down, forward),
            translation: DVec3::ZERO,
        }
    }

    #[test]
    fn upright_cameras_give_the_world_axis() {
        let mut e = UpEstimator::new();
        assert_eq!(e.up(), None);
        // One camera pitched down 25°: its up is 25° from +z, within the snap.
        e.observe(&upright_camera(0.3, 25f64.to_radians()));
        let first = -upright_camera(0.3, 25f64.to_radians()).rotation.y_axis;
        assert!((first.dot(DVec3::Z) - 25f64.to_radians().cos()).abs() < 1e-9);
        assert_eq!(e.up(), Some(DVec3::Z));
        for k in 0..12 {
            e.observe(&upright_camera(0.5 * k as f64, 15f64.to_radians()));
        }
        assert_eq!(e.up(), Some(DVec3::Z));
        assert_eq!(e.frames(), 13);
    }

    #[test]
    fn a_y_up_world_snaps_to_y_and_an_oblique_one_keeps_the_mean() {
        // The same cameras in a y-up world (HoloLens / ARKit convention).
        let to_y_up = DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y);
        let mut e = UpEstimator::new();
        for k in 0..8 {
            let c = upright_camera(0.7 * k as f64, 20f64.to_radians());
            e.observe(&Pose {
                rotation: to_y_up * c.rotation,
                translation: DVec3::ZERO,
            });
        }
        assert_eq!(e.up(), Some(DVec3::Y));
        // A world tilted 45° about x: the mean is kept, not snapped.
        let tilt = DMat3::from_rotation_x(45f64.to_radians());
        let mut e = UpEstimator::new();
        e.observe(&Pose {
            rotation: tilt * upright_camera(0.0, 0.0).rotation,
            translation: DVec3::ZERO,
        });
        let up = e.up().unwrap();
        assert!((up - tilt * DVec3::Z).length() < 1e-9, "{up:?}");
    }

    #[test]
    fn cameras_looking_down_beyond_the_snap_keep_the_axis_their_right_axes_stay_level_on() {
        // 40° down, yawing a little (`synth_room1`'s first second): the mean up is 40° off +z,
        // beyond the 30° snap, but every right axis is level.
        let mut e = UpEstimator::new();
        for k in 0..10 {
            e.observe(&upright_camera(0.02 * k as f64, 40f64.to_radians()));
        }
        assert_eq!(e.up(), Some(DVec3::Z));
        // Rolled 20° about the viewing direction as well: the right axes leave the level plane,
        // so the mean is kept.
        let rolled = |c: Pose| Pose {
            rotation: c.rotation * glam::DMat3::from_rotation_z(20f64.to_radians()),
            translation: DVec3::ZERO,
        };
        let mut e = UpEstimator::new();
        e.observe(&rolled(upright_camera(0.0, 40f64.to_radians())));
        let up = e.up().unwrap();
        assert!((up.dot(DVec3::Z) - 1.0).abs() > 1e-3, "{up:?}");
    }

    #[test]
    fn disagreeing_cameras_give_no_estimate() {
        let mut e = UpEstimator::new();
        let c = upright_camera(0.0, 0.0);
        e.observe(&c);
        // The same camera upside down (rolled 180°).
        e.observe(&Pose {
            rotation: c.rotation * DMat3::from_rotation_z(std::f64::consts::PI),
            translation: DVec3::ZERO,
        });
        assert_eq!(e.up(), None);
        let nan = Pose {
            rotation: DMat3::from_cols(DVec3::NAN, DVec3::NAN, DVec3::NAN),
            translation: DVec3::ZERO,
        };
        e.observe(&nan);
        assert_eq!(e.frames(), 2);
    }
}
