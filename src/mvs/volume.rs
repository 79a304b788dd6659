//! The coarse plane volume: every slanted hypothesis' cost at every pixel, edge-aware aggregation,
//! and the soft-argmax to per-pixel plane parameters with a confidence (paper §3.2, reference §4.5).
//!
//! Layout of the volume: `[hypothesis][pixel]`, pixel row-major, so each hypothesis' cost slice is
//! one contiguous image for the edge-aware filter.

use super::cost::CostCurves;
use crate::geometry::Intrinsics;
use crate::raster::Raster;
use glam::Vec3;
use rayon::prelude::*;

/// Cost of a hypothesis at a pixel where it gives no depth inside the sweep's range (behind the
/// camera, nearer than `near`, farther than `far`): such hypotheses must lose.
pub const OUT_OF_RANGE_COST: f32 = 2.0;
/// Cost where the depth is in range but no source sees the point: uninformative, the typical cost
/// of a mismatch, so it neither wins nor loses by itself.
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
        }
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

    /// Filters an image in place: forward and backward passes along rows, then along columns.
    pub fn filter(&self, img: &mut [f32]) {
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
            let (mut sum, mut n, mut min) = (0.0f32, 0u32, f32::INFINITY);
            for &c in curve
                .iter()
                .filter(|c| **c < super::cost::INVALID_THRESHOLD)
            {
                sum += c;
                n += 1;
                min = min.min(c);
            }
            if n < 2 {
                1e-3
            } else {
                (sum / n as f32 - min).max(0.0) + 1e-3
            }
        })
        .collect()
}

/// Hypotheses processed side by side (one SIMD register of f32).
pub const LANES: usize = 8;
/// One value per lane.
pub type Lane = [f32; LANES];

/// The aggregated hypothesis volume, `data[block][pixel][lane]` with hypothesis `block·LANES + lane`;
/// padding lanes past the last hypothesis hold +∞.
#[derive(Debug, Clone)]
pub struct Volume {
    /// Pixels per slice.
    pub pixels: usize,
    /// Number of real hypotheses.
    pub hypotheses: usize,
    /// Blocks of [`LANES`] slices.
    pub data: Vec<Lane>,
}

impl Volume {
    /// Cost of hypothesis `j` at pixel `i`.
    #[inline]
    pub fn get(&self, j: usize, i: usize) -> f32 {
        self.data[(j / LANES) * self.pixels + i][j % LANES]
    }
}

