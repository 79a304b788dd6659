//! Matching cost of the target against warped sources, per pixel, on a dense grid of inverse depths.
//!
//! For a target pixel x with ray `r = K_t⁻¹ x̃` and a plane p, the homography `H = K_s (R − t pᵀ) K_t⁻¹`
//! sends x to `K_s (R r − t (pᵀ r))`, and `−pᵀ r = 1/D` is the inverse depth the plane gives that pixel.
//! The warp of a pixel therefore depends on the hypothesis only through its inverse depth there. We
//! evaluate the warp (the same formula, written `y = A x̃ + b s` with `A = K_s R K_t⁻¹`, `b = K_s t`,
//! `s = 1/D`) once per pixel on a dense inverse-depth grid and keep, per pixel, the matching cost
//! along it; every slanted hypothesis — the 512 of the coarse volume and the continuous ones of
//! refinement — then reads its cost at each pixel by interpolating that curve. This costs one warp
//! per (pixel, level, source) instead of one per (pixel, hypothesis, source), with the hypotheses'
//! slant entering through which level each pixel of a window reads. [`reference_plane_cost`] is the
//! direct per-hypothesis homography warp, kept as the oracle of the tests.
//!
//! Layout of [`CostCurves::data`]: `[pixel][level]`, pixel row-major, so one pixel's curve is
//! contiguous for the lookups of the plane stages.

use super::features::FrameFeatures;
use crate::geometry::Pose;
use crate::raster::Raster;
use glam::{Mat3, Vec3};
use rayon::prelude::*;

/// Marker of a (pixel, level) that no source sees.
pub const INVALID_COST: f32 = 1e6;
/// Anything above this is treated as invalid after interpolation.
pub const INVALID_THRESHOLD: f32 = 1e5;
/// Per-sample costs are truncated here (robust L1: occlusions and specularities cost no more than
/// a plain mismatch). Standardised-intensity units.
pub const TRUNCATION: f32 = 1.5;
/// Largest amount by which one source's cost may exceed the best source's in the combination
/// (occlusion robustness), standardised-intensity units.
pub const SOURCE_OCCLUSION_MARGIN: f32 = 0.3;

/// A uniform grid of inverse depths `s_ℓ = min + ℓ·step`, 1/m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseDepthLevels {
    /// Smallest inverse depth (farthest depth), 1/m.
    pub min: f32,
    /// Spacing, 1/m.
    pub step: f32,
    /// Number of levels.
    pub count: usize,
}

impl InverseDepthLevels {
    /// `count` levels covering depths `[near_m, far_m]`.
    pub fn new(near_m: f32, far_m: f32, count: usize) -> Self {
        let count = count.max(2);
        let (lo, hi) = (1.0 / far_m, 1.0 / near_m);
        Self {
            min: lo,
            step: (hi - lo) / (count - 1) as f32,
            count,
        }
    }

    /// Inverse depth of level ℓ.
    pub fn at(&self, level: usize) -> f32 {
        self.min + self.step * level as f32
    }

    /// Fractional level of an inverse depth (may be outside `[0, count − 1]`).
    pub fn position(&self, s: f32) -> f32 {
        (s - self.min) / self.step
    }
}

/// The warp of one source: `y = a · (u, v, 1) + b · s`, source pixel `(y₀, y₁) / y₂`.
#[derive(Debug, Clone, Copy)]
pub struct SourceWarp<'a> {
    /// The source's features.
    pub features: &'a FrameFeatures,
    /// `K_s R K_t⁻¹` (f32).
    pub a: Mat3,
    /// `K_s t` (f32).
    pub b: Vec3,
}

impl<'a> SourceWarp<'a> {
    /// The warp from the target's working-resolution camera into a source's.
    pub fn new(target: &FrameFeatures, source: &'a FrameFeatures, src_from_tgt: &Pose) -> Self {
        let a = source.intrinsics.k() * src_from_tgt.rotation * target.intrinsics.k_inv();
        let b = source.intrinsics.k() * src_from_tgt.translation;
        Self {
            features: source,
            a: a.as_mat3(),
            b: b.as_vec3(),
        }
    }
}

/// Per-pixel matching-cost curves over inverse depth.
#[derive(Debug, Clone)]
pub struct CostCurves {
    /// Width of the grid, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// The inverse-depth grid.
    pub levels: InverseDepthLevels,
    /// `[pixel][level]` costs; [`INVALID_COST`] where no source sees the point.
    pub data: Vec<f32>,
    /// `1 / levels.step`, for the lookups.
    pub inv_step: f32,
}

