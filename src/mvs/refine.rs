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
///
/// Rows run in parallel; within a row, centres whose whole window lies inside the grid are fitted
/// [`LANES`] at a time ([`LocalFit::sums_of_lanes`], the same arithmetic per centre as the
/// one-centre [`LocalFit::sums`] used near the borders, so the result does not depend on the
/// path).
fn fit_local_planes(
    rays: &[Vec3],
    guide: &crate::raster::Raster<f32>,
    planes: &mut [Vec3],
    gamma: f32,
) {
    let w = guide.width() as usize;
    let inv = planes.iter().zip(rays).map(|(p, r)| -p.dot(*r)).collect();
    let fit = LocalFit::new(guide, inv, rays, gamma);
    let reach = FIT_RADIUS as usize;
    let mut fitted = planes.to_vec();
    fitted.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut x = 0;
        while x < w {
            let i = y * w + x;
            if x >= reach && x + LANES + reach <= w {
                let sums = fit.sums_of_lanes(i);
                for (k, sums) in sums.iter().enumerate() {
                    row[x + k] = fit.solve(sums, i + k, planes[i + k]);
                }
                x += LANES;
            } else {
                row[x] = fit.solve(&fit.sums(i), i, planes[i]);
                x += 1;
            }
        }
    });
    planes.copy_from_slice(&fitted);
}

/// What the local plane fit reads: the grid's inverse depths, rays (as three component planes, so
/// [`LANES`] neighbours load at once) and guide.
struct LocalFit<'g> {
    width: usize,
    height: usize,
    guide: &'g [f32],
    inv: Vec<f32>,
    ray_x: Vec<f32>,
    ray_y: Vec<f32>,
    ray_z: Vec<f32>,
    weight: super::upsample::RangeWeights,
}

/// The normal equations `(Σ w r rᵀ) p = −Σ w s r` of one centre and how many neighbours entered.
#[derive(Clone, Copy, Default)]
struct FitSums {
    a: [[f32; 3]; 3],
    b: [f32; 3],
    n: usize,
}

impl FitSums {
    /// Adds neighbour ray `r` with weight `wt` and inverse depth `s`.
    #[inline]
    fn add(&mut self, r: [f32; 3], wt: f32, s: f32) {
        for (row, ar) in self.a.iter_mut().zip(r) {
            for (v, ac) in row.iter_mut().zip(r) {
                *v += wt * ar * ac;
            }
        }
        for (b, rc) in self.b.iter_mut().zip(r) {
            *b -= rc * (wt * s);
        }
    }
}

impl<'g> LocalFit<'g> {
    /// The fit over `guide`'s grid with inverse depths `inv` and `rays` (both row-major on the
    /// grid) and range scale `gamma` (grey levels).
    fn new(
        guide: &'g crate::raster::Raster<f32>,
        inv: Vec<f32>,
        rays: &[Vec3],
        gamma: f32,
    ) -> Self {
        Self {
            width: guide.width() as usize,
            height: guide.height() as usize,
            guide: guide.as_slice(),
            inv,
            ray_x: rays.iter().map(|r| r.x).collect(),
            ray_y: rays.iter().map(|r| r.y).collect(),
            ray_z: rays.iter().map(|r| r.z).collect(),
            weight: super::upsample::RangeWeights::new(gamma),
        }
    }

    /// Whether a neighbour of inverse depth `s` lies on the surface of a centre of inverse depth
    /// `s0`.
    #[inline]
    fn same_surface(s: f32, s0: f32) -> bool {
        // `|`, not `||`: no branch, so the lane loop vectorises.
        !((s <= 0.0) | ((s - s0).abs() > FIT_DEPTH_GATE * s0))
    }

