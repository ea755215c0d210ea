//! The rigid-body scene of the close-range photogrammetry paper (002): two cameras
//! about 3.3 m and 2.8 m from a structure with 16 targets (4 × 4 over 0.9 × 0.6 m, on
//! two depths 150 mm apart) that moves sinusoidally along three directions and
//! rotates about three axes, 30 frames/s. World frame: X right, Y up, Z towards the
//! cameras' side (mm).

use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use rayon::prelude::*;

use crate::camera::Pose;
use crate::dynamics::rigid::rotation_from_euler;
use crate::imgproc::{BitDepth, write_png};
use crate::pipeline::PipelineError;
use crate::pipeline::session::rigid::RigidSettings;
use crate::pipeline::session::{CameraFramesInput, Session, SessionInput};
use crate::rig::{Grid, Rig, RigCamera};
use crate::synth::render::{FrameRenderer, RenderOptions};
use crate::tracks::Trajectories;

/// Frames per second.
pub const FPS: f64 = 30.0;

/// The 16 targets at rest (mm).
pub fn targets() -> Vec<Vector3<f64>> {
    (0..16)
        .map(|k| {
            let (i, j) = ((k % 4) as f64, (k / 4) as f64);
            let depth = if (k % 4 + k / 4) % 2 == 0 { 0.0 } else { 150.0 };
            Vector3::new(-450.0 + 300.0 * i, -300.0 + 200.0 * j, depth)
        })
        .collect()
}

/// The structure's motion at `t` (s): translation (mm) and ω, φ, κ (rad) about the
/// targets' centroid, zero at t = 0: 20, 15, 10 mm at 0.4, 0.65, 0.9 Hz; 1°, 0.6°,
/// 0.8° at 0.5, 0.75, 0.3 Hz.
pub fn motion(t: f64) -> (Vector3<f64>, [f64; 3]) {
    let s = |amp: f64, hz: f64| amp * (std::f64::consts::TAU * hz * t).sin();
    (
        Vector3::new(s(20.0, 0.4), s(15.0, 0.65), s(10.0, 0.9)),
        [
            s(1.0f64.to_radians(), 0.5),
            s(0.6f64.to_radians(), 0.75),
            s(0.8f64.to_radians(), 0.3),
        ],
    )
}

/// The targets at `t` (mm).
pub fn targets_at(t: f64) -> Vec<Vector3<f64>> {
    let body = targets();
    let centroid = body.iter().sum::<Vector3<f64>>() / body.len() as f64;
    let (shift, angles) = motion(t);
    let r = rotation_from_euler(angles);
    body.iter()
        .map(|p| r * (p - centroid) + centroid + shift)
        .collect()
}

/// A 1920 × 1080 camera (a 12 mm lens on 3.45 µm pixels, f 3478 px) at `centre` (mm)
/// looking at the origin, image y down along world −Y; `scale` shrinks the image and
/// the focal length alike (the same field of view).
pub fn camera(name: &str, centre: Vector3<f64>, scale: f64) -> RigCamera {
    let z = (-centre).normalize();
    let down = -Vector3::y();
    let y = (down - z * down.dot(&z)).normalize();
    let x = y.cross(&z);
    let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]));
    let pose = Pose {
        rotation,
        translation: -(rotation * centre),
    };
    RigCamera {
        name: name.into(),
        width: (1920.0 * scale).round() as u32,
        height: (1080.0 * scale).round() as u32,
        fx: 3478.0 * scale,
        fy: 3478.0 * scale,
        cx: 960.0 * scale - 0.5,
        cy: 540.0 * scale - 0.5,
        skew: 0.0,
        dist: [0.0; 5],
        pose: Some((&pose).into()),
    }
}