impl CostCurves {
    /// The cost of pixel `index` at inverse depth `s` by linear interpolation; `None` outside the
    /// grid or where no source sees it.
    #[inline]
    pub fn sample(&self, index: usize, s: f32) -> Option<f32> {
        let pos = self.levels.position(s);
        let last = (self.levels.count - 1) as f32;
        if !(0.0..=last).contains(&pos) {
            return None;
        }
        let l = (pos as usize).min(self.levels.count - 2);
        let f = pos - l as f32;
        let base = index * self.levels.count + l;
        let c = self.data[base] + f * (self.data[base + 1] - self.data[base]);
        (c < INVALID_THRESHOLD).then_some(c)
    }

    /// Replaces the unseen levels of every curve (at least two levels seen) by the mean of its seen
    /// levels. A fixed cost for unseen levels is not neutral: on a textureless surface every seen
    /// level costs little, so near hypotheses that leave the source images (large parallax at the
    /// image border) lost to far ones that stay in view. The curve's own mean neither wins nor
    /// loses against the levels that were measured.
    pub fn fill_unseen_with_mean(&mut self) {
        let l = self.levels.count;
        self.data.par_chunks_mut(l).for_each(|curve| {
            let (mut sum, mut n) = (0.0f32, 0.0f32);
            for &c in curve.iter() {
                let seen = c < INVALID_THRESHOLD;
                sum += if seen { c } else { 0.0 };
                n += if seen { 1.0 } else { 0.0 };
            }
            if n >= 2.0 && n < l as f32 {
                let mean = sum / n;
                for c in curve.iter_mut() {
                    if *c >= INVALID_THRESHOLD {
                        *c = mean;
                    }
                }
            }
        });
    }

    /// Averages `factor × factor` blocks of pixels (valid levels only), for the coarse volume.
    /// `storage` is a buffer to reuse (any length and content; every cost is written).
    pub fn pooled(&self, factor: u32, storage: Vec<f32>) -> CostCurves {
        let f = factor.max(1) as usize;
        let (w, h) = (self.width as usize / f, self.height as usize / f);
        let l = self.levels.count;
        let sw = self.width as usize;
        let mut data = reuse(storage, w * h * l);
        data.par_chunks_mut(w * l).enumerate().for_each(|(y, row)| {
            // Whole curves are added level-wise (contiguous, so the loops vectorise).
            let (mut acc, mut n) = (vec![0.0f32; l], vec![0.0f32; l]);
            for (x, out) in row.chunks_exact_mut(l).enumerate() {
                acc.fill(0.0);
                n.fill(0.0);
                for dy in 0..f {
                    for dx in 0..f {
                        let start = ((y * f + dy) * sw + x * f + dx) * l;
                        for ((a, k), &c) in
                            acc.iter_mut().zip(&mut n).zip(&self.data[start..start + l])
                        {
                            let seen = c < INVALID_THRESHOLD;
                            *a += if seen { c } else { 0.0 };
                            *k += if seen { 1.0 } else { 0.0 };
                        }
                    }
                }
                for ((o, &a), &k) in out.iter_mut().zip(&acc).zip(&n) {
                    *o = if k > 0.0 { a / k } else { INVALID_COST };
                }
            }
        });
        CostCurves {
            width: w as u32,
            height: h as u32,
            levels: self.levels,
            data,
            inv_step: self.inv_step,
        }
    }
}

/// Bilinear sample of a raster at (x, y); `None` outside `[0, w−1] × [0, h−1]` (only in-view
/// samples count, unlike the reference's zero padding).
#[inline]
pub fn bilinear(r: &Raster<f32>, x: f32, y: f32) -> Option<f32> {
    let (w, h) = (r.width() as usize, r.height() as usize);
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) {
        return None;
    }
    let (x0, y0) = (
        (x as usize).min(w.saturating_sub(2)),
        (y as usize).min(h.saturating_sub(2)),
    );
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let d = r.as_slice();
    let i = y0 * w + x0;
    let (x1, y1) = (usize::from(w > 1), if h > 1 { w } else { 0 });
    let top = d[i] + fx * (d[i + x1] - d[i]);
    let bottom = d[i + y1] + fx * (d[i + y1 + x1] - d[i + y1]);
    Some(top + fy * (bottom - top))
}

