//! Zhang's closed-form initialisation (Zhang 2000; Sturm & Maybank 1999): every view's
//! board → image homography gives two linear constraints on the image of the absolute
//! conic B = K⁻ᵀK⁻¹; its null vector gives K, and each homography with K the view's
//! pose. Distortion is ignored here (the refinement estimates it). With zero skew the
//! constraint B₁₂ = 0 is added; where the closed form degenerates (few or nearly
//! parallel views), the principal point is taken at the image centre and only the
//! focal lengths are solved for, as OpenCV does.
//!
//! Frames: board points (mm) in the board's Z = 0 plane; poses map board to camera.

use nalgebra::{DMatrix, Matrix3, Rotation3, Vector2, Vector3};

use crate::camera::{Intrinsics, Pose};
use crate::geometry::homography;

/// What cannot be initialised.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    /// A view's homography cannot be estimated.
    #[error("view {view}: no homography of the board ({what})")]
    Homography {
        /// The view.
        view: usize,
        /// Why.
        what: String,
    },
    /// The views do not determine the focal lengths.
    #[error("the views do not determine the focal lengths (need boards tilted in different ways)")]
    Degenerate,
}

/// A view's board points (mm) and their pixels, in one order.
pub type ViewPoints<'a> = (&'a [Vector2<f64>], &'a [Vector2<f64>]);

/// Homographies board plane (mm) → image (px), one per view from its board points
/// (mm) and their pixels.
pub fn view_homographies(views: &[ViewPoints]) -> Result<Vec<Matrix3<f64>>, InitError> {
    views
        .iter()
        .enumerate()
        .map(|(view, (board_mm, px))| {
            homography(board_mm, px).map_err(|e| InitError::Homography {
                view,
                what: e.to_string(),
            })
        })
        .collect()
}

/// Intrinsics (zero skew, no distortion) from the homographies; `centre` is the image
/// centre (px), used when the closed form degenerates or `fix_principal_point`.
pub fn initial_intrinsics(
    homographies: &[Matrix3<f64>],
    centre: Vector2<f64>,
    fix_principal_point: bool,
) -> Result<Intrinsics, InitError> {
    if !fix_principal_point
        && let Some(k) = closed_form(homographies)
        && (k.cx - centre.x).abs() < centre.x
        && (k.cy - centre.y).abs() < centre.y
    {
        return Ok(k);
    }
    focal_only(homographies, centre)
}

/// vᵢⱼ of Zhang's paper: hᵢᵀ B hⱼ = vᵢⱼᵀ b, b = (B11, B12, B22, B13, B23, B33).
fn v(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Zhang's closed form with zero skew; None where it degenerates.
fn closed_form(homographies: &[Matrix3<f64>]) -> Option<Intrinsics> {
    let n = homographies.len();
    if n < 2 {
        return None;
    }
    // Rows scaled so that every homography weighs alike.
    let mut a = DMatrix::<f64>::zeros(2 * n + 1, 6);
    for (k, h) in homographies.iter().enumerate() {
        let h = h / h.column(0).norm().max(h.column(1).norm());
        let (v12, v11, v22) = (v(&h, 0, 1), v(&h, 0, 0), v(&h, 1, 1));
        for c in 0..6 {
            a[(2 * k, c)] = v12[c];
            a[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    // Zero skew: B12 = 0, weighted like the data rows.
    a[(2 * n, 1)] = 1.0;
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let (k, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let b: Vec<f64> = v_t.row(k).iter().copied().collect();
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let gamma = -b12 * alpha * alpha * beta / lambda;
    let u0 = gamma * v0 / beta - b13 * alpha * alpha / lambda;
    let k = Intrinsics {
        fx: alpha,
        fy: beta,
        cx: u0,
        cy: v0,
        skew: 0.0,
        dist: [0.0; 5],
    };
    (k.validate().is_ok()).then_some(k)
}

/// Focal lengths with the principal point at `centre`: with the centre removed, the
/// orthogonality and equal-norm constraints are linear in 1/fx², 1/fy².
fn focal_only(
    homographies: &[Matrix3<f64>],
    centre: Vector2<f64>,
) -> Result<Intrinsics, InitError> {
    let shift = Matrix3::new(1.0, 0.0, -centre.x, 0.0, 1.0, -centre.y, 0.0, 0.0, 1.0);
    let n = homographies.len();
    let mut a = DMatrix::<f64>::zeros(2 * n, 2);
    let mut rhs = nalgebra::DVector::<f64>::zeros(2 * n);
    for (k, h) in homographies.iter().enumerate() {
        let h = shift * h;
        let h = h / h.column(0).norm().max(h.column(1).norm());
        let (h1, h2) = (h.column(0), h.column(1));
        // h1ᵀ B h2 = 0 and h1ᵀ B h1 = h2ᵀ B h2, B = diag(1/fx², 1/fy², 1).
        a[(2 * k, 0)] = h1[0] * h2[0];
        a[(2 * k, 1)] = h1[1] * h2[1];
        rhs[2 * k] = -h1[2] * h2[2];
        a[(2 * k + 1, 0)] = h1[0] * h1[0] - h2[0] * h2[0];
        a[(2 * k + 1, 1)] = h1[1] * h1[1] - h2[1] * h2[1];
        rhs[2 * k + 1] = -(h1[2] * h1[2] - h2[2] * h2[2]);
    }
    let x = a
        .svd(true, true)
        .solve(&rhs, 1e-12)
        .map_err(|_| InitError::Degenerate)?;
    if !(x[0] > 0.0 && x[1] > 0.0) {
        return Err(InitError::Degenerate);
    }
    let k = Intrinsics {
        fx: 1.0 / x[0].sqrt(),
        fy: 1.0 / x[1].sqrt(),
        cx: centre.x,
        cy: centre.y,
        skew: 0.0,
        dist: [0.0; 5],
    };
    k.validate().map_err(|_| InitError::Degenerate)?;
    Ok(k)
}

/// The board → camera pose of a view from its homography and K.
pub fn pose_from_homography(h: &Matrix3<f64>, k: &Intrinsics) -> Pose {
    let kmat = Matrix3::new(k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0);
    let m = kmat.try_inverse().unwrap_or_else(Matrix3::identity) * h;
    let scale = 1.0 / m.column(0).norm();
    // The board in front of the camera.
    let sign = if m[(2, 2)] * scale < 0.0 { -1.0 } else { 1.0 };
    let (r1, r2) = (m.column(0) * scale * sign, m.column(1) * scale * sign);
    let t: Vector3<f64> = m.column(2) * scale * sign;
    let r = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    // The nearest rotation.
    let svd = r.svd(true, true);
    let (u, v_t) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let mut rot = u * v_t;
    if rot.determinant() < 0.0 {
        rot = -rot;
    }
    Pose {
        rotation: Rotation3::from_matrix_unchecked(rot),
        translation: t,
    }
}
