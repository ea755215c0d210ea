//! Multi-view geometry: homography, exterior orientation (resection), N-view
//! triangulation, absolute orientation, rotation averaging and plane fits.
//!
//! Conventions: poses are cam_from_world (`p_cam = R·p_world + t`), lengths in mm,
//! pixels with the centre of the top-left pixel at (0, 0). Image inputs are distorted
//! pixels; every function undistorts them with the camera's intrinsics. Linear
//! solutions are computed on Hartley-normalised coordinates and refined by the dense
//! Levenberg–Marquardt of [`crate::lsq`] on the reprojection error in pixels.

use nalgebra::{
    DMatrix, DVector, Matrix3, Matrix4, Rotation3, SMatrix, UnitQuaternion, Vector2, Vector3,
    Vector4,
};

use crate::camera::{Camera, CameraError, Intrinsics, Pose, skew};
use crate::lsq::{LeastSquares, LmOptions, levenberg_marquardt};

/// Relative size of the second-smallest singular value below which a point set counts
/// as collinear (or a linear system as rank-deficient).
const DEGENERACY_RATIO: f64 = 1e-9;
/// A point set is treated as coplanar when its plane-fit RMS is below this fraction of
/// its extent.
const COPLANAR_RATIO: f64 = 1e-3;

/// Errors of the geometric solvers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// Not enough points for the method.
    #[error("{method} needs at least {needed} points, found {found}")]
    TooFewPoints {
        /// The method that was asked for.
        method: &'static str,
        /// Minimum count.
        needed: usize,
        /// Count given.
        found: usize,
    },
    /// Two lists that must pair up have different lengths.
    #[error("{what}: {left} against {right} entries")]
    LengthMismatch {
        /// What was paired.
        what: &'static str,
        /// First length.
        left: usize,
        /// Second length.
        right: usize,
    },
    /// The configuration does not determine a solution.
    #[error("degenerate configuration: {what}")]
    Degenerate {
        /// Why.
        what: &'static str,
    },
    /// A camera-model failure (undistortion, point behind a camera).
    #[error(transparent)]
    Camera(#[from] CameraError),
}

