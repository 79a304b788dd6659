//! From working resolution to full resolution: joint (cross) bilateral upsampling (2×2 taps) of the plane
//! parameters guided by the full-resolution image — a training-free analogue of the paper's learned
//! convex upsampling — and the pixel-planar depth `D = −1 / (pᵀ K⁻¹ x̃)`.
//!
//! Plane parameters of one target camera average meaningfully (soft pooling does the same), and on a
//! planar region they are constant, so upsampling p instead of depth keeps planes planar.

use super::volume::{LANES, Lane};
use crate::geometry::Intrinsics;
use crate::raster::{DepthMap, Raster};
use glam::Vec3;
use rayon::prelude::*;

/// Depths beyond this are reported invalid (0), metres.
pub const MAX_DEPTH_M: f32 = 20.0;

/// Edge-aware weights `exp(−|Δg|/σ_r)` tabulated by |Δgrey| in whole grey levels (0–255), so the
/// per-pixel loops need no `exp`.
#[derive(Debug, Clone)]
pub struct RangeWeights([f32; 256]);

impl RangeWeights {
    /// The table for range scale `sigma_r` (grey levels).
    pub fn new(sigma_r: f32) -> Self {
        Self(std::array::from_fn(|d| (-(d as f32) / sigma_r).exp()))
    }

    /// The weight of a grey-level difference.
    #[inline]
    pub fn at(&self, difference: f32) -> f32 {
        // `as u8` saturates to 0–255 (NaN to 0): the whole-level index, with no bounds check.
        self.0[usize::from(difference.abs() as u8)]
    }
}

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

/// The joint-bilateral upsampling of low-resolution planes to a `width × height` grid `factor`
/// times finer: per output pixel, the 2×2 low-resolution samples around it blended with bilinear ×
/// range × confidence weights, the range term comparing the pixel's guide value with each
/// sample's low-resolution guide value.
struct Blender<'a> {
    planes: &'a [Vec3],
    confidence: &'a [f32],
    guide_lo: &'a [f32],
    width_lo: usize,
    range: RangeWeights,
    columns: Vec<(usize, f32)>,
    rows: Vec<(usize, f32)>,
    /// Index steps to the right and lower neighbour (0 on a one-pixel-wide or -high grid).
    steps: (usize, usize),
}

impl<'a> Blender<'a> {
    fn new(
        planes: &'a [Vec3],
        confidence: &'a [f32],
        guide_lo: &'a Raster<f32>,
        (width, height): (usize, usize),
        factor: u32,
        sigma_r: f32,
    ) -> Self {
        let (wl, hl) = (guide_lo.width() as usize, guide_lo.height() as usize);
        let f = factor.max(1) as f32;
        Self {
            planes,
            confidence,
            guide_lo: guide_lo.as_slice(),
            width_lo: wl,
            range: RangeWeights::new(sigma_r),
            columns: taps_along(width, wl, f),
            rows: taps_along(height, hl, f),
            steps: (usize::from(wl > 1), if hl > 1 { wl } else { 0 }),
        }
    }

    /// The blended plane at output pixel (xh, yh) with guide value `g`, and the bilinear confidence.
    #[inline]
    fn at(&self, xh: usize, yh: usize, g: f32) -> (Vec3, f32) {
        let ((x0, fx), (y0, fy)) = (self.columns[xh], self.rows[yh]);
        let i = y0 * self.width_lo + x0;
        let (x_step, y_step) = self.steps;
        let taps = [
            (i, (1.0 - fx) * (1.0 - fy)),
            (i + x_step, fx * (1.0 - fy)),
            (i + y_step, (1.0 - fx) * fy),
            (i + y_step + x_step, fx * fy),
        ];
        let (mut acc, mut wsum, mut conf) = (Vec3::ZERO, 0.0f32, 0.0f32);
        for (j, spatial) in taps {
            let c = self.confidence[j];
            let wgt = spatial * self.range.at(g - self.guide_lo[j]) * (c + 0.05) + 1e-9;
            acc += self.planes[j] * wgt;
            wsum += wgt;
            conf += c * spatial;
        }
        (acc / wsum, conf)
    }