/// Combines per-source costs: the mean, with each cost capped at the best one plus
/// [`SOURCE_OCCLUSION_MARGIN`], so a source that sees an occluder instead of the target point adds at
/// most that margin while agreeing sources average their noise down.
#[inline]
fn combine(costs: &[f32]) -> f32 {
    let mut best = f32::INFINITY;
    for &c in costs {
        best = best.min(c);
    }
    if !best.is_finite() {
        return INVALID_COST;
    }
    let cap = best + SOURCE_OCCLUSION_MARGIN;
    let (mut acc, mut n) = (0.0, 0u32);
    for &c in costs.iter().filter(|c| c.is_finite()) {
        acc += c.min(cap);
        n += 1;
    }
    acc / n as f32
}

/// Most source views a target may use at once.
pub const MAX_SOURCES: usize = 8;

/// `storage` resized to `len` costs, its allocation kept: a stream reuses the previous frame's
/// curves instead of allocating several MB per frame, which the system allocator hands back to the
/// kernel and page-faults in again (the MVS bench with 2 sources: 29.1 ms allocating, 23.5-24.9
/// ms reusing, 21.3 ms with glibc's trimming turned off).
fn reuse(mut storage: Vec<f32>, len: usize) -> Vec<f32> {
    storage.clear();
    storage.resize(len, INVALID_COST);
    storage
}

/// Cost curves of the target against the warped sources (at most [`MAX_SOURCES`]). `storage` is a
/// buffer to reuse (any length and content; every cost is written).
pub fn cost_curves(
    target: &FrameFeatures,
    sources: &[SourceWarp],
    levels: InverseDepthLevels,
    storage: Vec<f32>,
) -> CostCurves {
    let (w, h) = (
        target.descriptor.width() as usize,
        target.descriptor.height() as usize,
    );
    let l = levels.count;
    let sources = &sources[..sources.len().min(MAX_SOURCES)];
    let mut data = reuse(storage, w * h * l);
    data.par_chunks_mut(w * l).enumerate().for_each(|(v, row)| {
        let zt = target.descriptor.row(v as u32);
        // Per-source costs of one pixel along all levels (∞ = not in view), and the combination's
        // per-level scratch; loops run over levels innermost so they vectorise.
        let mut per_source = vec![f32::INFINITY; sources.len() * l];
        let (mut best, mut acc, mut count) = (vec![0.0f32; l], vec![0.0f32; l], vec![0.0f32; l]);
        for u in 0..w {
            let x = Vec3::new(u as f32, v as f32, 1.0);
            for (src, costs) in sources.iter().zip(per_source.chunks_exact_mut(l)) {
                sweep_pixel(
                    src,
                    src.a * x + src.b * levels.min,
                    src.b * levels.step,
                    zt[u],
                    costs,
                );
            }
            combine_levels(
                &per_source,
                &mut best,
                &mut acc,
                &mut count,
                &mut row[u * l..(u + 1) * l],
            );
        }
    });
    CostCurves {
        width: w as u32,
        height: h as u32,
        levels,
        data,
        inv_step: 1.0 / levels.step,
    }
}

/// Levels processed together by [`sweep_pixel`]: one AVX register of positions.
const SWEEP_CHUNK: usize = 8;

/// Where one chunk of samples reads a source's descriptor: per sample the index of its 2×2
/// neighbourhood, the bilinear fractions and whether it is in view. Filled in a loop of fixed
/// length that vectorises (out-of-view samples read a clamped in-bounds position and are discarded,
/// since the view border is data-dependent), then read.
#[derive(Default)]
struct SampleChunk {
    index: [usize; SWEEP_CHUNK],
    frac: [(f32, f32); SWEEP_CHUNK],
    inside: [bool; SWEEP_CHUNK],
}

impl SampleChunk {
    /// Sample `k` at source pixel `(xs, ys)` of a `w`-wide descriptor, in view when `ahead` (the
    /// point is in front of the source) and strictly inside `[0, wm1) × [0, hm1)`.
    #[inline]
    fn set(
        &mut self,
        k: usize,
        ahead: bool,
        (xs, ys): (f32, f32),
        w: usize,
        (wm1, hm1): (f32, f32),
    ) {
        let seen = ahead & (xs >= 0.0) & (ys >= 0.0) & (xs < wm1) & (ys < hm1);
        let (xs, ys) = if seen { (xs, ys) } else { (0.0, 0.0) };
        // Through i32, which converts a vector at a time (f32 to usize does not).
        let (x0, y0) = (xs as i32, ys as i32);
        self.frac[k] = (xs - x0 as f32, ys - y0 as f32);
        self.index[k] = y0 as usize * w + x0 as usize;
        self.inside[k] = seen;
    }

