//! The binocular method as a session: one marker in the two views of a stereo camera
//! (two recordings, or the views of one side-by-side recording), clicked in each
//! view's first frame, followed and triangulated by [`crate::pipeline::binocular`]; the
//! marker's 3-D history (the left camera's frame, mm) is the session's trajectories,
//! for the views and the results layer. The new-measurement flow's plan becomes such
//! a session here ([`crate::pipeline::plan::MeasurementPlan::single_target`]).

pub use super::inputs::{TargetInput, TargetView};
use std::path::Path;

use nalgebra::Vector2;

use crate::pipeline::PipelineError;
use crate::pipeline::binocular::{TargetMeasurement, measure_target};

/// Runs the session's measurement; writes `trajectories.csv`, `covariance.csv` and
/// the triangulation's `summary.json` to `results` when given.
pub fn run_target(
    input: &TargetInput,
    results: Option<&Path>,
    progress: &dyn crate::progress::Progress,
) -> Result<(TargetMeasurement, crate::pipeline::Reconstruction), PipelineError> {
    let at = |v: &TargetView| Vector2::new(v.at_px[0], v.at_px[1]);
    let m = measure_target(
        (&input.left.recording, at(&input.left)),
        (&input.right.recording, at(&input.right)),
        &input.stereo,
        input.fps,
        &input.settings,
        progress,
    )?;
    if let Some(dir) = results {
        crate::pipeline::files::ensure_dir(dir)?;
        crate::pipeline::triangulate::write_triangulation(&m.triangulation, dir)?;
    }
    let reconstruction = m.triangulation.as_reconstruction(&m.rig)?;
    Ok((m, reconstruction))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    use crate::frames::VideoInfo;
    use crate::frames::split::StereoLayout;
    use crate::pipeline::binocular::TargetSettings;
    use crate::pipeline::plan::PlannedCamera;
    use crate::pipeline::plan::Workflow;
    use crate::pipeline::plan::{CalibrationSource, MeasurementPlan, RecordingInfo, Step};
    use crate::pipeline::rig_files::Side;
    use crate::pipeline::session::{Session, SessionInput};

    fn frames(width: usize, height: usize, count: usize) -> RecordingInfo {
        RecordingInfo::Frames(VideoInfo {
            frames: count,
            width,
            height,
            bit_depth: 8,
            fps: Some(60.0),
            duration_s: Some(count as f64 / 60.0),
            colour: None,
        })
    }

    fn camera(name: &str, recording: &str, stereo: &Path, side: Side) -> PlannedCamera {
        PlannedCamera {
            name: name.into(),
            recording: Some(PathBuf::from(recording)),
            calibration: Some(CalibrationSource::Stereo {
                path: stereo.to_path_buf(),
                side,
            }),
        }
    }

    #[test]
    fn a_plan_of_one_side_by_side_recording_or_two_becomes_a_target_session() {
        let dir = std::env::temp_dir().join(format!("oscilens-target-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stereo = dir.join("stereo.json");
        let rig = crate::pipeline::scenes::binocular::stereo_rig();
        crate::pipeline::scenes::write_known_stereo(&rig, &stereo, "test").unwrap();
        let (w, h) = (
            rig.cameras[0].width as usize,
            rig.cameras[0].height as usize,
        );
        let settings = TargetSettings::default();
        let workflow = Workflow::SingleTarget {
            layout: StereoLayout::SideBySide,
            settings: settings.clone(),
        };
        let mut plan = MeasurementPlan {
            cameras: vec![camera("cam1", "stereo.avi", &stereo, Side::Left)],
            workflow: workflow.clone(),
            ..MeasurementPlan::default()
        };
        let mut session = Session::default();
        // One 2560 × 720 recording: its two views, the stereo file's rig.
        let made = plan
            .single_target(
                &[frames(2 * w, h, 60)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap();
        assert_eq!(made.cameras.len(), 2);
        let SessionInput::Target(input) = &session.input else {
            panic!("{:?}", session.input);
        };
        assert_eq!(input.left.recording, PathBuf::from("stereo.avi#left"));
        assert_eq!(input.right.recording, PathBuf::from("stereo.avi#right"));
        assert_eq!(input.stereo, stereo);
        assert_eq!(session.input.cameras_without_clicks(), ["left", "right"]);
        // The picks are kept when the plan is checked again.
        if let SessionInput::Target(t) = &mut session.input {
            t.left.at_px = [640.5, 360.2];
        }
        plan.single_target(
            &[frames(2 * w, h, 60)],
            StereoLayout::SideBySide,
            &settings,
            &mut session,
        )
        .unwrap();
        assert_eq!(session.input.cameras_without_clicks(), ["right"]);
        // Top and bottom: the views are 2560 × 360, not the stereo file's size.
        let e = plan
            .single_target(
                &[frames(2 * w, h, 60)],
                StereoLayout::TopBottom,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(e.step, Step::Calibration);
        assert!(e.what.contains("top and bottom"), "{}", e.what);
        // Two recordings of one camera: as many frames, one stereo file.
        plan.cameras = vec![
            camera("left", "l.avi", &stereo, Side::Left),
            camera("right", "r.avi", &stereo, Side::Right),
        ];
        let e = plan
            .single_target(
                &[frames(w, h, 60), frames(w, h, 59)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert!(e.what.contains("59"), "{}", e.what);
        plan.single_target(
            &[frames(w, h, 60), frames(w, h, 60)],
            StereoLayout::SideBySide,
            &settings,
            &mut session,
        )
        .unwrap();
        let SessionInput::Target(input) = &session.input else {
            panic!("{:?}", session.input);
        };
        assert_eq!(input.right.recording, PathBuf::from("r.avi"));
        // A camera file instead of the stereo file; three recordings.
        plan.cameras[1].calibration = Some(CalibrationSource::Camera {
            path: stereo.clone(),
        });
        let e = plan
            .single_target(
                &[frames(w, h, 60), frames(w, h, 60)],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(
            (e.step, e.what.contains("stereo file")),
            (Step::Calibration, true),
            "{}",
            e.what
        );
        plan.cameras
            .push(camera("third", "t.avi", &stereo, Side::Left));
        let e = plan
            .single_target(
                &vec![frames(w, h, 60); 3],
                StereoLayout::SideBySide,
                &settings,
                &mut session,
            )
            .unwrap_err();
        assert_eq!(e.step, Step::Recordings);
        // Through the flow's entry: the workflow's own layout and settings.
        plan.cameras = vec![camera("cam1", "stereo.avi", &stereo, Side::Left)];
        plan.apply(&[frames(2 * w, h, 60)], &dir, &mut session)
            .unwrap();
        assert!(matches!(session.input, SessionInput::Target(_)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