    /// The pixel-planar depths of the [`LANES`] output pixels from (xh, yh) on (all inside the
    /// row), with guide values `g` and rays `(ray_x[k], ray_y, 1)`: [`Blender::at`] and
    /// [`planar_depth`] with the same arithmetic per pixel, laid out one array per quantity so the
    /// weights, sums and divisions vectorise.
    #[inline]
    fn depths(&self, xh: usize, yh: usize, g: &Lane, ray_x: &Lane, ray_y: f32) -> Lane {
        let (y0, fy) = self.rows[yh];
        let (x_step, y_step) = self.steps;
        let mut index = [0usize; LANES];
        let mut fx = [0.0f32; LANES];
        for (k, (index, fx)) in index.iter_mut().zip(&mut fx).enumerate() {
            let (x0, f) = self.columns[xh + k];
            *index = y0 * self.width_lo + x0;
            *fx = f;
        }
        let mut acc = [[0.0f32; LANES]; 3];
        let mut wsum = [0.0f32; LANES];
        // The taps of `at` in its order: (index offset, right column, row weight).
        let taps = [
            (0, false, 1.0 - fy),
            (x_step, true, 1.0 - fy),
            (y_step, false, fy),
            (y_step + x_step, true, fy),
        ];
        for (offset, right, wy) in taps {
            let range: Lane =
                std::array::from_fn(|k| self.range.at(g[k] - self.guide_lo[index[k] + offset]));
            for k in 0..LANES {
                let j = index[k] + offset;
                let spatial = if right {
                    fx[k] * wy
                } else {
                    (1.0 - fx[k]) * wy
                };
                let wgt = spatial * range[k] * (self.confidence[j] + 0.05) + 1e-9;
                let p = self.planes[j];
                acc[0][k] += p.x * wgt;
                acc[1][k] += p.y * wgt;
                acc[2][k] += p.z * wgt;
                wsum[k] += wgt;
            }
        }
        std::array::from_fn(|k| {
            let p = Vec3::new(
                acc[0][k] / wsum[k],
                acc[1][k] / wsum[k],
                acc[2][k] / wsum[k],
            );
            planar_depth(p, Vec3::new(ray_x[k], ray_y, 1.0))
        })
    }
}

/// Upsamples per-pixel planes and confidence by an integer `factor`, guided by `guide_hi`
/// ([`Blender`]).
pub fn upsample_planes(
    planes: &[Vec3],
    confidence: &[f32],
    guide_lo: &Raster<f32>,
    guide_hi: &Raster<f32>,
    factor: u32,
    sigma_r: f32,
) -> (Raster<[f32; 3]>, Raster<f32>) {
    let (wh, hh) = (guide_hi.width() as usize, guide_hi.height() as usize);
    let blender = Blender::new(planes, confidence, guide_lo, (wh, hh), factor, sigma_r);
    let mut out_p = vec![[0.0f32; 3]; wh * hh];
    let mut out_c = vec![0.0f32; wh * hh];
    out_p
        .par_chunks_mut(wh)
        .zip(out_c.par_chunks_mut(wh))
        .zip(guide_hi.as_slice().par_chunks(wh))
        .enumerate()
        .for_each(|(yh, ((row_p, row_c), guide))| {
            for (xh, ((p, c), &g)) in row_p
                .iter_mut()
                .zip(row_c.iter_mut())
                .zip(guide)
                .enumerate()
            {
                let (plane, conf) = blender.at(xh, yh, g);
                *p = plane.to_array();
                *c = conf;
            }
        });
    let size_ok = "sizes from the guide";
    (
        Raster::from_vec(wh as u32, hh as u32, out_p).expect(size_ok),
        Raster::from_vec(wh as u32, hh as u32, out_c).expect(size_ok),
    )
}