/// The two cameras, 3.3 m and 2.8 m away, 35° to either side, at `scale`; no grid.
pub fn rig(scale: f64) -> Rig {
    let at = |distance: f64, degrees: f64| {
        let a = degrees.to_radians();
        Vector3::new(distance * a.sin(), 300.0, distance * a.cos())
    };
    Rig {
        fps: FPS,
        cameras: vec![
            camera("left", at(3300.0, -35.0), scale),
            camera("right", at(2800.0, 35.0), scale),
        ],
        grid: Grid::none(),
        calibration: None,
    }
}

/// What a lab has beside the recordings: each camera's file (`left_camera.json`,
/// `right_camera.json`: the true intrinsics, σ 0, a warning that no calibration made
/// them) and the survey of the targets on the body (`targets.csv`, the body's frame =
/// the world at t = 0).
fn write_lab_files(rig: &Rig, dir: &Path) -> Result<(), PipelineError> {
    use crate::calib::files::CameraFile;
    for c in &rig.cameras {
        let file = CameraFile::known(
            c,
            "written by the rigid-body scene from the true camera, not by a calibration",
        );
        file.write(&dir.join(format!("{}_camera.json", c.name)))?;
    }
    let mut text = format!("{}\n", crate::pipeline::files::TARGETS_HEADER);
    for (j, p) in targets().iter().enumerate() {
        text += &format!("{j},{},{},{}\n", p.x, p.y, p.z);
    }
    let path = dir.join("targets.csv");
    crate::report::write_atomic(&path, text.as_bytes()).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Writes `frames` frames of both cameras at half size (960 × 540) into `dir/<camera>`
/// (12 mm bright targets, 2 grey levels of noise, PNG), `dir/rig.json` (the cameras'
/// true poses, as the paper's survey gives them), `dir/truth.csv`, each camera's file
/// and `dir/targets.csv`; the session:
/// keypoints at the targets' true pixels in the first frame, the rigid body asked for.
pub fn write_rigid_scene(dir: &Path, frames: usize) -> Result<Session, PipelineError> {
    let mut rig = rig(0.5);
    let body = targets();
    let mut render_rig = rig.clone();
    render_rig.grid = Grid {
        rows: 4,
        cols: 4,
        nominal_mm: body.iter().map(|p| [p.x, p.y, p.z]).collect(),
        marker_diameter_mm: Some(12.0),
        ..rig.grid.clone()
    };
    let mut truth = Trajectories::new((0..frames).map(|f| f as f64 / FPS).collect(), body.len());
    for f in 0..frames {
        for (j, p) in targets_at(f as f64 / FPS).into_iter().enumerate() {
            truth.set(f, j, p);
        }
    }
    super::super::files::ensure_dir(dir)?;
    let renderer = FrameRenderer::new(&render_rig, RenderOptions::default())?;
    for (k, c) in rig.cameras.iter().enumerate() {
        let folder = dir.join(&c.name);
        super::super::files::ensure_dir(&folder)?;
        (0..frames).into_par_iter().try_for_each(|f| {
            let markers: Vec<_> = (0..body.len()).map(|j| truth.get(f, j)).collect();
            let image = renderer.render(k, f, &markers);
            write_png(
                &folder.join(super::super::frames::frame_file_name(f)),
                &image,
                BitDepth::Eight,
            )
        })?;
    }
    rig.fps = FPS;
    rig.write(&dir.join("rig.json"))?;
    truth.write(&dir.join("truth.csv"))?;
    write_lab_files(&rig, dir)?;
    let cameras = rig
        .cameras
        .iter()
        .map(|c| {
            let cam = c.camera().expect("posed");
            CameraFramesInput {
                camera: c.name.clone(),
                frames: dir.join(&c.name),
                corners_px: [[0.0; 2]; 4],
                points_px: (0..body.len())
                    .filter_map(|j| truth.get(0, j))
                    .map(|p| cam.project(&p).map_or([f64::NAN; 2], |px| px.into()))
                    .collect(),
            }
        })
        .collect();
    Ok(Session {
        input: SessionInput::Keypoints {
            rig: dir.join("rig.json"),
            cameras,
        },
        rigid: Some(RigidSettings::default()),
        ..Session::default()
    })
}
