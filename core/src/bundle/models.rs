//! Camera models for [`super::solve`].
//!
//! - [`PoseModel`]: calibrated pinhole + Brown–Conrady cameras with fixed intrinsics;
//!   the block is `[ω (rad), t (mm)]` of the cam_from_world pose, `R = exp([ω]×)`,
//!   perturbed on the left (`R ← exp([δω]×)·R`, `t ← t + δt`).
//! - [`PoseIntrinsicsModel`]: the same cameras with their intrinsics refined too; the
//!   block is `[ω, t, fx, fy, cx, cy, k1, k2, p1, p2, k3]` (skew stays fixed).
//! - [`BalModel`]: the "Bundle Adjustment in the Large" camera of Snavely's Bundler:
//!   block `[ω, t, f, k1, k2]`, `P = R·X + t`, `p = −P.xy/P.z`,
//!   `pixel = f·(1 + k1‖p‖² + k2‖p‖⁴)·p` (origin at the image centre, y up), the same
//!   left perturbation on the rotation.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Rotation3, SMatrix, SVector, Vector2, Vector3};

use super::{BundleModel, ModelProjection};
use crate::camera::{Camera, Intrinsics, Pose, skew};

/// Pose block `[ω, t]` of a [`Pose`].
pub fn pose_block(pose: &Pose) -> SVector<f64, 6> {
    let w = pose.rotation_vector();
    let t = pose.translation;
    SVector::<f64, 6>::from_column_slice(&[w.x, w.y, w.z, t.x, t.y, t.z])
}

/// The [`Pose`] of a block `[ω, t]`.
pub fn block_pose(block: &SVector<f64, 6>) -> Pose {
    Pose {
        rotation: Rotation3::new(Vector3::new(block[0], block[1], block[2])),
        translation: Vector3::new(block[3], block[4], block[5]),
    }
}

/// Left perturbation of a rotation vector: `log(exp(δ)·exp(ω))`.
fn rotate_left(omega: Vector3<f64>, delta: Vector3<f64>) -> Vector3<f64> {
    (Rotation3::new(delta) * Rotation3::new(omega)).scaled_axis()
}

/// Calibrated cameras with fixed intrinsics, one per block.
#[derive(Debug, Clone)]
pub struct PoseModel {
    /// Intrinsics of camera k at index k.
    pub intrinsics: Vec<Intrinsics>,
}

impl PoseModel {
    /// The cameras described by pose blocks, with this model's intrinsics.
    pub fn cameras(&self, blocks: &[SVector<f64, 6>]) -> Vec<Camera> {
        blocks
            .iter()
            .zip(&self.intrinsics)
            .map(|(b, i)| Camera {
                intrinsics: *i,
                pose: block_pose(b),
            })
            .collect()
    }
}

impl BundleModel<6> for PoseModel {
    type Prepared = Camera;

    fn prepare(&self, camera: usize, params: &SVector<f64, 6>) -> Camera {
        Camera {
            intrinsics: self.intrinsics[camera],
            pose: block_pose(params),
        }
    }

    fn project(
        &self,
        camera: &Camera,
        point: &Vector3<f64>,
        jacobians: bool,
    ) -> Option<ModelProjection<6>> {
        if jacobians {
            let p = camera.project_with_jacobians(point).ok()?;
            Some(ModelProjection {
                pixel: p.pixel,
                d_camera: p.d_pose,
                d_point: p.d_point,
            })
        } else {
            let pixel = camera.project(point).ok()?;
            Some(ModelProjection {
                pixel,
                d_camera: SMatrix::zeros(),
                d_point: Matrix2x3::zeros(),
            })
        }
    }

    fn retract(&self, params: &SVector<f64, 6>, delta: &SVector<f64, 6>) -> SVector<f64, 6> {
        let w = rotate_left(
            params.fixed_rows::<3>(0).into(),
            delta.fixed_rows::<3>(0).into(),
        );
        let t = params.fixed_rows::<3>(3) + delta.fixed_rows::<3>(3);
        SVector::<f64, 6>::from_column_slice(&[w.x, w.y, w.z, t.x, t.y, t.z])
    }
}

/// Cameras whose pose and intrinsics are both refined (block of 15, see the module
/// doc); `skew` holds each camera's fixed skew (px).
#[derive(Debug, Clone)]
pub struct PoseIntrinsicsModel {
    /// Fixed skew of camera k at index k (px).
    pub skew: Vec<f64>,
}

/// Block `[ω, t, fx, fy, cx, cy, k1, k2, p1, p2, k3]` of a camera.
pub fn pose_intrinsics_block(camera: &Camera) -> SVector<f64, 15> {
    let p = pose_block(&camera.pose);
    let i = &camera.intrinsics;
    let mut b = SVector::<f64, 15>::zeros();
    b.fixed_rows_mut::<6>(0).copy_from(&p);
    b[6] = i.fx;
    b[7] = i.fy;
    b[8] = i.cx;
    b[9] = i.cy;
    b.fixed_rows_mut::<5>(10).copy_from_slice(&i.dist);
    b
}

/// The camera of a block of [`PoseIntrinsicsModel`].
pub fn block_camera(block: &SVector<f64, 15>, skew: f64) -> Camera {
    let pose = block_pose(&block.fixed_rows::<6>(0).into_owned());
    let intrinsics = Intrinsics {
        fx: block[6],
        fy: block[7],
        cx: block[8],
        cy: block[9],
        skew,
        dist: [block[10], block[11], block[12], block[13], block[14]],
    };
    Camera { intrinsics, pose }
}

