//! Planes in the camera form `p = n / e` (so `pᵀX = −1` on the plane) and in the world form
//! `n_wᵀX + d_w = 0` with a unit normal; conversions, depth, homography and fitting.

use super::{Intrinsics, Pose};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// A plane in one camera's frame as the paper's parameter `p = n / e` of `nᵀX + e = 0`, so that
/// `pᵀX = −1` for every point X on it. The sign ambiguity of (n, e) disappears in p; planes through
/// the camera centre (e = 0) have no p.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CamPlane {
    /// `n / e`, in 1/metres.
    pub p: DVec3,
}

/// A plane in the world frame: `normal · X + offset = 0` with `‖normal‖ = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldPlane {
    /// Unit normal.
    pub normal: DVec3,
    /// Offset, metres (signed distance of the origin along `normal`, negated).
    pub offset: f64,
}

impl CamPlane {
    /// A plane from a unit normal n and offset e of `nᵀX + e = 0`; `None` when e ≈ 0 (through the
    /// camera centre) or n has no direction.
    pub fn from_normal_offset(normal: DVec3, offset: f64) -> Option<Self> {
        let n = normal.try_normalize()?;
        if offset.abs() < 1e-9 || !offset.is_finite() {
            return None;
        }
        Some(Self { p: n / offset })
    }

    /// A fronto-parallel plane at depth `z` metres: `p = (0, 0, −1/z)`.
    pub fn fronto_parallel(z: f64) -> Self {
        Self {
            p: DVec3::new(0.0, 0.0, -1.0 / z),
        }
    }

    /// Unit normal and positive offset `(n, e)` with `nᵀX + e = 0`, e = 1/‖p‖ > 0 (the normal then
    /// points away from the camera side, i.e. `nᵀ·0 + e > 0`).
    pub fn normal_offset(&self) -> Option<(DVec3, f64)> {
        let len = self.p.length();
        if !(len.is_finite() && len > 1e-12) {
            return None;
        }
        Some((self.p / len, 1.0 / len))
    }

    /// Distance from the camera centre to the plane, metres (`1/‖p‖`).
    pub fn distance(&self) -> f64 {
        1.0 / self.p.length()
    }

    /// Depth along the optical axis at pixel (u, v): `D = −1 / (pᵀ K⁻¹ (u, v, 1)ᵀ)`; `None` when the
    /// ray does not hit the plane in front of the camera.
    pub fn depth_at(&self, k: &Intrinsics, u: f64, v: f64) -> Option<f64> {
        depth_from_plane_ray(self.p, k.ray(u, v))
    }

    /// The same plane in the world frame, given the camera's `world_from_cam` pose.
    pub fn to_world(&self, world_from_cam: &Pose) -> Option<WorldPlane> {
        let (n_c, e) = self.normal_offset()?;
        // X_c = Rᵀ(X_w − t): n_cᵀRᵀ(X_w − t) + e = 0 → n_w = R n_c, d_w = e − n_wᵀ t.
        let normal = world_from_cam.rotation * n_c;
        Some(WorldPlane {
            normal,
            offset: e - normal.dot(world_from_cam.translation),
        })
    }

    /// The same plane seen from another camera: `other_from_this` maps this camera's points into
    /// the other camera.
    pub fn transformed(&self, other_from_this: &Pose) -> Option<CamPlane> {
        // Going through the "world" of `this` frame.
        self.to_world(other_from_this)?.to_cam(&Pose::IDENTITY)
    }

    /// Plane-induced homography mapping **target** pixels to **source** pixels:
    /// `H = K_s (R − t pᵀ) K_t⁻¹` with `(R, t) = src_from_tgt` and `p = self` in the target frame.
    pub fn homography(&self, k_tgt: &Intrinsics, k_src: &Intrinsics, src_from_tgt: &Pose) -> DMat3 {
        homography(self.p, k_tgt, k_src, src_from_tgt)
    }

    /// Angle between the normals of two camera planes (ignoring orientation), radians.
    pub fn normal_angle(&self, other: &CamPlane) -> f64 {
        match (self.p.try_normalize(), other.p.try_normalize()) {
            (Some(a), Some(b)) => a.dot(b).abs().clamp(0.0, 1.0).acos(),
            _ => std::f64::consts::FRAC_PI_2,
        }
    }
}

