//! From working resolution to full resolution: joint (cross) bilateral upsampling (2×2 taps) of the plane
//! parameters guided by the full-resolution image — a training-free analogue of the paper's learned
//! convex upsampling — and the pixel-planar depth `D = −1 / (pᵀ K⁻¹ x̃)`.
//!
//! Plane parameters of one target camera average meaningfully (soft pooling does the same), and on a
//! planar region they are constant, so upsampling p instead of depth keeps planes planar.

use crate::geometry::Intrinsics;
use crate::raster::{DepthMap, Raster};
use glam::Vec3;
use rayon::prelude::*;

/// Depths beyond this are reported invalid (0), metres.
pub const MAX_DEPTH_M: f32 = 20.0;

/// Upsamples per-pixel planes and confidence by an integer `factor`: each output pixel blends the
/// 2×2 low-resolution samples around its position with bilinear × range × confidence weights (range
/// from the full-resolution guide against each sample's low-resolution guide value).
pub fn upsample_planes(
    planes: &[Vec3],
    confidence: &[f32],
    guide_lo: &Raster<f32>,
    guide_hi: &Raster<f32>,
    factor: u32,
    sigma_r: f32,
) -> (Raster<[f32; 3]>, Raster<f32>) {
    let (wl, hl) = (guide_lo.width() as usize, guide_lo.height() as usize);
    let (wh, hh) = (guide_hi.width() as usize, guide_hi.height() as usize);
    let f = factor.max(1) as f32;
    let gl = guide_lo.as_slice();
    let gh = guide_hi.as_slice();
    // Range weights by |Δgrey| in whole grey levels: no exp in the per-pixel loop.
    let range_lut: Vec<f32> = (0..256).map(|d| (-(d as f32) / sigma_r).exp()).collect();
    // Per column: the left low-res sample and the bilinear weight of the right one.
    let columns: Vec<(usize, f32)> = (0..wh)
        .map(|xh| {
            let x = ((xh as f32 + 0.5) / f - 0.5).clamp(0.0, (wl - 1) as f32);
            let x0 = (x as usize).min(wl.saturating_sub(2));
            (x0, x - x0 as f32)
        })
        .collect();
    let mut out_p = vec![[0.0f32; 3]; wh * hh];
    let mut out_c = vec![0.0f32; wh * hh];
    let x_step = usize::from(wl > 1);
    let y_step = if hl > 1 { wl } else { 0 };
    out_p
        .par_chunks_mut(wh)
        .zip(out_c.par_chunks_mut(wh))
        .enumerate()
        .for_each(|(yh, (row_p, row_c))| {
            let y = ((yh as f32 + 0.5) / f - 0.5).clamp(0.0, (hl - 1) as f32);
            let y0 = (y as usize).min(hl.saturating_sub(2));
            let fy = y - y0 as f32;
            for (xh, &(x0, fx)) in columns.iter().enumerate() {
                let g = gh[yh * wh + xh];
                let i = y0 * wl + x0;
                let taps = [
                    (i, (1.0 - fx) * (1.0 - fy)),
                    (i + x_step, fx * (1.0 - fy)),
                    (i + y_step, (1.0 - fx) * fy),
                    (i + y_step + x_step, fx * fy),
                ];
                let (mut acc, mut wsum, mut conf) = (Vec3::ZERO, 0.0f32, 0.0f32);
                for (j, spatial) in taps {
                    let range = range_lut[((g - gl[j]).abs() as usize).min(255)];
                    let wgt = spatial * range * (confidence[j] + 0.05) + 1e-9;
                    acc += planes[j] * wgt;
                    wsum += wgt;
                    conf += confidence[j] * spatial;
                }
                row_p[xh] = (acc / wsum).to_array();
                row_c[xh] = conf;
            }
        });
    let size_ok = "sizes from the guide";
    (
        Raster::from_vec(wh as u32, hh as u32, out_p).expect(size_ok),
        Raster::from_vec(wh as u32, hh as u32, out_c).expect(size_ok),
    )
}

/// Pixel-planar depth of a per-pixel plane map: `D = −1 / (pᵀ K⁻¹ x̃)`, 0 where the plane gives no
/// depth in (0, [`MAX_DEPTH_M`]].
pub fn depth_from_planes(planes: &Raster<[f32; 3]>, k: &Intrinsics) -> DepthMap {
    let (w, h) = planes.size();
    let kinv = k.k_inv_f32();
    let mut out = vec![0.0f32; w as usize * h as usize];
    out.par_chunks_mut(w as usize)
        .zip(planes.as_slice().par_chunks(w as usize))
        .enumerate()
        .for_each(|(y, (row, prow))| {
            for (x, (d, p)) in row.iter_mut().zip(prow).enumerate() {
                let r = kinv * Vec3::new(x as f32, y as f32, 1.0);
                let p = Vec3::from_array(*p);
                let depth = -1.0 / p.dot(r);
                *d = if depth.is_finite() && depth > 0.0 && depth <= MAX_DEPTH_M {
                    depth
                } else {
                    0.0
                };
            }
        });
    Raster::from_vec(w, h, out).expect("sizes from the plane map")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_planes_upsample_to_the_same_plane_and_exact_depth() {
        let p = Vec3::new(0.1, -0.05, -0.4);
        let lo = Raster::filled(8, 6, 100.0f32);
        let hi = Raster::filled(32, 24, 100.0f32);
        let (planes, conf) = upsample_planes(&vec![p; 48], &[0.7; 48], &lo, &hi, 4, 10.0);
        assert_eq!(planes.size(), (32, 24));
        for q in planes.as_slice() {
            assert!((Vec3::from_array(*q) - p).length() < 1e-6);
        }
        assert!((conf.get(5, 5) - 0.7).abs() < 1e-3);
        let k = Intrinsics::new(30.0, 30.0, 15.5, 11.5, 32, 24).unwrap();
        let d = depth_from_planes(&planes, &k);
        let expected = -1.0 / p.dot(k.k_inv_f32() * Vec3::new(3.0, 7.0, 1.0));
        assert!((d.get(3, 7) - expected).abs() < 1e-5);
    }

    #[test]
    fn upsampling_respects_guide_edges() {
        // Two planes split at an edge of the guide: full-res pixels take the plane of their side.
        let (a, b) = (Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.0, 0.0, -0.25));
        let planes: Vec<Vec3> = (0..48).map(|i| if i % 8 < 4 { a } else { b }).collect();
        let lo = Raster::from_fn(8, 6, |x, _| if x < 4 { 20.0 } else { 220.0 });
        let hi = Raster::from_fn(32, 24, |x, _| if x < 16 { 20.0 } else { 220.0 });
        let (up, _) = upsample_planes(&planes, &[1.0; 48], &lo, &hi, 4, 10.0);
        assert!((Vec3::from_array(*up.get(15, 10)) - a).length() < 1e-3);
        assert!((Vec3::from_array(*up.get(16, 10)) - b).length() < 1e-3);
    }
}
