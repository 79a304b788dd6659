//! The coarse plane volume: every slanted hypothesis' cost at every pixel, edge-aware aggregation,
//! and the soft-argmax to per-pixel plane parameters with a confidence (paper §3.2, reference §4.5).
//!
//! Hypotheses are processed in blocks of [`LANES`] slices, `slice[pixel][lane]`, so the recursive
//! filter runs eight slices per SIMD instruction; each filtered block folds into an online softmin
//! per pixel, so the full volume is never stored.

use super::cost::CostCurves;
use crate::geometry::Intrinsics;
use crate::raster::Raster;
use glam::Vec3;
use rayon::prelude::*;

/// Cost of a hypothesis at a pixel where it gives no depth inside the sweep's range (behind the
/// camera, nearer than `near`, farther than `far`): such hypotheses must lose.
pub const OUT_OF_RANGE_COST: f32 = 2.0;
/// Cost where the depth is in range but no source sees the point and the curve has no seen levels
/// to stand in for it (the volume's curves are filled with their own mean first,
/// [`super::cost::CostCurves::fill_unseen_with_mean`]; refinement's exact costs use this): the
/// typical cost of a mismatch.
pub const UNSEEN_COST: f32 = 0.8;

/// Edge-aware smoothing weights of a guide image for the recursive (domain-transform) filter:
/// `w = exp(−√2/σ_s)^(1 + σ_s/σ_r·|Δg|)` between horizontal and vertical neighbours.
#[derive(Debug, Clone)]
pub struct EdgeWeights {
    width: usize,
    height: usize,
    /// `horizontal[y·w + x]`: weight between (x−1, y) and (x, y) (x ≥ 1).
    horizontal: Vec<f32>,
    /// `vertical[y·w + x]`: weight between (x, y−1) and (x, y) (y ≥ 1).
    vertical: Vec<f32>,
    /// How many times the horizontal-then-vertical pass pair runs.
    iterations: usize,
}

