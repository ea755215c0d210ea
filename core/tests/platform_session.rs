//! A moving-platform session from rendered frames (the dual-stereo paper's method,
//! 004, end to end): a platform carrying a REF pair that looks down at five
//! reference markers on the ground and a ROI pair that looks at four markers on a
//! wall, two of them vibrating; every camera's frames rendered as the platform moves
//! (the scene drawn in the pair's own frame, so each pair's cameras stay put), the
//! markers picked as keypoints in the first frames, the ROI → REF transform from
//! the mounts (pair.json). The ROI pair's right camera exposes 7.3 ms late; every
//! camera's sound (claps, 48 kHz) is in the session. `process` finds the offsets,
//! tracks, aligns, triangulates, compensates and writes the results. The structure's
//! motion in the global frame against the truth. When written: offsets within 1.3 µs
//! (7296.9 µs for 7300); worst wall point 0.26 / 0.47 / 0.43 mm per global axis with
//! compensation (the same frames all on time: 0.22 / 0.39 / 0.42), 63 / 24 / 56 mm
//! without; the 5 Hz vibration's peak at 4.995 Hz.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};
use oscilens_core::camera::Pose;
use oscilens_core::dynamics::platform::PairTransform;
use oscilens_core::dynamics::rigid::rotation_from_euler;
use oscilens_core::imgproc::{BitDepth, write_png};
use oscilens_core::pipeline::audio_sync::{AudioSync, CameraSound};
use oscilens_core::pipeline::platform_session::{PairInput, PlatformInput};
use oscilens_core::pipeline::session::{
    CameraFramesInput, Session, SessionInput, SessionSettings, process,
};
use oscilens_core::progress::Silent;
use oscilens_core::rig::{Grid, Rig, RigCamera};
use oscilens_core::synth::claps::{Microphone, clap_audio, write_wav};
use oscilens_core::synth::render::{FrameRenderer, RenderOptions};
use rayon::prelude::*;

const FPS: f64 = 60.0;
const FRAMES: usize = 120;
const BASELINE_MM: f64 = 400.0;
/// The ROI pair's right camera exposes every frame this much late (s).
const LATE_S: f64 = 0.0073;

/// The platform's rotation and position in the world (mm) at `t` (s): ±20 mm and ±2°.
fn platform_at(t: f64) -> (Rotation3<f64>, Vector3<f64>) {
    let s = |amp: f64, hz: f64, phase: f64| amp * (std::f64::consts::TAU * hz * t + phase).sin();
    let two = 2f64.to_radians();
    (
        rotation_from_euler([s(two, 0.7, 0.3), s(two, 0.9, 1.2), s(two, 0.5, 2.0)]),
        Vector3::new(
            s(20.0, 0.6, 0.0),
            s(20.0, 0.8, 0.7),
            1200.0 + s(20.0, 1.1, 1.9),
        ),
    )
}

/// The wall points' displacement at `t` (s): points 0 and 1 vibrate 2 mm at 5 Hz
/// towards the platform (−y) and 1 mm at 3 Hz along x; 2 and 3 stay.
fn wall_motion(j: usize, t: f64) -> Vector3<f64> {
    let w = std::f64::consts::TAU;
    if j < 2 {
        Vector3::new(1.0 * (w * 3.0 * t).sin(), -2.0 * (w * 5.0 * t).sin(), 0.0)
    } else {
        Vector3::zeros()
    }
}

/// A camera's rotation camera ← frame looking along `ahead` with the image down along
/// `down` (in that frame).
fn looking(ahead: Vector3<f64>, down: Vector3<f64>) -> Rotation3<f64> {
    let z = ahead.normalize();
    let y = (down - z * down.dot(&z)).normalize();
    let x = y.cross(&z);
    Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]))
}

/// One pair on the platform: its cameras' centres (platform frame, mm) and rotations
/// camera ← platform, looking along `ahead`, turned in to meet `meet_mm` away.
struct Mounts {
    centres: [Vector3<f64>; 2],
    rotations: [Rotation3<f64>; 2],
}

impl Mounts {
    fn new(middle: Vector3<f64>, ahead: Vector3<f64>, down: Vector3<f64>, meet_mm: f64) -> Self {
        let across = down.cross(&ahead).normalize();
        let target = middle + meet_mm * ahead;
        let centres = [
            middle - 0.5 * BASELINE_MM * across,
            middle + 0.5 * BASELINE_MM * across,
        ];
        Self {
            centres,
            rotations: centres.map(|c| looking(target - c, down)),
        }
    }

    /// The pair's own frame (its left camera's) ← platform: X_pair = R·X_platform + t.
    fn pair_from_platform(&self) -> (Rotation3<f64>, Vector3<f64>) {
        (self.rotations[0], -(self.rotations[0] * self.centres[0]))
    }
}

