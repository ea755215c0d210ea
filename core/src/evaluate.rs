//! Errors against ground truth: the displacement error of reconstructed trajectories
//! and the noise floor of a rig (triangulation of its noisy tracks with the true
//! cameras). Lengths in mm, world frame of the nominal grid.

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::geometry::{self, View};
use crate::tracks::{Tracks2d, Trajectories};

/// Triangulates every (frame, marker) seen by ≥ 2 cameras with the given cameras,
/// leaving out observations flagged in `exclude` (same order as the tracks).
pub fn triangulate_all(
    tracks: &Tracks2d,
    markers: usize,
    cameras: &[Camera],
    exclude: Option<&[bool]>,
) -> Trajectories {
    let frames = tracks.frames();
    let mut views: Vec<Vec<View>> = vec![Vec::new(); frames * markers];
    for (i, o) in tracks.observations.iter().enumerate() {
        if exclude.is_some_and(|e| e.get(i).copied().unwrap_or(false)) {
            continue;
        }
        views[o.frame as usize * markers + o.marker as usize].push(View {
            camera: cameras[o.camera as usize],
            pixel: o.pixel,
        });
    }
    let points: Vec<Option<Vector3<f64>>> = views
        .par_iter()
        .map(|v| {
            if v.len() >= 2 {
                geometry::triangulate(v).ok().map(|t| t.point)
            } else {
                None
            }
        })
        .collect();
    Trajectories {
        markers,
        t_s: tracks.t_s.clone(),
        positions: points,
    }
}

/// RMS over frames of the displacement error of each marker and axis (mm):
/// `(estimate − its mean) − (truth − its mean)`, over the frames where `estimate`,
/// `truth` and, when given, `common` all have the marker.
pub fn displacement_rms(
    estimate: &Trajectories,
    truth: &Trajectories,
    common: Option<&Trajectories>,
) -> Vec<[f64; 3]> {
    (0..estimate.markers)
        .map(|j| {
            let frames: Vec<usize> = (0..estimate.frames().min(truth.frames()))
                .filter(|&f| {
                    estimate.get(f, j).is_some()
                        && truth.get(f, j).is_some()
                        && common.is_none_or(|c| c.get(f, j).is_some())
                })
                .collect();
            if frames.is_empty() {
                return [f64::NAN; 3];
            }
            let n = frames.len() as f64;
            let mean = |t: &Trajectories| {
                frames
                    .iter()
                    .map(|&f| t.get(f, j).expect("filtered"))
                    .sum::<Vector3<f64>>()
                    / n
            };
            let (me, mt) = (mean(estimate), mean(truth));
            let mut sq = Vector3::zeros();
            for &f in &frames {
                let e = (estimate.get(f, j).expect("filtered") - me)
                    - (truth.get(f, j).expect("filtered") - mt);
                sq += e.component_mul(&e);
            }
            let rms = (sq / n).map(f64::sqrt);
            [rms.x, rms.y, rms.z]
        })
        .collect()
}
