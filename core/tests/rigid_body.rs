//! Replica of the close-range photogrammetry paper's rigid-body experiment (002): two
//! 1920 × 1080 cameras about 3.3 m and 2.8 m from a rigid structure with 16 targets,
//! which moves sinusoidally along three directions and rotates about three axes;
//! 30 frames/s, 1,000 frames; the targets' tracks with 0.1 px noise and 2 % drops.
//! Triangulated per frame with the cameras' known poses, then the 6-DOF motion by
//! absolute orientation against the first frame; and from each camera alone by a
//! space resection per frame. Compared with the truth; σ checked to cover it.
//!
//! The cameras converge at 70° (35° to either side); at 50° the stereo pair's depth
//! error was 0.061 mm (tz), over the 0.05 mm asked.

use nalgebra::{Vector2, Vector3};
use oscilens_core::audio::{Audio, clap_offset, read_audio};
use oscilens_core::dynamics::resected::resected_motion;
use oscilens_core::dynamics::rigid::{
    RigidMotion, RigidOptions, RigidReference, euler_angles, rigid_motion, rotation_from_euler,
};
use oscilens_core::pipeline::apply_clock_offsets;
use oscilens_core::pipeline::scenes::rigid::{
    FPS, motion, rig as replica_rig_at, targets, write_rigid_scene,
};
use oscilens_core::pipeline::triangulate::{TriangulateOptions, triangulate_tracks};
use oscilens_core::progress::Silent;
use oscilens_core::rig::Rig;
use oscilens_core::synth::claps::{Microphone, clap_audio, write_wav};
use oscilens_core::tracks::{MarkerObservation, Tracks2d};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

const FRAMES: usize = 1000;

/// RMS error per parameter (tx, ty, tz mm; ω, φ, κ degrees) of `motion` against the
/// truth relative to its reference frame, how often the truth lies within 3σ, and the
/// frames compared.
fn against_truth(motion: &RigidMotion) -> ([f64; 6], [f64; 6], usize) {
    // The truth relative to the reference frame r: T(t) − T(r), R(t)·R(r)ᵀ.
    let r = motion.reference_frame.expect("a reference frame");
    let (shift_r, angles_r) = self::motion(r as f64 / FPS);
    let rotation_r = rotation_from_euler(angles_r);
    let (mut sq, mut within, mut n) = ([0.0f64; 6], [0usize; 6], 0usize);
    for pose in motion.poses.iter().flatten().filter(|p| p.frame != r) {
        let (shift, angles) = self::motion(pose.t_s);
        let shift = shift - shift_r;
        let angles = euler_angles(&(rotation_from_euler(angles) * rotation_r.inverse()));
        let truth = [
            shift.x,
            shift.y,
            shift.z,
            angles[0].to_degrees(),
            angles[1].to_degrees(),
            angles[2].to_degrees(),
        ];
        let found = [
            pose.translation_mm.x,
            pose.translation_mm.y,
            pose.translation_mm.z,
            pose.angles_deg[0],
            pose.angles_deg[1],
            pose.angles_deg[2],
        ];
        for a in 0..6 {
            let e = found[a] - truth[a];
            sq[a] += e * e;
            within[a] += usize::from(e.abs() <= 3.0 * pose.sigma[a]);
        }
        n += 1;
    }
    (
        sq.map(|s| (s / n as f64).sqrt()),
        within.map(|w| w as f64 / n as f64),
        n,
    )
}

/// The targets' tracks over `FRAMES` frames, camera k exposing frame f at
/// f/FPS + `late_s[k]`: 0.1 px of noise, 2 % dropped (seeded).
fn record(rig: &Rig, body: &[Vector3<f64>], late_s: [f64; 2]) -> Tracks2d {
    let centroid = body.iter().sum::<Vector3<f64>>() / body.len() as f64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let mut tracks = Tracks2d::default();
    for f in 0..FRAMES {
        tracks.set_time(f, f as f64 / FPS);
        for (j, p) in body.iter().enumerate() {
            for (k, c) in rig.cameras.iter().enumerate() {
                let (shift, angles) = motion(f as f64 / FPS + late_s[k]);
                let x = rotation_from_euler(angles) * (p - centroid) + centroid + shift;
                if rng.random::<f64>() < 0.02 {
                    continue;
                }
                let pixel = c.camera().unwrap().project(&x).unwrap();
                assert!(pixel.x > 0.0 && pixel.x < 1919.0 && pixel.y > 0.0 && pixel.y < 1079.0);
                tracks.observations.push(MarkerObservation {
                    frame: f as u32,
                    camera: k as u16,
                    marker: j as u32,
                    pixel: pixel + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)),
                });
            }
        }
    }
    tracks
}

