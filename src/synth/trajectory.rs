//! Hand-held-like camera paths: a walker following a smooth spline through free floor space at a
//! constant speed, looking at points of interest that change every few seconds, with a little
//! shake and roll.

use super::rng::Rng;
use super::scene::Scene;
use crate::geometry::Pose;
use glam::{DMat3, DVec3};

/// Clearance kept between the camera path and walls or furniture, metres.
const CLEARANCE_M: f64 = 0.45;
/// Spacing of the clearance checks along a leg between waypoints, metres.
const CLEARANCE_STEP_M: f64 = 0.05;

fn catmull_rom(p0: DVec3, p1: DVec3, p2: DVec3, p3: DVec3, t: f64) -> DVec3 {
    let t2 = t * t;
    let t3 = t2 * t;
    (p1 * 2.0
        + (p2 - p0) * t
        + (p0 * 2.0 - p1 * 5.0 + p2 * 4.0 - p3) * t2
        + (p1 * 3.0 - p0 - p2 * 3.0 + p3) * t3)
        * 0.5
}

/// A sampled spline through control points, evaluated at uniform arc length.
struct Spline {
    points: Vec<DVec3>,
    /// Dense samples (position, cumulative length).
    samples: Vec<(DVec3, f64)>,
}

impl Spline {
    fn new(points: Vec<DVec3>) -> Self {
        let mut samples = Vec::new();
        let mut len = 0.0;
        let mut prev: Option<DVec3> = None;
        let n = points.len();
        for seg in 0..n.saturating_sub(3) {
            for k in 0..64 {
                let p = catmull_rom(
                    points[seg],
                    points[seg + 1],
                    points[seg + 2],
                    points[seg + 3],
                    k as f64 / 64.0,
                );
                if let Some(q) = prev {
                    len += (p - q).length();
                }
                samples.push((p, len));
                prev = Some(p);
            }
        }
        Self { points, samples }
    }

