//! The "Manhattan" frame of a scene: indoor walls mostly meet at right angles, so the azimuths of
//! upright planes (about the world up, taken modulo 90°) cluster around one dominant direction. The
//! map holds far walls to it ([`crate::fusion`]); reconstruction holds a frame's upright planes
//! to the direction the stream has seen ([`ManhattanEstimator`]), since the azimuth of a blank or
//! oblique wall is what one frame's plane MVS gets most wrong.

use glam::{DVec2, DVec3};

/// Smallest agreement (resultant length over total weight of the azimuth votes, 0–1) for a
/// Manhattan frame to be used.
pub const MIN_AGREEMENT: f64 = 0.5;
/// Planes whose azimuth lies this far from the Manhattan frame's first estimate are left out of its
/// refinement, degrees.
pub const INLIER_DEG: f64 = 8.0;

/// The Manhattan axis nearest to the upright normal `n` (one of ±`axis`, ±`up × axis`) when it
/// lies within `snap` radians of it; `None` for other planes (and for normals not upright).
pub fn nearest_axis(n: DVec3, up: DVec3, axis: DVec3, snap: f64) -> Option<DVec3> {
    if n.dot(up).abs() > 1e-6 {
        return None;
    }
    let side = up.cross(axis);
    [axis, -axis, side, -side]
        .into_iter()
        .max_by(|a, b| n.dot(*a).total_cmp(&n.dot(*b)))
        .filter(|a| n.dot(*a) > snap.cos())
}

/// The dominant wall direction of upright planes `(normal, weight)` around `up`: the weighted
/// circular mean of their azimuths taken modulo 90° (angles ×4), refined over the planes within
/// [`INLIER_DEG`] of it (wrong planes at odd angles would otherwise pull it by degrees);
/// `None` without upright planes or where they disagree (agreement below
/// [`MIN_AGREEMENT`]).
pub fn dominant_axis(up: DVec3, planes: impl Iterator<Item = (DVec3, f64)>) -> Option<DVec3> {
    let (a, b) = up.any_orthonormal_pair();
    // Each upright plane's azimuth ×4 as a unit vector, and its weight.
    let votes: Vec<(DVec2, f64)> = planes
        .filter(|(n, w)| n.dot(up).abs() <= 1e-6 && *w > 0.0)
        .map(|(n, w)| {
            let theta = 4.0 * n.dot(b).atan2(n.dot(a));
            (DVec2::new(theta.cos(), theta.sin()), w)
        })
        .collect();
    let total: f64 = votes.iter().map(|(_, w)| w).sum();
    let mut mean = votes.iter().map(|(v, w)| *v * *w).sum::<DVec2>();
    if total <= 0.0 || total.is_nan() || mean.length() < MIN_AGREEMENT * total {
        return None;
    }
    let inlier_cos = (4.0 * INLIER_DEG.to_radians()).cos();
    for _ in 0..3 {
        let dir = mean.try_normalize()?;
        let inliers = votes.iter().filter(|(v, _)| v.dot(dir) > inlier_cos);
        mean = inliers.map(|(v, w)| *v * *w).sum::<DVec2>();
    }
    let theta = mean.y.atan2(mean.x) / 4.0;
    Some(a * theta.cos() + b * theta.sin())
}

/// The wall direction of upright planes `(normal, weight)` around `up` as their weighted median
/// azimuth (modulo 90°) over those within [`INLIER_DEG`] of [`dominant_axis`]: a few light planes
/// several degrees off move a mean but not the median, which the heaviest, best-seen walls decide.
/// `None` where [`dominant_axis`] is.
pub fn median_axis(up: DVec3, planes: impl Iterator<Item = (DVec3, f64)>) -> Option<DVec3> {
    let planes: Vec<(DVec3, f64)> = planes.collect();
    let axis = dominant_axis(up, planes.iter().copied())?;
    let side = up.cross(axis);
    // Each upright plane's azimuth from the axis, taken modulo 90° into (−45°, 45°].
    let quarter = std::f64::consts::FRAC_PI_2;
    let offsets: Vec<(f64, f64)> = planes
        .iter()
        .filter(|(n, w)| n.dot(up).abs() <= 1e-6 && *w > 0.0)
        .map(|(n, w)| {
            let theta = n.dot(side).atan2(n.dot(axis));
            (theta - quarter * (theta / quarter).round(), *w)
        })
        .filter(|(d, _)| d.abs() < INLIER_DEG.to_radians())
        .collect();
    let median = crate::stats::weighted_median(offsets)?;
    Some(axis * median.cos() + side * median.sin())
}

