//! Continuous refinement of per-pixel planes beyond the coarse hypothesis grid (whose z step is
//! 0.36 m⁻¹): a coarse-to-fine *residual* slanted sweep.
//!
//! Each stage scales every pixel's current plane by `1 + kδ`, k ∈ {−2, −1, 0, 1, 2} (moving it along
//! the rays: every pixel's inverse depth scales by that factor), reads each candidate's cost at the
//! pixel from the working-resolution cost curves, aggregates every candidate's cost slice with the
//! same edge-aware filter as the coarse volume (so uniform, textureless regions take the plane that
//! fits their textured borders), and keeps the best candidate per pixel; δ halves per stage. The
//! filter carries good planes across regions, which is the propagation; every step is a pure
//! function of the previous one, so the result is deterministic. A final quarter-level search
//! evaluates the exact warped cost (not the curves) so depth is not limited by the level spacing, and
//! a local least-squares fit of each pixel's plane to its neighbours' inverse depths sets the
//! orientation. (Tilting a candidate does not change its cost at its own pixel, which is all a
//! per-pixel slice measures, so tilt candidates were dropped: they only randomised the normals.)

use super::cost::CostCurves;
use super::volume::{EdgeWeights, LANES, Lane, OUT_OF_RANGE_COST, UNSEEN_COST, hypothesis_cost};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Refinement settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineConfig {
    /// Residual stages. By default 0: with the 48 fronto-parallel coarse hypotheses the coarse result
    /// is already within a level, and the residual stages (which aggregate neighbours' *own* scaled
    /// planes) made results worse — AbsRel on 8-frame subsets, 4 stages → 0: synthetic 0.092 → 0.076,
    /// HoloLens 0.160 → 0.150. Kept as a setting for sequences where the coarse volume is far off.
    pub stages: usize,
    /// First stage's relative inverse-depth step δ. By default 0.12 (then 0.06, 0.03, …).
    pub depth_step: f32,
    /// Spatial scale of the edge-aware aggregation, working-resolution pixels. By default 24.
    pub sigma_s: f32,
    /// Range scale of the edge-aware aggregation, grey levels. By default 25.
    pub sigma_r: f32,
    /// Times the aggregation's row-then-column pass pair runs. By default 1: a second pair, which
    /// helps the coarse volume, changed pixel AbsRel here by < 0.003 either way (HoloLens 0.1013 →
    /// 0.1011, synthetic rooms 0.1305 → 0.1283 and 0.0711 → 0.0716) for ~1 ms.
    pub iterations: usize,
}

impl Default for RefineConfig {
    fn default() -> Self {
        Self {
            stages: 0,
            depth_step: 0.12,
            sigma_s: 24.0,
            sigma_r: 25.0,
            iterations: 1,
        }
    }
}

/// Depth steps of a refinement stage, in units of that stage's δ.
const STAGE_STEPS: [f32; 5] = [-2.0, -1.0, 0.0, 1.0, 2.0];

/// The edge-aware filter with the per-pixel curve confidence it weighs costs by.
struct Aggregator<'c> {
    weights: EdgeWeights,
    confidence: &'c [f32],
    norm: Vec<f32>,
}

/// Offsets (in levels) of the final direct-warp search: quarter-level steps over ±0.75 level.
const FINE_OFFSETS: [f32; 7] = [-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75];
/// Index of the zero offset.
const CENTRE: usize = 3;

