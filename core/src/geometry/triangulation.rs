//! N-view triangulation: linear (homogeneous DLT on undistorted normalised
//! coordinates), then Gauss–Newton on the pixel reprojection error.

use nalgebra::{Matrix3, Matrix4, Vector2, Vector3, Vector4};

use super::{DEGENERACY_RATIO, GeometryError};
use crate::camera::{Camera, CameraError};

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