/// Azimuth bins of the streaming estimate, over 90°.
const BINS: usize = 90;
/// The estimate needs this much vote weight in all (ten planes at reconstruction's vote weight).
pub const MIN_SUPPORT: f64 = 1.0;
/// Two up directions closer than this (cosine) are the same; a new one starts the estimate over.
const SAME_UP_COS: f64 = 0.9999;

/// Running estimate of the dominant wall direction over the frames of a stream: the azimuth votes
/// (×4, as unit vectors) summed in 1° bins, so memory stays fixed however long the stream, and
/// [`dominant_axis`] over the bins.
#[derive(Debug, Clone)]
pub struct ManhattanEstimator {
    up: Option<DVec3>,
    /// Per bin: Σ weight · (cos 4θ, sin 4θ) and Σ weight.
    bins: [(DVec2, f64); BINS],
}

impl Default for ManhattanEstimator {
    fn default() -> Self {
        Self {
            up: None,
            bins: [(DVec2::ZERO, 0.0); BINS],
        }
    }
}

impl ManhattanEstimator {
    /// An estimator that has seen no plane.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an upright plane's world `normal` (unit, `|n·up| ≤ 1e-6`) with `weight`; others and
    /// non-finite values are ignored, and a different `up` than before starts the estimate over.
    pub fn observe(&mut self, up: DVec3, normal: DVec3, weight: f64) {
        if !(up.is_finite() && normal.is_finite() && weight.is_finite() && weight > 0.0)
            || normal.dot(up).abs() > 1e-6
        {
            return;
        }
        if self.up.is_none_or(|u| u.dot(up) < SAME_UP_COS) {
            *self = Self::new();
            self.up = Some(up);
        }
        let (a, b) = up.any_orthonormal_pair();
        let theta = 4.0 * normal.dot(b).atan2(normal.dot(a)); // (−4π, 4π]
        let turns = theta.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        let bin = ((turns * BINS as f64) as usize).min(BINS - 1);
        self.bins[bin].0 += DVec2::new(theta.cos(), theta.sin()) * weight;
        self.bins[bin].1 += weight;
    }