impl EdgeWeights {
    /// Weights of `guide` (grey, 0–255) for spatial scale `sigma_s` (pixels) and range scale
    /// `sigma_r` (grey levels).
    pub fn new(guide: &Raster<f32>, sigma_s: f32, sigma_r: f32) -> Self {
        let (w, h) = (guide.width() as usize, guide.height() as usize);
        let g = guide.as_slice();
        let a = (-std::f32::consts::SQRT_2 / sigma_s).exp();
        let ratio = sigma_s / sigma_r;
        let weight = |d: f32| a.powf(1.0 + ratio * d.abs());
        let mut horizontal = vec![0.0; w * h];
        let mut vertical = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if x > 0 {
                    horizontal[i] = weight(g[i] - g[i - 1]);
                }
                if y > 0 {
                    vertical[i] = weight(g[i] - g[i - w]);
                }
            }
        }
        Self {
            width: w,
            height: h,
            horizontal,
            vertical,
            iterations: 1,
        }
    }

    /// The same weights with the horizontal-then-vertical pass pair run `iterations` times (at least
    /// once). One pair leaves streaks along the last pass's direction on textureless regions (each
    /// column takes whatever its row pass brought in); a second pair spreads them across.
    pub fn repeated(mut self, iterations: usize) -> Self {
        self.iterations = iterations.max(1);
        self
    }

    /// Filters `values · confidence` and normalises by the filtered confidence (`norm`, from
    /// [`EdgeWeights::normaliser`]): pixels without information (confidence ≈ 0, textureless) take
    /// the cost of the informative pixels of their region, however far, instead of their own noise.
    pub fn filter_weighted(&self, img: &mut [f32], confidence: &[f32], norm: &[f32]) {
        for (v, c) in img.iter_mut().zip(confidence) {
            *v *= c;
        }
        self.filter(img);
        for (v, n) in img.iter_mut().zip(norm) {
            *v /= n.max(1e-6);
        }
    }

    /// The filtered confidence used by [`EdgeWeights::filter_weighted`].
    pub fn normaliser(&self, confidence: &[f32]) -> Vec<f32> {
        let mut n = confidence.to_vec();
        self.filter(&mut n);
        n
    }

    /// [`EdgeWeights::filter_weighted`] on [`LANES`] images at once (`img[pixel][lane]`): the
    /// horizontal recursions are sequential along a row, so running eight slices side by side is what
    /// lets them use SIMD.
    pub fn filter_weighted_lanes(&self, img: &mut [Lane], confidence: &[f32], norm: &[f32]) {
        for (v, c) in img.iter_mut().zip(confidence) {
            for x in v.iter_mut() {
                *x *= c;
            }
        }
        self.filter_lanes(img);
        for (v, n) in img.iter_mut().zip(norm) {
            let inv = 1.0 / n.max(1e-6);
            for x in v.iter_mut() {
                *x *= inv;
            }
        }
    }

    /// [`EdgeWeights::filter`] on [`LANES`] images at once.
    pub fn filter_lanes(&self, img: &mut [Lane]) {
        for _ in 0..self.iterations {
            self.pass_pair_lanes(img);
        }
    }

    fn pass_pair_lanes(&self, img: &mut [Lane]) {
        let (w, h) = (self.width, self.height);
        #[inline(always)]
        fn step(dst: &mut Lane, src: &Lane, wgt: f32) {
            for l in 0..LANES {
                dst[l] += wgt * (src[l] - dst[l]);
            }
        }
        for y in 0..h {
            let row = &mut img[y * w..(y + 1) * w];
            let wr = &self.horizontal[y * w..(y + 1) * w];
            for x in 1..w {
                let prev = row[x - 1];
                step(&mut row[x], &prev, wr[x]);
            }
            for x in (0..w - 1).rev() {
                let next = row[x + 1];
                step(&mut row[x], &next, wr[x + 1]);
            }
        }
        for y in 1..h {
            for x in 0..w {
                let i = y * w + x;
                let prev = img[i - w];
                step(&mut img[i], &prev, self.vertical[i]);
            }
        }
        for y in (0..h - 1).rev() {
            for x in 0..w {
                let i = y * w + x;
                let next = img[i + w];
                step(&mut img[i], &next, self.vertical[i + w]);
            }
        }
    }

    /// Filters an image in place: forward and backward passes along rows, then along columns, the
    /// pair [`EdgeWeights::repeated`] times.
    pub fn filter(&self, img: &mut [f32]) {
        for _ in 0..self.iterations {
            self.pass_pair(img);
        }
    }

    fn pass_pair(&self, img: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        for y in 0..h {
            let row = &mut img[y * w..(y + 1) * w];
            let wr = &self.horizontal[y * w..(y + 1) * w];
            for x in 1..w {
                row[x] += wr[x] * (row[x - 1] - row[x]);
            }
            for x in (0..w - 1).rev() {
                row[x] += wr[x + 1] * (row[x + 1] - row[x]);
            }
        }
        for y in 1..h {
            for x in 0..w {
                let i = y * w + x;
                img[i] += self.vertical[i] * (img[i - w] - img[i]);
            }
        }
        for y in (0..h - 1).rev() {
            for x in 0..w {
                let i = y * w + x;
                img[i] += self.vertical[i + w] * (img[i + w] - img[i]);
            }
        }
    }
}

/// How informative each pixel's cost curve is: the gap between its mean and its minimum over the
/// levels some source sees (0 for a flat curve: textureless or unseen), plus a small floor so that
/// regions without any informative pixel still aggregate their own costs.
pub fn curve_confidence(curves: &CostCurves) -> Vec<f32> {
    let l = curves.levels.count;
    curves
        .data
        .par_chunks(l)
        .map(|curve| {
            // Branch-free over the levels so it vectorises.
            let (mut sum, mut n, mut min) = (0.0f32, 0.0f32, f32::INFINITY);
            for &c in curve {
                let seen = c < super::cost::INVALID_THRESHOLD;
                sum += if seen { c } else { 0.0 };
                n += if seen { 1.0 } else { 0.0 };
                min = min.min(if seen { c } else { f32::INFINITY });
            }
            if n < 2.0 {
                1e-3
            } else {
                (sum / n - min).max(0.0) + 1e-3
            }
        })
        .collect()
}