/// The pixel-planar depth of the full-resolution image straight from the working-resolution planes:
/// each pixel's plane is the blend of [`upsample_planes`] guided by the pixel's grey value
/// ([`super::features::luma`] of `rgb`), and its depth `D = −1 / (pᵀ K⁻¹ x̃)`. One pass, without
/// storing the full-resolution planes that nothing downstream reads.
pub fn upsample_depth(
    planes: &[Vec3],
    confidence: &[f32],
    guide_lo: &Raster<f32>,
    rgb: &image::RgbImage,
    k: &Intrinsics,
    factor: u32,
    sigma_r: f32,
) -> DepthMap {
    use image::Pixel;
    let (wh, hh) = (rgb.width() as usize, rgb.height() as usize);
    let blender = Blender::new(planes, confidence, guide_lo, (wh, hh), factor, sigma_r);
    // K⁻¹ x̃ is (ray_x[x], ray_y[y], 1) for a pinhole without skew.
    let ray_x: Vec<f32> = (0..wh).map(|x| k.ray(x as f64, 0.0).x as f32).collect();
    let mut out = vec![0.0f32; wh * hh];
    out.par_chunks_mut(wh)
        .zip(rgb.as_raw().par_chunks(wh * 3))
        .enumerate()
        .for_each(|(yh, (row, px))| {
            let ray_y = k.ray(0.0, yh as f64).y as f32;
            let guide =
                |xh: usize| super::features::luma(image::Rgb::from_slice(&px[3 * xh..3 * xh + 3]));
            let lanes_end = wh - wh % LANES;
            for xh in (0..lanes_end).step_by(LANES) {
                let g: Lane = std::array::from_fn(|k| guide(xh + k));
                let rays: Lane = std::array::from_fn(|k| ray_x[xh + k]);
                row[xh..xh + LANES].copy_from_slice(&blender.depths(xh, yh, &g, &rays, ray_y));
            }
            for xh in lanes_end..wh {
                let (p, _) = blender.at(xh, yh, guide(xh));
                row[xh] = planar_depth(p, Vec3::new(ray_x[xh], ray_y, 1.0));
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

    /// Varying planes, confidences (zeros included) and guide on an 8×6 low-resolution grid.
    fn varied_low_resolution() -> (Vec<Vec3>, Vec<f32>, Raster<f32>) {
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
        (planes, conf, lo)
    }

    #[test]
    fn fused_depth_upsampling_matches_planes_then_depth() {
        // Varying planes and confidences, a colour image whose luma is the guide.
        let (planes, conf, lo) = varied_low_resolution();
        let rgb = image::RgbImage::from_fn(32, 24, |x, y| {
            let v = ((x * 8 + y * 2) % 256) as u8;
            image::Rgb([v, v, v])
        });
        let hi = Raster::from_fn(32, 24, |x, y| {
            super::super::features::luma(rgb.get_pixel(x, y))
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
    fn lane_depths_equal_the_one_pixel_blend() {
        // 30 columns: three lane blocks and a tail of six pixels on the one-pixel path.
        let (planes, conf, lo) = varied_low_resolution();
        let rgb = image::RgbImage::from_fn(30, 24, |x, y| {
            image::Rgb([(x * 9) as u8, (y * 10) as u8, 77])
        });
        let k = Intrinsics::new(30.0, 30.0, 14.5, 11.5, 30, 24).unwrap();
        let depth = upsample_depth(&planes, &conf, &lo, &rgb, &k, 4, 10.0);
        let blender = Blender::new(&planes, &conf, &lo, (30, 24), 4, 10.0);
        for y in 0..24 {
            for x in 0..30 {
                let g = super::super::features::luma(rgb.get_pixel(x, y));
                let (p, _) = blender.at(x as usize, y as usize, g);
                let ray = k.ray(f64::from(x), f64::from(y)).as_vec3();
                let expected = planar_depth(p, Vec3::new(ray.x, ray.y, 1.0));
                assert_eq!(
                    depth.get(x, y).to_bits(),
                    expected.to_bits(),
                    "pixel ({x}, {y})"
                );
            }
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
