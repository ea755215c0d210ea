//! Multi-view geometry: homography, exterior orientation (resection), N-view
//! triangulation, absolute orientation, rotation averaging and plane fits.
//!
//! Conventions: poses are cam_from_world (`p_cam = R·p_world + t`), lengths in mm,
//! pixels with the centre of the top-left pixel at (0, 0). Image inputs are distorted
//! pixels; every function undistorts them with the camera's intrinsics. Linear
//! solutions are computed on Hartley-normalised coordinates and refined by the dense
//! Levenberg–Marquardt of [`crate::lsq`] on the reprojection error in pixels.

mod homography;
mod orientation;
mod plane;
mod resection;
mod triangulation;

pub use homography::homography;
pub use orientation::{Similarity, absolute_orientation, mean_rotation, rotation_angle_between};
pub use plane::{Plane, fit_plane};
pub use resection::{
    ExteriorOrientation, ResectionMethod, exterior_orientation, linear_exterior_orientation,
    refine_pose, rms_reprojection, so3_left_jacobian,
};
pub use triangulation::{Triangulated, View, triangulate, triangulate_linear};

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector2, Vector3, Vector4};

use crate::camera::CameraError;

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

/// Maps a 2-D point through a homography.
pub(crate) fn apply_h(h: &Matrix3<f64>, p: &Vector2<f64>) -> Vector2<f64> {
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

fn largest_eigenvector(m: &Matrix4<f64>) -> Vector4<f64> {
    let eig = m.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    eig.eigenvectors.column(k).into_owned()
}

#[cfg(test)]
mod tests;
