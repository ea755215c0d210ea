//! The moving-platform scene of the dual-stereo paper (004) at reduced size: a
//! platform (±20 mm, ±2°) carrying a REF pair that looks down at five reference
//! markers on the ground 1.15 m below and a ROI pair that looks at four markers on a
//! wall 1.5 m ahead, two of them vibrating (2 mm at 5 Hz towards the platform, 1 mm
//! at 3 Hz along the wall); 400 mm baselines, 640 × 360 cameras with 500 px lenses,
//! 60 frames/s. Each pair's frames are rendered with the scene drawn in a frame fixed
//! to the pair (so its cameras stay put while the world moves). World frame: Z up,
//! the ground at z = 0, the wall at y = 1600 mm; the platform rests at (0, 0, 1200).
//!
//! Optionally the ROI pair's right camera exposes late and every camera records its
//! sound (three claps, 48 kHz, WAV beside its frames), the session then synchronising
//! them by audio.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;

use crate::camera::Pose;
use crate::dynamics::platform::PairTransform;
use crate::dynamics::rigid::rotation_from_euler;
use crate::imgproc::{BitDepth, write_png};
use crate::pipeline::PipelineError;
use crate::pipeline::audio_sync::{AudioSync, CameraSound};
use crate::pipeline::files::ensure_dir;
use crate::pipeline::frames::frame_file_name;
use crate::pipeline::session::platform::{PairInput, PlatformInput};
use crate::pipeline::session::{CameraFramesInput, Session, SessionInput, SessionSettings};
use crate::rig::{Grid, Rig, RigCamera};
use crate::synth::claps::{Microphone, clap_audio, write_wav};
use crate::synth::render::{FrameRenderer, RenderOptions};

/// Frames per second.
pub const FPS: f64 = 60.0;
const BASELINE_MM: f64 = 400.0;

/// How the scene is recorded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformScene {
    /// Frames per camera.
    pub frames: usize,
    /// How late the ROI pair's right camera exposes each frame (s); with sound when
    /// not 0.
    pub late_s: f64,
}

/// The five reference points on the ground (mm).
pub fn ground() -> Vec<Vector3<f64>> {
    [
        (-350.0, -100.0),
        (-200.0, 120.0),
        (0.0, 0.0),
        (200.0, -120.0),
        (350.0, 100.0),
    ]
    .iter()
    .map(|&(x, y)| Vector3::new(x, y, 0.0))
    .collect()
}

/// The four wall points at rest (mm).
pub fn wall() -> Vec<Vector3<f64>> {
    [
        (-200.0, 1300.0),
        (150.0, 1100.0),
        (200.0, 1350.0),
        (-150.0, 1050.0),
    ]
    .iter()
    .map(|&(x, z)| Vector3::new(x, 1600.0, z))
    .collect()
}

/// The global frame's axes in the world for the default groups (points 0–2 and 2–4):
/// u from C to D, w up, v = w × u.
pub fn global_axes() -> Matrix3<f64> {
    let g = ground();
    let centroid = |k: &[usize]| k.iter().map(|&i| g[i]).sum::<Vector3<f64>>() / k.len() as f64;
    let u = (centroid(&[2, 3, 4]) - centroid(&[0, 1, 2])).normalize();
    let w = Vector3::z();
    Matrix3::from_columns(&[u, w.cross(&u), w])
}

