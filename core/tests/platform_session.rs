//! A moving-platform session from rendered frames (the dual-stereo paper's method,
//! 004, end to end; `pipeline::scenes::platform`): a platform carrying a REF pair that
//! looks down at five reference markers on the ground and a ROI pair that looks at
//! four markers on a wall, two of them vibrating; every camera's frames rendered as
//! the platform moves, the markers picked as keypoints in the first frames, the
//! ROI → REF transform from the mounts (pair.json). The ROI pair's right camera exposes 7.3 ms late; every
//! camera's sound (claps, 48 kHz) is in the session. `process` finds the offsets,
//! tracks, aligns, triangulates, compensates and writes the results. The structure's
//! motion in the global frame against the truth. When written: offsets within 1.3 µs
//! (7296.9 µs for 7300); worst wall point 0.26 / 0.47 / 0.43 mm per global axis with
//! compensation (the same frames all on time: 0.22 / 0.39 / 0.42), 63 / 24 / 56 mm
//! without; the 5 Hz vibration's peak at 4.995 Hz.

use oscilens_core::pipeline::plan::Workflow;
use oscilens_core::pipeline::plan::{
    CalibrationSource, MeasurementPlan, PlannedCamera, PlannedTarget, RecordingInfo, Step,
};
use oscilens_core::pipeline::rig_files::Side;
use oscilens_core::pipeline::scenes::platform::{
    FPS, PlatformScene, global_axes, wall, wall_motion, write_platform_scene,
};
use oscilens_core::pipeline::session::run::process;
use oscilens_core::pipeline::session::{Session, SessionInput};
use oscilens_core::progress::Silent;

const FRAMES: usize = 120;
/// The ROI pair's right camera exposes every frame this much late (s).
const LATE_S: f64 = 0.0073;