/// Costs of all hypotheses at all pixels of the (pooled) cost curves, each slice aggregated with
/// the confidence-weighted edge-aware filter. `rays[pixel] = K⁻¹ (u, v, 1)` of the curves' grid.
pub fn plane_volume(
    curves: &CostCurves,
    rays: &[Vec3],
    hypotheses: &[Vec3],
    weights: &EdgeWeights,
) -> Volume {
    let n = curves.width as usize * curves.height as usize;
    let confidence = curve_confidence(curves);
    let norm = weights.normaliser(&confidence);
    let blocks = hypotheses.len().div_ceil(LANES);
    // Lookups pixel by pixel (one pixel's curve stays in L1 for all hypotheses), written as
    // `[pixel][block]` lanes; padding lanes are 0 during filtering and +∞ afterwards.
    let mut by_pixel = vec![[0.0f32; LANES]; n * blocks];
    by_pixel
        .par_chunks_mut(blocks)
        .enumerate()
        .for_each(|(i, out)| {
            let r = rays[i];
            for (j, p) in hypotheses.iter().enumerate() {
                out[j / LANES][j % LANES] = hypothesis_cost(curves, i, -p.dot(r));
            }
        });
    let mut data = vec![[0.0f32; LANES]; blocks * n];
    data.par_chunks_mut(n).enumerate().for_each(|(b, slice)| {
        for (i, c) in slice.iter_mut().enumerate() {
            *c = by_pixel[i * blocks + b];
        }
        weights.filter_weighted_lanes(slice, &confidence, &norm);
        let real = hypotheses.len().saturating_sub(b * LANES).min(LANES);
        for c in slice.iter_mut() {
            for v in c.iter_mut().skip(real) {
                *v = f32::INFINITY;
            }
        }
    });
    Volume {
        pixels: n,
        hypotheses: hypotheses.len(),
        data,
    }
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

/// Pixels per task of the soft-argmax: small enough that a chunk's accumulators stay in L1 while
/// the blocks stream past.
const SOFTMAX_CHUNK: usize = 256;

/// Softmin over hypotheses with temperature `temperature` (cost units), per pixel.
pub fn soft_argmax(volume: &Volume, hypotheses: &[Vec3], temperature: f32) -> SoftArgmax {
    let nh = hypotheses.len();
    let n = volume.pixels;
    let blocks = nh.div_ceil(LANES);
    let ln_n = (nh as f32).ln().max(1e-6);
    let mut planes = vec![Vec3::ZERO; n];
    let mut confidence = vec![0.0f32; n];
    planes
        .par_chunks_mut(SOFTMAX_CHUNK)
        .zip(confidence.par_chunks_mut(SOFTMAX_CHUNK))
        .enumerate()
        .for_each(|(chunk, (out_p, out_c))| {
            let start = chunk * SOFTMAX_CHUNK;
            let len = out_p.len();
            // Block-major passes: each block's lanes for this chunk are contiguous in memory.
            let mut best = vec![f32::INFINITY; len];
            for b in 0..blocks {
                let slice = &volume.data[b * n + start..b * n + start + len];
                for (m, c) in best.iter_mut().zip(slice) {
                    for v in c {
                        *m = m.min(*v);
                    }
                }
            }
            let mut wsum = vec![0.0f32; len];
            let mut ent = vec![0.0f32; len];
            out_p.fill(Vec3::ZERO);
            for b in 0..blocks {
                let slice = &volume.data[b * n + start..b * n + start + len];
                for (k, c) in slice.iter().enumerate() {
                    for (l, v) in c.iter().enumerate() {
                        let e = (best[k] - v) / temperature;
                        if e < -20.0 {
                            continue; // weight < 2e-9 (and the +∞ padding lanes): skip the exp
                        }
                        let w = e.exp();
                        wsum[k] += w;
                        ent[k] -= w * e;
                        out_p[k] += hypotheses[b * LANES + l] * w;
                    }
                }
            }
            for k in 0..len {
                out_p[k] /= wsum[k];
                // H = −Σ q ln q with q = w / W: H = ln W − Σ w·e / W.
                let entropy = wsum[k].ln() + ent[k] / wsum[k];
                out_c[k] = (1.0 - entropy / ln_n).clamp(0.0, 1.0);
            }
        });
    SoftArgmax { planes, confidence }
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

    #[test]
    fn lane_filter_matches_the_scalar_filter() {
        let guide = Raster::from_fn(13, 7, |x, y| ((x * 37 + y * 11) % 50) as f32 * 4.0);
        let weights = EdgeWeights::new(&guide, 5.0, 20.0);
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
    fn soft_argmax_of_a_sharp_minimum_is_that_hypothesis_with_high_confidence() {
        let hyps = vec![
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, -0.5),
            Vec3::new(0.5, 0.0, -0.5),
        ];
        // One pixel: costs 1.0, 0.0, 1.0 at a low temperature.
        let vol = |c: [f32; 3]| Volume {
            pixels: 1,
            hypotheses: 3,
            data: vec![[
                c[0],
                c[1],
                c[2],
                f32::INFINITY,
                f32::INFINITY,
                f32::INFINITY,
                f32::INFINITY,
                f32::INFINITY,
            ]],
        };
        let sa = soft_argmax(&vol([1.0, 0.0, 1.0]), &hyps, 0.01);
        assert!((sa.planes[0] - hyps[1]).length() < 1e-6);
        assert!(sa.confidence[0] > 0.99);
        // Flat costs: the mean hypothesis, no confidence.
        let sa = soft_argmax(&vol([0.5, 0.5, 0.5]), &hyps, 0.01);
        assert!((sa.planes[0] - (hyps[0] + hyps[1] + hyps[2]) / 3.0).length() < 1e-6);
        assert!(sa.confidence[0] < 1e-5);
    }
}
