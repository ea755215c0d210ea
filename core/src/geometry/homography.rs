//! Homography between two planes from point correspondences (normalised DLT).

use nalgebra::{DMatrix, Matrix3, Vector2};

use super::{GeometryError, apply_h, check_not_collinear_2d, normalise_2d, null_vector};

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