impl BundleModel<15> for PoseIntrinsicsModel {
    type Prepared = Camera;

    fn prepare(&self, camera: usize, params: &SVector<f64, 15>) -> Camera {
        block_camera(params, self.skew.get(camera).copied().unwrap_or(0.0))
    }

    fn project(
        &self,
        camera: &Camera,
        point: &Vector3<f64>,
        jacobians: bool,
    ) -> Option<ModelProjection<15>> {
        if !jacobians {
            let pixel = camera.project(point).ok()?;
            return Some(ModelProjection {
                pixel,
                d_camera: SMatrix::zeros(),
                d_point: Matrix2x3::zeros(),
            });
        }
        let p = camera.project_with_jacobians(point).ok()?;
        let mut d_camera = SMatrix::<f64, 2, 15>::zeros();
        d_camera.fixed_view_mut::<2, 6>(0, 0).copy_from(&p.d_pose);
        let intr = &camera.intrinsics;
        let p_cam = camera.pose.transform(point);
        let (x, y) = (p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let (d, _) = intr.distort(Vector2::new(x, y));
        // u = fx·xd + skew·yd + cx, v = fy·yd + cy.
        d_camera[(0, 6)] = d.x;
        d_camera[(1, 7)] = d.y;
        d_camera[(0, 8)] = 1.0;
        d_camera[(1, 9)] = 1.0;
        let r2 = x * x + y * y;
        // d(xd, yd)/d[k1, k2, p1, p2, k3].
        let d_dist = nalgebra::SMatrix::<f64, 2, 5>::new(
            x * r2,
            x * r2 * r2,
            2.0 * x * y,
            r2 + 2.0 * x * x,
            x * r2 * r2 * r2,
            y * r2,
            y * r2 * r2,
            r2 + 2.0 * y * y,
            2.0 * x * y,
            y * r2 * r2 * r2,
        );
        let linear = nalgebra::Matrix2::new(intr.fx, intr.skew, 0.0, intr.fy);
        d_camera
            .fixed_view_mut::<2, 5>(0, 10)
            .copy_from(&(linear * d_dist));
        Some(ModelProjection {
            pixel: p.pixel,
            d_camera,
            d_point: p.d_point,
        })
    }

    fn retract(&self, params: &SVector<f64, 15>, delta: &SVector<f64, 15>) -> SVector<f64, 15> {
        let pose = PoseModel { intrinsics: vec![] }.retract(
            &params.fixed_rows::<6>(0).into_owned(),
            &delta.fixed_rows::<6>(0).into_owned(),
        );
        let mut out = params + delta;
        out.fixed_rows_mut::<6>(0).copy_from(&pose);
        out
    }
}

/// Snavely/BAL cameras (see the module doc).
#[derive(Debug, Clone, Copy, Default)]
pub struct BalModel;

/// A BAL camera ready for projection.
#[derive(Debug, Clone, Copy)]
pub struct BalCamera {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    focal: f64,
    k1: f64,
    k2: f64,
}

impl BundleModel<9> for BalModel {
    type Prepared = BalCamera;

    fn prepare(&self, _camera: usize, c: &SVector<f64, 9>) -> BalCamera {
        BalCamera {
            rotation: *Rotation3::new(Vector3::new(c[0], c[1], c[2])).matrix(),
            translation: Vector3::new(c[3], c[4], c[5]),
            focal: c[6],
            k1: c[7],
            k2: c[8],
        }
    }

    fn project(
        &self,
        cam: &BalCamera,
        point: &Vector3<f64>,
        jacobians: bool,
    ) -> Option<ModelProjection<9>> {
        let rx = cam.rotation * point;
        let pc = rx + cam.translation;
        if pc.z.abs() < f64::MIN_POSITIVE.sqrt() {
            return None;
        }
        let p = Vector2::new(-pc.x / pc.z, -pc.y / pc.z);
        let r2 = p.norm_squared();
        let d = 1.0 + r2 * (cam.k1 + cam.k2 * r2);
        let pixel = p * (cam.focal * d);
        let mut out = ModelProjection {
            pixel,
            d_camera: SMatrix::zeros(),
            d_point: Matrix2x3::zeros(),
        };
        if !jacobians {
            return Some(out);
        }
        let iz = 1.0 / pc.z;
        let dp_dpc = Matrix2x3::new(-iz, 0.0, pc.x * iz * iz, 0.0, -iz, pc.y * iz * iz);
        let dd_dr2 = cam.k1 + 2.0 * cam.k2 * r2;
        let dpix_dp =
            Matrix2::identity() * (cam.focal * d) + p * p.transpose() * (2.0 * cam.focal * dd_dr2);
        let dpix_dpc = dpix_dp * dp_dpc;
        out.d_camera
            .fixed_view_mut::<2, 3>(0, 0)
            .copy_from(&(dpix_dpc * (-skew(&rx))));
        out.d_camera
            .fixed_view_mut::<2, 3>(0, 3)
            .copy_from(&dpix_dpc);
        out.d_camera.set_column(6, &(p * d));
        out.d_camera.set_column(7, &(p * (cam.focal * r2)));
        out.d_camera.set_column(8, &(p * (cam.focal * r2 * r2)));
        out.d_point = dpix_dpc * cam.rotation;
        Some(out)
    }

    fn retract(&self, c: &SVector<f64, 9>, delta: &SVector<f64, 9>) -> SVector<f64, 9> {
        let w = rotate_left(c.fixed_rows::<3>(0).into(), delta.fixed_rows::<3>(0).into());
        let mut out = c + delta;
        out.fixed_rows_mut::<3>(0).copy_from(&w);
        out
    }
}
