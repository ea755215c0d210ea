//! Pinhole camera with Brown–Conrady lens distortion and an SE(3) pose.
//!
//! Conventions (see ARCHITECTURE.md):
//! - Pixels: u to the right, v down, the centre of the top-left pixel at (0, 0).
//! - Camera frame: x right, y down, z forward (the optical axis).
//! - The pose maps world to camera: `p_cam = R·p_world + t`, lengths in millimetres.
//! - Distortion acts on normalised coordinates `(x, y) = (X/Z, Y/Z)` with OpenCV's
//!   coefficient order `[k1, k2, p1, p2, k3]`:
//!   `x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
//!   `y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`,
//!   then `u = fx·x_d + skew·y_d + cx`, `v = fy·y_d + cy`.
//!
//! Jacobians with respect to the pose use a left perturbation:
//! `R ← exp([δω]×)·R`, `t ← t + δt`, parameters ordered `[δω, δt]`.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Rotation3, SMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Smallest depth in front of the camera (mm) at which a point still projects.
pub const MIN_DEPTH_MM: f64 = 1e-9;
/// Newton iterations allowed when undistorting one point.
const UNDISTORT_MAX_ITERS: usize = 50;
/// Convergence of undistortion, in normalised image units (≈ 1e-10 px at f = 1000 px).
const UNDISTORT_TOL: f64 = 1e-13;

/// Errors of camera projection and undistortion.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The point lies on or behind the camera's image plane.
    #[error("point at depth {depth_mm} mm is not in front of the camera")]
    BehindCamera {
        /// Depth z of the point in the camera frame (mm).
        depth_mm: f64,
    },
    /// The distortion model cannot be inverted at this pixel.
    #[error("pixel ({u_px}, {v_px}) cannot be undistorted: the lens model does not invert there")]
    UndistortFailed {
        /// Column of the pixel.
        u_px: f64,
        /// Row of the pixel.
        v_px: f64,
    },
    /// Intrinsic parameters that cannot describe a camera.
    #[error("invalid intrinsics: {what}")]
    InvalidIntrinsics {
        /// Which parameter is wrong and why.
        what: String,
    },
}

/// Interior orientation: focal lengths, principal point, skew (all in pixels) and
/// Brown–Conrady distortion `[k1, k2, p1, p2, k3]` (OpenCV's order, dimensionless).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along u (px).
    pub fx: f64,
    /// Focal length along v (px).
    pub fy: f64,
    /// Principal point column (px).
    pub cx: f64,
    /// Principal point row (px).
    pub cy: f64,
    /// Skew term multiplying y_d in u (px).
    pub skew: f64,
    /// Distortion coefficients `[k1, k2, p1, p2, k3]`.
    pub dist: [f64; 5],
}

impl Intrinsics {
    /// A distortion-free camera with square pixels and no skew.
    pub fn pinhole(f_px: f64, cx_px: f64, cy_px: f64) -> Self {
        Self {
            fx: f_px,
            fy: f_px,
            cx: cx_px,
            cy: cy_px,
            skew: 0.0,
            dist: [0.0; 5],
        }
    }