/// The stereo pair's 6-DOF of the body from `tracks`: triangulated with the rig's
/// poses, then the rigid fit against the first frame with the points' covariances.
fn stereo_motion(rig: &Rig, tracks: &Tracks2d, markers: usize) -> RigidMotion {
    let triangulated =
        triangulate_tracks(rig, tracks, markers, TriangulateOptions::default(), &Silent).unwrap();
    let covariances: Vec<_> = triangulated
        .covariances
        .iter()
        .map(|c| c.map(|c| c.full))
        .collect();
    let markers: Vec<usize> = (0..markers).collect();
    let options = RigidOptions {
        reference: RigidReference::First,
        ..RigidOptions::default()
    };
    rigid_motion(
        &triangulated.trajectories,
        Some(&covariances),
        &markers,
        options,
    )
    .unwrap()
}

#[test]
fn six_dof_of_a_rigid_structure_from_a_stereo_pair_and_from_each_camera_matches_the_truth() {
    let body = targets();
    let rig = replica_rig_at(1.0);
    let tracks = record(&rig, &body, [0.0, 0.0]);
    let triangulated = triangulate_tracks(
        &rig,
        &tracks,
        body.len(),
        TriangulateOptions::default(),
        &Silent,
    )
    .unwrap();
    let covariances: Vec<_> = triangulated
        .covariances
        .iter()
        .map(|c| c.map(|c| c.full))
        .collect();
    let markers: Vec<usize> = (0..body.len()).collect();
    let options = RigidOptions {
        reference: RigidReference::First,
        ..RigidOptions::default()
    };
    let sixdof = rigid_motion(
        &triangulated.trajectories,
        Some(&covariances),
        &markers,
        options,
    )
    .unwrap();
    let (rms, share, n) = against_truth(&sixdof);
    let rejected: usize = sixdof
        .poses
        .iter()
        .flatten()
        .map(|p| p.rejected.len())
        .sum();
    let median_fit = {
        let mut f: Vec<f64> = sixdof
            .poses
            .iter()
            .flatten()
            .map(|p| p.fit_rms_mm)
            .collect();
        f.sort_by(f64::total_cmp);
        f[f.len() / 2]
    };
    println!(
        "fit RMS median {median_fit:.4} mm, {rejected} marker-frames left out by the 5σ test, reference frame {:?}",
        sixdof.reference_frame
    );
    println!(
        "stereo pair, {n} frames: RMS error tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°; truth within 3σ in {share:.3?} of the frames; triangulation noise {:.3} px",
        rms[0], rms[1], rms[2], rms[3], rms[4], rms[5], triangulated.summary.noise_sigma_px
    );
    assert_eq!(n, FRAMES - 1);
    assert!(rms[..3].iter().all(|&e| e <= 0.05), "translation {rms:?}");
    assert!(rms[3..].iter().all(|&e| e <= 0.01), "rotation {rms:?}");
    assert!(share.iter().all(|&s| s >= 0.95), "within 3σ: {share:?}");
    // Each camera alone: a resection per frame against the targets' positions on the
    // body (here the world frame at rest), the camera's pose from the rig.
    for (k, c) in rig.cameras.iter().enumerate() {
        let mut pixels = vec![vec![None; body.len()]; FRAMES];
        for o in tracks
            .observations
            .iter()
            .filter(|o| o.camera as usize == k)
        {
            pixels[o.frame as usize][o.marker as usize] = Some(o.pixel);
        }
        let pose = c.camera().unwrap().pose;
        let single = resected_motion(
            &c.intrinsics(),
            Some(&pose),
            &body,
            (&pixels, &tracks.t_s),
            RigidReference::First,
        )
        .unwrap();
        let (rms, share, n) = against_truth(&single);
        println!(
            "{} alone, {n} frames: RMS error tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°; truth within 3σ in {share:.3?}",
            c.name, rms[0], rms[1], rms[2], rms[3], rms[4], rms[5]
        );
        assert_eq!(n, FRAMES - 1);
        assert!(
            share.iter().all(|&s| s >= 0.95),
            "{}: within 3σ: {share:?}",
            c.name
        );
    }
}

