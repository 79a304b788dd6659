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

/// Where each output pixel reads the low-resolution grid (one axis): the first of its two taps and
/// the bilinear weight of the second.
fn taps_along(n_hi: usize, n_lo: usize, factor: f32) -> Vec<(usize, f32)> {
    (0..n_hi)
        .map(|xh| {
            let x = ((xh as f32 + 0.5) / factor - 0.5).clamp(0.0, (n_lo - 1) as f32);
            let x0 = (x as usize).min(n_lo.saturating_sub(2));
            (x0, x - x0 as f32)
        })
        .collect()
}

/// The joint-bilateral blend of the 2×2 low-resolution planes around one output pixel with guide
/// value `g`: bilinear × range × confidence weights. Returns the plane and the bilinear confidence.
#[inline]
#[allow(clippy::too_many_arguments)]
fn blend(
    planes: &[Vec3],
    confidence: &[f32],
    gl: &[f32],
    range_lut: &[f32; 256],
    i: usize,
    (x_step, y_step): (usize, usize),
    (fx, fy): (f32, f32),
    g: f32,
) -> (Vec3, f32) {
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
    (acc / wsum, conf)
}

/// Range weights by |Δgrey| in whole grey levels: no exp in the per-pixel loops.
fn range_weights(sigma_r: f32) -> [f32; 256] {
    std::array::from_fn(|d| (-(d as f32) / sigma_r).exp())
}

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
    let range_lut = range_weights(sigma_r);
    let columns = taps_along(wh, wl, f);
    let rows = taps_along(hh, hl, f);
    let steps = (usize::from(wl > 1), if hl > 1 { wl } else { 0 });
    let mut out_p = vec![[0.0f32; 3]; wh * hh];
    let mut out_c = vec![0.0f32; wh * hh];
    out_p
        .par_chunks_mut(wh)
        .zip(out_c.par_chunks_mut(wh))
        .zip(&rows)
        .enumerate()
        .for_each(|(yh, ((row_p, row_c), &(y0, fy)))| {
            for (xh, &(x0, fx)) in columns.iter().enumerate() {
                let g = gh[yh * wh + xh];
                let (p, c) = blend(
                    planes,
                    confidence,
                    gl,
                    &range_lut,
                    y0 * wl + x0,
                    steps,
                    (fx, fy),
                    g,
                );
                row_p[xh] = p.to_array();
                row_c[xh] = c;
            }
        });
    let size_ok = "sizes from the guide";
    (
        Raster::from_vec(wh as u32, hh as u32, out_p).expect(size_ok),
        Raster::from_vec(wh as u32, hh as u32, out_c).expect(size_ok),
    )
}

/// The pixel-planar depth of the full-resolution image straight from the working-resolution planes:
/// each pixel's plane is the joint-bilateral blend of [`upsample_planes`] guided by the pixel's grey
/// value (Rec. 601 luma of `rgb`), and its depth `D = −1 / (pᵀ K⁻¹ x̃)` as in
/// [`depth_from_planes`]. One pass, without storing the full-resolution planes that nothing
/// downstream reads.
pub fn upsample_depth(
    planes: &[Vec3],
    confidence: &[f32],
    guide_lo: &Raster<f32>,
    rgb: &image::RgbImage,
    k: &Intrinsics,
    factor: u32,
    sigma_r: f32,
) -> DepthMap {
    let (wl, hl) = (guide_lo.width() as usize, guide_lo.height() as usize);
    let (wh, hh) = (rgb.width() as usize, rgb.height() as usize);
    let f = factor.max(1) as f32;
    let gl = guide_lo.as_slice();
    let range_lut = range_weights(sigma_r);
    let columns = taps_along(wh, wl, f);
    let rows = taps_along(hh, hl, f);
    let steps = (usize::from(wl > 1), if hl > 1 { wl } else { 0 });
    let (fx_inv, fy_inv) = ((1.0 / k.fx) as f32, (1.0 / k.fy) as f32);
    let (cx, cy) = (k.cx as f32, k.cy as f32);
    let ray_x: Vec<f32> = (0..wh).map(|x| (x as f32 - cx) * fx_inv).collect();
    let raw = rgb.as_raw();
    let mut out = vec![0.0f32; wh * hh];
    out.par_chunks_mut(wh)
        .zip(&rows)
        .enumerate()
        .for_each(|(yh, (row, &(y0, fy)))| {
            let ray_y = (yh as f32 - cy) * fy_inv;
            let px = &raw[yh * wh * 3..(yh + 1) * wh * 3];
            for (xh, (&(x0, fx), d)) in columns.iter().zip(row.iter_mut()).enumerate() {
                let c = &px[xh * 3..xh * 3 + 3];
                let g = 0.299 * f32::from(c[0]) + 0.587 * f32::from(c[1]) + 0.114 * f32::from(c[2]);
                let (p, _) = blend(
                    planes,
                    confidence,
                    gl,
                    &range_lut,
                    y0 * wl + x0,
                    steps,
                    (fx, fy),
                    g,
                );
                *d = planar_depth(p, Vec3::new(ray_x[xh], ray_y, 1.0));
            }
        });
    Raster::from_vec(wh as u32, hh as u32, out).expect("sizes from the image")
}