/// A 640 × 360 camera with a 500 px lens and `pose` (camera ← world).
fn rig_camera(name: &str, pose: &Pose) -> RigCamera {
    RigCamera {
        name: name.into(),
        width: 640,
        height: 360,
        fx: 500.0,
        fy: 500.0,
        cx: 319.5,
        cy: 179.5,
        skew: 0.0,
        dist: [0.0; 5],
        pose: Some(pose.into()),
    }
}

/// The pair's rig in its own frame (left camera = identity), for the session.
fn pair_rig(names: [&str; 2], m: &Mounts) -> Rig {
    let (r0, t0) = m.pair_from_platform();
    let poses = [0, 1].map(|k| {
        // camera ← pair = camera ← platform · platform ← pair.
        let rotation = m.rotations[k] * r0.inverse();
        Pose {
            rotation,
            translation: -(m.rotations[k] * m.centres[k]) - rotation * t0,
        }
    });
    Rig {
        fps: FPS,
        cameras: vec![
            rig_camera(names[0], &poses[0]),
            rig_camera(names[1], &poses[1]),
        ],
        grid: Grid {
            rows: 0,
            cols: 0,
            nominal_mm: Vec::new(),
            marker_diameter_mm: None,
            beam: None,
            dark_markers: false,
        },
    }
}

/// Renders one pair's frames into `dir/<camera>`: the scene `points(t)` (world, mm) in
/// a render frame fixed to the pair — `render ← world` at rest is (`rest_r`, `rest_t`),
/// the scene's plane the render frame's X–Y — as the platform moves; the picked
/// keypoints (true pixels of the first frame) per camera.
fn render_pair(
    (names, m): ([&str; 2], &Mounts),
    render_from_world_at_rest: (Rotation3<f64>, Vector3<f64>),
    points: &(dyn Fn(f64) -> Vec<Vector3<f64>> + Sync),
    diameter_mm: f64,
    late_s: [f64; 2],
    dir: &Path,
) -> Vec<CameraFramesInput> {
    let (rest_r, rest_t) = render_from_world_at_rest;
    // At rest the platform stands at (0, 0, 1200) mm unturned; the cameras' poses in
    // the render frame are the rest ones: camera ← render = camera ← world(rest) ·
    // world ← render.
    let rest_platform = Vector3::new(0.0, 0.0, 1200.0);
    let poses = [0, 1].map(|k| {
        // camera ← world at rest: X_cam = R_m·(X_w − c_p − m).
        let r_cw = m.rotations[k];
        let t_cw = -(m.rotations[k] * (rest_platform + m.centres[k]));
        // world ← render: X_w = rest_rᵀ·(X_r − rest_t).
        let rotation = r_cw * rest_r.inverse();
        Pose {
            rotation,
            translation: t_cw - rotation * rest_t,
        }
    });
    let nominal = points(0.0);
    let mut render_rig = pair_rig(names, m);
    render_rig.cameras = vec![
        rig_camera(names[0], &poses[0]),
        rig_camera(names[1], &poses[1]),
    ];
    render_rig.grid.nominal_mm = nominal
        .iter()
        .map(|p| {
            let q = rest_r * p + rest_t;
            [q.x, q.y, q.z]
        })
        .collect();
    render_rig.grid.marker_diameter_mm = Some(diameter_mm);
    render_rig.grid.rows = 1;
    render_rig.grid.cols = nominal.len();
    // No beam face: the markers on a plain background (the face would stay put while
    // the scene moves in the pair's frame).
    let options = RenderOptions {
        levels: [70.0, 70.0, 225.0],
        ..RenderOptions::default()
    };
    let renderer = FrameRenderer::new(&render_rig, options).unwrap();
    // The scene in the render frame at t: the platform's motion undone.
    let in_render = |t: f64| -> Vec<Option<Vector3<f64>>> {
        let (pr, pt) = platform_at(t);
        points(t)
            .iter()
            .map(|x| {
                // platform ← world, then world(rest) ← platform, then render ← world.
                let local = pr.inverse() * (x - pt);
                let at_rest = local + rest_platform;
                Some(rest_r * at_rest + rest_t)
            })
            .collect()
    };
    for (k, name) in names.iter().enumerate() {
        let folder = dir.join(name);
        std::fs::create_dir_all(&folder).unwrap();
        (0..FRAMES).into_par_iter().for_each(|f| {
            let image = renderer.render(k, f, &in_render(f as f64 / FPS + late_s[k]));
            write_png(
                &folder.join(format!("frame_{f:06}.png")),
                &image,
                BitDepth::Eight,
            )
            .unwrap();
        });
    }
    names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let first = in_render(late_s[k]);
            let cam = render_rig.cameras[k].camera().unwrap();
            CameraFramesInput {
                camera: name.to_string(),
                frames: dir.join(name),
                corners_px: [[0.0; 2]; 4],
                points_px: first
                    .iter()
                    .map(|p| cam.project(&p.unwrap()).unwrap().into())
                    .collect(),
            }
        })
        .collect()
}

