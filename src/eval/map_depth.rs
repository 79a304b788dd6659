//! The fused map against GT depth alone, for sequences without plane ground truth (real data):
//! how much of each confirmed plane's extent lies on a surface the GT depth saw, and how far from
//! it. The GT depth of every evaluated frame is back-projected (every [`PIXEL_STEP`]-th pixel)
//! into voxels of [`VOXEL_M`] that keep the centroid of their points; a plane cell is supported
//! where a voxel near its centre (one voxel aside, up to [`SUPPORT_M`] along its normal) has its
//! centroid within [`SUPPORT_M`] of the plane. A false plane (fused from MVS errors, or a curved
//! object taken for a plane) has little support; a plane shifted from its surface by more than the
//! gate has none.

use crate::classes::PlaneClass;
use crate::frame::PosedFrame;
use crate::fusion::{PlaneMap, Voxel, voxel_key};
use crate::raster::DepthMap;
use glam::DVec3;
use serde::Serialize;
use std::collections::HashMap;

/// Every this many pixels, along rows and columns, a GT depth pixel is back-projected.
pub const PIXEL_STEP: u32 = 4;
/// Voxel edge of the GT surface samples, m.
pub const VOXEL_M: f64 = 0.02;
/// A plane cell is supported by a GT surface within this distance along its normal, m (the map
/// eval's match offset).
pub const SUPPORT_M: f64 = 0.05;
/// A plane counts as supported where at least this share of its extent is.
pub const SUPPORTED_PLANE_SHARE: f64 = 0.5;

/// The GT surface seen by the evaluated frames, as voxel centroids.
#[derive(Debug, Default)]
pub struct SurfaceSamples {
    /// Per voxel: sum of its points and their count.
    voxels: HashMap<Voxel, (DVec3, u32)>,
}

impl SurfaceSamples {
    /// No samples yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one frame's GT depth (`gt`, same size as the frame; 0 = invalid).
    pub fn observe(&mut self, frame: &PosedFrame, gt: &DepthMap) {
        let k = &frame.intrinsics;
        for v in (0..gt.height()).step_by(PIXEL_STEP as usize) {
            for u in (0..gt.width()).step_by(PIXEL_STEP as usize) {
                let d = f64::from(*gt.get(u, v));
                if d.is_finite() && d > 0.0 {
                    let ray = k.ray(f64::from(u), f64::from(v));
                    self.add(frame.world_from_cam.transform_point(ray * d));
                }
            }
        }
    }

    /// Whether no GT depth sample was added.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    fn add(&mut self, x: DVec3) {
        let e = self
            .voxels
            .entry(voxel_key(x, VOXEL_M))
            .or_insert((DVec3::ZERO, 0));
        e.0 += x;
        e.1 += 1;
    }

    /// The distance to the plane (unit `normal`, through `x`) of the nearest voxel centroid
    /// within one voxel of `x` in the plane and [`SUPPORT_M`] along the normal, if any is within
    /// [`SUPPORT_M`] of the plane. One voxel aside, because the samples of a far surface lie
    /// centimetres apart.
    fn support(&self, x: DVec3, normal: DVec3) -> Option<f64> {
        let steps = (SUPPORT_M / (0.5 * VOXEL_M)).ceil() as i32;
        let (a, b) = normal.any_orthonormal_pair();
        let mut seen: Vec<Voxel> = Vec::new();
        let mut best: Option<f64> = None;
        for (da, db) in (-1..=1).flat_map(|i| (-1..=1).map(move |j| (i, j))) {
            let aside = x + (a * f64::from(da) + b * f64::from(db)) * VOXEL_M;
            for i in -steps..=steps {
                let key = voxel_key(aside + normal * (f64::from(i) * 0.5 * VOXEL_M), VOXEL_M);
                if seen.contains(&key) {
                    continue;
                }
                seen.push(key);
                if let Some((sum, n)) = self.voxels.get(&key) {
                    let d = (*sum / f64::from(*n) - x).dot(normal).abs();
                    if d <= SUPPORT_M && best.is_none_or(|b| d < b) {
                        best = Some(d);
                    }
                }
            }
        }
        best
    }
}

/// One confirmed plane against the GT surface.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlaneSupport {
    /// Map plane id.
    pub map_id: u64,
    /// The map's class of it.
    pub class: PlaneClass,
    /// Its unit normal and offset (`n·x + d = 0`, world frame), to find it in the viewer.
    pub normal: [f64; 3],
    /// See `normal`.
    pub offset: f64,
    /// Its extent, m².
    pub area_m2: f64,
    /// Share of its extent's cells with GT surface within [`SUPPORT_M`].
    pub supported_share: f64,
    /// Mean distance of the supported cells to the GT surface, m (`None` without any).
    pub distance_m: Option<f64>,
}