/// Hartley normalisation of 2-D points: centroid to the origin, mean distance √2.
fn normalise_2d(points: &[Vector2<f64>]) -> Result<Matrix3<f64>, GeometryError> {
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector2<f64>>() / n;
    let mean_dist = points.iter().map(|p| (p - centroid).norm()).sum::<f64>() / n;
    if !(mean_dist > 0.0) || !mean_dist.is_finite() {
        return Err(GeometryError::Degenerate {
            what: "all points coincide",
        });
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Ok(Matrix3::new(
        s,
        0.0,
        -s * centroid.x,
        0.0,
        s,
        -s * centroid.y,
        0.0,
        0.0,
        1.0,
    ))
}

fn apply_h(h: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// Checks that 2-D points span a plane (not all on one line).
fn check_not_collinear_2d(
    points: &[Vector2<f64>],
    what: &'static str,
) -> Result<(), GeometryError> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mut cov = nalgebra::Matrix2::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    let ev = cov.symmetric_eigenvalues();
    let (lo, hi) = (ev.min(), ev.max());
    if !(hi > 0.0) || lo <= DEGENERACY_RATIO * hi {
        return Err(GeometryError::Degenerate { what });
    }
    Ok(())
}

/// Homography `dst ~ H·src` from ≥ 4 correspondences by the normalised DLT.
pub fn homography(
    src: &[Vector2<f64>],
    dst: &[Vector2<f64>],
) -> Result<Matrix3<f64>, GeometryError> {
    if src.len() != dst.len() {
        return Err(GeometryError::LengthMismatch {
            what: "homography correspondences",
            left: src.len(),
            right: dst.len(),
        });
    }
    if src.len() < 4 {
        return Err(GeometryError::TooFewPoints {
            method: "homography",
            needed: 4,
            found: src.len(),
        });
    }
    check_not_collinear_2d(src, "source points are collinear")?;
    check_not_collinear_2d(dst, "destination points are collinear")?;
    let t_src = normalise_2d(src)?;
    let t_dst = normalise_2d(dst)?;
    let mut a = DMatrix::<f64>::zeros(2 * src.len(), 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let s = apply_h(&t_src, s);
        let d = apply_h(&t_dst, d);
        let row0 = [s.x, s.y, 1.0, 0.0, 0.0, 0.0, -d.x * s.x, -d.x * s.y, -d.x];
        let row1 = [0.0, 0.0, 0.0, s.x, s.y, 1.0, -d.y * s.x, -d.y * s.y, -d.y];
        for k in 0..9 {
            a[(2 * i, k)] = row0[k];
            a[(2 * i + 1, k)] = row1[k];
        }
    }
    let h = null_vector(a, 9)?;
    let hn = Matrix3::from_row_slice(h.as_slice());
    let t_dst_inv = t_dst.try_inverse().ok_or(GeometryError::Degenerate {
        what: "normalisation not invertible",
    })?;
    let h = t_dst_inv * hn * t_src;
    let scale = h[(2, 2)];
    Ok(if scale.abs() > f64::EPSILON {
        h / scale
    } else {
        h / h.norm()
    })
}

/// Right singular vector of the smallest singular value of `a` (n columns), with a
/// check that it is unique.
fn null_vector(a: DMatrix<f64>, n: usize) -> Result<DVector<f64>, GeometryError> {
    // Square up through AᵀA only when A has fewer rows than columns.
    let a = if a.nrows() < n {
        let mut padded = DMatrix::zeros(n, n);
        padded.view_mut((0, 0), (a.nrows(), n)).copy_from(&a);
        padded
    } else {
        a
    };
    let svd = a
        .try_svd(false, true, f64::EPSILON, 10_000)
        .ok_or(GeometryError::Degenerate {
            what: "SVD did not converge",
        })?;
    let v_t = svd.v_t.ok_or(GeometryError::Degenerate {
        what: "SVD without V",
    })?;
    let s = &svd.singular_values;
    let mut order: Vec<usize> = (0..s.len()).collect();
    order.sort_by(|&i, &j| s[j].total_cmp(&s[i]));
    let smallest = order[n - 1];
    let second = order[n - 2];
    if !(s[second] > DEGENERACY_RATIO * s[order[0]]) {
        return Err(GeometryError::Degenerate {
            what: "the linear system has more than one solution",
        });
    }
    Ok(v_t.row(smallest).transpose())
}

/// Least-squares plane through 3-D points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Centroid of the points (mm).
    pub centroid: Vector3<f64>,
    /// Unit normal; its sign is arbitrary.
    pub normal: Vector3<f64>,
    /// Two in-plane unit axes, `axes[0] × axes[1] = normal`.
    pub axes: [Vector3<f64>; 2],
    /// RMS distance of the points from the plane (mm).
    pub rms_mm: f64,
}

impl Plane {
    /// Signed distance of a point from the plane along the normal (mm).
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.centroid).dot(&self.normal)
    }
}

