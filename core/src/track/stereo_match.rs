//! Points picked in one camera of a calibrated rig found in another camera's view of
//! the same instant: a search along each point's epipolar curve by patch correlation
//! ([`super::epipolar`]) gives a start, the subset tracker refines it by IC-GN with the
//! second-order shape (the affine one where that fails), since the views differ by
//! the cameras' angle, and
//! carries it to the neighbours that were not searched (reliability-guided
//! propagation), so that a region of thousands of points needs the curve searched at
//! a few hundred only. A match is then checked against the rig: one farther from the
//! epipolar curve than the limit, or triangulating outside the depths searched, is a
//! false match (or poses that do not fit the views) and is left out with the status
//! `epipolar`.
//!
//! Pixels in the convention of [`crate::imgproc`]: distorted, as recorded.

use nalgebra::Vector2;
use rayon::prelude::*;

use super::epipolar::{EpipolarOptions, epipolar_distance_px, match_along_epipolar};
use super::subset::{
    Shape, SubsetError, SubsetOptions, SubsetStatus, SubsetTrack, SubsetTracker, Warp,
};
use crate::camera::Camera;
use crate::imgproc::ImageView;

/// Settings of the match between two views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatchOptions {
    /// The subsets: their size and thresholds for the match, and everything for the
    /// tracking over each camera's frames.
    pub subset: SubsetOptions,
    /// The shape function of the match (the first view's subsets as the second view
    /// sees them: a curved surface, or a plane in perspective, is not affine across a
    /// subset).
    pub match_shape: Shape,
    /// The search along the epipolar curve.
    pub epipolar: EpipolarOptions,
    /// Largest distance of a match from the epipolar curve (px).
    pub max_epipolar_px: f64,
    /// Points with neighbours searched along the curve at most (spread evenly; the
    /// rest are reached by propagation). Isolated points are always searched.
    pub max_searched: usize,
}

impl Default for StereoMatchOptions {
    /// The subset tracker's defaults, matched with the second-order shape; depths 0.1–5 m searched with 21 × 21 px patches
    /// every 1 px of the curve; matches within 1 px of the curve; 256 points searched.
    fn default() -> Self {
        Self {
            subset: SubsetOptions::default(),
            match_shape: Shape::Quadratic,
            epipolar: EpipolarOptions {
                depth_mm: (100.0, 5000.0),
                half_patch_px: 10,
                step_px: 1.0,
                min_ncc: 0.6,
            },
            max_epipolar_px: 1.0,
            max_searched: 256,
        }
    }
}

/// One point's match in the second view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoMatch {
    /// The subset fit in the second view (its pixel is None when not matched, with the
    /// reason in its status).
    pub track: SubsetTrack,
    /// Distance of the fit from the first point's epipolar curve (px; NaN where no
    /// fit was made, or it triangulates outside the depths searched).
    pub epipolar_px: f64,
}

/// Finds `points` (px in `first`, seen by `cam_first`) in `second` (seen by
/// `cam_second`, the same instant): one match per point.
pub fn match_in_second_view(
    first: &ImageView,
    cam_first: &Camera,
    points: &[Vector2<f64>],
    second: &ImageView,
    cam_second: &Camera,
    options: &StereoMatchOptions,
) -> Result<Vec<StereoMatch>, SubsetError> {
    if !(options.max_epipolar_px > 0.0) {
        return Err(SubsetError::Options {
            what: format!(
                "the epipolar limit {} px must be positive",
                options.max_epipolar_px
            ),
        });
    }
    let subset = SubsetOptions {
        shape: options.match_shape,
        ..options.subset
    };
    let mut tracker = SubsetTracker::new(first, points, subset)?;
    let with_neighbours = (0..points.len())
        .filter(|&k| tracker.has_neighbours(k))
        .count();
    let stride = with_neighbours.div_ceil(options.max_searched.max(1)).max(1);
    let mut nth = 0usize;
    let searched: Vec<bool> = (0..points.len())
        .map(|k| {
            if !tracker.has_neighbours(k) {
                return true;
            }
            nth += 1;
            (nth - 1).is_multiple_of(stride)
        })
        .collect();
    let starts: Vec<Option<Warp>> = points
        .par_iter()
        .zip(&searched)
        .map(|(p, &search)| {
            if !search {
                return None;
            }
            let m =
                match_along_epipolar(first, cam_first, *p, second, cam_second, options.epipolar)?;
            Some(Warp::translation(m.pixel - p))
        })
        .collect();
    let mut tracks = tracker.track_from(second, &starts);
    // Where the second-order fit fails from a start (a subset of little texture, such
    // as a marker on a plain face, does not fix twelve parameters), the affine one.
    let retry: Vec<usize> = (0..points.len())
        .filter(|&k| tracks[k].pixel.is_none() && starts[k].is_some())
        .collect();
    if options.match_shape != Shape::Affine && !retry.is_empty() {
        let affine = SubsetOptions {
            shape: Shape::Affine,
            ..options.subset
        };
        let at: Vec<Vector2<f64>> = retry.iter().map(|&k| points[k]).collect();
        let from: Vec<Option<Warp>> = retry.iter().map(|&k| starts[k]).collect();
        let refits = SubsetTracker::new(first, &at, affine)?.track_from(second, &from);
        for (&k, t) in retry.iter().zip(refits) {
            if t.pixel.is_some() {
                tracks[k] = t;
            }
        }
    }
    Ok(points
        .iter()
        .zip(tracks)
        .map(|(p, mut track)| {
            let (near, far) = options.epipolar.depth_mm;
            let epipolar_px = track
                .pixel
                .and_then(|q| epipolar_distance_px(cam_first, *p, cam_second, q))
                .filter(|(_, depth)| *depth >= near && *depth <= far)
                .map_or(f64::NAN, |(d, _)| d);
            if track.pixel.is_some() && !(epipolar_px <= options.max_epipolar_px) {
                track.pixel = None;
                track.status = SubsetStatus::Epipolar;
            }
            StereoMatch { track, epipolar_px }
        })
        .collect())
}
