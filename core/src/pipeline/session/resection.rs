//! A rigid body seen by one camera as a session (the close-range photogrammetry
//! paper, 002): the body's targets picked as keypoints in the first frame, in the
//! order of `targets.csv` (their known positions on the body, mm), tracked through
//! the frames, and per frame a space resection of the camera against them
//! ([`crate::dynamics::resected::resected_motion`]). The body's 6-DOF is the session's
//! rigid body (`sixdof.csv`); the targets carried by it are its trajectories (in the
//! world frame of the camera's rig pose, or the camera's own without one), for the
//! views and the results layer. They carry no covariance: the resection's σ is that
//! of the six parameters, in `sixdof.csv`.

pub use super::inputs::ResectionInput;
use std::path::Path;

use super::SessionSettings;
use super::points::CameraPoints;
use crate::camera::Pose;
use crate::dynamics::resected::{FramePixels, resected_motion};
use crate::dynamics::rigid::{RigidMotion, RigidReference, rotation_from_euler, write_sixdof};
use crate::pipeline::PipelineError;
use crate::pipeline::triangulate::{TriangulatedCamera, Triangulation, TriangulationSummary};
use crate::rig::Rig;
use crate::tracks::Trajectories;

/// What a resection session gives.
pub struct ResectionRun {
    /// The rig of the one camera (given a pose: the rig's, or the identity).
    pub rig: Rig,
    /// The targets carried by the body, as a reconstruction.
    pub reconstruction: crate::pipeline::Reconstruction,
    /// The camera's 2-D point tracks.
    pub points: Vec<CameraPoints>,
    /// The body's motion.
    pub motion: RigidMotion,
}

fn bad(what: String) -> PipelineError {
    PipelineError::Session { what }
}

/// Runs the resection session; writes `sixdof.csv`, `trajectories.csv` and the point
/// tracks to `results` when given.
pub fn run_resection(
    input: &ResectionInput,
    settings: &SessionSettings,
    reference: RigidReference,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<ResectionRun, PipelineError> {
    let full = Rig::read(&input.rig)?;
    let k = full.camera_index(&input.camera.camera).ok_or_else(|| {
        bad(format!(
            "camera {:?} of the session is not in {}",
            input.camera.camera,
            input.rig.display()
        ))
    })?;
    let targets = crate::pipeline::files::read_targets(&input.targets)?;
    if input.camera.points_px.len() != targets.len() {
        return Err(bad(format!(
            "{}: {} targets picked, {} has {}: pick them in its order",
            input.camera.camera,
            input.camera.points_px.len(),
            input.targets.display(),
            targets.len()
        )));
    }
    let mut rig = full.clone();
    rig.cameras = vec![full.cameras[k].clone()];
    let pose = rig.cameras[0].pose.as_ref().map(Pose::from);
    if pose.is_none() {
        rig.cameras[0].pose = Some((&Pose::default()).into());
    }
    progress.update("tracking the targets", 0.0);
    let points = super::points::track_camera_points(
        &[&input.camera],
        settings.keypoints.options(),
        progress,
    )?;
    let tracks = &points[0].tracks;
    let pixels: Vec<FramePixels> = tracks
        .iter()
        .map(|frame| frame.iter().map(|p| (!p.lost).then_some(p.pixel)).collect())
        .collect();
    let times: Vec<f64> = (0..tracks.len()).map(|f| f as f64 / rig.fps).collect();
    let body: Vec<_> = targets.iter().map(|(_, p)| *p).collect();
    progress.update("resection", 0.0);
    let mut motion = resected_motion(
        &rig.cameras[0].intrinsics(),
        pose.as_ref(),
        &body,
        (&pixels, &times),
        reference,
    )
    .map_err(|e| {
        bad(format!(
            "{} with {}: {e}",
            input.camera.camera,
            input.targets.display()
        ))
    })?;
    motion.markers = targets.iter().map(|(m, _)| *m).collect();
    // The targets carried by the body: X(t) = R·(X_ref − c_ref) + c_ref + T.
    let mut trajectories = Trajectories::new(times.clone(), targets.len());
    for (f, p) in motion.poses.iter().enumerate() {
        let Some(p) = p else { continue };
        let r = rotation_from_euler(p.angles_deg.map(f64::to_radians));
        for (j, x) in motion.reference_mm.iter().enumerate() {
            trajectories.set(
                f,
                j,
                r * (x - motion.centroid_mm) + motion.centroid_mm + p.translation_mm,
            );
        }
    }
    let posed: Vec<_> = motion.poses.iter().flatten().collect();
    let observations: usize = pixels.iter().flatten().flatten().count();
    let fx = rig.cameras[0].fx;
    // Each frame's reprojection RMS (px), back from the fit's residual at the depth.
    let mut rms: Vec<f64> = posed.iter().map(|p| p.fit_rms_mm).collect();
    rms.sort_by(f64::total_cmp);
    let median_mm = rms.get(rms.len() / 2).copied().unwrap_or(f64::NAN);
    let camera = rig.cameras[0].camera().expect("given a pose above");
    let depth = camera.pose.transform(&motion.centroid_mm).z.max(1.0);
    let rms_px = median_mm * fx / depth;
    let summary = TriangulationSummary {
        cameras: vec![TriangulatedCamera {
            name: rig.cameras[0].name.clone(),
            rms_px,
            observations,
        }],
        frames: trajectories.frames(),
        markers: targets.len(),
        points: posed.len() * targets.len(),
        rejected_points: 0,
        single_view: 0,
        noise_sigma_px: rms_px,
        reprojection_rms_px: rms_px,
        median_sigma_mm: [f64::NAN; 3],
        calibration_uncertainty: "not included: one camera, resected".into(),
    };
    let triangulation = Triangulation {
        covariances: vec![None; trajectories.positions.len()],
        trajectories,
        summary,
    };
    let reconstruction = triangulation.as_reconstruction(&rig)?;
    if let Some(dir) = results {
        crate::pipeline::files::ensure_dir(dir)?;
        reconstruction
            .trajectories
            .write(&dir.join("trajectories.csv"))?;
        let path = dir.join("sixdof.csv");
        write_sixdof(&path, &motion).map_err(|source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        })?;
        super::points::write_camera_points(&points, dir, rig.fps)?;
    }
    Ok(ResectionRun {
        rig,
        reconstruction,
        points,
        motion,
    })
}