    /// Checks that every parameter is finite and the focal lengths are positive.
    pub fn validate(&self) -> Result<(), CameraError> {
        let values = [self.fx, self.fy, self.cx, self.cy, self.skew];
        if values
            .iter()
            .chain(self.dist.iter())
            .any(|v| !v.is_finite())
        {
            return Err(CameraError::InvalidIntrinsics {
                what: "a parameter is not finite".into(),
            });
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CameraError::InvalidIntrinsics {
                what: format!(
                    "focal lengths must be positive, found fx={} fy={}",
                    self.fx, self.fy
                ),
            });
        }
        Ok(())
    }

    /// Applies the distortion to normalised coordinates; returns the distorted point and
    /// the 2×2 Jacobian d(x_d, y_d)/d(x, y).
    pub fn distort(&self, n: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let dxd_dx = radial + x * dradial_dr2 * 2.0 * x + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxd_dy = x * dradial_dr2 * 2.0 * y + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dx = y * dradial_dr2 * 2.0 * x + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyd_dy = radial + y * dradial_dr2 * 2.0 * y + 6.0 * p1 * y + 2.0 * p2 * x;
        (
            Vector2::new(xd, yd),
            Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy),
        )
    }

    /// Linear part of the camera matrix acting on distorted normalised coordinates.
    fn linear(&self) -> Matrix2<f64> {
        Matrix2::new(self.fx, self.skew, 0.0, self.fy)
    }

    /// Distorted normalised coordinates → pixels.
    pub fn pixel_from_distorted(&self, d: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * d.x + self.skew * d.y + self.cx,
            self.fy * d.y + self.cy,
        )
    }

    /// Pixels → distorted normalised coordinates (inverse of the linear camera matrix).
    pub fn distorted_from_pixel(&self, px: Vector2<f64>) -> Vector2<f64> {
        let yd = (px.y - self.cy) / self.fy;
        let xd = (px.x - self.cx - self.skew * yd) / self.fx;
        Vector2::new(xd, yd)
    }

    /// Normalised (undistorted) coordinates → pixels.
    pub fn pixel_from_normalised(&self, n: Vector2<f64>) -> Vector2<f64> {
        self.pixel_from_distorted(self.distort(n).0)
    }

    /// Pixels → normalised undistorted coordinates `(X/Z, Y/Z)` by Newton's method on
    /// the distortion model, started from the distorted coordinates.
    pub fn normalised_from_pixel(&self, px: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        let target = self.distorted_from_pixel(px);
        let fail = CameraError::UndistortFailed {
            u_px: px.x,
            v_px: px.y,
        };
        if !target.x.is_finite() || !target.y.is_finite() {
            return Err(fail);
        }
        let mut n = target;
        for _ in 0..UNDISTORT_MAX_ITERS {
            let (d, jac) = self.distort(n);
            let err = d - target;
            if err.norm() < UNDISTORT_TOL {
                return Ok(n);
            }
            let Some(inv) = jac.try_inverse() else {
                return Err(fail);
            };
            n -= inv * err;
            if !n.x.is_finite() || !n.y.is_finite() {
                return Err(fail);
            }
        }
        let (d, _) = self.distort(n);
        if (d - target).norm() < 1e3 * UNDISTORT_TOL {
            Ok(n)
        } else {
            Err(fail)
        }
    }

    /// Undistorts a pixel: the pixel where an ideal pinhole camera with the same
    /// fx, fy, cx, cy and skew would have seen the point.
    pub fn undistort_pixel(&self, px: Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        let n = self.normalised_from_pixel(px)?;
        Ok(self.pixel_from_distorted(n))
    }
}

/// Rigid transform world → camera: `p_cam = rotation·p_world + translation` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation cam_from_world.
    pub rotation: Rotation3<f64>,
    /// Translation (mm): the world origin expressed in the camera frame.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// Builds a pose from a rotation matrix (orthonormalised) and translation (mm).
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation: Rotation3::from_matrix(&rotation),
            translation,
        }
    }

    /// A camera at `centre_world` (mm) looking at `target_world` with image-up close to
    /// `up_world`.
    pub fn look_at(
        centre_world: Vector3<f64>,
        target_world: Vector3<f64>,
        up_world: Vector3<f64>,
    ) -> Self {
        let z = (target_world - centre_world).normalize();
        let x = (-up_world).cross(&z).normalize();
        let y = z.cross(&x);
        let rotation = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let rotation = Rotation3::from_matrix_unchecked(rotation);
        Self {
            rotation,
            translation: -(rotation * centre_world),
        }
    }

    /// Maps a world point to the camera frame.
    pub fn transform(&self, p_world: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_world + self.translation
    }

    /// The inverse transform (camera → world).
    pub fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self {
            rotation: r_inv,
            translation: -(r_inv * self.translation),
        }
    }

    /// Projection centre in world coordinates (mm).
    pub fn centre(&self) -> Vector3<f64> {
        -(self.rotation.inverse() * self.translation)
    }

    /// Applies a left perturbation `[δω (rad), δt (mm)]`.
    pub fn perturbed(&self, delta: &[f64; 6]) -> Self {
        let dr = Rotation3::new(Vector3::new(delta[0], delta[1], delta[2]));
        let mut rotation = dr * self.rotation;
        rotation.renormalize();
        let translation = self.translation + Vector3::new(delta[3], delta[4], delta[5]);
        Self {
            rotation,
            translation,
        }
    }

    /// Rotation as a rotation vector (axis × angle, rad).
    pub fn rotation_vector(&self) -> Vector3<f64> {
        self.rotation.scaled_axis()
    }
}