/// Fits a plane to ≥ 3 non-collinear points by the SVD of their scatter.
pub fn fit_plane(points: &[Vector3<f64>]) -> Result<Plane, GeometryError> {
    if points.len() < 3 {
        return Err(GeometryError::TooFewPoints {
            method: "plane fit",
            needed: 3,
            found: points.len(),
        });
    }
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let mut scatter = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        scatter += d * d.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if !(l0 > 0.0) || l1 <= DEGENERACY_RATIO * l0 {
        return Err(GeometryError::Degenerate {
            what: "points are collinear",
        });
    }
    let a0: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
    let a1: Vector3<f64> = eig.eigenvectors.column(order[1]).into();
    let normal = a0.cross(&a1).normalize();
    let rms_mm = (points
        .iter()
        .map(|p| (p - centroid).dot(&normal).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Ok(Plane {
        centroid,
        normal,
        axes: [a0, normal.cross(&a0)],
        rms_mm,
    })
}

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

/// Nearest rotation matrix (SVD projection onto SO(3)).
fn nearest_rotation(m: &Matrix3<f64>) -> Result<Matrix3<f64>, GeometryError> {
    let svd = m
        .try_svd(true, true, f64::EPSILON, 10_000)
        .ok_or(GeometryError::Degenerate {
            what: "SVD did not converge",
        })?;
    let (u, v_t) = (svd.u.expect("u"), svd.v_t.expect("v"));
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Ok(u * d * v_t)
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

/// One view of a point for triangulation.
#[derive(Debug, Clone, Copy)]
pub struct View {
    /// The observing camera.
    pub camera: Camera,
    /// Distorted pixel position of the point.
    pub pixel: Vector2<f64>,
}

/// A triangulated point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangulated {
    /// Position in the world frame (mm).
    pub point: Vector3<f64>,
    /// RMS reprojection error over the views (px, per view).
    pub rms_px: f64,
}

/// Linear N-view triangulation (homogeneous DLT on undistorted normalised coordinates)
/// followed by least squares on the pixel reprojection error.
pub fn triangulate(views: &[View]) -> Result<Triangulated, GeometryError> {
    let point = triangulate_linear(views)?;
    let point = refine_point(views, point)?;
    let mut sum = 0.0;
    for v in views {
        sum += (v.camera.project(&point)? - v.pixel).norm_squared();
    }
    Ok(Triangulated {
        point,
        rms_px: (sum / views.len() as f64).sqrt(),
    })
}

/// The linear (DLT) part of [`triangulate`].
pub fn triangulate_linear(views: &[View]) -> Result<Vector3<f64>, GeometryError> {
    if views.len() < 2 {
        return Err(GeometryError::TooFewPoints {
            method: "triangulation",
            needed: 2,
            found: views.len(),
        });
    }
    // Normal matrix AᵀA of the homogeneous system (rows normalised); its smallest
    // eigenvector is the linear solution, which the refinement then polishes.
    let mut ata = Matrix4::zeros();
    for v in views {
        let n = v.camera.intrinsics.normalised_from_pixel(v.pixel)?;
        let r = v.camera.pose.rotation.matrix();
        let t = v.camera.pose.translation;
        let p = |row: usize| Vector4::new(r[(row, 0)], r[(row, 1)], r[(row, 2)], t[row]);
        for row in [p(0) - p(2) * n.x, p(1) - p(2) * n.y] {
            let row = row / row.norm();
            ata += row * row.transpose();
        }
    }
    let eig = ata.symmetric_eigen();
    let mut order = [0usize, 1, 2, 3];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    if !(eig.eigenvalues[order[1]] > DEGENERACY_RATIO * eig.eigenvalues[order[3]]) {
        return Err(GeometryError::Degenerate {
            what: "rays are parallel or coincide",
        });
    }
    let h: Vector4<f64> = eig.eigenvectors.column(order[0]).into();
    if h[3].abs() < 1e-12 * h.norm() {
        return Err(GeometryError::Degenerate {
            what: "the point lies at infinity (parallel rays)",
        });
    }
    let point = Vector3::new(h[0], h[1], h[2]) / h[3];
    for v in views {
        let depth = v.camera.pose.transform(&point).z;
        if depth <= 0.0 {
            return Err(CameraError::BehindCamera { depth_mm: depth }.into());
        }
    }
    Ok(point)
}

/// Gauss–Newton refinement of a point on the reprojection error (cameras fixed).
fn refine_point(views: &[View], start: Vector3<f64>) -> Result<Vector3<f64>, GeometryError> {
    const MAX_ITERS: usize = 20;
    const STEP_TOL_MM: f64 = 1e-12;
    let mut point = start;
    for _ in 0..MAX_ITERS {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        for v in views {
            let proj = v.camera.project_with_jacobians(&point)?;
            let r = proj.pixel - v.pixel;
            jtj += proj.d_point.transpose() * proj.d_point;
            jtr += proj.d_point.transpose() * r;
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else {
            return Err(GeometryError::Degenerate {
                what: "rays do not intersect in a point",
            });
        };
        point += step;
        if step.norm() < STEP_TOL_MM * (1.0 + point.norm()) {
            break;
        }
    }
    Ok(point)
}

/// Angle of the rotation taking `a` to `b` (rad), accurate near zero, where
/// `acos((tr − 1)/2)` loses half the digits.
pub fn rotation_angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let q = UnitQuaternion::from_rotation_matrix(&(a.inverse() * b));
    2.0 * q.imag().norm().atan2(q.w.abs())
}

/// Similarity transform `dst = scale·R·src + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Scale factor (1 when fitted without scale).
    pub scale: f64,
    /// Rotation dst_from_src.
    pub rotation: Rotation3<f64>,
    /// Translation (mm).
    pub translation: Vector3<f64>,
}

impl Similarity {
    /// Applies the transform to a point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p * self.scale + self.translation
    }
}

