//! A session run: the dispatcher that sends each kind of session to its step, the
//! reconstruction and the dynamics after it, and what the run gives.

use std::path::{Path, PathBuf};

use super::points::{CameraPoints, write_camera_points};
use super::{Session, SessionInput};
use crate::pipeline::PipelineError;

/// The result of processing a session.
#[derive(Debug, Clone)]
pub struct Processed {
    /// The rig (intrinsics and nominal grid).
    pub rig: crate::rig::Rig,
    /// The reconstruction.
    pub reconstruction: crate::pipeline::Reconstruction,
    /// For the demo: the truth and the errors against it.
    pub demo: Option<(
        crate::tracks::Trajectories,
        crate::pipeline::demo::DemoErrors,
    )>,
    /// For frames: the 2-D tracks and their quality per camera.
    pub tracking: Option<crate::pipeline::tracking::GridTracking>,
    /// For keypoints: each camera's 2-D point tracks.
    pub points: Vec<CameraPoints>,
    /// For keypoints: the triangulation's figures (`summary.json`).
    pub triangulation: Option<crate::pipeline::triangulate::TriangulationSummary>,
    /// The dynamics of the trajectories and the report's figures, or why they could
    /// not be made (the reconstruction stands either way).
    pub dynamics: Result<crate::pipeline::dynamics::DynamicsOutcome, String>,
    /// The rigid body's 6-DOF motion when the session asks for it, or why it could not
    /// be found.
    pub rigid: Option<Result<crate::dynamics::rigid::RigidMotion, String>>,
    /// For a platform: the compensation and the structure's motion in the band.
    pub platform: Option<super::platform::PlatformOutcome>,
    /// The audio synchronisation, when the session asks for it.
    pub audio: Option<crate::pipeline::audio_sync::AudioOutcome>,
}

impl Processed {
    /// A run's rig, reconstruction, point tracks and dynamics, nothing else yet.
    fn of(
        rig: crate::rig::Rig,
        reconstruction: crate::pipeline::Reconstruction,
        points: Vec<CameraPoints>,
        dynamics: Result<crate::pipeline::dynamics::DynamicsOutcome, String>,
    ) -> Self {
        Self {
            rig,
            reconstruction,
            demo: None,
            tracking: None,
            points,
            triangulation: None,
            dynamics,
            rigid: None,
            platform: None,
            audio: None,
        }
    }
}

/// Writes the grid tracker's 2-D tracks of `processed` (`tracks2d.csv`,
/// `tracking_quality.csv`) into `dir`, as a run with a results folder does; nothing
/// for sessions tracked otherwise.
pub fn write_grid_tracks(processed: &Processed, dir: &Path) -> Result<(), PipelineError> {
    if let Some(grid) = &processed.tracking {
        write_tracks(Some(dir), &processed.rig, &grid.tracks, Some(grid))?;
    }
    Ok(())
}

/// Writes `tracks2d.csv` (and the grid tracker's `tracking_quality.csv`) into
/// `results` when given; the tracks file's path.
fn write_tracks(
    results: Option<&Path>,
    rig: &crate::rig::Rig,
    tracks: &crate::tracks::Tracks2d,
    grid: Option<&crate::pipeline::tracking::GridTracking>,
) -> Result<Option<PathBuf>, PipelineError> {
    let Some(dir) = results else { return Ok(None) };
    crate::pipeline::files::ensure_dir(dir)?;
    let path = dir.join("tracks2d.csv");
    tracks.write(&path, rig)?;
    if let Some(grid) = grid {
        let quality = dir.join("tracking_quality.csv");
        crate::track::quality::write_quality(&quality, &grid.quality).map_err(|source| {
            PipelineError::Io {
                path: quality.display().to_string(),
                source,
            }
        })?;
    }
    Ok(Some(path))
}