/// The platform's rotation and position in the world (mm) at `t` (s): ±20 mm and ±2°.
pub fn platform_at(t: f64) -> (Rotation3<f64>, Vector3<f64>) {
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
pub fn wall_motion(j: usize, t: f64) -> Vector3<f64> {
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
pub struct Mounts {
    /// The cameras' centres (platform frame, mm).
    pub centres: [Vector3<f64>; 2],
    /// Their rotations camera ← platform.
    pub rotations: [Rotation3<f64>; 2],
}

impl Mounts {
    /// A pair centred at `middle` (platform frame) looking along `ahead` with the image
    /// down along `down`, its baseline along down × ahead.
    pub fn new(
        middle: Vector3<f64>,
        ahead: Vector3<f64>,
        down: Vector3<f64>,
        meet_mm: f64,
    ) -> Self {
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
    pub fn pair_from_platform(&self) -> (Rotation3<f64>, Vector3<f64>) {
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
        grid: Grid::none(),
        calibration: None,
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
    (late_s, frames): ([f64; 2], usize),
    dir: &Path,
) -> Result<Vec<CameraFramesInput>, PipelineError> {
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
    let renderer = FrameRenderer::new(&render_rig, options)?;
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
        ensure_dir(&folder)?;
        (0..frames).into_par_iter().try_for_each(|f| {
            let image = renderer.render(k, f, &in_render(f as f64 / FPS + late_s[k]));
            write_png(&folder.join(frame_file_name(f)), &image, BitDepth::Eight)
        })?;
    }
    Ok(names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let first = in_render(late_s[k]);
            let cam = render_rig.cameras[k].camera().expect("posed");
            CameraFramesInput {
                camera: name.to_string(),
                frames: dir.join(name),
                corners_px: [[0.0; 2]; 4],
                points_px: first
                    .iter()
                    .flatten()
                    .map(|p| cam.project(p).map_or([f64::NAN; 2], |px| px.into()))
                    .collect(),
            }
        })
        .collect())
}

/// The REF pair's mounts: 50 mm below the platform's origin, looking down (image down
/// along −y).
fn reference_mounts() -> Mounts {
    Mounts::new(
        Vector3::new(0.0, 0.0, -50.0),
        -Vector3::z(),
        -Vector3::y(),
        1150.0,
    )
}

/// The ROI pair's mounts: 100 mm ahead, looking along +y at the wall.
fn roi_mounts() -> Mounts {
    Mounts::new(
        Vector3::new(0.0, 100.0, 0.0),
        Vector3::y(),
        -Vector3::z(),
        1500.0,
    )
}

/// Writes the scene into `dir`: each camera's frames (`ref_l`, `ref_r`, `roi_l`,
/// `roi_r`), each pair's rig (`ref_rig.json`, `roi_rig.json`, its left camera's frame)
/// and stereo file (`ref_stereo.json`, `roi_stereo.json`, as a lab's calibration of
/// the pair would give),
/// `pair.json` from the mounts and, when a camera is late, every camera's sound; the
/// session: the markers' true pixels in the first frames as keypoints, the default
/// groups, audio sync when there is sound.
pub fn write_platform_scene(dir: &Path, scene: PlatformScene) -> Result<Session, PipelineError> {
    ensure_dir(dir)?;
    let (reference_mounts, roi_mounts) = (reference_mounts(), roi_mounts());
    let (ground, wall) = (ground(), wall());
    // Render frames: the ground's own (world); the wall's: X along it, Y up, Z out of
    // it towards the platform (render ← world: x → x, z → y, y → −z, from the wall).
    let wall_frame = Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0,
    ));
    let reference = render_pair(
        (["ref_l", "ref_r"], &reference_mounts),
        (Rotation3::identity(), Vector3::zeros()),
        &|_| ground.clone(),
        24.0,
        ([0.0, 0.0], scene.frames),
        dir,
    )?;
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
        ([0.0, scene.late_s], scene.frames),
        dir,
    )?;
    for (names, mounts, name) in [
        (["ref_l", "ref_r"], &reference_mounts, "ref"),
        (["roi_l", "roi_r"], &roi_mounts, "roi"),
    ] {
        let rig = pair_rig(names, mounts);
        rig.write(&dir.join(format!("{name}_rig.json")))?;
        super::write_known_stereo(
            &rig,
            &dir.join(format!("{name}_stereo.json")),
            "written by the moving-platform scene from the true mounts, not by a calibration",
        )?;
    }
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
        left_out: Vec::new(),
    };
    let io = |path: std::path::PathBuf| {
        move |source| PipelineError::Io {
            path: path.display().to_string(),
            source,
        }
    };
    let text = serde_json::to_string_pretty(&pair).expect("serialises");
    crate::report::write_atomic(&dir.join("pair.json"), text.as_bytes())
        .map_err(io(dir.join("pair.json")))?;
    let mut settings = SessionSettings::default();
    if scene.late_s != 0.0 {
        // Every camera's sound: three claps, the late camera's heard that much early.
        let names = ["ref_l", "ref_r", "roi_l", "roi_r"];
        let mut cameras = Vec::new();
        for (k, name) in names.iter().enumerate() {
            let mic = Microphone {
                gain: 0.3 + 0.15 * k as f64,
                corner_hz: [6000.0, 3500.0, 8000.0, 4500.0][k],
                noise: 0.003,
                seed: 300 + k as u64,
            };
            let start = if *name == "roi_r" { scene.late_s } else { 0.0 };
            let file = dir.join(format!("{name}.wav"));
            let sound = clap_audio(48000.0, 3.0, start, &[0.4, 0.9, 1.7], 5, mic);
            write_wav(&file, 48000, &sound).map_err(io(file.clone()))?;
            cameras.push(CameraSound {
                camera: name.to_string(),
                file,
            });
        }
        settings.audio = Some(AudioSync {
            cameras,
            seconds: 2.5,
            max_offset_ms: 500.0,
        });
    }
    Ok(Session {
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
    })
}