/// `D = −1 / (pᵀ r)`, 0 where that is not in (0, [`MAX_DEPTH_M`]].
#[inline]
fn planar_depth(p: Vec3, ray: Vec3) -> f32 {
    let depth = -1.0 / p.dot(ray);
    if depth.is_finite() && depth > 0.0 && depth <= MAX_DEPTH_M {
        depth
    } else {
        0.0
    }
}

/// Pixel-planar depth of a per-pixel plane map: `D = −1 / (pᵀ K⁻¹ x̃)`, 0 where the plane gives no
/// depth in (0, [`MAX_DEPTH_M`]]. The tests' oracle for [`upsample_depth`].
#[cfg(test)]
fn depth_from_planes(planes: &Raster<[f32; 3]>, k: &Intrinsics) -> DepthMap {
    let (w, h) = planes.size();
    let kinv = k.k_inv_f32();
    let mut out = vec![0.0f32; w as usize * h as usize];
    out.par_chunks_mut(w as usize)
        .zip(planes.as_slice().par_chunks(w as usize))
        .enumerate()
        .for_each(|(y, (row, prow))| {
            for (x, (d, p)) in row.iter_mut().zip(prow).enumerate() {
                *d = planar_depth(
                    Vec3::from_array(*p),
                    kinv * Vec3::new(x as f32, y as f32, 1.0),
                );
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
    fn fused_depth_upsampling_matches_planes_then_depth() {
        // Varying planes and confidences, a colour image whose luma is the guide.
        let planes: Vec<Vec3> = (0..48)
            .map(|i| {
                Vec3::new(
                    0.01 * (i % 8) as f32,
                    -0.02 * (i / 8) as f32,
                    -0.3 - 0.01 * i as f32,
                )
            })
            .collect();
        let conf: Vec<f32> = (0..48).map(|i| (i % 5) as f32 * 0.2).collect();
        let lo = Raster::from_fn(8, 6, |x, y| (x * 30 + y * 7) as f32);
        let rgb = image::RgbImage::from_fn(32, 24, |x, y| {
            let v = ((x * 8 + y * 2) % 256) as u8;
            image::Rgb([v, v, v])
        });
        let hi = Raster::from_fn(32, 24, |x, y| {
            let v = f32::from(rgb.get_pixel(x, y).0[0]);
            0.299 * v + 0.587 * v + 0.114 * v
        });
        let k = Intrinsics::new(30.0, 30.0, 15.5, 11.5, 32, 24).unwrap();
        let (up, _) = upsample_planes(&planes, &conf, &lo, &hi, 4, 10.0);
        let expected = depth_from_planes(&up, &k);
        let fused = upsample_depth(&planes, &conf, &lo, &rgb, &k, 4, 10.0);
        for (a, b) in fused.as_slice().iter().zip(expected.as_slice()) {
            assert!((a - b).abs() <= 1e-4 * b.max(1.0), "{a} vs {b}");
        }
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
