//! The embedded default job: synthesise the 4-camera mode-1 beam rig, reconstruct it
//! and compare the result with the truth and with the rig's noise floor.

use std::path::Path;

use serde::Serialize;

use super::dynamics::run_dynamics;
use super::files::{write_reconstruction, write_synthetic};
use super::{PipelineError, ReconstructOptions, Reconstruction, reconstruct};
use crate::dynamics::analysis::DynamicsSettings;
use crate::evaluate::{displacement_rms, triangulate_all};
use crate::progress::Progress;
use crate::report::write_atomic;
use crate::synth::{SynthOptions, SyntheticRecording, synthesize, true_cameras};

/// Errors of the demo against the truth, per axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DemoErrors {
    /// Largest displacement RMS error over the markers, per axis X, Y, Z (mm).
    pub worst_displacement_rms_mm: [f64; 3],
    /// Mean displacement RMS error over the markers, per axis (mm).
    pub mean_displacement_rms_mm: [f64; 3],
    /// Mean noise floor (triangulation with the true cameras), per axis (mm).
    pub mean_noise_floor_mm: [f64; 3],
    /// Largest ratio of a marker's displacement RMS to its noise floor.
    pub worst_ratio_to_floor: f64,
    /// Largest camera-centre error of the estimated poses (mm).
    pub worst_camera_centre_error_mm: f64,
}

/// Everything the demo produced.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// The synthetic recording (rig, truth, tracks).
    pub recording: SyntheticRecording,
    /// The reconstruction.
    pub reconstruction: Reconstruction,
    /// Errors against the truth.
    pub errors: DemoErrors,
    /// The dynamics of the reconstruction and its report's figures, or why they could
    /// not be made (the reconstruction stands either way).
    pub dynamics: Result<super::dynamics::DynamicsOutcome, String>,
}

impl DemoOutcome {
    /// A short human-readable report.
    pub fn text(&self) -> String {
        let s = &self.reconstruction.summary;
        let e = &self.errors;
        let axes = |v: [f64; 3]| format!("X {:.4}  Y {:.4}  Z {:.4}", v[0], v[1], v[2]);
        format!(
            "Oscilens demo: {} cameras, {} markers, {} frames at {} fps, mode-1 beam ({:.2} Hz)\n\
             reprojection RMS: resection {:.3} px, partial BA {:.3} px, full BA {:.4} px\n\
             rejected observations: {} of {}\n\
             displacement RMS error, mean over markers (mm): {}\n\
             noise floor, mean over markers (mm):            {}\n\
             displacement RMS error, worst marker (mm):      {}\n\
             worst ratio to the noise floor: {:.3}; worst camera centre error: {:.3} mm\n\
             solve time: {:.2} s\n\
             {}",
            s.cameras.len(),
            s.markers,
            s.frames,
            self.recording.rig.fps,
            self.recording.frequency_hz,
            s.reprojection_rms_px.resection,
            s.reprojection_rms_px.partial_ba,
            s.reprojection_rms_px.full_ba,
            s.rejected_observations,
            s.observations,
            axes(e.mean_displacement_rms_mm),
            axes(e.mean_noise_floor_mm),
            axes(e.worst_displacement_rms_mm),
            e.worst_ratio_to_floor,
            e.worst_camera_centre_error_mm,
            s.seconds,
            self.dynamics_text(),
        )
    }

    /// The dynamics' lines: the frequency, the shape's mode fit and its MAC against
    /// the true shape.
    fn dynamics_text(&self) -> String {
        let r = match &self.dynamics {
            Ok(d) => &d.result,
            Err(why) => return format!("no dynamics: {why}\n"),
        };
        let f_true = self.recording.frequency_hz;
        let mut text = format!(
            "excitation frequency: {:.4} Hz (truth {:.4} Hz, error {:+.4} %)\n",
            r.freq_hz,
            f_true,
            100.0 * (r.freq_hz / f_true - 1.0)
        );
        if let Some(m) = r.modes.iter().find(|m| m.axis == 2) {
            text += &format!(
                "Z deflection shape: mode {} fitted, MAC {:.6}, tip amplitude {:.4} mm\n",
                m.fit.mode,
                m.fit.mac,
                r.harmonics
                    .iter()
                    .filter(|h| h.axis == 2)
                    .map(|h| h.harmonic.amplitude)
                    .fold(0.0, f64::max)
            );
        }
        text
    }
}

/// Runs the demo with the given reconstruction and dynamics settings; with `out`,
/// writes the inputs, the results, the dynamics' report and `errors.txt` there.
pub fn run_demo(
    out: Option<&Path>,
    options: &ReconstructOptions,
    dynamics: &DynamicsSettings,
    progress: &dyn Progress,
) -> Result<DemoOutcome, PipelineError> {
    progress.update("synthesise", 0.0);
    let recording = synthesize(&SynthOptions::default())?;
    let reconstruction = reconstruct(&recording.rig, &recording.tracks, options, progress)?;
    let errors = compare_with_truth(&recording, &reconstruction);
    if let Some(dir) = out {
        write_synthetic(&recording, dir)?;
        write_reconstruction(&reconstruction, dir)?;
    }
    progress.update("dynamics", 0.0);
    let inputs = out.map(|d| [d.join("rig.json"), d.join("tracks2d.csv")]);
    let named: Vec<(&str, &Path)> = inputs
        .as_ref()
        .map(|[rig, tracks]| vec![("rig", rig.as_path()), ("tracks", tracks.as_path())])
        .unwrap_or_default();
    let dynamics = run_dynamics(&reconstruction, &recording.rig, dynamics, out, &named)
        .map_err(|e| super::error_chain(&e));
    if let (Err(why), Some(dir)) = (&dynamics, out) {
        crate::dynamics::files::write_not_run(dir, why)?;
    }
    let outcome = DemoOutcome {
        recording,
        reconstruction,
        errors,
        dynamics,
    };
    if let Some(dir) = out {
        let path = dir.join("errors.txt");
        write_atomic(&path, outcome.text().as_bytes()).map_err(|source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(outcome)
}

/// Displacement errors and camera errors of a reconstruction of a synthetic recording.
pub fn compare_with_truth(rec: &SyntheticRecording, recon: &Reconstruction) -> DemoErrors {
    let markers = rec.rig.grid.markers();
    let cams = true_cameras(&rec.true_rig).expect("synthetic rigs carry their poses");
    let floor_traj = triangulate_all(&rec.tracks, markers, &cams, Some(&rec.is_outlier));
    let floor = displacement_rms(&floor_traj, &rec.truth, Some(&recon.trajectories));
    let found = displacement_rms(&recon.trajectories, &rec.truth, Some(&floor_traj));
    let mut worst = [0.0_f64; 3];
    let mut mean = [0.0; 3];
    let mut mean_floor = [0.0; 3];
    let mut ratio = 0.0_f64;
    for (e, f) in found.iter().zip(&floor) {
        for a in 0..3 {
            worst[a] = worst[a].max(e[a]);
            mean[a] += e[a] / markers as f64;
            mean_floor[a] += f[a] / markers as f64;
            ratio = ratio.max(e[a] / f[a]);
        }
    }
    let worst_centre = cams
        .iter()
        .zip(&recon.poses)
        .map(|(t, p)| (t.pose.centre() - p.centre()).norm())
        .fold(0.0, f64::max);
    DemoErrors {
        worst_displacement_rms_mm: worst,
        mean_displacement_rms_mm: mean,
        mean_noise_floor_mm: mean_floor,
        worst_ratio_to_floor: ratio,
        worst_camera_centre_error_mm: worst_centre,
    }
}