    /// The dominant wall direction (a horizontal unit vector; the others are it turned by
    /// multiples of 90° about `up`), `None` before [`MIN_SUPPORT`] was seen, for another `up`, or
    /// where the votes disagree.
    pub fn axis(&self, up: DVec3) -> Option<DVec3> {
        if self.up.is_none_or(|u| u.dot(up) < SAME_UP_COS) {
            return None;
        }
        let total: f64 = self.bins.iter().map(|b| b.1).sum();
        if total < MIN_SUPPORT {
            return None;
        }
        let (a, b) = up.any_orthonormal_pair();
        // Each bin votes as one plane at its mean azimuth with its weight.
        dominant_axis(
            up,
            self.bins.iter().filter(|(_, w)| *w > 0.0).map(|(v, w)| {
                let theta = v.y.atan2(v.x) / 4.0;
                (a * theta.cos() + b * theta.sin(), *w)
            }),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn azimuth(deg: f64) -> DVec3 {
        let a = deg.to_radians();
        DVec3::new(a.cos(), a.sin(), 0.0)
    }

    /// Degrees between `axis` and the nearest of the four wall directions `base_deg` + k·90°.
    fn degrees_off_frame(axis: DVec3, base_deg: f64) -> f64 {
        [0.0, 90.0, 180.0, 270.0]
            .map(|k| {
                azimuth(base_deg + k)
                    .dot(axis)
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees()
            })
            .into_iter()
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn the_manhattan_axis_is_the_weighted_mean_azimuth_modulo_90_degrees() {
        // Walls at 3°, 93° and 183° (+2° and −2° noise on two more) and a wrong plane at 25°, which
        // the refinement leaves out: one frame at 3°.
        let walls = [
            (3.0, 1.0),
            (93.0, 1.0),
            (183.0, 2.0),
            (5.0, 0.5),
            (271.0, 0.5),
            (25.0, 1.0),
        ];
        let axis = dominant_axis(DVec3::Z, walls.iter().map(|&(d, w)| (azimuth(d), w))).unwrap();
        let off = degrees_off_frame(axis, 3.0);
        assert!(off < 1e-5, "{axis} is {off}° from the 3° frame"); // acos near 1: ~1e-6° of rounding
        assert!(axis.z.abs() < 1e-12);
        // Walls 45° apart in equal weight disagree completely; level planes do not vote.
        assert_eq!(
            dominant_axis(
                DVec3::Z,
                [(azimuth(0.0), 1.0), (azimuth(45.0), 1.0)].into_iter()
            ),
            None
        );
        assert_eq!(dominant_axis(DVec3::Z, [(DVec3::Z, 1.0)].into_iter()), None);
    }

    /// The seed-1 map's four upright planes (azimuths and weights as traced at its frame 288,
    /// weights in units of 10⁵): their weighted mean is 0.70° off the room, their median the
    /// heaviest wall's 0.17°.
    #[test]
    fn the_median_wall_direction_is_the_heaviest_walls_not_the_mean() {
        let planes = [
            (90.172, 2.016),
            (1.165, 0.875),
            (5.451, 0.151),
            (83.819, 0.007),
        ];
        let votes = || planes.iter().map(|&(d, w)| (azimuth(d), w));
        let mean = dominant_axis(DVec3::Z, votes()).unwrap();
        assert!((degrees_off_frame(mean, 0.0) - 0.70).abs() < 0.01);
        let median = median_axis(DVec3::Z, votes()).unwrap();
        let off = degrees_off_frame(median, 0.172);
        assert!(off < 1e-5, "{median} is {off}° from the 0.172° frame");
        assert!(median.z.abs() < 1e-12);
        assert_eq!(median_axis(DVec3::Z, [(DVec3::Z, 1.0)].into_iter()), None);
    }

    #[test]
    fn an_upright_normal_near_a_manhattan_axis_is_held_to_it() {
        let snap = 12f64.to_radians();
        let axis = azimuth(30.0);
        // 10° off the side axis (120°): held to it; 20° off everything: left alone.
        let got = nearest_axis(azimuth(130.0), DVec3::Z, axis, snap).unwrap();
        assert!(got.dot(azimuth(120.0)) > 1.0 - 1e-12, "{got}");
        assert_eq!(nearest_axis(azimuth(50.0), DVec3::Z, axis, snap), None);
        // The opposite-facing wall keeps its side: −axis.
        let got = nearest_axis(azimuth(205.0), DVec3::Z, axis, snap).unwrap();
        assert!(got.dot(-axis) > 1.0 - 1e-12, "{got}");
        // Not upright: none.
        let tilted = (azimuth(30.0) + DVec3::Z * 0.1).normalize_or_zero();
        assert_eq!(nearest_axis(tilted, DVec3::Z, axis, snap), None);
    }

    #[test]
    fn the_stream_estimate_is_the_dominant_direction_once_enough_was_seen() {
        let up = DVec3::Z;
        let mut e = ManhattanEstimator::new();
        assert_eq!(e.axis(up), None);
        // Walls at 10° and 100° with ±1.5° of noise, a wrong plane at 40°, a level plane.
        for i in 0..12 {
            let noise = if i % 2 == 0 { 1.5 } else { -1.5 };
            e.observe(up, azimuth(10.0 + noise), 0.1);
            e.observe(up, azimuth(100.0 - noise), 0.05);
        }
        e.observe(up, azimuth(40.0), 0.2);
        e.observe(up, DVec3::Z, 1.0);
        let axis = e.axis(up).unwrap();
        let off = degrees_off_frame(axis, 10.0);
        assert!(off < 0.01, "{off}°");
        // Another up starts over.
        e.observe(DVec3::Y, DVec3::X, 0.5);
        assert_eq!(e.axis(up), None);
        assert_eq!(e.axis(DVec3::Y), None);
    }
}
