//! What the views draw, prepared once from a processed session: marker trajectories
//! (mm, world frame of the nominal grid), each marker's mean position and displacement
//! amplitude, the estimated cameras, the frame times.

use nalgebra::{Matrix3, Vector3};
use oscilens_core::pipeline::session::Processed;

/// One estimated camera, for drawing.
#[derive(Debug, Clone)]
pub struct SceneCamera {
    /// Name from the rig.
    pub name: String,
    /// Projection centre (mm).
    pub centre: Vector3<f64>,
    /// world_from_cam rotation: columns are the camera's x, y, z axes in the world.
    pub world_from_cam: Matrix3<f64>,
    /// Half the horizontal and vertical field of view as tangents (width/2f, height/2f).
    pub half_fov_tan: [f64; 2],
}

/// Everything the 3-D view and the plots show.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Markers per frame.
    pub markers: usize,
    /// Time of each frame (s).
    pub t_s: Vec<f64>,
    /// Position of marker j in frame f at f·markers + j (mm); None where missing.
    pub positions: Vec<Option<Vector3<f64>>>,
    /// Mean position of each marker over its frames (mm).
    pub mean: Vec<Vector3<f64>>,
    /// Largest displacement norm from the mean of each marker (mm).
    pub amplitude_mm: Vec<f64>,
    /// The cameras.
    pub cameras: Vec<SceneCamera>,
    /// Reprojection RMS after the full adjustment (px).
    pub full_rms_px: f64,
}

impl Scene {
    /// Prepares the scene of a processed session.
    pub fn new(processed: &Processed) -> Self {
        let traj = &processed.reconstruction.trajectories;
        let markers = traj.markers;
        let mut mean = vec![Vector3::zeros(); markers];
        let mut count = vec![0usize; markers];
        for f in 0..traj.frames() {
            for (j, m) in mean.iter_mut().enumerate() {
                if let Some(p) = traj.get(f, j) {
                    *m += p;
                    count[j] += 1;
                }
            }
        }
        for (m, c) in mean.iter_mut().zip(&count) {
            if *c > 0 {
                *m /= *c as f64;
            }
        }
        let mut amplitude_mm = vec![0.0_f64; markers];
        for f in 0..traj.frames() {
            for (j, a) in amplitude_mm.iter_mut().enumerate() {
                if let Some(p) = traj.get(f, j) {
                    *a = a.max((p - mean[j]).norm());
                }
            }
        }
        let cameras = processed
            .rig
            .cameras
            .iter()
            .zip(&processed.reconstruction.poses)
            .map(|(c, pose)| SceneCamera {
                name: c.name.clone(),
                centre: pose.centre(),
                world_from_cam: pose.rotation.inverse().into_inner(),
                half_fov_tan: [
                    c.width as f64 / (2.0 * c.fx),
                    c.height as f64 / (2.0 * c.fy),
                ],
            })
            .collect();
        Self {
            markers,
            t_s: traj.t_s.clone(),
            positions: traj.positions.clone(),
            mean,
            amplitude_mm,
            cameras,
            full_rms_px: processed.reconstruction.summary.reprojection_rms_px.full_ba,
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.t_s.len()
    }

    /// Position of marker j in frame f (mm).
    pub fn position(&self, frame: usize, marker: usize) -> Option<Vector3<f64>> {
        self.positions
            .get(frame * self.markers + marker)
            .copied()
            .flatten()
    }

    /// The frame nearest a time (s).
    pub fn frame_at(&self, t_s: f64) -> usize {
        let (Some(&first), n) = (self.t_s.first(), self.t_s.len()) else {
            return 0;
        };
        let dt = if n > 1 {
            (self.t_s[n - 1] - first) / (n - 1) as f64
        } else {
            1.0
        };
        (((t_s - first) / dt).round().max(0.0) as usize).min(n.saturating_sub(1))
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}
