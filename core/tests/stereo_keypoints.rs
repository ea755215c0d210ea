//! Keypoints to 3-D through a calibrated stereo pair, against the grid pipeline on the
//! same frames: two cameras of the rendered rig calibrated as a pair from rendered
//! chessboards (the stereo file supplies the poses, `oscilens rig` style), the markers
//! picked as natural keypoints in the first frame, tracked and triangulated by a
//! keypoints session; the same two cameras' frames through the grid tracker and the
//! bundle adjustment. Both compared with the true displacements.

use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Vector3};
use oscilens_core::calib::chessboard::{Board, BoardSize};
use oscilens_core::calib::stereo::StereoOptions;
use oscilens_core::camera::{Camera, Pose};
use oscilens_core::evaluate::displacement_rms;
use oscilens_core::pipeline::calibration::calibrate_stereo_images;
use oscilens_core::pipeline::frames::write_synthetic_frames;
use oscilens_core::pipeline::rig_files::{CameraSource, Side, Target, build_rig};
use oscilens_core::pipeline::session::keypoints::tracks_of_points;
use oscilens_core::pipeline::session::run::process;
use oscilens_core::pipeline::session::{CameraFramesInput, Session, SessionInput};
use oscilens_core::pipeline::triangulate::triangulate_tracks;
use oscilens_core::progress::Silent;
use oscilens_core::synth::boards::{BoardRenderOptions, BoardRenderer, BoardTarget};
use oscilens_core::synth::render::RenderOptions;
use oscilens_core::synth::{SynthOptions, SyntheticRecording, synthesize};
use oscilens_core::tracks::Trajectories;
use rand::{Rng, SeedableRng};

fn compose(a: &Pose, b: &Pose) -> Pose {
    Pose {
        rotation: a.rotation * b.rotation,
        translation: a.rotation * b.translation + a.translation,
    }
}