/// Hypotheses processed side by side (one SIMD register of f32).
pub const LANES: usize = 8;
/// One value per lane.
pub type Lane = [f32; LANES];

/// Online softmin over hypotheses for one pixel: the best cost `m`, and relative to it
/// `W = Σ w_j`, `S = Σ w_j c_j`, `A = Σ w_j p_j` with `w_j = exp(−(c_j − m)/T)`; rescaled when a
/// better cost arrives, so slices can be folded in any order and partial results merged.
#[derive(Debug, Clone, Copy)]
pub struct Softmin {
    best: f32,
    w: f32,
    s: f32,
    a: Vec3,
}

impl Default for Softmin {
    fn default() -> Self {
        Self {
            best: f32::INFINITY,
            w: 0.0,
            s: 0.0,
            a: Vec3::ZERO,
        }
    }
}

/// Relative weights below e⁻²⁰ are skipped (the best only decreases, so they never matter).
const SOFTMIN_CUTOFF: f32 = 20.0;

/// `eˣ` for x in [−[`SOFTMIN_CUTOFF`], 0] to a relative error below 5·10⁻⁶, branch-free so that a
/// loop over lanes vectorises (the library `exp` is a call per value): `eˣ = 2ⁿ·2ᶠ` with n the
/// nearest integer to x·log₂e, |f| ≤ ½ and 2ᶠ by its degree-5 Taylor polynomial.
#[inline(always)]
fn exp_approx(x: f32) -> f32 {
    let t = x.max(-87.0) * std::f32::consts::LOG2_E;
    let n = (t + 0.5).floor();
    let f = (t - n) * std::f32::consts::LN_2;
    let poly = 1.0 + f * (1.0 + f * (0.5 + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (1.0 / 120.0)))));
    poly * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

impl Softmin {
    #[inline]
    fn rescale(&mut self, new_best: f32, temperature: f32) {
        if self.best.is_finite() {
            let e = (new_best - self.best) / temperature;
            // What falls below the cutoff no longer matters; dropping it also keeps the sums from
            // sinking into subnormal floats, which are slow in everything computed from them.
            let f = if e < -SOFTMIN_CUTOFF { 0.0 } else { e.exp() };
            self.w *= f;
            self.s *= f;
            self.a *= f;
        }
        self.best = new_best;
    }

    /// Adds hypothesis `p` with cost `c`.
    #[inline]
    pub fn push(&mut self, c: f32, p: Vec3, temperature: f32) {
        self.push_block(&[c], &[p], temperature);
    }

    /// Adds a block of hypotheses `planes[j]` with costs `costs[j]` (at most [`LANES`]): one rescale
    /// per block and the weights as one vectorisable loop of [`exp_approx`], which is most of what
    /// the coarse volume costs besides the filter.
    #[inline]
    pub fn push_block(&mut self, costs: &[f32], planes: &[Vec3], temperature: f32) {
        let n = costs.len().min(planes.len()).min(LANES);
        let block_best = costs[..n]
            .iter()
            .filter(|c| c.is_finite())
            .fold(f32::INFINITY, |m, &c| m.min(c));
        if !block_best.is_finite() {
            return;
        }
        if block_best < self.best {
            self.rescale(block_best, temperature);
        }
        let inv_t = 1.0 / temperature;
        let mut weights = [0.0f32; LANES];
        for (w, &c) in weights.iter_mut().zip(&costs[..n]) {
            let e = (self.best - c) * inv_t;
            // Relative weights below e⁻²⁰ are dropped (and non-finite costs with them).
            *w = if e >= -SOFTMIN_CUTOFF {
                exp_approx(e)
            } else {
                0.0
            };
        }
        for ((&w, &c), &p) in weights.iter().zip(&costs[..n]).zip(&planes[..n]) {
            if w > 0.0 {
                self.w += w;
                self.s += w * c;
                self.a += p * w;
            }
        }
    }