/// The `"map_depth"` object of the eval report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MapDepthReport {
    /// Confirmed planes.
    pub planes: usize,
    /// Of those, the ones with at least [`SUPPORTED_PLANE_SHARE`] of their extent supported.
    pub supported_planes: usize,
    /// Mean supported share over the planes, weighted by area.
    pub supported_share: f64,
    /// Mean distance to the GT surface over every supported cell, m.
    pub distance_m: f64,
    /// Per plane, in map id order.
    pub per_plane: Vec<PlaneSupport>,
}

/// Scores the confirmed planes of `map` against the GT surface `samples`.
pub fn evaluate_map_depth(samples: &SurfaceSamples, map: &PlaneMap) -> MapDepthReport {
    let (mut area_sum, mut share_sum, mut dist_sum, mut dist_n) = (0.0, 0.0, 0.0, 0usize);
    let per_plane: Vec<PlaneSupport> = map
        .confirmed()
        .map(|p| {
            let shape = p.shape(map.config());
            let normal = p.plane.normal;
            let (mut cells, mut supported, mut dist) = (0usize, 0usize, 0.0);
            for c in shape.occupied() {
                cells += 1;
                let x = p.plane.project(shape.point_in_cell(c, 0.5, 0.5));
                if let Some(d) = samples.support(x, normal) {
                    supported += 1;
                    dist += d;
                }
            }
            let share = supported as f64 / cells.max(1) as f64;
            let area_m2 = shape.area_m2();
            area_sum += area_m2;
            share_sum += share * area_m2;
            dist_sum += dist;
            dist_n += supported;
            PlaneSupport {
                map_id: p.id,
                class: map.class_of(p),
                normal: p.plane.normal.to_array(),
                offset: p.plane.offset,
                area_m2,
                supported_share: share,
                distance_m: (supported > 0).then(|| dist / supported as f64),
            }
        })
        .collect();
    MapDepthReport {
        planes: per_plane.len(),
        supported_planes: per_plane
            .iter()
            .filter(|p| p.supported_share >= SUPPORTED_PLANE_SHARE)
            .count(),
        supported_share: if area_sum > 0.0 {
            share_sum / area_sum
        } else {
            0.0
        },
        distance_m: if dist_n > 0 {
            dist_sum / dist_n as f64
        } else {
            0.0
        },
        per_plane,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::map::tests::sighting;
    use crate::fusion::FusionConfig;
    use crate::geometry::{Intrinsics, Pose};
    use crate::raster::Raster;
    use glam::DMat3;

    /// The GT depth of a 512 × 384 camera at (1, 0, 1) looking along +y at the wall of
    /// [`sighting`] (`y = 2`): `depth(u)` per column, the left half of the image seeing x < 1
    /// (samples 3 cm apart at 2 m).
    fn gt_samples(depth: impl Fn(u32) -> f32) -> SurfaceSamples {
        let k = Intrinsics::new(256.0, 256.0, 255.5, 191.5, 512, 384).unwrap();
        let gt = Raster::from_fn(512, 384, |u, _| depth(u));
        let looking_along_y = Pose {
            rotation: DMat3::from_cols(DVec3::X, DVec3::NEG_Z, DVec3::Y),
            translation: DVec3::new(1.0, 0.0, 1.0),
        };
        let frame = PosedFrame::new(
            0,
            0,
            image::RgbImage::new(512, 384),
            Some(gt.clone()),
            k,
            looking_along_y,
        )
        .unwrap();
        let mut s = SurfaceSamples::new();
        s.observe(&frame, &gt);
        s
    }

    fn confirmed_wall() -> PlaneMap {
        let mut map = PlaneMap::new(FusionConfig {
            confirm_observations: 3,
            confirm_view_span_m: 0.3,
            ..FusionConfig::default()
        });
        for f in 0..3 {
            map.integrate(&[sighting(f, 0.0, 0.0)]);
        }
        assert_eq!(map.confirmed_len(), 1);
        map
    }

    #[test]
    fn a_plane_on_the_gt_surface_is_supported_and_one_off_it_is_not() {
        let map = confirmed_wall();
        // GT 1 cm behind the wall: supported everywhere the camera saw (the frame's view at 2 m
        // is 4 × 3 m, more than the wall), at 1 cm.
        let r = evaluate_map_depth(&gt_samples(|_| 2.01), &map);
        assert_eq!((r.planes, r.supported_planes), (1, 1));
        assert!(r.supported_share > 0.95, "{r:?}");
        assert!((r.distance_m - 0.01).abs() < 1e-6, "{r:?}");
        // GT 20 cm behind it: no support.
        let r = evaluate_map_depth(&gt_samples(|_| 2.2), &map);
        assert_eq!(r.supported_planes, 0, "{r:?}");
        assert_eq!(r.per_plane[0].distance_m, None);
        // The left half of the view at 2 m, the right at 3 m: about half the wall is supported.
        let r = evaluate_map_depth(&gt_samples(|u| if u < 256 { 2.0 } else { 3.0 }), &map);
        let share = r.per_plane[0].supported_share;
        assert!((0.4..0.6).contains(&share), "{r:?}");
    }
}
