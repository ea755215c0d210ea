//! What the grid tracker sees in one frame, for display as the papers draw it: the
//! frame rectified onto the grid plane by the tracker's homography, with the nominal
//! marker positions, the detections (candidates assigned to markers) and the rejected
//! spurious candidates.
//!
//! Frames: the rectified image's pixel (i, j) is the plane point
//! `origin_mm + (i, j) / px_per_mm` (grid x, y in mm); pixel positions of the frame in
//! the convention of [`crate::imgproc`].

use nalgebra::Vector2;

use super::grid::{GridTrackError, GridTracker, GridTrackerOptions};
use crate::geometry::apply_h;
use crate::imgproc::{GrayImage, ImageView, sample::bilinear};
use crate::rig::Grid;

/// Largest rectified image side (px); the scale is lowered to fit.
const MAX_SIDE_PX: f64 = 1200.0;

/// One frame as the grid tracker sees it.
#[derive(Debug, Clone)]
pub struct GridPreview {
    /// The frame rectified onto the grid plane (grey levels; 0 outside the frame).
    pub rectified: GrayImage,
    /// Plane point of the rectified image's pixel (0, 0) (mm).
    pub origin_mm: Vector2<f64>,
    /// Scale of the rectified image (px per mm).
    pub px_per_mm: f64,
    /// Nominal marker positions on the plane (mm).
    pub nominal_mm: Vec<Vector2<f64>>,
    /// Each marker's detection on the plane (mm), None when not found.
    pub detections_mm: Vec<Option<Vector2<f64>>>,
    /// Each marker's position in the frame (px), None when not found.
    pub pixels: Vec<Option<Vector2<f64>>>,
    /// Candidates no marker took — spurious spots (plane, mm) with their NCC.
    pub rejected_mm: Vec<(Vector2<f64>, f64)>,
    /// Half-width of the search window around each marker in this (first) frame (mm):
    /// a spot outside every window is never a candidate.
    pub search_mm: f64,
}

impl GridPreview {
    /// The rectified image's pixel position of a plane point (mm).
    pub fn rectified_px(&self, plane_mm: Vector2<f64>) -> Vector2<f64> {
        (plane_mm - self.origin_mm) * self.px_per_mm
    }
}

/// Runs the grid tracker on `frame` from the four corner clicks (as for a first
/// frame) and rectifies the frame with the homography it ends with, `margin_mm`
/// around the nominal grid, at the tracker's scale (lowered to keep the image at most
/// 1,200 px a side).
pub fn preview_grid(
    grid: &Grid,
    corners_px: [Vector2<f64>; 4],
    frame: &ImageView,
    options: GridTrackerOptions,
    margin_mm: f64,
) -> Result<GridPreview, GridTrackError> {
    let mut tracker = GridTracker::new(grid, corners_px, options)?;
    let track = tracker.track(frame);
    let h = *tracker.homography();
    let nominal_mm: Vec<Vector2<f64>> = grid
        .nominal_mm
        .iter()
        .map(|p| Vector2::new(p[0], p[1]))
        .collect();
    let lo = nominal_mm
        .iter()
        .fold(Vector2::repeat(f64::MAX), |a, p| a.inf(p))
        - Vector2::repeat(margin_mm);
    let hi = nominal_mm
        .iter()
        .fold(Vector2::repeat(f64::MIN), |a, p| a.sup(p))
        + Vector2::repeat(margin_mm);
    let extent = hi - lo;
    let px_per_mm = options.px_per_mm.min(MAX_SIDE_PX / extent.max());
    let (w, hgt) = (
        (extent.x * px_per_mm).ceil() as usize + 1,
        (extent.y * px_per_mm).ceil() as usize + 1,
    );
    let rectified = GrayImage::from_fn(w, hgt, |i, j| {
        let plane = lo + Vector2::new(i as f64, j as f64) / px_per_mm;
        let p = apply_h(&h, &plane);
        bilinear(frame, p.x, p.y).unwrap_or(0.0)
    });
    let inverse = h.try_inverse();
    let detections_mm = track
        .pixels
        .iter()
        .map(|p| Some(apply_h(inverse.as_ref()?, p.as_ref()?)))
        .collect();
    let taken: Vec<usize> = track.assigned.iter().flatten().copied().collect();
    let rejected_mm = track
        .candidates
        .iter()
        .enumerate()
        .filter(|(c, _)| !taken.contains(c))
        .map(|(_, c)| (c.plane, c.ncc))
        .collect();
    Ok(GridPreview {
        rectified,
        origin_mm: lo,
        px_per_mm,
        nominal_mm,
        detections_mm,
        pixels: track.pixels,
        rejected_mm,
        search_mm: options.first_search_mm,
    })
}