    /// Merges another partial result.
    pub fn merge(&mut self, mut other: Softmin, temperature: f32) {
        if !other.best.is_finite() {
            return;
        }
        if other.best < self.best {
            self.rescale(other.best, temperature);
        } else {
            other.rescale(self.best, temperature);
        }
        self.w += other.w;
        self.s += other.s;
        self.a += other.a;
    }

    /// Expected plane and confidence `1 − H/ln N` for `n` hypotheses.
    pub fn finish(&self, n: usize, temperature: f32) -> (Vec3, f32) {
        if self.w <= 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        // q_j = w_j / W: H = Σ q_j (c_j − m)/T + ln W = (S/W − m)/T + ln W.
        let entropy = (self.s / self.w - self.best) / temperature + self.w.ln();
        let ln_n = (n as f32).ln().max(1e-6);
        // Components that are zero but for vanishing weights (a hypothesis set where most planes
        // have p_x = 0, say) come out subnormal, and subnormal planes slow every later step ~2×.
        let p = self.a / self.w;
        let p = Vec3::select(p.abs().cmplt(Vec3::splat(1e-20)), Vec3::ZERO, p);
        (p, (1.0 - entropy / ln_n).clamp(0.0, 1.0))
    }
}

/// How each volume slice is aggregated: the coarse edge-aware filter, optionally blended with a
/// fine one as `(1 − w)·coarse + w·fine` (`fine = (filter, w)`; see
/// `MvsConfig::fine_aggregation_sigma_s`).
#[derive(Debug, Clone, Copy)]
pub struct Aggregation<'a> {
    /// The main, long-reaching filter.
    pub coarse: &'a EdgeWeights,
    /// The fine filter and its weight in the blend.
    pub fine: Option<(&'a EdgeWeights, f32)>,
}

/// An [`Aggregation`] with the filtered confidences its filters normalise by.
struct Normalised<'a> {
    aggregation: &'a Aggregation<'a>,
    confidence: Vec<f32>,
    coarse_norm: Vec<f32>,
    fine_norm: Vec<f32>,
}

impl<'a> Normalised<'a> {
    fn new(aggregation: &'a Aggregation<'a>, confidence: Vec<f32>) -> Self {
        let coarse_norm = aggregation.coarse.normaliser(&confidence);
        let fine_norm = aggregation
            .fine
            .map(|(f, _)| f.normaliser(&confidence))
            .unwrap_or_default();
        Self {
            aggregation,
            confidence,
            coarse_norm,
            fine_norm,
        }
    }

    /// Aggregates [`LANES`] slices in place; `spare` (same length) holds the fine copy.
    fn apply(&self, slice: &mut [Lane], spare: &mut [Lane]) {
        if let Some((fine, w)) = self.aggregation.fine {
            spare.copy_from_slice(slice);
            fine.filter_weighted_lanes(spare, &self.confidence, &self.fine_norm);
            self.aggregation.coarse.filter_weighted_lanes(
                slice,
                &self.confidence,
                &self.coarse_norm,
            );
            for (c, f) in slice.iter_mut().zip(spare.iter()) {
                for (x, y) in c.iter_mut().zip(f) {
                    *x = (1.0 - w) * *x + w * y;
                }
            }
        } else {
            self.aggregation.coarse.filter_weighted_lanes(
                slice,
                &self.confidence,
                &self.coarse_norm,
            );
        }
    }
}

/// Every hypothesis' cost at every pixel of the (pooled) cost curves, each slice aggregated with the
/// confidence-weighted edge-aware filter(s) of `aggregation`, folded straight into a per-pixel
/// softmin (temperature in cost units) — the volume itself is never stored.
/// `rays[pixel] = K⁻¹ (u, v, 1)` of the grid.
pub fn plane_soft_argmax(
    curves: &CostCurves,
    rays: &[Vec3],
    hypotheses: &[Vec3],
    aggregation: &Aggregation,
    temperature: f32,
) -> SoftArgmax {
    plane_soft_argmax_with_priors(curves, rays, hypotheses, &[], aggregation, temperature, 0.0)
}