/// `D = −1 / (pᵀ r)` for a ray `r = K⁻¹ x̃` (z = 1); `None` unless `D > 0` and finite.
pub fn depth_from_plane_ray(p: DVec3, ray: DVec3) -> Option<f64> {
    let denom = p.dot(ray);
    let d = -1.0 / denom;
    (d.is_finite() && d > 0.0).then_some(d)
}

/// `H = K_s (R − t pᵀ) K_t⁻¹` for a raw plane parameter p (as used by the hypothesis table).
pub fn homography(p: DVec3, k_tgt: &Intrinsics, k_src: &Intrinsics, src_from_tgt: &Pose) -> DMat3 {
    let t = src_from_tgt.translation;
    // Outer product t pᵀ: column j is t · p_j.
    let t_pt = DMat3::from_cols(t * p.x, t * p.y, t * p.z);
    k_src.k() * (src_from_tgt.rotation - t_pt) * k_tgt.k_inv()
}

impl WorldPlane {
    /// A world plane from any normal (normalised here) and offset; `None` for a zero normal.
    pub fn new(normal: DVec3, offset: f64) -> Option<Self> {
        let len = normal.length();
        if !(len.is_finite() && len > 1e-12 && offset.is_finite()) {
            return None;
        }
        Some(Self {
            normal: normal / len,
            offset: offset / len,
        })
    }

    /// The same plane in a camera's frame, given its `world_from_cam` pose; `None` when the plane
    /// passes through the camera centre.
    pub fn to_cam(&self, world_from_cam: &Pose) -> Option<CamPlane> {
        // X_w = R X_c + t: n_wᵀ(R X_c + t) + d = 0 → n_c = Rᵀ n_w, e = n_wᵀ t + d.
        let n_c = world_from_cam.rotation.transpose() * self.normal;
        let e = self.normal.dot(world_from_cam.translation) + self.offset;
        CamPlane::from_normal_offset(n_c, e)
    }

    /// Signed distance of a world point to the plane, metres.
    pub fn signed_distance(&self, x: DVec3) -> f64 {
        self.normal.dot(x) + self.offset
    }

    /// The orthogonal projection of a point onto the plane.
    pub fn project(&self, x: DVec3) -> DVec3 {
        x - self.normal * self.signed_distance(x)
    }

    /// The same plane with the normal flipped (`−n, −d`).
    pub fn flipped(&self) -> Self {
        Self {
            normal: -self.normal,
            offset: -self.offset,
        }
    }

    /// This plane oriented so that its normal agrees with `reference` (dot ≥ 0).
    pub fn oriented_like(&self, reference: DVec3) -> Self {
        if self.normal.dot(reference) < 0.0 {
            self.flipped()
        } else {
            *self
        }
    }
}

/// A least-squares plane fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// The fitted plane in the frame of the input points (normal · X + offset = 0).
    pub plane: WorldPlane,
    /// Root-mean-square orthogonal distance of the points to the plane, metres.
    pub rms: f64,
    /// Centroid of the points.
    pub centroid: DVec3,
    /// Eigenvalues of the scatter matrix per point, ascending (spread along normal, then in-plane).
    pub spread: [f64; 3],
}