#[test]
fn a_platform_session_from_rendered_frames_recovers_the_walls_motion() {
    let dir =
        std::env::temp_dir().join(format!("oscilens-platform-session-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let session = write_platform_scene(
        &dir,
        PlatformScene {
            frames: FRAMES,
            late_s: LATE_S,
        },
    )
    .unwrap();
    let wall = wall();
    // The flow's plan of the same recordings, as a lab would enter it: four cameras,
    // each pair's stereo file, keypoints, the pair.json, audio sync (each camera's
    // WAV beside its frames); applied to the scene's session, whose clicks it keeps.
    let scene_input = session.input.clone();
    let side = |file: &str, side: Side| CalibrationSource::Stereo {
        path: dir.join(file),
        side,
    };
    let plan = MeasurementPlan {
        cameras: [
            ("ref_l", side("ref_stereo.json", Side::Left)),
            ("ref_r", side("ref_stereo.json", Side::Right)),
            ("roi_l", side("roi_stereo.json", Side::Left)),
            ("roi_r", side("roi_stereo.json", Side::Right)),
        ]
        .into_iter()
        .map(|(name, calibration)| PlannedCamera {
            name: name.into(),
            recording: Some(dir.join(name)),
            calibration: Some(calibration),
        })
        .collect(),
        target: PlannedTarget::Keypoints,
        fps: Some(FPS),
        workflow: Workflow::MovingPlatform {
            pair: Some(dir.join("pair.json")),
        },
        audio_sync: true,
        ..MeasurementPlan::default()
    };
    let infos: Vec<RecordingInfo> = plan
        .cameras
        .iter()
        .map(|c| RecordingInfo::read(c.recording.as_ref().unwrap(), &Silent).unwrap())
        .collect();
    let mut session = session;
    let roi_rig = plan.apply(&infos, &dir.join("flow"), &mut session).unwrap();
    assert_eq!(roi_rig.cameras.len(), 2);
    let (SessionInput::Platform(flow), SessionInput::Platform(scene)) =
        (&session.input, &scene_input)
    else {
        panic!("a platform input");
    };
    assert_eq!(
        flow.reference.cameras,
        scene
            .reference
            .cameras
            .iter()
            .map(|c| {
                let mut c = c.clone();
                c.frames = dir.join(&c.camera);
                c
            })
            .collect::<Vec<_>>()
    );
    assert_eq!(flow.roi.rig, dir.join("flow/roi_rig.json"));
    assert_eq!(
        session.settings.audio.as_ref().unwrap().cameras[3].file,
        dir.join("roi_r.wav")
    );
    // Without the pair.json the calibration step says so.
    let mut no_pair = plan.clone();
    no_pair.workflow = Workflow::MovingPlatform { pair: None };
    let e = no_pair
        .apply(&infos, &dir.join("flow"), &mut session.clone())
        .unwrap_err();
    assert_eq!(e.step, Step::Calibration, "{e}");
    assert!(e.what.contains("pair.json"), "{e}");
    let text = serde_json::to_string_pretty(&session).unwrap();
    assert!(text.contains(r#""kind": "platform""#), "{text}");
    let session: Session = serde_json::from_str(&text).unwrap();
    let results = dir.join("results");
    let processed = process(&session, Some(&results), &Silent).unwrap();
    let audio = processed.audio.as_ref().unwrap();
    for c in &audio.cameras {
        println!(
            "{}: clock offset from the claps {:.2} µs, waveform match {:.2}",
            c.camera, c.clock_offset_us, c.waveform_match
        );
        let truth = if c.camera == "roi_r" {
            1e6 * LATE_S
        } else {
            0.0
        };
        assert!(
            (c.clock_offset_us - truth).abs() < 100.0,
            "{}: {} µs",
            c.camera,
            c.clock_offset_us
        );
    }
    let platform = processed.platform.as_ref().unwrap();
    let c = &platform.compensated;
    assert_eq!(c.platform.iter().flatten().count(), FRAMES);
    let axes = global_axes();
    let mut worst = [0.0f64; 3];
    let mut worst_without = [0.0f64; 3];
    for j in 0..wall.len() {
        let (mut sq, mut sq_without) = ([0.0f64; 3], [0.0f64; 3]);
        let first = c.trajectories.get(0, j).unwrap();
        let first_without = platform.uncompensated.get(0, j).unwrap();
        for f in 0..FRAMES {
            let t = f as f64 / FPS;
            let truth = axes.transpose() * (wall_motion(j, t) - wall_motion(j, 0.0));
            let found = c.trajectories.get(f, j).unwrap() - first;
            let without = platform.uncompensated.get(f, j).unwrap() - first_without;
            for a in 0..3 {
                sq[a] += (found[a] - truth[a]).powi(2);
                sq_without[a] += (without[a] - truth[a]).powi(2);
            }
        }
        for a in 0..3 {
            worst[a] = worst[a].max((sq[a] / FRAMES as f64).sqrt());
            worst_without[a] = worst_without[a].max((sq_without[a] / FRAMES as f64).sqrt());
        }
    }
    println!(
        "platform session from rendered frames ({FRAMES} frames × 4 cameras): worst wall point's displacement RMS error per global axis {worst:.4?} mm with compensation, {worst_without:.2?} mm without"
    );
    for f in [
        "trajectories.csv",
        "platform_sixdof.csv",
        "summary.json",
        "reference/trajectories.csv",
        "roi/points_roi_l.csv",
    ] {
        assert!(results.join(f).is_file(), "{f}");
    }
    // The vibrating point's largest peak along its direction of largest motion.
    let band = platform.band.as_ref().unwrap();
    let peak = band.motions[0].peaks[0];
    println!(
        "wall point 0: largest peak {:.3} Hz, {:.3} mm; dynamics: {}",
        peak.freq_hz,
        peak.value,
        match &processed.dynamics {
            Ok(d) => format!("{:.3} Hz", d.result.freq_hz),
            Err(e) => e.clone(),
        }
    );
    std::fs::remove_dir_all(&dir).unwrap();
    assert!((peak.freq_hz - 5.0).abs() < 0.05, "{peak:?}");
    // At this size (640 × 360, f 500 px, 400 mm baselines) the ROI pair's depth noise
    // at the wall is 0.2 mm per frame (0.014 px); displacements from the first frame
    // carry it twice.
    assert!(worst.iter().all(|&e| e < 0.6), "{worst:?} mm");
    assert!(
        worst_without.iter().any(|&e| e > 5.0),
        "{worst_without:?} mm"
    );
}