    fn length(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.1)
    }

    fn at_length(&self, s: f64) -> DVec3 {
        if self.samples.is_empty() {
            return self.points.first().copied().unwrap_or(DVec3::ZERO);
        }
        let i = self
            .samples
            .partition_point(|x| x.1 < s)
            .clamp(1, self.samples.len() - 1);
        let (a, b) = (self.samples[i - 1], self.samples[i]);
        let t = if b.1 > a.1 {
            ((s - a.1) / (b.1 - a.1)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        a.0.lerp(b.0, t)
    }
}

/// Camera poses (`world_from_cam`) at `rate_hz` for `frames` frames.
pub fn trajectory(scene: &Scene, seed: u64, frames: usize, rate_hz: f64) -> Vec<Pose> {
    let mut rng = Rng::new(seed ^ 0x7A11_7A11);
    let speed = rng.range(0.3, 0.6);
    let duration = frames as f64 / rate_hz;
    let size = scene.size;
    let free = |p: DVec3| {
        p.x > CLEARANCE_M
            && p.y > CLEARANCE_M
            && p.x < size.x - CLEARANCE_M
            && p.y < size.y - CLEARANCE_M
            && !scene
                .footprints
                .iter()
                .any(|f| f.contains(p.x, p.y, CLEARANCE_M))
    };
    // Waypoints roughly 1–2 m apart until the path is long enough.
    let mut waypoints: Vec<DVec3> = Vec::new();
    let needed = speed * duration + 4.0;
    let mut total = 0.0;
    let mut tries = 0;
    while (waypoints.len() < 4 || total < needed) && tries < 5000 {
        tries += 1;
        let p = DVec3::new(
            rng.range(0.0, size.x),
            rng.range(0.0, size.y),
            rng.range(1.25, 1.7).min(size.z - 0.4),
        );
        if !free(p) {
            continue;
        }
        if let Some(last) = waypoints.last() {
            let d = (p - *last).length();
            if !(0.7..=2.5).contains(&d) && tries < 4000 {
                continue;
            }
            // The walker keeps the clearance between waypoints too, not only at them: seed 1's
            // first leg had passed a lamp globe 0.17 m from the camera.
            let steps = (d / CLEARANCE_STEP_M).ceil() as usize;
            if tries < 4000 && !(1..steps).all(|k| free(last.lerp(p, k as f64 / steps as f64))) {
                continue;
            }
            total += d;
        }
        waypoints.push(p);
    }
    while waypoints.len() < 4 {
        // Degenerate (tiny or crowded) room: stand near the centre.
        let c = DVec3::new(size.x / 2.0, size.y / 2.0, 1.5)
            + DVec3::new(0.05 * waypoints.len() as f64, 0.0, 0.0);
        waypoints.push(c);
    }
    let path = Spline::new(waypoints);
    // Look targets: points of interest (plus wall midpoints), changing every 2–4 s.
    let mut targets_pool = scene.points_of_interest.clone();
    targets_pool.extend([
        DVec3::new(size.x / 2.0, 0.0, 1.2),
        DVec3::new(size.x / 2.0, size.y, 1.2),
        DVec3::new(0.0, size.y / 2.0, 1.2),
        DVec3::new(size.x, size.y / 2.0, 1.2),
    ]);
    let dwell = rng.range(2.0, 4.0);
    let n_targets = (duration / dwell).ceil() as usize + 4;
    let targets: Vec<DVec3> = (0..n_targets)
        .map(|_| targets_pool[rng.below(targets_pool.len())])
        .collect();
    let (shake_f, roll_f) = (rng.range(1.0, 2.5), rng.range(0.2, 0.5));
    let phases = [
        rng.range(0.0, 6.3),
        rng.range(0.0, 6.3),
        rng.range(0.0, 6.3),
    ];
    let path_len = path.length().max(1e-9);
    (0..frames)
        .map(|i| {
            let t = i as f64 / rate_hz;
            let mut pos = path.at_length((speed * t + 1.0).min(path_len));
            pos += DVec3::new(
                (shake_f * t * std::f64::consts::TAU + phases[0]).sin(),
                (shake_f * 1.3 * t * std::f64::consts::TAU + phases[1]).sin(),
                (shake_f * 0.7 * t * std::f64::consts::TAU + phases[2]).sin(),
            ) * 0.004;
            // Smoothly blended look target.
            let s = t / dwell;
            let k = (s.floor() as usize).min(n_targets - 4);
            let f = s - s.floor();
            let target = catmull_rom(
                targets[k],
                targets[k + 1],
                targets[k + 2],
                targets[k + 3],
                f,
            );
            let mut forward = (target - pos).try_normalize().unwrap_or(DVec3::X);
            // Keep the pitch within ±40° so the view stays hand-held-like.
            let horiz = DVec3::new(forward.x, forward.y, 0.0)
                .try_normalize()
                .unwrap_or(DVec3::X);
            let pitch = forward.z.clamp(-0.64, 0.45);
            forward = (horiz * (1.0 - pitch * pitch).sqrt() + DVec3::Z * pitch)
                .try_normalize()
                .unwrap_or(horiz);
            let roll = 0.025 * (roll_f * t * std::f64::consts::TAU + phases[0]).sin();
            look_pose(pos, forward, roll)
        })
        .collect()
}

/// `world_from_cam` of an OpenCV camera at `pos` looking along `forward` (world z up), rolled by
/// `roll` radians about the optical axis.
pub fn look_pose(pos: DVec3, forward: DVec3, roll: f64) -> Pose {
    let z = forward.try_normalize().unwrap_or(DVec3::X);
    let x0 = z.cross(DVec3::Z).try_normalize().unwrap_or(DVec3::Y);
    let y0 = z.cross(x0);
    let (c, s) = (roll.cos(), roll.sin());
    let x = x0 * c + y0 * s;
    let y = z.cross(x);
    Pose {
        rotation: DMat3::from_cols(x, y, z),
        translation: pos,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_pose_is_opencv_with_z_up_world() {
        // Looking along world +x with z up: camera x (right) = world −y, camera y (down) = world −z.
        let p = look_pose(DVec3::ZERO, DVec3::X, 0.0);
        assert!((p.rotation.x_axis - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-12);
        assert!((p.rotation.y_axis - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
        assert!(p.validate().is_ok());
    }

    /// Horizontal distance from a floor point to a footprint (0 inside it).
    fn distance_to(f: &super::super::scene::Footprint, x: f64, y: f64) -> f64 {
        let dx = (f.min[0] - x).max(x - f.max[0]).max(0.0);
        let dy = (f.min[1] - y).max(y - f.max[1]).max(0.0);
        dx.hypot(dy)
    }

    #[test]
    fn the_walk_keeps_its_clearance_between_waypoints_too() {
        // Seed 1's first leg had passed a lamp 0.17 m from the camera when only the waypoints
        // were checked. The spline between the checked chords and the hand shake may cut a little
        // closer than the chords: measured 2026-12-24 over these seeds, nearest 0.43 m (seed 0;
        // 0.14 m without the check along the legs).
        for seed in [0, 1, 2, 3, 5, 7] {
            let scene = super::super::scene::generate(seed);
            let poses = trajectory(&scene, seed, 300, 30.0);
            let nearest = poses
                .iter()
                .flat_map(|p| {
                    let t = p.translation;
                    scene
                        .footprints
                        .iter()
                        .map(move |f| distance_to(f, t.x, t.y))
                })
                .fold(f64::INFINITY, f64::min);
            assert!(nearest > 0.3, "seed {seed}: {nearest:.2} m");
        }
    }
}