/// [`plane_soft_argmax`] over `hypotheses` and `priors`, where a pixel takes the priors into its
/// softmin only if its own cost curve dips less than `prior_max_matchability` below its mean
/// ([`curve_confidence`]; 0: every pixel does). A matched pixel keeps the estimate of the fixed
/// hypotheses; a textureless one (blank wall) takes the prior plane its aggregated evidence
/// favours.
pub fn plane_soft_argmax_with_priors(
    curves: &CostCurves,
    rays: &[Vec3],
    hypotheses: &[Vec3],
    priors: &[Vec3],
    aggregation: &Aggregation,
    temperature: f32,
    prior_max_matchability: f32,
) -> SoftArgmax {
    let normalised = Normalised::new(aggregation, curve_confidence(curves));
    let fixed = accumulate(curves, rays, hypotheses, &normalised, temperature);
    if priors.is_empty() {
        let (planes, confidence) = fixed
            .iter()
            .map(|a| a.finish(hypotheses.len(), temperature))
            .unzip();
        return SoftArgmax { planes, confidence };
    }
    let with_priors = accumulate(curves, rays, priors, &normalised, temperature);
    let all = hypotheses.len() + priors.len();
    let (planes, confidence) = fixed
        .iter()
        .zip(with_priors)
        .zip(&normalised.confidence)
        .map(|((f, p), &matchability)| {
            if prior_max_matchability > 0.0 && matchability >= prior_max_matchability {
                f.finish(hypotheses.len(), temperature)
            } else {
                let mut merged = *f;
                merged.merge(p, temperature);
                merged.finish(all, temperature)
            }
        })
        .unzip();
    SoftArgmax { planes, confidence }
}

/// Every pixel's softmin over `hypotheses`, each slice aggregated by `normalised`.
fn accumulate(
    curves: &CostCurves,
    rays: &[Vec3],
    hypotheses: &[Vec3],
    normalised: &Normalised,
    temperature: f32,
) -> Vec<Softmin> {
    let n = curves.width as usize * curves.height as usize;
    let spare_len = if normalised.aggregation.fine.is_some() {
        n
    } else {
        0
    };
    let blocks: Vec<&[Vec3]> = hypotheses.chunks(LANES).collect();
    blocks
        .par_iter()
        .fold(
            || {
                (
                    vec![Softmin::default(); n],
                    vec![[0.0f32; LANES]; n],
                    vec![[0.0f32; LANES]; spare_len],
                )
            },
            |(mut acc, mut slice, mut spare), hyps| {
                for (i, c) in slice.iter_mut().enumerate() {
                    let r = rays[i];
                    for (l, p) in hyps.iter().enumerate() {
                        c[l] = hypothesis_cost(curves, i, -p.dot(r));
                    }
                    for v in c.iter_mut().skip(hyps.len()) {
                        *v = 0.0;
                    }
                }
                normalised.apply(&mut slice, &mut spare);
                for (a, c) in acc.iter_mut().zip(&slice) {
                    a.push_block(&c[..hyps.len()], hyps, temperature);
                }
                (acc, slice, spare)
            },
        )
        .map(|(acc, _, _)| acc)
        .reduce(
            || vec![Softmin::default(); n],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    x.merge(y, temperature);
                }
                a
            },
        )
}

/// The cost of inverse depth `s` at pixel `i` with the out-of-range and unseen rules.
#[inline]
pub fn hypothesis_cost(curves: &CostCurves, i: usize, s: f32) -> f32 {
    // Branch-free: whether a hypothesis is in range is data-dependent and mispredicts about half
    // the time, so clamp, interpolate, then select.
    let count = curves.levels.count;
    let last = (count - 1) as f32;
    let pos = (s - curves.levels.min) * curves.inv_step;
    let in_range = pos >= 0.0 && pos <= last;
    let clamped = pos.clamp(0.0, last);
    let l = (clamped as usize).min(count - 2);
    let f = clamped - l as f32;
    let base = i * count + l;
    let (a, b) = (curves.data[base], curves.data[base + 1]);
    let c = a + f * (b - a);
    let c = if c < super::cost::INVALID_THRESHOLD {
        c
    } else {
        UNSEEN_COST
    };
    if in_range { c } else { OUT_OF_RANGE_COST }
}

