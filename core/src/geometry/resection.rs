//! Exterior orientation of a camera with known intrinsics from control points: the
//! planar-homography method for coplanar points, the 12-parameter DLT otherwise, then
//! least squares on the pixel reprojection error.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Rotation3, SMatrix, Vector2, Vector3, Vector4};

use super::{
    COPLANAR_RATIO, GeometryError, Plane, fit_plane, homography, nearest_rotation, null_vector,
};
use crate::camera::{Camera, Intrinsics, Pose, skew};
use crate::lsq::{LeastSquares, LmOptions, levenberg_marquardt};

/// How an exterior orientation was initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResectionMethod {
    /// Homography of coplanar control points.
    PlanarHomography,
    /// 12-parameter DLT of general control points.
    Dlt,
}

/// Exterior orientation of one camera from control points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExteriorOrientation {
    /// Linear (closed-form) pose.
    pub linear_pose: Pose,
    /// RMS reprojection error of the linear pose (px, per point).
    pub linear_rms_px: f64,
    /// Pose refined by least squares on the reprojection error.
    pub pose: Pose,
    /// RMS reprojection error after refinement (px, per point).
    pub rms_px: f64,
    /// Which linear method was used.
    pub method: ResectionMethod,
}

/// Exterior orientation from ≥ 4 coplanar or ≥ 6 general control points (mm) and their
/// distorted pixel positions, with known intrinsics: linear solution, then least squares.
pub fn exterior_orientation(
    intrinsics: &Intrinsics,
    world: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
) -> Result<ExteriorOrientation, GeometryError> {
    let (linear_pose, method) = linear_exterior_orientation(intrinsics, world, image_px)?;
    let linear_rms_px = rms_reprojection(intrinsics, &linear_pose, world, image_px)?;
    let pose = refine_pose(intrinsics, &linear_pose, world, image_px)?;
    let rms_px = rms_reprojection(intrinsics, &pose, world, image_px)?;
    Ok(ExteriorOrientation {
        linear_pose,
        linear_rms_px,
        pose,
        rms_px,
        method,
    })
}

/// The closed-form exterior orientation, choosing the planar or the general method.
pub fn linear_exterior_orientation(
    intrinsics: &Intrinsics,
    world: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
) -> Result<(Pose, ResectionMethod), GeometryError> {
    if world.len() != image_px.len() {
        return Err(GeometryError::LengthMismatch {
            what: "control points and pixels",
            left: world.len(),
            right: image_px.len(),
        });
    }
    if world.len() < 4 {
        return Err(GeometryError::TooFewPoints {
            method: "exterior orientation",
            needed: 4,
            found: world.len(),
        });
    }
    let plane = fit_plane(world)?;
    let extent = world
        .iter()
        .map(|p| (p - plane.centroid).norm())
        .fold(0.0, f64::max);
    let normalised: Vec<Vector2<f64>> = image_px
        .iter()
        .map(|p| intrinsics.normalised_from_pixel(*p))
        .collect::<Result<_, _>>()?;
    if plane.rms_mm <= COPLANAR_RATIO * extent {
        Ok((
            planar_resection(&plane, world, &normalised)?,
            ResectionMethod::PlanarHomography,
        ))
    } else if world.len() >= 6 {
        Ok((dlt_resection(world, &normalised)?, ResectionMethod::Dlt))
    } else {
        Err(GeometryError::TooFewPoints {
            method: "DLT resection of non-coplanar points",
            needed: 6,
            found: world.len(),
        })
    }
}

fn planar_resection(
    plane: &Plane,
    world: &[Vector3<f64>],
    normalised: &[Vector2<f64>],
) -> Result<Pose, GeometryError> {
    let [e1, e2] = plane.axes;
    let plane_xy: Vec<Vector2<f64>> = world
        .iter()
        .map(|p| Vector2::new((p - plane.centroid).dot(&e1), (p - plane.centroid).dot(&e2)))
        .collect();
    let h = homography(&plane_xy, normalised)?;
    let (h1, h2, h3) = (
        h.column(0).into_owned(),
        h.column(1).into_owned(),
        h.column(2).into_owned(),
    );
    let mut scale = 2.0 / (h1.norm() + h2.norm());
    if (h3 * scale).z < 0.0 {
        scale = -scale;
    }
    let r1 = h1 * scale;
    let r2 = h2 * scale;
    let r = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]))?;
    let t_cam_from_plane = h3 * scale;
    // p_world = centroid + [e1 e2 n]·p_plane, so cam_from_world = cam_from_plane ∘ plane_from_world.
    let world_from_plane = Matrix3::from_columns(&[e1, e2, plane.normal]);
    let rotation = r * world_from_plane.transpose();
    let translation = t_cam_from_plane - rotation * plane.centroid;
    Ok(Pose::new(rotation, translation))
}