impl Aggregator<'_> {
    /// Aggregated costs of up to [`LANES`] candidates per pixel; `costs(i)` is pixel i's raw cost of
    /// every lane (lanes past the candidates 0).
    fn aggregate(&self, n: usize, costs: impl Fn(usize) -> Lane + Sync) -> Vec<Lane> {
        let mut slice: Vec<Lane> = (0..n).into_par_iter().map(&costs).collect();
        self.weights
            .filter_weighted_lanes(&mut slice, self.confidence, &self.norm);
        slice
    }

    /// Aggregated costs of up to [`LANES`] candidate planes per pixel, read from the cost curves:
    /// `candidate(i, lane)` is the plane of lane `lane` at pixel i.
    fn costs(
        &self,
        curves: &CostCurves,
        rays: &[Vec3],
        lanes: usize,
        candidate: impl Fn(usize, usize) -> Vec3 + Sync,
    ) -> Vec<Lane> {
        self.aggregate(rays.len(), |i| {
            let mut c = [0.0f32; LANES];
            for (l, v) in c.iter_mut().enumerate().take(lanes) {
                *v = hypothesis_cost(curves, i, -candidate(i, l).dot(rays[i]));
            }
            c
        })
    }

    /// As [`Aggregator::costs`], with the exact per-pixel costs: `exact(pixel, inverse depths, out)`
    /// writes the pixel's cost at each inverse depth.
    fn exact_costs(
        &self,
        exact: &ExactCost<'_>,
        rays: &[Vec3],
        lanes: usize,
        candidate: impl Fn(usize, usize) -> Vec3 + Sync,
    ) -> Vec<Lane> {
        self.aggregate(rays.len(), |i| {
            let s: Lane = std::array::from_fn(|l| {
                if l < lanes {
                    -candidate(i, l).dot(rays[i])
                } else {
                    0.0
                }
            });
            let mut c = [0.0f32; LANES];
            exact(i, &s[..lanes], &mut c[..lanes]);
            for (c, &s) in c.iter_mut().zip(&s).take(lanes) {
                *c = if s <= 0.0 {
                    OUT_OF_RANGE_COST
                } else if *c < super::cost::INVALID_THRESHOLD {
                    *c
                } else {
                    UNSEEN_COST
                };
            }
            c
        })
    }
}

/// The direct-warp matching cost of one pixel at several inverse depths:
/// `exact(pixel, inverse depths, costs out)` ([`super::cost::pixel_costs`]).
pub type ExactCost<'a> = dyn Fn(usize, &[f32], &mut [f32]) + Sync + 'a;

