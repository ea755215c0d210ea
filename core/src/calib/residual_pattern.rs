//! The part of a calibration's residuals that every view shares, board point by board
//! point. Image noise differs from view to view and averages away; a board point that
//! is not where the target's nominal geometry puts it (a misprint, a plate that is not
//! flat) is off by the same amount on the board in every view. Each residual is carried
//! onto the board's plane through the view's local projection (2 × 2, px/mm), the
//! displacement each point shares is fitted by least squares over its views, and the
//! residuals are split into that shared pattern and the scatter about it.
//!
//! Lens error that the distortion model lacks looks the same when the views image the
//! board at nearly the same place, so the words name both causes.

use nalgebra::{Matrix2, Matrix2x3, Matrix3x2, Vector2, Vector3};

use crate::camera::{Intrinsics, Pose, project_cam, project_cam_with_jacobian};

/// Fewest views a board point must be in for its shared displacement to be fitted.
pub const MIN_VIEWS_PER_POINT: usize = 3;

/// The residuals split into what the views share and the scatter about it.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualPattern {
    /// RMS over every fitted point and view of the shared displacement's image (px).
    pub shared_rms_px: f64,
    /// RMS of the residuals less their shared part (px).
    pub scatter_rms_px: f64,
    /// What `shared_rms_px` would be from the scatter alone, were nothing shared (px):
    /// the mean of n noisy views keeps 1/√(n − 1) of their scatter.
    pub shared_from_noise_px: f64,
    /// The largest shared displacement on the board's plane (mm) …
    pub largest_mm: f64,
    /// … the board point (index into the board's points) it belongs to …
    pub largest_point: usize,
    /// … and where that point is on the board (mm, board frame).
    pub largest_at_mm: Vector2<f64>,
    /// Board points fitted (in at least [`MIN_VIEWS_PER_POINT`] views).
    pub points: usize,
    /// Per board point, the displacement on the board's plane (mm, board frame) its
    /// views share; None where it is in too few views.
    pub shift_mm: Vec<Option<Vector2<f64>>>,
}

/// Shared part above which the pattern is named, as a multiple of what noise gives.
const SIGNIFICANT: f64 = 3.0;

/// Shared RMS below which no calibration is said to be limited by it (px).
const NEGLIGIBLE_PX: f64 = 0.1;

impl ResidualPattern {
    /// Splits `residuals` (reprojected − detected, px, per view in the order of
    /// `points`) of the views' board points `points` (indices into the board) at
    /// `board_mm` (the board's plane, z = 0) seen from `poses` by the camera `k`. None
    /// when no board point is in [`MIN_VIEWS_PER_POINT`] views.
    pub fn of(
        k: &Intrinsics,
        poses: &[Pose],
        board_mm: &[Vector2<f64>],
        points: &[Vec<usize>],
        residuals: &[Vec<Vector2<f64>>],
    ) -> Option<Self> {
        // Per view and point: the local projection J (px/mm on the board) and −r, so
        // that J δ = −r for a point displaced by δ on the board.
        let mut normal =
            vec![(Matrix2::<f64>::zeros(), Vector2::<f64>::zeros(), 0usize); board_mm.len()];
        let mut seen = Vec::new();
        for ((pose, ids), r) in poses.iter().zip(points).zip(residuals) {
            let in_plane: Matrix3x2<f64> = pose.rotation.matrix().fixed_view::<3, 2>(0, 0).into();
            let mut view = Vec::with_capacity(ids.len());
            for (&id, e) in ids.iter().zip(r) {
                let Some(p) = board_mm.get(id) else { continue };
                let b = Vector3::new(p.x, p.y, 0.0);
                let Ok((_, d_cam)) = project_cam_with_jacobian(k, &pose.transform(&b)) else {
                    continue;
                };
                let j: Matrix2<f64> = (d_cam as Matrix2x3<f64>) * in_plane;
                let (n, g, count) = &mut normal[id];
                *n += j.transpose() * j;
                *g -= j.transpose() * e;
                *count += 1;
                view.push((id, j, *e));
            }
            seen.push(view);
        }
        let shift: Vec<Option<Vector2<f64>>> = normal
            .iter()
            .map(|(n, g, count)| {
                (*count >= MIN_VIEWS_PER_POINT)
                    .then(|| n.try_inverse().map(|inv| inv * g))
                    .flatten()
            })
            .collect();
        let (mut shared, mut scatter, mut n_obs, mut views_sum) = (0.0, 0.0, 0usize, 0usize);
        for (id, j, e) in seen.iter().flatten() {
            let Some(d) = shift[*id] else { continue };
            let s = -(j * d);
            shared += s.norm_squared();
            scatter += (e - s).norm_squared();
            n_obs += 1;
        }
        let fitted: Vec<usize> = (0..board_mm.len())
            .filter(|&i| shift[i].is_some())
            .collect();
        for &i in &fitted {
            views_sum += normal[i].2;
        }
        if fitted.is_empty() {
            return None;
        }
        let (largest_point, largest_mm) = fitted
            .iter()
            .map(|&i| (i, shift[i].map_or(0.0, |d| d.norm())))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let mean_views = views_sum as f64 / fitted.len() as f64;
        let scatter_rms_px = (scatter / n_obs as f64).sqrt();
        Some(Self {
            shared_rms_px: (shared / n_obs as f64).sqrt(),
            scatter_rms_px,
            shared_from_noise_px: scatter_rms_px / (mean_views - 1.0).sqrt(),
            largest_mm,
            largest_point,
            largest_at_mm: board_mm[largest_point],
            points: fitted.len(),
            shift_mm: shift,
        })
    }

    /// The shared part of one view's residuals (reprojected − detected, px) at its
    /// board points `points` (indices into the board at `board_mm`) seen from `pose` by
    /// `k`: each point's shared displacement imaged in that view; None where the point
    /// has none.
    pub fn in_view(
        &self,
        k: &Intrinsics,
        pose: &Pose,
        board_mm: &[Vector2<f64>],
        points: &[usize],
    ) -> Vec<Option<Vector2<f64>>> {
        let image =
            |p: Vector2<f64>| project_cam(k, &pose.transform(&Vector3::new(p.x, p.y, 0.0))).ok();
        points
            .iter()
            .map(|&id| {
                let (b, d) = (board_mm.get(id)?, self.shift_mm.get(id).copied().flatten()?);
                // Detected where the displaced point images: the residual is the negative.
                Some(image(*b)? - image(b + d)?)
            })
            .collect()
    }

    /// True when the shared part is well beyond what the scatter gives and large
    /// enough to limit the calibration.
    pub fn is_significant(&self) -> bool {
        self.shared_rms_px > SIGNIFICANT * self.shared_from_noise_px
            && self.shared_rms_px > NEGLIGIBLE_PX
    }

    /// The pattern in words, for the calibration's warnings.
    pub fn words(&self) -> String {
        format!(
            "the residuals hold a pattern every view shares ({:.3} px RMS; the scatter about \
             it, the image noise, {:.3} px): the target's points are off their nominal places \
             by up to {:.1} µm (point {}, at ({:.1}, {:.1}) mm on the board) — a misprint, a \
             target not flat — or the lens has error the distortion model lacks; it limits \
             the calibration, not the noise (views with the target all over the image at \
             several tilts tell the two apart)",
            self.shared_rms_px,
            self.scatter_rms_px,
            1000.0 * self.largest_mm,
            self.largest_point,
            self.largest_at_mm.x,
            self.largest_at_mm.y
        )
    }
}