    /// The truncated |Δz| of the first `out.len()` samples against target descriptor `z`, ∞ out
    /// of view; `d` is the `w`-wide descriptor.
    #[inline]
    fn costs(&self, d: &[f32], w: usize, z: f32, out: &mut [f32]) {
        for (k, o) in out.iter_mut().enumerate() {
            let (i, (fx, fy)) = (self.index[k], self.frac[k]);
            // One bounds check for the 2×2 neighbourhood.
            let q = &d[i..i + w + 2];
            let top = q[0] + fx * (q[1] - q[0]);
            let bottom = q[w] + fx * (q[w + 1] - q[w]);
            let cost = (z - (top + fy * (bottom - top))).abs().min(TRUNCATION);
            *o = if self.inside[k] { cost } else { f32::INFINITY };
        }
    }
}

/// A source's descriptor as a slice, its width and the in-view bounds `(w − 1, h − 1)`.
fn descriptor_of<'d>(src: &SourceWarp<'d>) -> (&'d [f32], usize, (f32, f32)) {
    let d = &src.features.descriptor;
    let (w, h) = (d.width() as usize, d.height() as usize);
    (d.as_slice(), w, ((w - 1) as f32, (h - 1) as f32))
}

/// One target pixel against one source along the levels: `y = base + ℓ·step_vec`, the source
/// descriptor sampled bilinearly at `(y₀, y₁)/y₂` (strictly inside the image), truncated |Δz|, ∞ out
/// of view, a [`SampleChunk`] of levels at a time.
#[inline]
fn sweep_pixel(src: &SourceWarp, base: Vec3, step_vec: Vec3, z: f32, out: &mut [f32]) {
    let (d, w, bounds) = descriptor_of(src);
    let mut chunk = SampleChunk::default();
    for (c, out) in out.chunks_mut(SWEEP_CHUNK).enumerate() {
        for k in 0..SWEEP_CHUNK {
            let y = base + step_vec * (c * SWEEP_CHUNK + k) as f32;
            let inv = 1.0 / y.z;
            chunk.set(k, y.z > 1e-6, (y.x * inv, y.y * inv), w, bounds);
        }
        chunk.costs(d, w, z, out);
    }
}

/// The truncated |Δz| of up to [`SWEEP_CHUNK`] samples of one target pixel (descriptor `z`) in one
/// source, at the homogeneous source positions `ax + b·s` for the inverse depths `s`; ∞ out of
/// view. A full [`SampleChunk`] is located (padding lanes are discarded), then read.
#[inline]
fn sample_costs(src: &SourceWarp, ax: Vec3, z: f32, s: &[f32], out: &mut [f32]) {
    let (d, w, bounds) = descriptor_of(src);
    let mut chunk = SampleChunk::default();
    for k in 0..SWEEP_CHUNK {
        let y = ax + src.b * s.get(k).copied().unwrap_or(0.0);
        chunk.set(k, y.z > 1e-6, (y.x / y.z, y.y / y.z), w, bounds);
    }
    chunk.costs(d, w, z, out);
}

/// [`combine`] level by level: `per_source` holds each source's curve (`[source][level]`, ∞ = not in
/// view); `best`, `acc` and `count` are scratch of one curve's length.
#[inline]
fn combine_levels(
    per_source: &[f32],
    best: &mut [f32],
    acc: &mut [f32],
    count: &mut [f32],
    out: &mut [f32],
) {
    let l = out.len();
    best.fill(f32::INFINITY);
    acc.fill(0.0);
    count.fill(0.0);
    for costs in per_source.chunks_exact(l) {
        for (b, &c) in best.iter_mut().zip(costs) {
            *b = b.min(c);
        }
    }
    for costs in per_source.chunks_exact(l) {
        for (((a, n), &b), &c) in acc.iter_mut().zip(count.iter_mut()).zip(&*best).zip(costs) {
            let seen = c < f32::INFINITY;
            *a += if seen {
                c.min(b + SOURCE_OCCLUSION_MARGIN)
            } else {
                0.0
            };
            *n += if seen { 1.0 } else { 0.0 };
        }
    }
    for ((o, &a), &n) in out.iter_mut().zip(&*acc).zip(&*count) {
        *o = if n > 0.0 { a / n } else { INVALID_COST };
    }
}

