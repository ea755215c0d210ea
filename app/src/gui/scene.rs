//! What the views draw, prepared once from a processed session: marker trajectories
//! (mm, world frame of the nominal grid), each marker's mean position and displacement
//! amplitude, the estimated cameras, the frame times.

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{Matrix3, Vector3};
use oscilens_core::dynamics::analysis::DynamicsResult;
use oscilens_core::pipeline::session::run::Processed;

/// Frames of one period of the deflection-shape animation.
pub const SHAPE_FRAMES: usize = 48;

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
    /// Distinct for every prepared scene, so the GPU knows when to upload again.
    pub id: u64,
    /// Markers per frame.
    pub markers: usize,
    /// Rows and columns of the marker grid (marker j = row·cols + col).
    pub grid: (usize, usize),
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
        // A platform's ROI cameras are posed in their pair's frame and its points are in
        // the global frame: the cameras are drawn where the first frame that gives the
        // global frame puts them (global ← REF pair ← ROI pair).
        let (turn, shift) = processed
            .platform
            .as_ref()
            .and_then(|p| {
                let pose = p.compensated.platform.iter().flatten().next()?;
                let global_from_ref = oscilens_core::dynamics::rigid::rotation_from_euler(
                    pose.angles_deg.map(f64::to_radians),
                );
                Some((
                    global_from_ref * p.pair.rotation,
                    global_from_ref * p.pair.translation + pose.position_mm,
                ))
            })
            .unwrap_or((nalgebra::Rotation3::identity(), Vector3::zeros()));
        let cameras = processed
            .rig
            .cameras
            .iter()
            .zip(&processed.reconstruction.poses)
            .map(|(c, pose)| SceneCamera {
                name: c.name.clone(),
                centre: turn * pose.centre() + shift,
                world_from_cam: turn.matrix() * pose.rotation.inverse().into_inner(),
                half_fov_tan: [
                    c.width as f64 / (2.0 * c.fx),
                    c.height as f64 / (2.0 * c.fy),
                ],
            })
            .collect();
        static NEXT_ID: AtomicU64 = AtomicU64::new(1);
        Self {
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
            markers,
            grid: (processed.rig.grid.rows, processed.rig.grid.cols),
            t_s: traj.t_s.clone(),
            positions: traj.positions.clone(),
            mean,
            amplitude_mm,
            cameras,
            full_rms_px: processed.reconstruction.summary.reprojection_rms_px.full_ba,
        }
    }

    /// The grid moving in its operating deflection shape at the dynamics' frequency:
    /// one period in [`SHAPE_FRAMES`] frames, each marker at its mean plus
    /// Σ_axis A·cos(2πft + φ) of its harmonics (mm).
    pub fn deflection_shape(&self, result: &DynamicsResult) -> Self {
        let period = 1.0 / result.freq_hz;
        let t_s: Vec<f64> = (0..SHAPE_FRAMES)
            .map(|k| k as f64 * period / SHAPE_FRAMES as f64)
            .collect();
        let mut positions = Vec::with_capacity(SHAPE_FRAMES * self.markers);
        let mut amplitude_mm = vec![0.0_f64; self.markers];
        for &t in &t_s {
            for (j, amplitude) in amplitude_mm.iter_mut().enumerate() {
                let mut d = Vector3::zeros();
                let mut seen = false;
                for a in 0..result.axes.min(3) {
                    if let Some(h) = result.harmonic(j, a) {
                        let h = h.harmonic;
                        d[a] = h.amplitude
                            * (2.0 * std::f64::consts::PI * h.freq_hz * t + h.phase_rad).cos();
                        seen = true;
                    }
                }
                *amplitude = amplitude.max(d.norm());
                positions.push(seen.then(|| self.mean[j] + d));
            }
        }
        static NEXT: AtomicU64 = AtomicU64::new(1 << 40);
        Self {
            id: NEXT.fetch_add(1, Ordering::Relaxed),
            t_s,
            positions,
            amplitude_mm,
            ..self.clone()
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

    /// Largest displacement amplitude of any marker (mm), at least 1e-9.
    pub fn max_amplitude_mm(&self) -> f64 {
        self.amplitude_mm.iter().cloned().fold(1e-9, f64::max)
    }

    /// The centre of the markers' mean positions (mm).
    pub fn centre(&self) -> Vector3<f64> {
        if self.mean.is_empty() {
            return Vector3::zeros();
        }
        self.mean.iter().sum::<Vector3<f64>>() / self.mean.len() as f64
    }

    /// Radius of a sphere about [`Scene::centre`] holding the markers and cameras (mm).
    pub fn radius_mm(&self) -> f64 {
        let c = self.centre();
        self.mean
            .iter()
            .chain(self.cameras.iter().map(|cam| &cam.centre))
            .map(|p| (p - c).norm())
            .fold(1.0, f64::max)
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        match (self.t_s.first(), self.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// 3 markers in a 1×3 grid, 4 frames at 1 kHz; marker j moves in z by
    /// 0.01·(j+1)·(-1)^f mm; marker 1 misses frame 2. One camera 500 mm in front.
    pub(crate) fn small_scene() -> Scene {
        let markers = 3;
        let mut positions = Vec::new();
        for f in 0..4 {
            for j in 0..markers {
                let z = 0.01 * (j + 1) as f64 * if f % 2 == 0 { 1.0 } else { -1.0 };
                positions
                    .push((!(f == 2 && j == 1)).then(|| Vector3::new(100.0 * j as f64, 0.0, z)));
            }
        }
        let mean = (0..markers)
            .map(|j| Vector3::new(100.0 * j as f64, 0.0, 0.0))
            .collect();
        Scene {
            id: 0,
            markers,
            grid: (1, 3),
            t_s: vec![0.0, 0.001, 0.002, 0.003],
            positions,
            mean,
            amplitude_mm: vec![0.01, 0.02, 0.03],
            cameras: vec![SceneCamera {
                name: "cam0".into(),
                centre: Vector3::new(100.0, 0.0, 500.0),
                world_from_cam: Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)),
                half_fov_tan: [0.4, 0.3],
            }],
            full_rms_px: 0.05,
        }
    }

    #[test]
    fn centre_radius_and_frame_lookup() {
        let scene = small_scene();
        assert_eq!(scene.centre(), Vector3::new(100.0, 0.0, 0.0));
        assert!((scene.radius_mm() - 500.0).abs() < 1e-9);
        assert_eq!(scene.frame_at(0.0021), 2);
        assert_eq!(scene.frame_at(5.0), 3);
        assert_eq!(scene.max_amplitude_mm(), 0.03);
    }
}
