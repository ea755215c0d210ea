//! Absolute orientation (Horn's unit quaternions), rotation averaging and rotation
//! distances.

use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3, Vector4};

use super::{GeometryError, fit_plane, largest_eigenvector};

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
