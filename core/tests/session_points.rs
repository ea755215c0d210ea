//! Keypoints picked in a frames session, tracked per camera: against the projected
//! marker centres of the rendered rig, and written as `points_<camera>.csv`.

use nalgebra::Vector2;
use oscilens_core::pipeline::frames::write_synthetic_frames;
use oscilens_core::pipeline::session::points::track_session_points;
use oscilens_core::pipeline::session::{CameraFramesInput, Session, SessionInput};
use oscilens_core::progress::Silent;
use oscilens_core::synth::render::RenderOptions;
use oscilens_core::synth::{SynthOptions, synthesize};

#[test]
fn picked_keypoints_of_each_camera_are_tracked_and_written() {
    let dir = std::env::temp_dir().join(format!("oscilens-points-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut rec = synthesize(&SynthOptions {
        frames: 8,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let corners = write_synthetic_frames(&rec, &RenderOptions::default(), &dir, &Silent).unwrap();
    let truth = |k: usize, f: usize, j: usize| {
        let cam = rec.true_rig.cameras[k].camera().unwrap();
        cam.project(&rec.truth.get(f, j).unwrap()).unwrap()
    };
    let picked = [3usize, 14, 29];
    // Cameras 0 and 2 have keypoints (marker centres, as a user would pick texture).
    let cameras = rec
        .rig
        .cameras
        .iter()
        .enumerate()
        .map(|(k, c)| CameraFramesInput {
            camera: c.name.clone(),
            frames: dir.join(&c.name),
            corners_px: corners.cameras[&c.name],
            points_px: if k % 2 == 0 {
                picked.iter().map(|&j| truth(k, 0, j).into()).collect()
            } else {
                Vec::new()
            },
        })
        .collect();
    let session = Session {
        input: SessionInput::Frames {
            rig: dir.join("rig.json"),
            cameras,
        },
        ..Session::default()
    };
    let out = dir.join("results");
    let tracked = track_session_points(&session, Some(&out), &Silent).unwrap();
    let names: Vec<&str> = tracked.iter().map(|c| c.camera.as_str()).collect();
    assert_eq!(names, ["cam1", "cam3"]);
    for (c, k) in tracked.iter().zip([0, 2]) {
        assert_eq!(c.tracks.len(), 8);
        for (f, frame) in c.tracks.iter().enumerate() {
            for (t, &j) in frame.iter().zip(&picked) {
                assert!(!t.lost, "{} frame {f} point {j} lost", c.camera);
                // Displacement against the first frame, as the tracker measures it.
                let moved = truth(k, f, j) - truth(k, 0, j);
                let e: Vector2<f64> = t.pixel - truth(k, 0, j) - moved;
                assert!(e.norm() < 0.1, "{} frame {f} point {j}: {e:?}", c.camera);
            }
        }
        let csv = std::fs::read_to_string(out.join(format!("points_{}.csv", c.camera))).unwrap();
        assert_eq!(csv.lines().count(), 1 + 8 * 3);
    }
    let mut none = session.clone();
    if let SessionInput::Frames { cameras, .. } = &mut none.input {
        cameras.iter_mut().for_each(|c| c.points_px.clear());
    }
    let e = track_session_points(&none, None, &Silent).unwrap_err();
    assert!(e.to_string().contains("no camera has keypoints"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