/// A camera: intrinsics plus pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Interior orientation.
    pub intrinsics: Intrinsics,
    /// Exterior orientation cam_from_world.
    pub pose: Pose,
}

/// Projection of one point with its Jacobians.
#[derive(Debug, Clone, Copy)]
pub struct Projection {
    /// Pixel position (px).
    pub pixel: Vector2<f64>,
    /// d(pixel)/d[δω, δt] for the left pose perturbation (px/rad, px/mm).
    pub d_pose: SMatrix<f64, 2, 6>,
    /// d(pixel)/d(p_world) (px/mm).
    pub d_point: Matrix2x3<f64>,
}

impl Camera {
    /// Projects a world point (mm) to a pixel.
    pub fn project(&self, p_world: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        project_cam(&self.intrinsics, &self.pose.transform(p_world))
    }

    /// Projects a world point and returns the analytic Jacobians with respect to the
    /// pose (left perturbation) and to the point.
    pub fn project_with_jacobians(
        &self,
        p_world: &Vector3<f64>,
    ) -> Result<Projection, CameraError> {
        let p_cam = self.pose.transform(p_world);
        let (pixel, d_cam) = project_cam_with_jacobian(&self.intrinsics, &p_cam)?;
        let rot = self.pose.rotation.matrix();
        let rp = p_cam - self.pose.translation;
        let mut d_pose = SMatrix::<f64, 2, 6>::zeros();
        // d p_cam / d δω = -[R p]×, d p_cam / d δt = I.
        d_pose
            .fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&(d_cam * (-skew(&rp))));
        d_pose.fixed_view_mut::<2, 3>(0, 3).copy_from(&d_cam);
        Ok(Projection {
            pixel,
            d_pose,
            d_point: d_cam * rot,
        })
    }
}

/// Projects a point given in the camera frame (mm) to a pixel.
pub fn project_cam(intr: &Intrinsics, p_cam: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
    if p_cam.z.is_nan() || p_cam.z <= MIN_DEPTH_MM {
        return Err(CameraError::BehindCamera { depth_mm: p_cam.z });
    }
    let n = Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
    Ok(intr.pixel_from_normalised(n))
}

/// Projects a camera-frame point and returns d(pixel)/d(p_cam) (2×3, px/mm).
pub fn project_cam_with_jacobian(
    intr: &Intrinsics,
    p_cam: &Vector3<f64>,
) -> Result<(Vector2<f64>, Matrix2x3<f64>), CameraError> {
    if p_cam.z.is_nan() || p_cam.z <= MIN_DEPTH_MM {
        return Err(CameraError::BehindCamera { depth_mm: p_cam.z });
    }
    let iz = 1.0 / p_cam.z;
    let n = Vector2::new(p_cam.x * iz, p_cam.y * iz);
    let (d, d_dist) = intr.distort(n);
    let d_norm = Matrix2x3::new(iz, 0.0, -n.x * iz, 0.0, iz, -n.y * iz);
    let jac = intr.linear() * d_dist * d_norm;
    Ok((intr.pixel_from_distorted(d), jac))
}