/// Total-least-squares plane through 3D points (the normal is the eigenvector of the scatter matrix
/// with the smallest eigenvalue). `None` with fewer than 3 points or when the points are collinear.
pub fn fit_plane(points: &[DVec3]) -> Option<PlaneFit> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let centroid = points.iter().copied().sum::<DVec3>() / n;
    let mut c = [[0.0f64; 3]; 3];
    for p in points {
        let d = *p - centroid;
        let a = [d.x, d.y, d.z];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] += a[i] * a[j];
            }
        }
    }
    for row in &mut c {
        for v in row.iter_mut() {
            *v /= n;
        }
    }
    let (values, vectors) = symmetric_eigen3(c);
    // values ascending; reject a degenerate (collinear) set: the two largest must both be > 0.
    if !values[2].is_finite() || values[1] <= 1e-12 * values[2].max(1e-300) {
        return None;
    }
    let normal = vectors[0].try_normalize()?;
    Some(PlaneFit {
        plane: WorldPlane {
            normal,
            offset: -normal.dot(centroid),
        },
        rms: values[0].max(0.0).sqrt(),
        centroid,
        spread: values,
    })
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations. Returns eigenvalues in
/// ascending order and the matching unit eigenvectors.
pub(crate) fn symmetric_eigen3(mut a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-300 {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A ← Jᵀ A J
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
            for row in &mut v {
                let vp = row[p];
                let vq = row[q];
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let values = [a[idx[0]][idx[0]], a[idx[1]][idx[1]], a[idx[2]][idx[2]]];
    let vectors = idx.map(|i| DVec3::new(v[0][i], v[1][i], v[2][i]));
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn k() -> Intrinsics {
        Intrinsics::new(500.0, 520.0, 320.0, 240.0, 640, 480).unwrap()
    }

    #[test]
    fn fronto_parallel_depth_is_constant() {
        let p = CamPlane::fronto_parallel(2.5);
        for (u, v) in [(0.0, 0.0), (320.0, 240.0), (639.0, 12.0)] {
            assert!((p.depth_at(&k(), u, v).unwrap() - 2.5).abs() < 1e-12);
        }
    }

    #[test]
    fn slanted_plane_depth_by_hand() {
        // Plane z = 2 + x (normal ∝ (1, 0, −1)): x − z + 2 = 0 → n = (1,0,−1)/√2, e = 2/√2,
        // p = n/e = (0.5, 0, −0.5). At the pixel whose ray is (0.5, 0, 1): pᵀr = 0.25 − 0.5 = −0.25,
        // D = 4 (check: X = (2, 0, 4), z = 2 + x ✓).
        let plane =
            CamPlane::from_normal_offset(DVec3::new(1.0, 0.0, -1.0), 2.0 / 2f64.sqrt()).unwrap();
        assert!((plane.p - DVec3::new(0.5, 0.0, -0.5)).length() < 1e-12);
        let u = 320.0 + 0.5 * 500.0;
        assert!((plane.depth_at(&k(), u, 240.0).unwrap() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn plane_behind_the_camera_has_no_depth() {
        let p = CamPlane::fronto_parallel(-1.0);
        assert!(p.depth_at(&k(), 320.0, 240.0).is_none());
    }

    #[test]
    fn homography_moves_a_pixel_to_where_its_point_projects() {
        let k_t = k();
        let k_s = Intrinsics::new(480.0, 490.0, 310.0, 250.0, 640, 480).unwrap();
        let world_from_tgt = Pose::new(
            DMat3::from_quat(DQuat::from_euler(glam::EulerRot::YXZ, 0.1, -0.2, 0.05)),
            DVec3::new(0.3, -0.1, 1.0),
        )
        .unwrap();
        let world_from_src = Pose::new(
            DMat3::from_quat(DQuat::from_euler(glam::EulerRot::YXZ, 0.15, -0.18, 0.02)),
            DVec3::new(0.38, -0.08, 1.03),
        )
        .unwrap();
        let src_from_tgt = Pose::src_from_tgt(&world_from_src, &world_from_tgt);
        let plane = CamPlane::from_normal_offset(DVec3::new(0.2, -0.3, -1.0), 2.2).unwrap();
        let h = plane.homography(&k_t, &k_s, &src_from_tgt);
        for (u, v) in [(100.0, 50.0), (320.0, 240.0), (600.0, 400.0)] {
            let d = plane.depth_at(&k_t, u, v).unwrap();
            let x_in_tgt = k_t.ray(u, v) * d;
            let (us, vs) = k_s.project(src_from_tgt.transform_point(x_in_tgt)).unwrap();
            let y = h * DVec3::new(u, v, 1.0);
            let (uh, vh) = (y.x / y.z, y.y / y.z);
            assert!(
                (uh - us).abs() < 1e-9 && (vh - vs).abs() < 1e-9,
                "({uh},{vh}) vs ({us},{vs})"
            );
        }
    }

    #[test]
    fn homography_for_pure_translation_by_hand() {
        // Source 0.1 m to the right of the target (world +x), fronto-parallel plane at 2 m, f = 500:
        // disparity = f·b/Z = 25 px to the left.
        let tgt = Pose::IDENTITY;
        let src = Pose::new(DMat3::IDENTITY, DVec3::new(0.1, 0.0, 0.0)).unwrap();
        let rel = Pose::src_from_tgt(&src, &tgt);
        let h = CamPlane::fronto_parallel(2.0).homography(&k(), &k(), &rel);
        let y = h * DVec3::new(300.0, 200.0, 1.0);
        assert!((y.x / y.z - 275.0).abs() < 1e-9 && (y.y / y.z - 200.0).abs() < 1e-9);
    }

    #[test]
    fn camera_world_round_trip() {
        let pose = Pose::new(
            DMat3::from_quat(DQuat::from_euler(glam::EulerRot::XYZ, 0.7, 0.2, -1.3)),
            DVec3::new(2.0, 1.0, -3.0),
        )
        .unwrap();
        let cam = CamPlane::from_normal_offset(DVec3::new(0.1, 0.9, -0.3), 1.7).unwrap();
        let world = cam.to_world(&pose).unwrap();
        assert!((world.normal.length() - 1.0).abs() < 1e-12);
        let back = world.to_cam(&pose).unwrap();
        assert!((back.p - cam.p).length() < 1e-12);
        // A point on the camera plane lies on the world plane.
        let d = cam.depth_at(&k(), 200.0, 100.0).unwrap();
        let x_w = pose.transform_point(k().ray(200.0, 100.0) * d);
        assert!(world.signed_distance(x_w).abs() < 1e-12);
    }

    #[test]
    fn world_floor_seen_from_a_camera_by_hand() {
        // Floor y_w = 0 as n = (0, 1, 0), d = 0 (world y down... here simply the plane y = 0).
        // Camera at height y = −1.5 looking along +z, unrotated: in the camera the plane is
        // y_c + (−1.5) = 0 → n_c = (0,1,0), e = −1.5, p = (0, −2/3, 0).
        let floor = WorldPlane::new(DVec3::Y, 0.0).unwrap();
        let pose = Pose::new(DMat3::IDENTITY, DVec3::new(0.0, -1.5, 0.0)).unwrap();
        let cam = floor.to_cam(&pose).unwrap();
        assert!((cam.p - DVec3::new(0.0, -1.0 / 1.5, 0.0)).length() < 1e-12);
        assert!((cam.distance() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn least_squares_fit_recovers_a_noisy_plane() {
        let truth = WorldPlane::new(DVec3::new(0.3, -0.4, 0.866), -1.25).unwrap();
        let (u, v) = (
            truth.normal.any_orthonormal_pair().0,
            truth.normal.any_orthonormal_pair().1,
        );
        let mut pts = Vec::new();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for _ in 0..500 {
            let x = -truth.normal * truth.offset + u * (4.0 * rnd()) + v * (4.0 * rnd());
            pts.push(x + truth.normal * (0.002 * rnd()));
        }
        let fit = fit_plane(&pts).unwrap();
        let plane = fit.plane.oriented_like(truth.normal);
        assert!(plane.normal.angle_between(truth.normal) < 1e-3);
        assert!((plane.offset - truth.offset).abs() < 1e-3);
        assert!(fit.rms < 0.002);
    }

    #[test]
    fn fit_rejects_collinear_points() {
        let pts: Vec<DVec3> = (0..10)
            .map(|i| DVec3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        assert!(fit_plane(&pts).is_none());
        assert!(fit_plane(&pts[..2]).is_none());
    }

    #[test]
    fn jacobi_eigen_by_hand() {
        let (vals, vecs) = symmetric_eigen3([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]);
        assert!(
            (vals[0] - 1.0).abs() < 1e-12
                && (vals[1] - 3.0).abs() < 1e-12
                && (vals[2] - 5.0).abs() < 1e-12
        );
        assert!(vecs[0].dot(DVec3::new(1.0, -1.0, 0.0)).abs() > 0.707);
    }
}
