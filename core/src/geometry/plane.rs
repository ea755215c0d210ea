//! Least-squares plane through 3-D points.

use nalgebra::{Matrix3, Vector3};

use super::{DEGENERACY_RATIO, GeometryError};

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