/// The replica with the right camera's clock 7.3 ms late (0.22 frame): both cameras'
/// sound (48 kHz, three claps, different microphones) gives its offset, which the
/// session's clock offsets apply (`pipeline::apply_clock_offsets`: the late camera's
/// tracks interpolated onto the reference clock); the 6-DOF errors must stay within
/// 1.2× the synchronised case. When written: the offset 7299.9 µs; RMS errors
/// synchronised tx 0.0202 ty 0.0188 tz 0.0446 mm, ω 0.0069 φ 0.0074 κ 0.0025°;
/// aligned tx 0.0195 ty 0.0182 tz 0.0422 mm, ω 0.0076 φ 0.0080 κ 0.0023° (at most
/// 1.10×); not aligned tx 0.166 ty 0.284 tz 0.236 mm, ω 0.024 φ 0.016 κ 0.011°.
#[test]
fn a_camera_late_by_7_3_ms_is_found_by_its_claps_and_its_tracks_aligned() {
    let body = targets();
    let rig = replica_rig_at(1.0);
    let dir = std::env::temp_dir().join(format!("oscilens-rigid-claps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let late = [0.0, 0.0073];
    let sound: Vec<Audio> = late
        .iter()
        .enumerate()
        .map(|(k, &start)| {
            let mic = Microphone {
                gain: [0.7, 0.4][k],
                corner_hz: [5000.0, 8000.0][k],
                noise: 0.004,
                seed: 200 + k as u64,
            };
            let path = dir.join(format!("{}.wav", rig.cameras[k].name));
            write_wav(
                &path,
                48000,
                &clap_audio(48000.0, 4.0, start, &[0.5, 1.2, 1.6], 11, mic),
            )
            .unwrap();
            read_audio(&path, 3.0).unwrap()
        })
        .collect();
    std::fs::remove_dir_all(&dir).unwrap();
    let offset_s = -clap_offset(&sound[0], &sound[1], 0.5).unwrap().offset_s;
    println!(
        "right camera's clock offset from the claps: {:.2} µs (truth 7300)",
        1e6 * offset_s
    );
    assert!((offset_s - 0.0073).abs() < 1e-4, "{offset_s} s");
    let errors = |tracks: &Tracks2d| {
        let (rms, _, n) = against_truth(&stereo_motion(&rig, tracks, body.len()));
        assert_eq!(n, FRAMES - 1);
        rms
    };
    let synchronised = errors(&record(&rig, &body, [0.0, 0.0]));
    let late_tracks = record(&rig, &body, late);
    let offsets_us = std::collections::BTreeMap::from([("right".to_string(), 1e6 * offset_s)]);
    let (aligned_tracks, applied) = apply_clock_offsets(&rig, &late_tracks, &offsets_us).unwrap();
    assert_eq!(applied.len(), 1);
    let aligned = errors(&aligned_tracks);
    let not_aligned = errors(&late_tracks);
    let show = |e: [f64; 6]| {
        format!(
            "tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°",
            e[0], e[1], e[2], e[3], e[4], e[5]
        )
    };
    println!(
        "RMS errors: synchronised {}; 7.3 ms late and aligned {}; late and not aligned {}",
        show(synchronised),
        show(aligned),
        show(not_aligned)
    );
    for a in 0..6 {
        assert!(
            aligned[a] <= 1.2 * synchronised[a],
            "parameter {a}: {aligned:?} vs {synchronised:?}"
        );
    }
    assert!(
        not_aligned
            .iter()
            .zip(&synchronised)
            .any(|(n, s)| *n > 2.0 * s)
    );
}

/// The replica from rendered frames through the keypoint tracker, at half size to stay
/// fast: the two cameras at 960 × 540 (f 1739 px, the same field of view), 12 mm
/// bright targets on the dark structure, 90 frames (3 s) of the motion rendered with
/// 2 grey levels of noise, written as PNG; the targets' true pixels in the first frame
/// picked as keypoints of a keypoints session (the cameras' poses known, as in the
/// paper) that asks for the rigid body, tracked, triangulated and fitted by `process`
/// (the 6-DOF by the rigid fit with the points' covariances, `sixdof.csv`). When written: reprojection RMS 0.0115 px (4 of 1440
/// points rejected); RMS error tx 0.0051 ty 0.0063 tz 0.0064 mm, ω 0.0032 φ 0.0013
/// κ 0.0007°, the truth within 3σ in every frame — better than the full-size replica's
/// 0.1 px tracks, the tracker's noise on these targets being about 0.01 px. Then the
/// left camera alone through the flow's plan (camera file, keypoints, targets.csv):
/// a resection session, tx 0.189 ty 0.043 tz 0.269 mm, ω 0.0084 φ 0.0075 κ 0.0032°,
/// the truth within 3σ in ≥ 97.8 % of the frames (depth, along the camera's axis,
/// the weak direction).
#[test]
fn six_dof_from_rendered_frames_through_the_keypoint_tracker_matches_the_truth() {
    use oscilens_core::pipeline::plan::Workflow;
    use oscilens_core::pipeline::plan::{
        CalibrationSource, MeasurementPlan, PlannedCamera, PlannedTarget, RecordingInfo,
    };
    use oscilens_core::pipeline::session::run::process;
    use oscilens_core::pipeline::session::{Session, SessionInput};

    const RENDERED: usize = 90;
    let dir = std::env::temp_dir().join(format!("oscilens-rigid-rendered-{}", std::process::id()));
    let session = write_rigid_scene(&dir, RENDERED).unwrap();
    // Through the session file, as `oscilens process` reads it.
    let text = serde_json::to_string(&session).unwrap();
    assert!(
        text.contains(r#""rigid":{"markers":[],"reference":"first","reject_sigmas":5.0}"#),
        "{text}"
    );
    let session: Session = serde_json::from_str(&text).unwrap();
    let processed = process(&session, Some(&dir.join("results")), &Silent).unwrap();
    let t = processed.triangulation.as_ref().unwrap();
    let sixdof = processed.rigid.clone().unwrap().unwrap();
    let written = std::fs::read_to_string(dir.join("results/sixdof.csv")).unwrap();
    assert_eq!(written.lines().count(), RENDERED + 1);
    let (rms, share, n) = against_truth(&sixdof);
    println!(
        "rendered frames ({RENDERED} at 960 × 540) through the keypoint tracker: reprojection RMS {:.4} px, {} points rejected; 6-DOF RMS error tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°; truth within 3σ in {share:.3?}",
        t.reprojection_rms_px, t.rejected_points, rms[0], rms[1], rms[2], rms[3], rms[4], rms[5]
    );
    assert_eq!(n, RENDERED - 1);
    assert!(rms[..3].iter().all(|&e| e <= 0.05), "translation {rms:?}");
    assert!(rms[3..].iter().all(|&e| e <= 0.01), "rotation {rms:?}");

    // The left camera alone, as the new-measurement flow plans it: its camera file,
    // keypoints, the rigid body with the targets' survey; the plan keeps the picks.
    let SessionInput::Keypoints { cameras, .. } = &session.input else {
        panic!("a keypoints session");
    };
    let plan = MeasurementPlan {
        cameras: vec![PlannedCamera {
            name: "left".into(),
            recording: Some(dir.join("left")),
            calibration: Some(CalibrationSource::Camera {
                path: dir.join("left_camera.json"),
            }),
        }],
        target: PlannedTarget::Keypoints,
        fps: Some(FPS),
        workflow: Workflow::RigidBody {
            markers: Vec::new(),
            reference: RigidReference::First,
            targets: Some(dir.join("targets.csv")),
        },
        ..MeasurementPlan::default()
    };
    let info = RecordingInfo::read(&dir.join("left"), &Silent).unwrap();
    let mut flow = session.clone();
    plan.apply(&[info], &dir.join("flow"), &mut flow).unwrap();
    let SessionInput::Resection(r) = &mut flow.input else {
        panic!("one camera's rigid body is a resection: {:?}", flow.input);
    };
    assert_eq!(r.camera.points_px, cameras[0].points_px);
    assert_eq!(r.targets, dir.join("targets.csv"));
    // The flow's rig has no pose (a camera file): the body's motion in the camera's
    // frame. The scene's rig places the camera: the motion in the world, to compare.
    r.rig = dir.join("rig.json");
    let single = process(&flow, Some(&dir.join("single")), &Silent).unwrap();
    let motion = single.rigid.clone().unwrap().unwrap();
    let (rms, share, n) = against_truth(&motion);
    println!(
        "left camera alone (rendered, resection per frame): RMS error tx {:.4} ty {:.4} tz {:.4} mm, ω {:.5} φ {:.5} κ {:.5}°; truth within 3σ in {share:.3?}",
        rms[0], rms[1], rms[2], rms[3], rms[4], rms[5]
    );
    assert!(dir.join("single/sixdof.csv").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(n, RENDERED - 1);
    assert!(share.iter().all(|&s| s >= 0.9), "within 3σ: {share:?}");
    assert!(rms[..3].iter().all(|&e| e <= 0.3), "translation {rms:?}");
}