/// Absolute orientation by Horn's closed form with unit quaternions: the rigid (or,
/// with `with_scale`, similarity) transform minimising `Σ‖dst − (s·R·src + t)‖²`.
/// The scale is the least-squares one, `s = Σ dst'·R src' / Σ‖src'‖²`.
pub fn absolute_orientation(
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Similarity, GeometryError> {
    if src.len() != dst.len() {
        return Err(GeometryError::LengthMismatch {
            what: "absolute orientation points",
            left: src.len(),
            right: dst.len(),
        });
    }
    if src.len() < 3 {
        return Err(GeometryError::TooFewPoints {
            method: "absolute orientation",
            needed: 3,
            found: src.len(),
        });
    }
    fit_plane(src).map_err(|_| GeometryError::Degenerate {
        what: "source points are collinear",
    })?;
    let n = src.len() as f64;
    let cs = src.iter().sum::<Vector3<f64>>() / n;
    let cd = dst.iter().sum::<Vector3<f64>>() / n;
    let mut m = Matrix3::zeros();
    for (a, b) in src.iter().zip(dst) {
        m += (a - cs) * (b - cd).transpose();
    }
    let (sxx, sxy, sxz) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (syx, syy, syz) = (m[(1, 0)], m[(1, 1)], m[(1, 2)]);
    let (szx, szy, szz) = (m[(2, 0)], m[(2, 1)], m[(2, 2)]);
    let nmat = Matrix4::new(
        sxx + syy + szz,
        syz - szy,
        szx - sxz,
        sxy - syx,
        syz - szy,
        sxx - syy - szz,
        sxy + syx,
        szx + sxz,
        szx - sxz,
        sxy + syx,
        -sxx + syy - szz,
        syz + szy,
        sxy - syx,
        szx + sxz,
        syz + szy,
        -sxx - syy + szz,
    );
    let q = largest_eigenvector(&nmat);
    let rotation =
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
            .to_rotation_matrix();
    let scale = if with_scale {
        let num: f64 = src
            .iter()
            .zip(dst)
            .map(|(a, b)| (b - cd).dot(&(rotation * (a - cs))))
            .sum();
        let den: f64 = src.iter().map(|a| (a - cs).norm_squared()).sum();
        num / den
    } else {
        1.0
    };
    let translation = cd - rotation * cs * scale;
    Ok(Similarity {
        scale,
        rotation,
        translation,
    })
}

fn largest_eigenvector(m: &Matrix4<f64>) -> Vector4<f64> {
    let eig = m.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    eig.eigenvectors.column(k).into_owned()
}

/// Weighted mean of rotations: the eigenvector of `Σ wᵢ qᵢqᵢᵀ` with the largest
/// eigenvalue (Markley et al. 2007), insensitive to the sign of each quaternion.
pub fn mean_rotation(
    rotations: &[Rotation3<f64>],
    weights: Option<&[f64]>,
) -> Result<Rotation3<f64>, GeometryError> {
    if rotations.is_empty() {
        return Err(GeometryError::TooFewPoints {
            method: "rotation average",
            needed: 1,
            found: 0,
        });
    }
    if let Some(w) = weights
        && w.len() != rotations.len()
    {
        return Err(GeometryError::LengthMismatch {
            what: "rotations and weights",
            left: rotations.len(),
            right: w.len(),
        });
    }
    let mut acc = Matrix4::zeros();
    for (i, r) in rotations.iter().enumerate() {
        let q = UnitQuaternion::from_rotation_matrix(r);
        let v = Vector4::new(q.w, q.i, q.j, q.k);
        acc += v * v.transpose() * weights.map_or(1.0, |w| w[i]);
    }
    let q = largest_eigenvector(&acc);
    Ok(
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
            .to_rotation_matrix(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const EXACT_MM: f64 = 1e-7;
    const EXACT_PX: f64 = 1e-7;

    fn camera() -> Camera {
        let intrinsics = Intrinsics {
            fx: 1300.0,
            fy: 1298.0,
            cx: 335.0,
            cy: 231.0,
            skew: 0.0,
            dist: [-0.25, 0.08, 0.001, -0.0005, 0.0],
        };
        let pose = Pose::look_at(
            Vector3::new(250.0, 60.0, 430.0),
            Vector3::new(90.0, 10.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        Camera { intrinsics, pose }
    }

    fn grid() -> Vec<Vector3<f64>> {
        (0..10)
            .flat_map(|r| (0..3).map(move |c| Vector3::new(r as f64 * 20.0, c as f64 * 10.0, 0.0)))
            .collect()
    }

    fn assert_pose_close(found: &Pose, expected: &Pose) {
        let rot_err = rotation_angle_between(&found.rotation, &expected.rotation);
        let t_err = (found.translation - expected.translation).norm();
        assert!(
            rot_err < 1e-9 && t_err < EXACT_MM,
            "rotation error {rot_err} rad, translation error {t_err} mm"
        );
    }

    #[test]
    fn homography_recovers_a_known_map() {
        let h = Matrix3::new(1.2, 0.1, 5.0, -0.05, 0.9, -3.0, 1e-4, 2e-4, 1.0);
        let src: Vec<Vector2<f64>> = grid().iter().map(|p| p.xy()).collect();
        let dst: Vec<Vector2<f64>> = src.iter().map(|p| apply_h(&h, p)).collect();
        let found = homography(&src, &dst).unwrap();
        assert!((found - h).norm() < 1e-9, "{found}");
    }

    #[test]
    fn collinear_points_are_degenerate() {
        let src: Vec<Vector2<f64>> = (0..6)
            .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(matches!(
            homography(&src, &src),
            Err(GeometryError::Degenerate { .. })
        ));
        let world: Vec<Vector3<f64>> = (0..6).map(|i| Vector3::new(i as f64, 0.0, 0.0)).collect();
        assert!(matches!(
            fit_plane(&world),
            Err(GeometryError::Degenerate { .. })
        ));
        let cam = camera();
        let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
        assert!(exterior_orientation(&cam.intrinsics, &world, &pixels).is_err());
    }

    #[test]
    fn too_few_points_are_typed_errors() {
        let cam = camera();
        assert!(matches!(
            exterior_orientation(&cam.intrinsics, &[], &[]),
            Err(GeometryError::TooFewPoints {
                needed: 4,
                found: 0,
                ..
            })
        ));
        let one = [View {
            camera: cam,
            pixel: Vector2::new(100.0, 100.0),
        }];
        assert!(matches!(
            triangulate(&one),
            Err(GeometryError::TooFewPoints {
                needed: 2,
                found: 1,
                ..
            })
        ));
    }

    #[test]
    fn planar_resection_is_exact_on_clean_points() {
        let cam = camera();
        let world = grid();
        let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
        let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
        assert_eq!(eo.method, ResectionMethod::PlanarHomography);
        assert_pose_close(&eo.linear_pose, &cam.pose);
        assert_pose_close(&eo.pose, &cam.pose);
        assert!(eo.rms_px < EXACT_PX);
    }

    #[test]
    fn dlt_resection_is_exact_on_general_points() {
        let cam = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let world: Vec<Vector3<f64>> = (0..12)
            .map(|_| {
                Vector3::new(
                    rng.random_range(0.0..180.0),
                    rng.random_range(0.0..30.0),
                    rng.random_range(-20.0..20.0),
                )
            })
            .collect();
        let pixels: Vec<Vector2<f64>> = world.iter().map(|p| cam.project(p).unwrap()).collect();
        let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
        assert_eq!(eo.method, ResectionMethod::Dlt);
        assert_pose_close(&eo.linear_pose, &cam.pose);
        assert_pose_close(&eo.pose, &cam.pose);
    }

    #[test]
    fn refinement_lowers_the_error_on_noisy_points() {
        let cam = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let world = grid();
        let pixels: Vec<Vector2<f64>> = world
            .iter()
            .map(|p| {
                cam.project(p).unwrap()
                    + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5))
            })
            .collect();
        let eo = exterior_orientation(&cam.intrinsics, &world, &pixels).unwrap();
        assert!(
            eo.rms_px < eo.linear_rms_px,
            "refined {} ≥ linear {}",
            eo.rms_px,
            eo.linear_rms_px
        );
        assert!(eo.rms_px < 0.5);
    }

    #[test]
    fn triangulation_is_exact_and_parallel_rays_are_rejected() {
        let c1 = camera();
        let c2 = Camera {
            pose: Pose::look_at(
                Vector3::new(-80.0, -30.0, 470.0),
                Vector3::new(90.0, 10.0, 0.0),
                Vector3::new(0.0, -1.0, 0.0),
            ),
            ..c1
        };
        let p = Vector3::new(77.0, 12.0, 4.0);
        let views = [
            View {
                camera: c1,
                pixel: c1.project(&p).unwrap(),
            },
            View {
                camera: c2,
                pixel: c2.project(&p).unwrap(),
            },
        ];
        let t = triangulate(&views).unwrap();
        assert!((t.point - p).norm() < EXACT_MM, "{}", t.point);
        let same = [views[0], views[0]];
        assert!(triangulate(&same).is_err());
    }

    #[test]
    fn horn_recovers_similarity_and_rotation_mean_is_central() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let src: Vec<Vector3<f64>> = (0..20)
            .map(|_| Vector3::new(rng.random(), rng.random(), rng.random()) * 100.0)
            .collect();
        let truth = Similarity {
            scale: 1.7,
            rotation: Rotation3::new(Vector3::new(0.3, -1.1, 2.0)),
            translation: Vector3::new(5.0, -7.0, 9.0),
        };
        let dst: Vec<Vector3<f64>> = src.iter().map(|p| truth.apply(p)).collect();
        let fit = absolute_orientation(&src, &dst, true).unwrap();
        assert!((fit.scale - truth.scale).abs() < 1e-12);
        assert!(rotation_angle_between(&fit.rotation, &truth.rotation) < 1e-12);
        assert!((fit.translation - truth.translation).norm() < 1e-9);
        let rigid = absolute_orientation(
            &src,
            &src.iter().map(|p| truth.rotation * p).collect::<Vec<_>>(),
            false,
        )
        .unwrap();
        assert!(
            rotation_angle_between(&rigid.rotation, &truth.rotation) < 1e-12 && rigid.scale == 1.0
        );

        let base = Rotation3::new(Vector3::new(0.2, 0.5, -3.0));
        let offsets = [
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::new(-0.01, 0.0, 0.0),
            Vector3::new(0.0, 0.02, 0.0),
            Vector3::new(0.0, -0.02, 0.0),
        ];
        let rots: Vec<Rotation3<f64>> = offsets.iter().map(|o| Rotation3::new(*o) * base).collect();
        let mean = mean_rotation(&rots, None).unwrap();
        assert!(rotation_angle_between(&mean, &base) < 1e-4);
    }

    #[test]
    fn plane_fit_recovers_tilted_plane() {
        let normal = Vector3::new(0.1, -0.2, 1.0).normalize();
        let a = normal.cross(&Vector3::x()).normalize();
        let b = normal.cross(&a);
        let pts: Vec<Vector3<f64>> = (0..25)
            .map(|i| a * (i % 5) as f64 * 10.0 + b * (i / 5) as f64 * 7.0 + normal * 3.0)
            .collect();
        let plane = fit_plane(&pts).unwrap();
        assert!(plane.normal.dot(&normal).abs() > 1.0 - 1e-12);
        assert!(plane.rms_mm < 1e-9);
        assert!((plane.distance(&Vector3::zeros()).abs() - 3.0).abs() < 1e-9);
    }
}