#[test]
fn a_platform_session_from_rendered_frames_recovers_the_walls_motion() {
    let dir =
        std::env::temp_dir().join(format!("oscilens-platform-session-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // REF pair 50 mm below the platform's origin looking down (image down along −y),
    // ROI pair 100 mm ahead looking along +y at a wall 1.5 m away.
    let reference_mounts = Mounts::new(
        Vector3::new(0.0, 0.0, -50.0),
        -Vector3::z(),
        -Vector3::y(),
        1150.0,
    );
    let roi_mounts = Mounts::new(
        Vector3::new(0.0, 100.0, 0.0),
        Vector3::y(),
        -Vector3::z(),
        1500.0,
    );
    let ground: Vec<Vector3<f64>> = [
        (-350.0, -100.0),
        (-200.0, 120.0),
        (0.0, 0.0),
        (200.0, -120.0),
        (350.0, 100.0),
    ]
    .iter()
    .map(|&(x, y)| Vector3::new(x, y, 0.0))
    .collect();
    let wall: Vec<Vector3<f64>> = [
        (-200.0, 1300.0),
        (150.0, 1100.0),
        (200.0, 1350.0),
        (-150.0, 1050.0),
    ]
    .iter()
    .map(|&(x, z)| Vector3::new(x, 1600.0, z))
    .collect();
    // Render frames: the ground's own (world), the wall's: X along it, Y up, Z out of
    // it towards the platform (render ← world: x → x, z → y, y → −z, from the wall).
    let wall_frame = Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0,
    ));
    let reference = render_pair(
        (["ref_l", "ref_r"], &reference_mounts),
        (Rotation3::identity(), Vector3::zeros()),
        &|_| ground.clone(),
        24.0,
        [0.0, 0.0],
        &dir,
    );
    let roi = render_pair(
        (["roi_l", "roi_r"], &roi_mounts),
        (wall_frame, wall_frame * Vector3::new(0.0, -1600.0, 0.0)),
        &|t| {
            wall.iter()
                .enumerate()
                .map(|(j, p)| p + wall_motion(j, t))
                .collect()
        },
        24.0,
        [0.0, LATE_S],
        &dir,
    );
    pair_rig(["ref_l", "ref_r"], &reference_mounts)
        .write(&dir.join("ref_rig.json"))
        .unwrap();
    pair_rig(["roi_l", "roi_r"], &roi_mounts)
        .write(&dir.join("roi_rig.json"))
        .unwrap();
    // pair.json from the mounts: X_REF = R·X_ROI + t.
    let (rr, rt) = reference_mounts.pair_from_platform();
    let (or, ot) = roi_mounts.pair_from_platform();
    let rotation = rr * or.inverse();
    let pair = PairTransform {
        rotation,
        translation: rt - rotation * ot,
        residual_mm: 0.0,
        sigma_rotation_deg: 0.0,
        sigma_translation_mm: Vector3::zeros(),
        frames: 1,
    };
    std::fs::write(dir.join("pair.json"), serde_json::to_string(&pair).unwrap()).unwrap();
    // Every camera's sound: three claps, the late camera's heard 7.3 ms early.
    let names = ["ref_l", "ref_r", "roi_l", "roi_r"];
    let cameras_sound: Vec<CameraSound> = names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let mic = Microphone {
                gain: 0.3 + 0.15 * k as f64,
                corner_hz: [6000.0, 3500.0, 8000.0, 4500.0][k],
                noise: 0.003,
                seed: 300 + k as u64,
            };
            let start = if *name == "roi_r" { LATE_S } else { 0.0 };
            let file = dir.join(format!("{name}.wav"));
            write_wav(
                &file,
                48000,
                &clap_audio(48000.0, 3.0, start, &[0.4, 0.9, 1.7], 5, mic),
            )
            .unwrap();
            CameraSound {
                camera: name.to_string(),
                file,
            }
        })
        .collect();
    let settings = SessionSettings {
        audio: Some(AudioSync {
            cameras: cameras_sound,
            seconds: 2.5,
            max_offset_ms: 500.0,
        }),
        ..SessionSettings::default()
    };
    let session = Session {
        settings,
        input: SessionInput::Platform(PlatformInput {
            reference: PairInput {
                rig: dir.join("ref_rig.json"),
                cameras: reference,
            },
            roi: PairInput {
                rig: dir.join("roi_rig.json"),
                cameras: roi,
            },
            pair: dir.join("pair.json"),
            groups: None,
        }),
        ..Session::default()
    };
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
    // The global frame in the world: C and D the groups' centroids (0–2, 2–4), w up.
    let centroid =
        |g: &[usize]| g.iter().map(|&k| ground[k]).sum::<Vector3<f64>>() / g.len() as f64;
    let u = (centroid(&[2, 3, 4]) - centroid(&[0, 1, 2])).normalize();
    let w = Vector3::z();
    let axes = Matrix3::from_columns(&[u, w.cross(&u), w]);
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
