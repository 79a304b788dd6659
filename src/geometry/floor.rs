//! The floor's height in the world, remembered across the frames of a stream.
//!
//! A frame's lowest large horizontal surface is its floor only when the floor is in view. Looking
//! at a sofa from close by, its seat is the lowest surface and was classed as floor, the surfaces
//! above it shifted down a class with it. The estimator keeps the heights (along the world up) of
//! each frame's lowest surface in 5 cm bins weighted by their image area, and takes the floor to
//! be the lowest bin that holds at least half the weight of the heaviest (moved up to where the
//! weight of it and its neighbours peaks, so as to hold the whole cluster): a seat is seen above a
//! floor that other frames saw lower, and the frames' wrong low planes (a far floor whose MVS depth
//! ran long, 0.1–0.7 m below the floor and at up to 19 % of the view on the seed-7 room) scatter over
//! many heights, each weighing far less than the floor.

use glam::DVec3;
use std::collections::BTreeMap;

/// Height bin, metres.
const BIN_M: f64 = 0.05;
/// The floor bin (with its two neighbours) holds at least this much weight (summed image-area
/// fractions: ten frames with a floor over a tenth of the view)…
const MIN_SUPPORT: f64 = 1.0;
/// … and at least this fraction of the heaviest bin's.
const RELATIVE_SUPPORT: f64 = 0.5;
/// Two up directions closer than this (cosine) are the same; a new one starts the estimate over.
const SAME_UP_COS: f64 = 0.9999;

/// Running estimate of the floor's height along the world up.
#[derive(Debug, Clone, Default)]
pub struct FloorEstimator {
    up: Option<DVec3>,
    /// Per bin: Σ weight and Σ weight · height.
    bins: BTreeMap<i64, (f64, f64)>,
}

impl FloorEstimator {
    /// An estimator that has seen no frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a frame's lowest large horizontal surface at `height` (world, along the unit `up`),
    /// covering `weight` of the image. Non-finite values are ignored; a different `up` than before
    /// discards what was seen (heights along another axis do not compare).
    pub fn observe(&mut self, up: DVec3, height: f64, weight: f64) {
        if !(height.is_finite() && weight.is_finite() && weight > 0.0 && up.is_finite()) {
            return;
        }
        if self.up.is_none_or(|u| u.dot(up) < SAME_UP_COS) {
            self.up = Some(up);
            self.bins.clear();
        }
        let bin = self
            .bins
            .entry((height / BIN_M).floor() as i64)
            .or_default();
        bin.0 += weight;
        bin.1 += weight * height;
    }

    /// The floor's height along `up`: the weighted mean height of the lowest bin that, with its
    /// neighbours, holds [`MIN_SUPPORT`] and [`RELATIVE_SUPPORT`] of the heaviest such window,
    /// moved up to where the window's weight stops growing. Without the move, heights clustered on
    /// a bin edge gave the window below the cluster, the mean of its lower half alone (the seed-5
    /// room's floor dropped from 0.2 to 1.3 cm low between frames 159 and 164, 1.6 cm by frame
    /// 179, as that half grew heavy enough).
    /// `None` before enough was seen or for another `up`.
    pub fn floor(&self, up: DVec3) -> Option<f64> {
        if self.up.is_none_or(|u| u.dot(up) < SAME_UP_COS) {
            return None;
        }
        let window = |b: i64| -> (f64, f64) {
            (b - 1..=b + 1)
                .filter_map(|k| self.bins.get(&k))
                .fold((0.0, 0.0), |(w, h), &(bw, bh)| (w + bw, h + bh))
        };
        let heaviest = self.bins.keys().map(|&b| window(b).0).fold(0.0, f64::max);
        let needed = MIN_SUPPORT.max(RELATIVE_SUPPORT * heaviest);
        let mut bin = *self.bins.keys().find(|&&b| window(b).0 >= needed)?;
        while window(bin + 1).0 > window(bin).0 {
            bin += 1;
        }
        let (w, h) = window(bin);
        Some(h / w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_is_the_lowest_well_supported_height() {
        let mut e = FloorEstimator::new();
        assert_eq!(e.floor(DVec3::Z), None);
        // Forty frames looking at a sofa seat at 0.45 m, filling 30 % of the view: the seat is all
        // that was seen, so it is the floor for now.
        for _ in 0..40 {
            e.observe(DVec3::Z, 0.45, 0.3);
        }
        assert!((e.floor(DVec3::Z).unwrap() - 0.45).abs() < 1e-9);
        // Fifty-nine frames of floor at 0.01 m over 10 %: 5.9 < 12 / 2, not yet.
        for _ in 0..59 {
            e.observe(DVec3::Z, 0.01, 0.1);
        }
        assert!((e.floor(DVec3::Z).unwrap() - 0.45).abs() < 1e-9);
        // One more at 0.07 m over 20 %: the window of bin 0 (bins −1 to 1, −5 to 10 cm) holds 6.1,
        // at the weighted mean height (5.9 · 0.01 + 0.2 · 0.07) / 6.1.
        e.observe(DVec3::Z, 0.07, 0.2);
        let expected = (5.9 * 0.01 + 0.2 * 0.07) / 6.1;
        let floor = e.floor(DVec3::Z).unwrap();
        assert!((floor - expected).abs() < 1e-9, "{floor}");
        // A plane 0.3 m below the floor in three bad frames (1.2 against the floor's 6.1) does
        // not count.
        for _ in 0..3 {
            e.observe(DVec3::Z, -0.3, 0.4);
        }
        assert!((e.floor(DVec3::Z).unwrap() - expected).abs() < 1e-9);
        // Another up axis: nothing is known along it, and observing along it starts over.
        assert_eq!(e.floor(DVec3::Y), None);
        e.observe(DVec3::Y, 1.0, 0.6);
        e.observe(DVec3::Y, 1.0, 0.6);
        assert_eq!(e.floor(DVec3::Z), None);
        assert!((e.floor(DVec3::Y).unwrap() - 1.0).abs() < 1e-12);
        // Non-finite input is ignored.
        e.observe(DVec3::Y, f64::NAN, 0.6);
        e.observe(DVec3::Y, 0.0, f64::INFINITY);
        assert!((e.floor(DVec3::Y).unwrap() - 1.0).abs() < 1e-12);
    }

    /// Floor heights 1 cm either side of a bin edge (3.0 of weight each side) and a tail of five
    /// frames at −6 cm (0.5): the lowest window holding half the heaviest (bins −3 to −1, 3.5 of
    /// 6.5) holds the tail and the lower side alone, at −1.7 cm. The floor is the window above it,
    /// which holds all three bins, at −0.46 cm.
    #[test]
    fn a_floor_on_a_bin_edge_takes_both_sides() {
        let mut e = FloorEstimator::new();
        for _ in 0..30 {
            e.observe(DVec3::Z, -0.01, 0.1);
            e.observe(DVec3::Z, 0.01, 0.1);
        }
        for _ in 0..5 {
            e.observe(DVec3::Z, -0.06, 0.1);
        }
        let expected = (3.0 * -0.01 + 3.0 * 0.01 + 0.5 * -0.06) / 6.5;
        let floor = e.floor(DVec3::Z);
        assert!(
            floor.is_some_and(|f| (f - expected).abs() < 1e-9),
            "{floor:?}"
        );
    }
}