/// The matching costs of target pixel `index` (row-major in the target's working grid) at the
/// inverse depths `s` (written to `out`, same length) by the direct warp — what
/// [`CostCurves::sample`] approximates between levels. Used where the curves' level spacing is too
/// coarse (the final sub-level search); the pixel's warp `A x̃` is formed once for all depths.
pub fn pixel_costs(
    target: &FrameFeatures,
    sources: &[SourceWarp],
    index: usize,
    s: &[f32],
    out: &mut [f32],
) {
    let w = target.descriptor.width() as usize;
    let (u, v) = ((index % w) as f32, (index / w) as f32);
    let z = target.descriptor.as_slice()[index];
    let x = Vec3::new(u, v, 1.0);
    let sources = &sources[..sources.len().min(MAX_SOURCES)];
    let mut ax = [Vec3::ZERO; MAX_SOURCES];
    for (a, src) in ax.iter_mut().zip(sources) {
        *a = src.a * x;
    }
    // Chunks of depths: every source's costs `[source][depth]`, then their level-wise combination.
    let mut per_source = [f32::INFINITY; MAX_SOURCES * SWEEP_CHUNK];
    let mut scratch = [[0.0f32; SWEEP_CHUNK]; 3];
    for (s, out) in s.chunks(SWEEP_CHUNK).zip(out.chunks_mut(SWEEP_CHUNK)) {
        let n = s.len();
        let costs = &mut per_source[..sources.len() * n];
        for ((src, a), costs) in sources.iter().zip(&ax).zip(costs.chunks_exact_mut(n)) {
            sample_costs(src, *a, z, s, costs);
        }
        let [best, acc, count] = &mut scratch;
        combine_levels(costs, &mut best[..n], &mut acc[..n], &mut count[..n], out);
    }
}