/// Per-pixel result of the soft-argmax.
#[derive(Debug, Clone)]
pub struct SoftArgmax {
    /// Expected plane parameters `Σ_j w_j p_j`.
    pub planes: Vec<Vec3>,
    /// `1 − H(w)/ln N`: 1 for a single sharp peak, 0 for a flat distribution.
    pub confidence: Vec<f32>,
}

/// Rays `K⁻¹(u, v, 1)` of every pixel of an image, row-major (f32).
pub fn pixel_rays(k: &Intrinsics) -> Vec<Vec3> {
    let mut rays = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            rays.push(k.ray(f64::from(u), f64::from(v)).as_vec3());
        }
    }
    rays
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mvs::cost::InverseDepthLevels;

    #[test]
    fn lane_filter_matches_the_scalar_filter() {
        let guide = Raster::from_fn(13, 7, |x, y| ((x * 37 + y * 11) % 50) as f32 * 4.0);
        let weights = EdgeWeights::new(&guide, 5.0, 20.0).repeated(2);
        let slices: Vec<Vec<f32>> = (0..LANES)
            .map(|l| (0..91).map(|i| ((i * (l + 3)) % 17) as f32).collect())
            .collect();
        let mut lanes: Vec<Lane> = (0..91)
            .map(|i| std::array::from_fn(|l| slices[l][i]))
            .collect();
        weights.filter_lanes(&mut lanes);
        for (l, s) in slices.iter().enumerate() {
            let mut s = s.clone();
            weights.filter(&mut s);
            for i in 0..91 {
                assert!((s[i] - lanes[i][l]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn the_fine_blend_is_the_weighted_sum_of_both_normalised_filters() {
        let (w, h) = (13usize, 7usize);
        let guide = Raster::from_fn(w as u32, h as u32, |x, y| {
            ((x * 37 + y * 11) % 50) as f32 * 4.0
        });
        let coarse = EdgeWeights::new(&guide, 24.0, 20.0).repeated(2);
        let fine = EdgeWeights::new(&guide, 2.0, 20.0).repeated(2);
        let confidence: Vec<f32> = (0..w * h)
            .map(|i| 0.01 + ((i * 7) % 5) as f32 * 0.2)
            .collect();
        let slices: Vec<Vec<f32>> = (0..LANES)
            .map(|l| (0..w * h).map(|i| ((i * (l + 3)) % 17) as f32).collect())
            .collect();
        let lanes = || -> Vec<Lane> {
            (0..w * h)
                .map(|i| std::array::from_fn(|l| slices[l][i]))
                .collect()
        };
        let blend = Aggregation {
            coarse: &coarse,
            fine: Some((&fine, 0.3)),
        };
        let normalised = Normalised::new(&blend, confidence.clone());
        let mut got = lanes();
        let mut spare = lanes();
        normalised.apply(&mut got, &mut spare);
        let filtered = |weights: &EdgeWeights, s: &[f32]| {
            let mut s = s.to_vec();
            weights.filter_weighted(&mut s, &confidence, &weights.normaliser(&confidence));
            s
        };
        for (l, s) in slices.iter().enumerate() {
            let (a, b) = (filtered(&coarse, s), filtered(&fine, s));
            for i in 0..w * h {
                assert!(
                    (got[i][l] - (0.7 * a[i] + 0.3 * b[i])).abs() < 1e-3,
                    "{l} {i}"
                );
            }
        }
        // Without a fine filter: the coarse filter alone.
        let plain = Aggregation {
            coarse: &coarse,
            fine: None,
        };
        let mut got = lanes();
        Normalised::new(&plain, confidence.clone()).apply(&mut got, &mut []);
        for (l, s) in slices.iter().enumerate() {
            let a = filtered(&coarse, s);
            for i in 0..w * h {
                assert!((got[i][l] - a[i]).abs() < 1e-3);
            }
        }
        // The two filters differ, or the blend check above would prove nothing.
        assert!((0..w * h).any(|i| {
            (filtered(&fine, &slices[0])[i] - filtered(&coarse, &slices[0])[i]).abs() > 0.5
        }));
    }

    #[test]
    fn edge_aware_filter_smooths_within_regions_but_not_across_edges() {
        // Guide: left half 0, right half 200. Input: noise-free step plus one spike on the left.
        let guide = Raster::from_fn(20, 4, |x, _| if x < 10 { 0.0 } else { 200.0 });
        let weights = EdgeWeights::new(&guide, 8.0, 10.0);
        let mut img: Vec<f32> = (0..80)
            .map(|i| if i % 20 < 10 { 1.0 } else { 5.0 })
            .collect();
        img[2 * 20 + 4] = 3.0;
        weights.filter(&mut img);
        // The right side stays at 5 (the edge blocks the left's values)...
        assert!(
            (img[2 * 20 + 15] - 5.0).abs() < 0.01,
            "{}",
            img[2 * 20 + 15]
        );
        // ...and the spike is spread over the left side.
        assert!(img[2 * 20 + 4] < 2.0 && img[2 * 20 + 4] > 1.0);
        assert!((img[20] - 1.0).abs() < 0.5);
    }

    #[test]
    fn only_textureless_pixels_take_the_plane_priors_when_gated() {
        // Left half textured: a steep cost curve with its minimum at inverse depth 0.58, between
        // the fixed hypotheses 0.5 and 1.5 and next to the prior 0.6. Right half textureless: a
        // dip of 0.05 at 0.6. An edge in the guide keeps the halves apart.
        let (w, h) = (20usize, 4usize);
        let levels = InverseDepthLevels::new(0.5, 10.0, 96);
        let mut data = Vec::with_capacity(w * h * levels.count);
        for i in 0..w * h {
            for l in 0..levels.count {
                let s = levels.at(l);
                data.push(if i % w < 10 {
                    (s - 0.58).abs()
                } else {
                    0.5 - 0.05 * (1.0 - (s - 0.6).abs() / 0.1).max(0.0)
                });
            }
        }
        let curves = CostCurves {
            width: w as u32,
            height: h as u32,
            inv_step: 1.0 / levels.step,
            levels,
            data,
        };
        let guide = Raster::from_fn(w as u32, h as u32, |x, _| if x < 10 { 0.0 } else { 200.0 });
        let weights = EdgeWeights::new(&guide, 2.0, 5.0);
        let aggregation = Aggregation {
            coarse: &weights,
            fine: None,
        };
        let rays = vec![Vec3::Z; w * h];
        let fixed = [0.25f32, 0.5, 1.5].map(|s| Vec3::new(0.0, 0.0, -s));
        let priors = [Vec3::new(0.0, 0.0, -0.6)];
        let run = |gate: f32| {
            plane_soft_argmax_with_priors(
                &curves,
                &rays,
                &fixed,
                &priors,
                &aggregation,
                0.002,
                gate,
            )
            .planes
        };
        let (left, right) = (2 * w + 3, 2 * w + 16);
        let everywhere = run(0.0);
        assert!(
            (everywhere[left].z + 0.6).abs() < 1e-3,
            "{}",
            everywhere[left]
        );
        assert!(
            (everywhere[right].z + 0.6).abs() < 1e-3,
            "{}",
            everywhere[right]
        );
        let gated = run(0.2);
        assert!((gated[left].z + 0.5).abs() < 1e-3, "{}", gated[left]);
        assert!((gated[right].z + 0.6).abs() < 1e-3, "{}", gated[right]);
        // Without priors the textureless half has no plane of its own at 0.6.
        let none = plane_soft_argmax(&curves, &rays, &fixed, &aggregation, 0.002).planes;
        assert!((none[right].z + 0.6).abs() > 0.05, "{}", none[right]);
    }

    #[test]
    fn softmin_of_a_sharp_minimum_is_that_hypothesis_with_high_confidence() {
        let hyps = [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, -0.5),
            Vec3::new(0.5, 0.0, -0.5),
        ];
        let run = |costs: [f32; 3]| {
            let mut s = Softmin::default();
            for (c, p) in costs.iter().zip(hyps) {
                s.push(*c, p, 0.01);
            }
            s.finish(3, 0.01)
        };
        let (p, conf) = run([1.0, 0.0, 1.0]);
        assert!((p - hyps[1]).length() < 1e-6 && conf > 0.99);
        // Flat costs: the mean hypothesis, no confidence.
        let (p, conf) = run([0.5, 0.5, 0.5]);
        assert!((p - (hyps[0] + hyps[1] + hyps[2]) / 3.0).length() < 1e-5);
        assert!(conf < 1e-4, "{conf}");
    }

    #[test]
    fn approximate_exp_is_within_its_bound() {
        for i in 0..=2000 {
            let x = -20.0 * i as f32 / 2000.0;
            let (a, e) = (exp_approx(x), x.exp());
            assert!(((a - e) / e).abs() < 5e-6, "{x}: {a} vs {e}");
        }
        assert_eq!(exp_approx(0.0), 1.0);
    }

    #[test]
    fn block_pushes_give_the_closed_form_softmin() {
        let hyps: Vec<Vec3> = (0..11)
            .map(|i| Vec3::new(i as f32 * 0.1, -0.05 * i as f32, -0.5))
            .collect();
        let costs = [
            0.30,
            0.10,
            0.12,
            0.50,
            0.11,
            0.2,
            0.105,
            f32::INFINITY,
            0.13,
            0.09,
            0.4,
        ];
        let t = 0.01;
        // Σ wⱼ pⱼ / Σ wⱼ with wⱼ = exp(−(cⱼ − min c)/T) over the finite costs, in f64.
        let best = 0.09f64;
        let (mut w_sum, mut wc_sum, mut p_sum) = (0.0f64, 0.0f64, glam::DVec3::ZERO);
        for (c, p) in costs.iter().zip(&hyps).filter(|(c, _)| c.is_finite()) {
            let w = (-(f64::from(*c) - best) / t).exp();
            w_sum += w;
            wc_sum += w * f64::from(*c);
            p_sum += p.as_dvec3() * w;
        }
        let expected_p = (p_sum / w_sum).as_vec3();
        let entropy = (wc_sum / w_sum - best) / t + w_sum.ln();
        let expected_conf = (1.0 - entropy / 11f64.ln()) as f32;
        let mut blocks = Softmin::default();
        for (c, p) in costs.chunks(LANES).zip(hyps.chunks(LANES)) {
            blocks.push_block(c, p, t as f32);
        }
        let (p, conf) = blocks.finish(11, t as f32);
        assert!((p - expected_p).length() < 1e-5, "{p:?} vs {expected_p:?}");
        assert!(
            (conf - expected_conf).abs() < 1e-4,
            "{conf} vs {expected_conf}"
        );
    }

    #[test]
    fn softmin_partials_merge_in_any_order() {
        let hyps: Vec<Vec3> = (0..6)
            .map(|i| Vec3::new(i as f32 * 0.1, 0.0, -0.5))
            .collect();
        let costs = [0.30, 0.10, 0.12, 0.50, 0.11, 0.2];
        let t = 0.05;
        let mut all = Softmin::default();
        for (c, p) in costs.iter().zip(&hyps) {
            all.push(*c, *p, t);
        }
        let (mut a, mut b) = (Softmin::default(), Softmin::default());
        for (k, (c, p)) in costs.iter().zip(&hyps).enumerate() {
            if k % 2 == 0 {
                a.push(*c, *p, t)
            } else {
                b.push(*c, *p, t)
            }
        }
        b.merge(a, t);
        let (x, y) = (all.finish(6, t), b.finish(6, t));
        assert!((x.0 - y.0).length() < 1e-5 && (x.1 - y.1).abs() < 1e-5);
    }
}