/// The cross-product matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FD_STEP: f64 = 1e-6;
    const MAX_JAC_REL_ERR: f64 = 1e-6;

    fn test_camera() -> Camera {
        let intrinsics = Intrinsics {
            fx: 1250.0,
            fy: 1246.0,
            cx: 331.0,
            cy: 228.0,
            skew: 0.7,
            dist: [-0.26, 0.09, 0.0012, -0.0008, 0.01],
        };
        let pose = Pose::look_at(
            Vector3::new(300.0, -40.0, 420.0),
            Vector3::new(90.0, 10.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        Camera { intrinsics, pose }
    }

    fn assert_close(found: f64, expected: f64, what: &str) {
        let scale = expected.abs().max(1.0);
        assert!(
            (found - expected).abs() <= MAX_JAC_REL_ERR * scale,
            "{what}: found {found}, expected {expected}"
        );
    }

    #[test]
    fn pose_jacobian_matches_finite_differences() {
        let cam = test_camera();
        let p = Vector3::new(120.0, 25.0, 1.5);
        let proj = cam.project_with_jacobians(&p).unwrap();
        for k in 0..6 {
            let mut delta = [0.0; 6];
            delta[k] = FD_STEP;
            let plus = Camera {
                pose: cam.pose.perturbed(&delta),
                ..cam
            }
            .project(&p)
            .unwrap();
            delta[k] = -FD_STEP;
            let minus = Camera {
                pose: cam.pose.perturbed(&delta),
                ..cam
            }
            .project(&p)
            .unwrap();
            let fd = (plus - minus) / (2.0 * FD_STEP);
            for row in 0..2 {
                assert_close(
                    proj.d_pose[(row, k)],
                    fd[row],
                    &format!("d_pose[{row},{k}]"),
                );
            }
        }
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        let cam = test_camera();
        let p = Vector3::new(-12.0, 31.0, -2.5);
        let proj = cam.project_with_jacobians(&p).unwrap();
        for k in 0..3 {
            let mut dp = Vector3::zeros();
            dp[k] = FD_STEP;
            let fd = (cam.project(&(p + dp)).unwrap() - cam.project(&(p - dp)).unwrap())
                / (2.0 * FD_STEP);
            for row in 0..2 {
                assert_close(
                    proj.d_point[(row, k)],
                    fd[row],
                    &format!("d_point[{row},{k}]"),
                );
            }
        }
    }

    #[test]
    fn undistortion_inverts_distortion_across_the_image() {
        let intr = test_camera().intrinsics;
        for v in (0..480).step_by(40) {
            for u in (0..640).step_by(40) {
                let px = Vector2::new(u as f64, v as f64);
                let n = intr.normalised_from_pixel(px).unwrap();
                let back = intr.pixel_from_normalised(n);
                assert!(
                    (back - px).norm() < 1e-9,
                    "pixel {px:?} came back as {back:?}"
                );
            }
        }
    }

    #[test]
    fn point_behind_camera_is_an_error_not_nan() {
        let cam = test_camera();
        let behind = cam.pose.centre() - (cam.pose.rotation.inverse() * Vector3::z()) * 10.0;
        assert!(matches!(
            cam.project(&behind),
            Err(CameraError::BehindCamera { .. })
        ));
    }

    #[test]
    fn look_at_puts_target_on_optical_axis() {
        let cam = test_camera();
        let p_cam = cam.pose.transform(&Vector3::new(90.0, 10.0, 0.0));
        assert!(p_cam.x.abs() < 1e-9 && p_cam.y.abs() < 1e-9 && p_cam.z > 0.0);
        assert!((cam.pose.centre() - Vector3::new(300.0, -40.0, 420.0)).norm() < 1e-9);
    }
}