    /// The sums of centre `i`, any position in the grid.
    fn sums(&self, i: usize) -> FitSums {
        let (w, h) = (self.width as i32, self.height as i32);
        let (x, y) = (i as i32 % w, i as i32 / w);
        let s0 = self.inv[i];
        let mut sums = FitSums::default();
        for dy in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
            for dx in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
                let (xx, yy) = (x + dx, y + dy);
                if xx < 0 || yy < 0 || xx >= w || yy >= h {
                    continue;
                }
                let j = (yy * w + xx) as usize;
                let s = self.inv[j];
                if !Self::same_surface(s, s0) {
                    continue;
                }
                let wt = self.weight.at(self.guide[j] - self.guide[i]);
                sums.add([self.ray_x[j], self.ray_y[j], self.ray_z[j]], wt, s);
                sums.n += 1;
            }
        }
        sums
    }

    /// The sums of the [`LANES`] centres from `i` on, all of whose windows lie inside the grid
    /// columns (rows outside the grid are skipped as in [`LocalFit::sums`]). The accumulators are
    /// one lane array per matrix entry so the loops vectorise; a neighbour off the surface adds
    /// zero, which leaves the sums as skipping it does.
    fn sums_of_lanes(&self, i: usize) -> [FitSums; LANES] {
        let w = self.width;
        let y = i / w;
        let s0: Lane = std::array::from_fn(|k| self.inv[i + k]);
        let g0: Lane = std::array::from_fn(|k| self.guide[i + k]);
        let mut a = [[[0.0f32; LANES]; 3]; 3];
        let mut b = [[0.0f32; LANES]; 3];
        let mut n = [0usize; LANES];
        for dy in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
            let yy = y as i32 + dy;
            if yy < 0 || yy >= self.height as i32 {
                continue;
            }
            for dx in (-FIT_RADIUS..=FIT_RADIUS).step_by(FIT_STRIDE) {
                let j = (i as i32 + dy * w as i32 + dx) as usize;
                let lane = |v: &[f32]| -> Lane {
                    let mut out = [0.0f32; LANES];
                    out.copy_from_slice(&v[j..j + LANES]);
                    out
                };
                let (inv, guide) = (lane(&self.inv), lane(self.guide));
                let r = [lane(&self.ray_x), lane(&self.ray_y), lane(&self.ray_z)];
                // The table reads in a loop of their own, so the gate and sums vectorise.
                let weight: Lane = std::array::from_fn(|k| self.weight.at(guide[k] - g0[k]));
                let mut wt = [0.0f32; LANES];
                let mut ws = [0.0f32; LANES];
                for k in 0..LANES {
                    let on = Self::same_surface(inv[k], s0[k]);
                    wt[k] = if on { weight[k] } else { 0.0 };
                    ws[k] = if on { weight[k] * inv[k] } else { 0.0 };
                    n[k] += usize::from(on);
                }
                for (row, ar) in a.iter_mut().zip(&r) {
                    for (v, ac) in row.iter_mut().zip(&r) {
                        for k in 0..LANES {
                            v[k] += wt[k] * ar[k] * ac[k];
                        }
                    }
                }
                for (bc, rc) in b.iter_mut().zip(&r) {
                    for k in 0..LANES {
                        bc[k] -= rc[k] * ws[k];
                    }
                }
            }
        }
        std::array::from_fn(|k| FitSums {
            a: a.map(|row| row.map(|v| v[k])),
            b: b.map(|bc| bc[k]),
            n: n[k],
        })
    }

    /// Centre `i`'s fitted plane scaled to its own inverse depth, or its current plane `p` where
    /// the fit is undetermined (too few neighbours, singular, or behind the camera).
    fn solve(&self, sums: &FitSums, i: usize, p: Vec3) -> Vec3 {
        let s0 = self.inv[i];
        if s0 <= 0.0 || sums.n < 8 {
            return p;
        }
        let m = glam::Mat3::from_cols_array_2d(&sums.a);
        if m.determinant().abs() < 1e-12 {
            return p;
        }
        let fitted = m.inverse() * Vec3::from_array(sums.b);
        let sp = -fitted.dot(Vec3::new(self.ray_x[i], self.ray_y[i], self.ray_z[i]));
        if !(sp > 0.0 && fitted.is_finite()) {
            return p;
        }
        fitted * (s0 / sp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_sums_equal_the_one_centre_sums() {
        // Two surfaces, a ragged guide and some pixels without depth, so the gate, the range
        // weights and the row clipping all vary across the lanes.
        let (w, h) = (40usize, 12usize);
        let k =
            crate::geometry::Intrinsics::new(30.0, 30.0, 19.5, 5.5, w as u32, h as u32).unwrap();
        let rays = super::super::volume::pixel_rays(&k);
        let inv: Vec<f32> = (0..w * h)
            .map(|i| match i % 17 {
                0 => 0.0,
                n if n < 9 => 0.5 + 0.01 * (i % 5) as f32,
                _ => 0.9,
            })
            .collect();
        let guide = crate::raster::Raster::from_fn(w as u32, h as u32, |x, y| {
            ((((y as usize) * w + x as usize) * 37) % 91) as f32
        });
        let fit = LocalFit::new(&guide, inv, &rays, 25.0);
        let reach = FIT_RADIUS as usize;
        let mut checked = 0;
        for y in 0..h {
            for x0 in reach..=w - LANES - reach {
                let i = y * w + x0;
                for (k, lane) in fit.sums_of_lanes(i).iter().enumerate() {
                    let one = fit.sums(i + k);
                    assert_eq!(lane.n, one.n, "centre {}", i + k);
                    assert_eq!(lane.a, one.a, "centre {}", i + k);
                    assert_eq!(lane.b, one.b, "centre {}", i + k);
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, h * (w - LANES - 2 * reach + 1) * LANES);
    }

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