/// The dynamics of a reconstruction, written to `results` when given; why they could
/// not be made is the inner error (and `results`' note), the reconstruction standing.
fn dynamics_into(
    reconstruction: &crate::pipeline::Reconstruction,
    rig: &crate::rig::Rig,
    settings: &crate::dynamics::analysis::DynamicsSettings,
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Result<crate::pipeline::dynamics::DynamicsOutcome, String>, PipelineError> {
    progress.update("dynamics", 0.0);
    let dynamics =
        crate::pipeline::dynamics::run_dynamics(reconstruction, rig, settings, results, inputs)
            .map_err(|e| crate::pipeline::error_chain(&e));
    if let (Err(why), Some(dir)) = (&dynamics, results) {
        crate::dynamics::files::write_not_run(dir, why)?;
    }
    Ok(dynamics)
}

/// Reconstructs `tracks` and writes the results to `results` when given.
fn reconstruct_into(
    rig: crate::rig::Rig,
    tracks: &crate::tracks::Tracks2d,
    (options, dynamics, clock_offsets_us): (
        &crate::pipeline::ReconstructOptions,
        &crate::dynamics::analysis::DynamicsSettings,
        &std::collections::BTreeMap<String, f64>,
    ),
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let (tracks, offsets) = crate::pipeline::apply_clock_offsets(&rig, tracks, clock_offsets_us)?;
    let mut reconstruction = crate::pipeline::reconstruct(&rig, &tracks, options, progress)?;
    reconstruction.summary.clock_offsets_s = offsets;
    if let Some(dir) = results {
        crate::pipeline::files::write_reconstruction(&reconstruction, dir)?;
    }
    with_dynamics(
        (rig, reconstruction, Vec::new()),
        dynamics,
        results,
        inputs,
        progress,
    )
}

/// A run's rig, reconstruction and point tracks with their dynamics (written to
/// `results` when given): the [`Processed`] of every session but the demo.
fn with_dynamics(
    (rig, reconstruction, points): (
        crate::rig::Rig,
        crate::pipeline::Reconstruction,
        Vec<CameraPoints>,
    ),
    settings: &crate::dynamics::analysis::DynamicsSettings,
    results: Option<&Path>,
    inputs: &[(&str, &Path)],
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let dynamics = dynamics_into(&reconstruction, &rig, settings, results, inputs, progress)?;
    Ok(Processed::of(rig, reconstruction, points, dynamics))
}

/// Runs a session's reconstruction — the demo or the files it names — and writes the
/// results to `results` when given. The workbench and `oscilens process` both call this.
pub fn process(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let Some(sync) = &session.settings.audio else {
        return process_synchronised(session, results, progress);
    };
    if matches!(
        session.input,
        SessionInput::Events { .. } | SessionInput::Demo
    ) {
        return Err(PipelineError::Session {
            what: "audio sync is for frame cameras; event cameras are synchronised by their events (the sync check)".into(),
        });
    }
    progress.update("audio sync", 0.0);
    let audio = crate::pipeline::audio_sync::audio_offsets(sync)?;
    let mut synchronised = session.clone();
    synchronised.settings.clock_offsets_us =
        crate::pipeline::audio_sync::merged_offsets(&session.settings.clock_offsets_us, &audio);
    let mut processed = process_synchronised(&synchronised, results, progress)?;
    processed.audio = Some(audio);
    Ok(processed)
}

/// [`process`] with the clock offsets as they are.
fn process_synchronised(
    session: &Session,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<Processed, PipelineError> {
    let options = session.settings.options()?;
    let processed = match &session.input {
        SessionInput::Demo => {
            let outcome =
                crate::pipeline::demo::run_demo(results, &options, &session.dynamics, progress)?;
            Processed {
                rig: outcome.recording.rig.clone(),
                reconstruction: outcome.reconstruction,
                demo: Some((outcome.recording.truth, outcome.errors)),
                tracking: None,
                points: Vec::new(),
                triangulation: None,
                dynamics: outcome.dynamics,
                rigid: None,
                platform: None,
                audio: None,
            }
        }
        SessionInput::Files {
            rig: rig_path,
            tracks: tracks_path,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let tracks = crate::tracks::Tracks2d::read(tracks_path, &rig)?;
            let inputs = [
                ("rig", rig_path.as_path()),
                ("tracks", tracks_path.as_path()),
            ];
            let offsets = &session.settings.clock_offsets_us;
            let settings = (&options, &session.dynamics, offsets);
            reconstruct_into(rig, &tracks, settings, results, &inputs, progress)?
        }
        SessionInput::Frames {
            rig: rig_path,
            cameras,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let mut inputs = Vec::new();
            for c in cameras {
                let camera = rig
                    .camera_index(&c.camera)
                    .ok_or_else(|| PipelineError::Session {
                        what: format!("camera {:?} of the session is not in the rig", c.camera),
                    })?;
                inputs.push(crate::pipeline::tracking::CameraFrames {
                    camera,
                    source: crate::frames::open(&c.frames)?,
                    corners_px: c.corners_px.map(|[u, v]| nalgebra::Vector2::new(u, v)),
                });
            }
            let tracking = crate::pipeline::tracking::track_grid_cameras(
                &rig,
                inputs,
                Default::default(),
                progress,
            )?;
            let tracks_path = write_tracks(results, &rig, &tracking.tracks, Some(&tracking))?;
            // The recordings are named in the session; the tracks made from them and the
            // rig are the hashed inputs of the report.
            let mut inputs = vec![("rig", rig_path.as_path())];
            if let Some(p) = &tracks_path {
                inputs.push(("tracks", p.as_path()));
            }
            let offsets = &session.settings.clock_offsets_us;
            let settings = (&options, &session.dynamics, offsets);
            let mut processed =
                reconstruct_into(rig, &tracking.tracks, settings, results, &inputs, progress)?;
            processed.tracking = Some(tracking);
            processed
        }
        SessionInput::Events {
            rig: rig_path,
            cameras,
            tracker,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let tracked = super::events::track_session_events(&rig, cameras, *tracker, progress)?;
            let tracks_path = write_tracks(
                results,
                &tracked.rig,
                &tracked.tracks,
                tracked.grid.as_ref(),
            )?;
            let mut inputs = vec![("rig", rig_path.as_path())];
            if let Some(p) = &tracks_path {
                inputs.push(("tracks", p.as_path()));
            }
            // The lags are applied to the events; no frame-camera offsets here.
            let settings = (&options, &session.dynamics, &Default::default());
            let mut processed = reconstruct_into(
                tracked.rig,
                &tracked.tracks,
                settings,
                results,
                &inputs,
                progress,
            )?;
            processed.tracking = tracked.grid;
            processed
        }
        SessionInput::Keypoints {
            rig: rig_path,
            cameras,
        } => {
            let rig = crate::rig::Rig::read(rig_path)?;
            let triangulate = crate::pipeline::triangulate::TriangulateOptions {
                reject_sigmas: options.reject_sigmas,
            };
            let k = super::keypoints::triangulate_session_keypoints(
                &rig,
                cameras,
                &session.settings,
                triangulate,
                progress,
            )?;
            let mut reconstruction = k.triangulation.as_reconstruction(&k.rig)?;
            reconstruction.summary.clock_offsets_s = k.clock_offsets_s.clone();
            let mut inputs = vec![("rig", rig_path.as_path())];
            let points_paths = match results {
                Some(dir) => {
                    crate::pipeline::triangulate::write_triangulation(&k.triangulation, dir)?;
                    write_camera_points(&k.points, dir, k.rig.fps)?
                }
                None => Vec::new(),
            };
            inputs.extend(points_paths.iter().map(|p| ("points", p.as_path())));
            Processed {
                triangulation: Some(k.triangulation.summary),
                ..with_dynamics(
                    (k.rig, reconstruction, k.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            }
        }
        SessionInput::Platform(input) => {
            let band = session.dynamics.bandpass;
            let run =
                super::platform::run_platform(input, &session.settings, band, results, progress)?;
            let inputs = [
                ("rig", input.roi.rig.as_path()),
                ("pair", input.pair.as_path()),
            ];
            Processed {
                platform: Some(run.outcome),
                ..with_dynamics(
                    (run.rig, run.reconstruction, run.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            }
        }
        SessionInput::Target(input) => {
            let (m, reconstruction) = super::target::run_target(input, results, progress)?;
            let inputs = [("stereo", input.stereo.as_path())];
            return with_dynamics(
                (m.rig, reconstruction, Vec::new()),
                &session.dynamics,
                results,
                &inputs,
                progress,
            );
        }
        SessionInput::Resection(input) => {
            let reference = session
                .rigid
                .as_ref()
                .map(|r| r.reference)
                .unwrap_or_default();
            let run = super::resection::run_resection(
                input,
                &session.settings,
                reference,
                results,
                progress,
            )?;
            let inputs = [
                ("rig", input.rig.as_path()),
                ("targets", input.targets.as_path()),
            ];
            return Ok(Processed {
                rigid: Some(Ok(run.motion)),
                ..with_dynamics(
                    (run.rig, run.reconstruction, run.points),
                    &session.dynamics,
                    results,
                    &inputs,
                    progress,
                )?
            });
        }
    };
    let mut processed = processed;
    if let Some(rigid) = &session.rigid {
        progress.update("rigid body", 0.0);
        processed.rigid = Some(super::rigid::rigid_into(
            &processed.reconstruction,
            rigid,
            results,
        )?);
    }
    Ok(processed)
}