/// Refines `planes` (one per pixel of the curves' grid, target camera) in place. `confidence` is
/// the curves' [`super::volume::curve_confidence`], the aggregation weight; `guide` is the
/// working-resolution grey image; `exact` gives the direct-warp matching costs of a pixel
/// ([`ExactCost`]). Returns the aggregated cost of the final plane per pixel.
pub fn refine(
    curves: &CostCurves,
    confidence: &[f32],
    rays: &[Vec3],
    guide: &crate::raster::Raster<f32>,
    planes: &mut [Vec3],
    exact: &ExactCost<'_>,
    config: &RefineConfig,
) -> Vec<f32> {
    let weights =
        EdgeWeights::new(guide, config.sigma_s, config.sigma_r).repeated(config.iterations);
    let norm = weights.normaliser(confidence);
    let agg = Aggregator {
        weights,
        confidence,
        norm,
    };
    for stage in 0..config.stages {
        let d = config.depth_step * 0.5f32.powi(stage as i32);
        let factors = STAGE_STEPS.map(|k| 1.0 + k * d);
        let current: &[Vec3] = planes;
        let costs = agg.costs(curves, rays, factors.len(), |i, l| current[i] * factors[l]);
        let best: Vec<Vec3> = (0..planes.len())
            .into_par_iter()
            .map(|i| {
                let c = &costs[i][..factors.len()];
                let k = (0..factors.len())
                    .min_by(|&a, &b| c[a].total_cmp(&c[b]))
                    .unwrap_or(2);
                current[i] * factors[k]
            })
            .collect();
        planes.copy_from_slice(&best);
    }
    // Sub-level search by direct warping: the curves sample inverse depth about one pixel of
    // disparity apart, too coarse for the narrow cost minimum of fine texture. Scale each pixel's
    // plane so the centre moves by fractions of a level, evaluate the exact warped cost there,
    // aggregate, take the best offset and fit a parabola through its neighbours.
    let current: &[Vec3] = planes;
    let step = curves.levels.step;
    let scaled = |i: usize, offset: f32| {
        let p = current[i];
        let s = -p.dot(rays[i]);
        if s <= 0.0 {
            p
        } else {
            p * ((s + offset * step) / s)
        }
    };
    let c = agg.exact_costs(exact, rays, FINE_OFFSETS.len(), |i, l| {
        scaled(i, FINE_OFFSETS[l])
    });
    let polished: Vec<(Vec3, f32)> = (0..planes.len())
        .into_par_iter()
        .map(|i| {
            let costs = &c[i][..FINE_OFFSETS.len()];
            let (k, &ck) = costs
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .unwrap_or((CENTRE, &costs[CENTRE]));
            if k == 0 || k == FINE_OFFSETS.len() - 1 {
                return (scaled(i, FINE_OFFSETS[k]), ck);
            }
            let (cm, cp) = (costs[k - 1], costs[k + 1]);
            let denom = cm - 2.0 * ck + cp;
            let frac = if denom > 1e-9 {
                (0.5 * (cm - cp) / denom).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let spacing = FINE_OFFSETS[1] - FINE_OFFSETS[0];
            (scaled(i, FINE_OFFSETS[k] + frac * spacing), ck)
        })
        .collect();
    let mut out = Vec::with_capacity(planes.len());
    for (i, (p, cost)) in polished.into_iter().enumerate() {
        planes[i] = p;
        out.push(cost);
    }
    fit_local_planes(rays, guide, planes, config.sigma_r);
    out
}

/// Window of the local plane fit: 7×7 taps two pixels apart (a 13×13 footprint).
const FIT_RADIUS: i32 = 6;
const FIT_STRIDE: usize = 2;
/// Neighbours whose inverse depth differs from the centre's by more than this fraction belong to
/// another surface and are left out of the fit.
const FIT_DEPTH_GATE: f32 = 0.08;

/// Re-estimates each pixel's plane orientation from its neighbours' inverse depths. The residual
/// sweep scores every candidate at its own pixel, so it refines depth but cannot see a tilt; a
/// plane's inverse depth is linear in the ray (`s = −pᵀr`), so a weighted linear least-squares fit
/// of p to the neighbours' `(r, s)` (edge-aware weights, same-surface gate) gives the orientation.
/// The fitted plane is then scaled to keep the pixel's own refined depth.
fn fit_local_planes(
    rays: &[Vec3],
    guide: &crate::raster::Raster<f32>,
    planes: &mut [Vec3],
    gamma: f32,
) {
    let (w, h) = (guide.width() as i32, guide.height() as i32);
    let g = guide.as_slice();
    let inv: Vec<f32> = planes.iter().zip(rays).map(|(p, r)| -p.dot(*r)).collect();
    let weight = super::upsample::RangeWeights::new(gamma);
    let fitted: Vec<Vec3> = (0..planes.len())
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i as i32 % w, i as i32 / w);
            let s0 = inv[i];
            if s0 <= 0.0 {
                return planes[i];
            }
            // Normal equations of min Σ w (rᵀp + s)²: (Σ w r rᵀ) p = −Σ w s r.
            let (mut a, mut b, mut n) = ([[0.0f32; 3]; 3], Vec3::ZERO, 0usize);
            for dy in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
                for dx in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
                    let (xx, yy) = (x + dx, y + dy);
                    if xx < 0 || yy < 0 || xx >= w || yy >= h {
                        continue;
                    }
                    let j = (yy * w + xx) as usize;
                    let s = inv[j];
                    if s <= 0.0 || (s - s0).abs() > FIT_DEPTH_GATE * s0 {
                        continue;
                    }
                    let wt = weight.at(g[j] - g[i]);
                    let r = rays[j];
                    let ra = r.to_array();
                    for (row, ar) in a.iter_mut().zip(ra) {
                        for (v, ac) in row.iter_mut().zip(ra) {
                            *v += wt * ar * ac;
                        }
                    }
                    b -= r * (wt * s);
                    n += 1;
                }
            }
            if n < 8 {
                return planes[i];
            }
            let m = glam::Mat3::from_cols_array_2d(&a);
            if m.determinant().abs() < 1e-12 {
                return planes[i];
            }
            let p = m.inverse() * b;
            let sp = -p.dot(rays[i]);
            if !(sp > 0.0 && p.is_finite()) {
                return planes[i];
            }
            p * (s0 / sp)
        })
        .collect();
    planes.copy_from_slice(&fitted);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_fit_recovers_a_slanted_plane_from_inverse_depths() {
        // A 20×20 grid whose planes all carry the right depth but a wrong (fronto) orientation.
        let k = crate::geometry::Intrinsics::new(20.0, 20.0, 9.5, 9.5, 20, 20).unwrap();
        let rays = super::super::volume::pixel_rays(&k);
        let truth = Vec3::new(0.3, -0.2, -0.5);
        let mut planes: Vec<Vec3> = rays
            .iter()
            .map(|r| Vec3::new(0.0, 0.0, truth.dot(*r)))
            .collect();
        let guide = crate::raster::Raster::filled(20, 20, 100.0f32);
        fit_local_planes(&rays, &guide, &mut planes, 25.0);
        let p = planes[10 * 20 + 10];
        assert!((p - truth).length() < 1e-3, "{p:?}");
    }
}