/// Oracle: the cost at target pixel (u, v) of plane `p` (target camera, working resolution) by the
/// direct homography warp `H(p)` into every source, combined as in [`cost_curves`].
pub fn reference_plane_cost(
    target: &FrameFeatures,
    sources: &[(&FrameFeatures, Pose)],
    p: glam::DVec3,
    u: u32,
    v: u32,
) -> f32 {
    let z = *target.descriptor.get(u, v);
    let costs: Vec<f32> = sources
        .iter()
        .map(|(src, src_from_tgt)| {
            let h = crate::geometry::plane::homography(
                p,
                &target.intrinsics,
                &src.intrinsics,
                src_from_tgt,
            );
            let y = h * glam::DVec3::new(f64::from(u), f64::from(v), 1.0);
            if y.z <= 1e-9 {
                return f32::INFINITY;
            }
            bilinear(&src.descriptor, (y.x / y.z) as f32, (y.y / y.z) as f32)
                .map_or(f32::INFINITY, |zs| (z - zs).abs().min(TRUNCATION))
        })
        .collect();
    combine(&costs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Intrinsics;

    #[test]
    fn bilinear_by_hand_and_out_of_view() {
        let r = Raster::from_vec(2, 2, vec![0.0, 1.0, 2.0, 3.0]).unwrap();
        assert_eq!(bilinear(&r, 0.5, 0.5), Some(1.5));
        assert_eq!(bilinear(&r, 1.0, 1.0), Some(3.0));
        assert_eq!(bilinear(&r, 0.25, 0.0), Some(0.25));
        assert_eq!(bilinear(&r, -0.01, 0.0), None);
        assert_eq!(bilinear(&r, 0.0, 1.01), None);
    }

    #[test]
    fn pixel_costs_equal_the_one_sample_oracle() {
        // Two sources (one shifted sideways, one forwards), nine depths (a full chunk and one
        // more), pixels whose samples leave the view at some depths.
        let k = Intrinsics::new(20.0, 20.0, 11.5, 7.5, 24, 16).unwrap();
        let features = |id: u64, shift: usize| FrameFeatures {
            frame_id: id,
            intrinsics: k,
            grey: Raster::filled(24, 16, 100.0),
            descriptor: Raster::from_fn(24, 16, |x, y| {
                (((x as usize + shift) * 7 + y as usize * 3) % 11) as f32 * 0.2 - 1.0
            }),
        };
        let (target, left, ahead) = (features(0, 0), features(1, 2), features(2, 5));
        let pose = |t: glam::DVec3| Pose::new(glam::DMat3::IDENTITY, t).unwrap();
        let warps = [
            SourceWarp::new(&target, &left, &pose(glam::DVec3::new(-0.1, 0.0, 0.0))),
            SourceWarp::new(&target, &ahead, &pose(glam::DVec3::new(0.02, 0.01, -0.08))),
        ];
        let depths = [0.1f32, 0.3, 0.7, 1.2, 2.0, 3.5, 5.0, 9.0, -0.5];
        let oracle = |src: &SourceWarp, y: Vec3, z: f32| -> f32 {
            if y.z <= 1e-6 {
                return f32::INFINITY;
            }
            let d = &src.features.descriptor;
            let (xs, ys) = (y.x / y.z, y.y / y.z);
            if !(xs >= 0.0 && ys >= 0.0 && xs < 23.0 && ys < 15.0) {
                return f32::INFINITY;
            }
            bilinear(d, xs, ys).map_or(f32::INFINITY, |zs| (z - zs).abs().min(TRUNCATION))
        };
        let mut unseen = 0;
        for index in [0usize, 5, 100, 200, 383] {
            let mut out = [0.0f32; 9];
            pixel_costs(&target, &warps, index, &depths, &mut out);
            let (u, v) = ((index % 24) as f32, (index / 24) as f32);
            let z = target.descriptor.as_slice()[index];
            for (&s, &got) in depths.iter().zip(&out) {
                let costs = warps
                    .iter()
                    .map(|w| oracle(w, w.a * Vec3::new(u, v, 1.0) + w.b * s, z));
                let costs: Vec<f32> = costs.collect();
                unseen += costs.iter().filter(|c| c.is_infinite()).count();
                assert_eq!(
                    got.to_bits(),
                    combine(&costs).to_bits(),
                    "pixel {index}, s {s}"
                );
            }
        }
        assert!(unseen > 0, "some samples leave the view");
    }

    #[test]
    fn unseen_levels_take_the_mean_of_the_seen_ones() {
        let levels = InverseDepthLevels::new(0.5, 10.0, 4);
        let mut curves = CostCurves {
            width: 3,
            height: 1,
            levels,
            data: vec![
                0.2,
                INVALID_COST,
                0.4,
                0.9, // mean of the seen: 0.5
                INVALID_COST,
                0.3,
                INVALID_COST,
                INVALID_COST, // one seen level: no mean
                0.1,
                0.2,
                0.3,
                0.4, // all seen: unchanged
            ],
            inv_step: 1.0 / levels.step,
        };
        curves.fill_unseen_with_mean();
        let want = [0.2, 0.5, 0.4, 0.9];
        for (got, want) in curves.data[..4].iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert_eq!(curves.data[4], INVALID_COST);
        assert_eq!(curves.data[6], INVALID_COST);
        assert_eq!(&curves.data[8..], &[0.1, 0.2, 0.3, 0.4]);
    }

    #[test]
    fn levels_span_the_depth_range() {
        let l = InverseDepthLevels::new(0.5, 10.0, 20);
        assert!((l.at(0) - 0.1).abs() < 1e-6 && (l.at(19) - 2.0).abs() < 1e-5);
        assert!((l.position(0.1 + 3.0 * l.step) - 3.0).abs() < 1e-4);
    }

    #[test]
    fn combination_caps_an_occluded_source() {
        assert_eq!(combine(&[0.3]), 0.3);
        // 1.4 is capped at 0.1 + 0.3: mean (0.1 + 0.4) / 2.
        assert!((combine(&[0.1, 1.4]) - 0.25).abs() < 1e-6);
        assert!((combine(&[0.2, 0.3]) - 0.25).abs() < 1e-6);
        assert_eq!(combine(&[f32::INFINITY, 0.7]), 0.7);
        assert_eq!(combine(&[f32::INFINITY]), INVALID_COST);
    }

    #[test]
    fn level_wise_combination_matches_the_scalar_one() {
        let inf = f32::INFINITY;
        // Two sources over four levels: both seen, one occluded, one unseen, none seen.
        let per_source = [0.1, 0.2, inf, inf, 1.4, 0.3, 0.7, inf];
        let (mut best, mut acc, mut count, mut out) = ([0.0; 4], [0.0; 4], [0.0; 4], [0.0; 4]);
        combine_levels(&per_source, &mut best, &mut acc, &mut count, &mut out);
        for lv in 0..4 {
            assert_eq!(
                out[lv],
                combine(&[per_source[lv], per_source[4 + lv]]),
                "level {lv}"
            );
        }
    }
}