fn dlt_resection(
    world: &[Vector3<f64>],
    normalised: &[Vector2<f64>],
) -> Result<Pose, GeometryError> {
    let n = world.len() as f64;
    let centroid = world.iter().sum::<Vector3<f64>>() / n;
    let mean_dist = world.iter().map(|p| (p - centroid).norm()).sum::<f64>() / n;
    let s = 3.0_f64.sqrt() / mean_dist;
    let t_world = Matrix4::new(
        s,
        0.0,
        0.0,
        -s * centroid.x,
        0.0,
        s,
        0.0,
        -s * centroid.y,
        0.0,
        0.0,
        s,
        -s * centroid.z,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let mut a = DMatrix::<f64>::zeros(2 * world.len(), 12);
    for (i, (p, q)) in world.iter().zip(normalised).enumerate() {
        let ph = t_world * Vector4::new(p.x, p.y, p.z, 1.0);
        for k in 0..4 {
            a[(2 * i, k)] = ph[k];
            a[(2 * i, 8 + k)] = -q.x * ph[k];
            a[(2 * i + 1, 4 + k)] = ph[k];
            a[(2 * i + 1, 8 + k)] = -q.y * ph[k];
        }
    }
    let p = null_vector(a, 12)?;
    let mut p = SMatrix::<f64, 3, 4>::from_row_slice(p.as_slice()) * t_world;
    let mut m = p.fixed_view::<3, 3>(0, 0).into_owned();
    if m.determinant() < 0.0 {
        p = -p;
        m = -m;
    }
    let sv = m.singular_values();
    let lambda = sv.sum() / 3.0;
    if !(lambda > 0.0) {
        return Err(GeometryError::Degenerate {
            what: "DLT camera matrix is singular",
        });
    }
    let rotation = nearest_rotation(&(m / lambda))?;
    let translation = p.column(3) / lambda;
    Ok(Pose::new(rotation, translation))
}

/// RMS reprojection error (px, per point) of a pose on control points.
pub fn rms_reprojection(
    intrinsics: &Intrinsics,
    pose: &Pose,
    world: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
) -> Result<f64, GeometryError> {
    let camera = Camera {
        intrinsics: *intrinsics,
        pose: *pose,
    };
    let mut sum = 0.0;
    for (p, q) in world.iter().zip(image_px) {
        sum += (camera.project(p)? - q).norm_squared();
    }
    Ok((sum / world.len().max(1) as f64).sqrt())
}

/// Left Jacobian of SO(3): `exp(ω + dω) ≈ exp(J_l(ω)·dω)·exp(ω)`.
pub fn so3_left_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = omega.norm_squared();
    let w = skew(omega);
    if theta2 < 1e-12 {
        return Matrix3::identity() + w * 0.5 + w * w / 6.0;
    }
    let theta = theta2.sqrt();
    Matrix3::identity()
        + w * ((1.0 - theta.cos()) / theta2)
        + w * w * ((theta - theta.sin()) / (theta2 * theta))
}

/// Pose refinement: parameters `[ω, t]` with `R = exp(ω)·R₀`, residuals in pixels.
struct PoseProblem<'a> {
    intrinsics: &'a Intrinsics,
    start: Pose,
    world: &'a [Vector3<f64>],
    image_px: &'a [Vector2<f64>],
}

impl PoseProblem<'_> {
    fn pose(&self, x: &DVector<f64>) -> Pose {
        let omega = Vector3::new(x[0], x[1], x[2]);
        Pose {
            rotation: Rotation3::new(omega) * self.start.rotation,
            translation: Vector3::new(x[3], x[4], x[5]),
        }
    }
}

impl LeastSquares for PoseProblem<'_> {
    fn residual_count(&self) -> usize {
        2 * self.world.len()
    }
    fn evaluate(
        &self,
        x: &DVector<f64>,
        r: &mut DVector<f64>,
        mut jac: Option<&mut DMatrix<f64>>,
    ) -> bool {
        let camera = Camera {
            intrinsics: *self.intrinsics,
            pose: self.pose(x),
        };
        let jl = so3_left_jacobian(&Vector3::new(x[0], x[1], x[2]));
        for (i, (p, q)) in self.world.iter().zip(self.image_px).enumerate() {
            let Ok(proj) = camera.project_with_jacobians(p) else {
                return false;
            };
            let res = proj.pixel - q;
            r[2 * i] = res.x;
            r[2 * i + 1] = res.y;
            if let Some(j) = jac.as_deref_mut() {
                let d_rot = proj.d_pose.fixed_view::<2, 3>(0, 0) * jl;
                for row in 0..2 {
                    for k in 0..3 {
                        j[(2 * i + row, k)] = d_rot[(row, k)];
                        j[(2 * i + row, 3 + k)] = proj.d_pose[(row, 3 + k)];
                    }
                }
            }
        }
        true
    }
}

/// Refines a pose by least squares on the pixel reprojection error of control points.
pub fn refine_pose(
    intrinsics: &Intrinsics,
    start: &Pose,
    world: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
) -> Result<Pose, GeometryError> {
    if world.len() < 3 {
        return Err(GeometryError::TooFewPoints {
            method: "pose refinement",
            needed: 3,
            found: world.len(),
        });
    }
    let problem = PoseProblem {
        intrinsics,
        start: *start,
        world,
        image_px,
    };
    let t = start.translation;
    let x0 = DVector::from_vec(vec![0.0, 0.0, 0.0, t.x, t.y, t.z]);
    let report = levenberg_marquardt(
        &problem,
        x0,
        &LmOptions {
            max_iterations: 100,
            ..LmOptions::default()
        },
    )
    .map_err(|_| GeometryError::Degenerate {
        what: "control points are behind the camera",
    })?;
    Ok(problem.pose(&report.x))
}