/// Renders `views` chessboard poses that both cameras `left`, `right` of the rig see
/// whole — held where the structure is, facing the pair, tilted up to 30° — into
/// `dir/left` and `dir/right`; the image lists.
fn render_board_pairs(
    rec: &SyntheticRecording,
    (left, right): (usize, usize),
    board: BoardTarget,
    views: usize,
    dir: &Path,
) -> (Vec<PathBuf>, Vec<PathBuf>) {
    let cams = [left, right].map(|k| rec.true_rig.cameras[k].camera().unwrap());
    let renderers = [left, right].map(|k| {
        let c = &rec.true_rig.cameras[k];
        BoardRenderer::new(
            c.intrinsics(),
            (c.width as usize, c.height as usize),
            board,
            BoardRenderOptions::default(),
        )
        .unwrap()
    });
    let eye = (cams[0].pose.centre() + cams[1].pose.centre()) / 2.0;
    let target = rec
        .true_rig
        .grid
        .nominal_mm
        .iter()
        .fold(Vector3::zeros(), |a, p| {
            a + Vector3::from(*p) / rec.true_rig.grid.markers() as f64
        });
    let world_from_view = Pose::look_at(eye, target, Vector3::new(0.0, 1.0, 0.0)).inverse();
    let distance = (target - eye).norm();
    let s = board.square_mm;
    let centre = Vector3::new(
        (board.size.cols as f64 - 1.0) * s / 2.0,
        (board.size.rows as f64 - 1.0) * s / 2.0,
        0.0,
    );
    let m = (1.0 + board.margin_squares) * s;
    let (x1, y1) = (
        (board.size.cols as f64 - 1.0) * s + m,
        (board.size.rows as f64 - 1.0) * s + m,
    );
    let outline = [(-m, -m), (x1, -m), (x1, y1), (-m, y1)].map(|(x, y)| Vector3::new(x, y, 0.0));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let (mut left_files, mut right_files) = (Vec::new(), Vec::new());
    for d in ["left", "right"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let mut tries = 0;
    while left_files.len() < views {
        tries += 1;
        assert!(tries < 10_000, "too few board poses both cameras see");
        let tilt = 30f64.to_radians();
        let rotation = Rotation3::from_euler_angles(
            rng.random_range(-tilt..=tilt),
            rng.random_range(-tilt..=tilt),
            rng.random_range(-0.5..0.5),
        );
        let offset = Vector3::new(
            rng.random_range(-25.0..25.0),
            rng.random_range(-25.0..25.0),
            distance + rng.random_range(-60.0..40.0),
        );
        let world_from_board = compose(
            &world_from_view,
            &Pose {
                rotation,
                translation: offset - rotation * centre,
            },
        );
        let poses = cams.map(|c| compose(&c.pose, &world_from_board));
        let seen = poses.iter().zip(&cams).all(|(pose, c)| {
            let cam = Camera {
                intrinsics: c.intrinsics,
                pose: *pose,
            };
            outline.iter().all(|p| {
                cam.project(p)
                    .is_ok_and(|q| q.x > 10.0 && q.y > 10.0 && q.x < 629.0 && q.y < 469.0)
            })
        });
        if !seen {
            continue;
        }
        let i = left_files.len();
        for (side, (pose, r)) in poses.iter().zip(&renderers).enumerate() {
            let name = if side == 0 { "left" } else { "right" };
            let path = dir.join(name).join(format!("view_{i:02}.png"));
            let image = r.render(pose, 1000 * side as u64 + i as u64);
            oscilens_core::imgproc::write_png(
                &path,
                &image,
                oscilens_core::imgproc::BitDepth::Eight,
            )
            .unwrap();
            [&mut left_files, &mut right_files][side].push(path);
        }
    }
    (left_files, right_files)
}

/// The displacement RMS per axis over every marker and frame (mm), `estimate` turned
/// into the world frame by `world_from`.
fn rms_per_axis(
    estimate: &Trajectories,
    truth: &Trajectories,
    world_from: &Rotation3<f64>,
) -> [f64; 3] {
    let mut turned = estimate.clone();
    for p in turned.positions.iter_mut().flatten() {
        *p = world_from * *p;
    }
    let rms: Vec<[f64; 3]> = displacement_rms(&turned, truth, None)
        .into_iter()
        .filter(|e| e[0].is_finite())
        .collect();
    [0, 1, 2].map(|a| (rms.iter().map(|e| e[a] * e[a]).sum::<f64>() / rms.len() as f64).sqrt())
}

fn norm(e: [f64; 3]) -> f64 {
    (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
}

/// The three errors (mm, ‖displacement RMS per axis‖ over every marker and frame).
struct Figures {
    /// The keypoint session: tracked keypoints through the stereo file's poses.
    keypoints: f64,
    /// The true pixels through the stereo file's poses: the calibration's part.
    stereo_file: f64,
    /// The grid pipeline on the same two cameras' frames.
    grid: f64,
}

fn stereo_and_grid(name: &str) -> Figures {
    let dir =
        std::env::temp_dir().join(format!("oscilens-stereo-kp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let frames = 24;
    let mut rec = synthesize(&SynthOptions {
        frames,
        ..SynthOptions::default()
    })
    .unwrap();
    rec.rig.grid.marker_diameter_mm = Some(3.8);
    rec.true_rig.grid.marker_diameter_mm = Some(3.8);
    let (left, right) = (1, 2);
    let names = [left, right].map(|k| rec.rig.cameras[k].name.clone());

    // The pair calibrated from 14 rendered views of a 9 × 6 board of 10 mm squares.
    let board = BoardTarget {
        kind: Default::default(),
        size: BoardSize { cols: 9, rows: 6 },
        square_mm: 10.0,
        margin_squares: 0.6,
    };
    let (lf, rf) = render_board_pairs(&rec, (left, right), board, 14, &dir.join("boards"));
    let stereo_path = dir.join("stereo.json");
    let (stereo, _) = calibrate_stereo_images(
        &lf,
        &rf,
        &Board {
            kind: Default::default(),
            size: board.size,
            square_mm: board.square_mm,
        },
        &StereoOptions::default(),
        Some(&stereo_path),
        &Silent,
    )
    .unwrap();
    let true_baseline = (rec.true_rig.cameras[left].camera().unwrap().pose.centre()
        - rec.true_rig.cameras[right].camera().unwrap().pose.centre())
    .norm();
    println!(
        "stereo: baseline {:.3} ± {:.3} mm (true {true_baseline:.3}), RMS {:.3} px",
        stereo.baseline_mm.0, stereo.baseline_mm.1, stereo.rms_px
    );
    let sources =
        [(Side::Left, &names[0]), (Side::Right, &names[1])].map(|(side, name)| CameraSource {
            name: name.clone(),
            file: stereo_path.clone(),
            side: Some(side),
        });
    let stereo_rig = build_rig(&sources, Target::Keypoints, rec.rig.fps).unwrap();
    stereo_rig.write(&dir.join("stereo_rig.json")).unwrap();

    // The rig's frames; the markers picked as keypoints where they are in frame 0.
    let corners = write_synthetic_frames(&rec, &RenderOptions::default(), &dir, &Silent).unwrap();
    let picked = |k: usize| -> Vec<[f64; 2]> {
        let cam = rec.true_rig.cameras[k].camera().unwrap();
        (0..rec.rig.grid.markers())
            .map(|j| cam.project(&rec.truth.get(0, j).unwrap()).unwrap().into())
            .collect()
    };
    let input = |k: usize, points_px: Vec<[f64; 2]>| CameraFramesInput {
        camera: rec.rig.cameras[k].name.clone(),
        frames: dir.join(&rec.rig.cameras[k].name),
        corners_px: corners.cameras[&rec.rig.cameras[k].name],
        points_px,
    };
    let keypoints = Session {
        input: SessionInput::Keypoints {
            rig: dir.join("stereo_rig.json"),
            cameras: vec![input(left, picked(left)), input(right, picked(right))],
        },
        ..Session::default()
    };
    let kp = process(&keypoints, Some(&dir.join("keypoints")), &Silent).unwrap();
    let t = kp.triangulation.as_ref().unwrap();
    println!(
        "keypoints: {} points, {} rejected, {} single-view, RMS {:.4} px",
        t.points, t.rejected_points, t.single_view, t.reprojection_rms_px
    );
    // The calibration's part: the true pixels triangulated through the stereo file.
    let mut exact = tracks_of_points(&kp.points, rec.rig.fps);
    for o in exact.observations.iter_mut() {
        let cam = rec.true_rig.cameras[[left, right][o.camera as usize]]
            .camera()
            .unwrap();
        o.pixel = cam
            .project(&rec.truth.get(o.frame as usize, o.marker as usize).unwrap())
            .unwrap();
    }
    let markers = rec.rig.grid.markers();
    let exact = triangulate_tracks(&kp.rig, &exact, markers, Default::default(), &Silent).unwrap();
    assert_eq!(
        t.points + t.rejected_points,
        frames * rec.rig.grid.markers()
    );
    // The world frame is the left camera's: turn it into the rig's world frame.
    let world_from_left = rec.true_rig.cameras[left]
        .camera()
        .unwrap()
        .pose
        .rotation
        .inverse();
    let kp_rms = rms_per_axis(
        &kp.reconstruction.trajectories,
        &rec.truth,
        &world_from_left,
    );
    let exact_rms = rms_per_axis(&exact.trajectories, &rec.truth, &world_from_left);
    for f in [
        "trajectories.csv",
        "covariance.csv",
        "summary.json",
        "points_cam2.csv",
    ] {
        assert!(dir.join("keypoints").join(f).is_file(), "{f}");
    }

    // The grid pipeline on the same two cameras' frames.
    let mut pair_rig = rec.rig.clone();
    pair_rig.cameras = vec![
        rec.rig.cameras[left].clone(),
        rec.rig.cameras[right].clone(),
    ];
    pair_rig.write(&dir.join("pair_rig.json")).unwrap();
    let grid = Session {
        input: SessionInput::Frames {
            rig: dir.join("pair_rig.json"),
            cameras: vec![input(left, Vec::new()), input(right, Vec::new())],
        },
        ..Session::default()
    };
    let g = process(&grid, None, &Silent).unwrap();
    let grid_rms = rms_per_axis(
        &g.reconstruction.trajectories,
        &rec.truth,
        &Rotation3::identity(),
    );
    println!(
        "displacement RMS per axis (mm): keypoints {kp_rms:.4?}, true pixels through the stereo file {exact_rms:.4?}, grid pipeline {grid_rms:.4?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    Figures {
        keypoints: norm(kp_rms),
        stereo_file: norm(exact_rms),
        grid: norm(grid_rms),
    }
}

/// Issue 16's figure: the keypoint session through the stereo file's poses within
/// 1.5× the grid pipeline's displacement error; the stereo file alone (true pixels)
/// within it too.
#[test]
fn stereo_keypoints_triangulate_within_one_and_a_half_times_the_grid_pipeline() {
    let f = stereo_and_grid("figure");
    assert!(
        f.stereo_file <= 1.5 * f.grid,
        "{} vs {} mm",
        f.stereo_file,
        f.grid
    );
    assert!(
        f.keypoints <= 1.5 * f.grid,
        "{} vs {} mm",
        f.keypoints,
        f.grid
    );
}
