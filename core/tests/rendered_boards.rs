//! Calibration on rendered chessboards with known truth: corner accuracy of the
//! detector, and whether the reported standard deviations are honest.

use nalgebra::Vector2;
use oscilens_core::calib::calibrate::{
    BoardView, Calibration, CalibrationOptions, board_points, calibrate,
};
use oscilens_core::calib::chessboard::{Board, BoardSize, ChessboardOptions, detect_chessboard};
use oscilens_core::calib::stereo::{StereoOptions, StereoPair, calibrate_stereo};
use oscilens_core::camera::Intrinsics;
use oscilens_core::camera::{Camera, Pose};
use oscilens_core::synth::boards::{BoardRenderOptions, BoardRenderer, BoardTarget};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn camera() -> Intrinsics {
    Intrinsics {
        fx: 530.0,
        fy: 531.0,
        cx: 322.0,
        cy: 236.0,
        skew: 0.0,
        dist: [-0.25, 0.08, 0.0005, -0.0003, 0.0],
    }
}

fn target() -> BoardTarget {
    BoardTarget {
        kind: Default::default(),
        size: BoardSize { cols: 9, rows: 6 },
        square_mm: 25.0,
        margin_squares: 0.6,
    }
}

/// The default renderer of the board and `count` random poses to 40° drawn with `seed`.
fn clean_views(count: usize, seed: u64) -> (BoardRenderer, Vec<Pose>) {
    let renderer = BoardRenderer::new(
        camera(),
        (640, 480),
        target(),
        BoardRenderOptions::default(),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses(count, 40.0, &mut rng);
    (renderer, poses)
}

#[test]
fn rendered_corners_are_found_where_they_are() {
    let (renderer, poses) = clean_views(8, 3);
    assert_eq!(poses.len(), 8);
    let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
    for (i, pose) in poses.iter().enumerate() {
        let img = renderer.render(pose, i as u64);
        let truth = renderer.corners(pose);
        let found = detect_chessboard(&img.view(), target().size, &ChessboardOptions::default())
            .unwrap_or_else(|| panic!("view {i}: no board"));
        // Corner 0 is the one beside the dark outer square: the detector's order is
        // the board's (or the same board turned by 180°).
        let same = (found.corners[0] - truth[0]).norm() < (found.corners[0] - truth[53]).norm();
        for (k, p) in found.corners.iter().enumerate() {
            let t: Vector2<f64> = if same { truth[k] } else { truth[53 - k] };
            let e = (p - t).norm();
            sq += e * e;
            n += 1;
            worst = worst.max(e);
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("rendered corners: RMS {rms:.4} px, worst {worst:.4} px over {n}");
    assert!(rms < 0.05, "RMS {rms:.4} px");
}

/// Corner RMS error (px) over 6 random views rendered with `options` through
/// `camera`, with 180° turns of the labelling allowed (see below).
fn corner_error(camera: Intrinsics, options: BoardRenderOptions, seed: u64) -> f64 {
    let renderer = BoardRenderer::new(camera, (640, 480), target(), options).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut sq, mut n) = (0.0, 0);
    for (i, pose) in renderer.random_poses(6, 40.0, &mut rng).iter().enumerate() {
        let img = renderer.render(pose, seed + i as u64);
        let truth = renderer.corners(pose);
        let found = detect_chessboard(&img.view(), target().size, &ChessboardOptions::default())
            .unwrap_or_else(|| panic!("view {i} of {options:?}: no board"));
        let same = (found.corners[0] - truth[0]).norm() < (found.corners[0] - truth[53]).norm();
        for (k, p) in found.corners.iter().enumerate() {
            let t = if same { truth[k] } else { truth[53 - k] };
            sq += (p - t).norm_squared();
            n += 1;
        }
    }
    (sq / n as f64).sqrt()
}

#[test]
fn blurred_unevenly_lit_and_strongly_distorted_boards_are_found_accurately() {
    let blurred = BoardRenderOptions {
        blur_px: 2.0,
        ..BoardRenderOptions::default()
    };
    let uneven = BoardRenderOptions {
        gradient: 0.8,
        ..BoardRenderOptions::default()
    };
    let mut fisheye_like = camera();
    fisheye_like.dist = [-0.42, 0.18, 0.0, 0.0, -0.03];
    for (name, e) in [
        ("blur 2 px", corner_error(camera(), blurred, 11)),
        (
            "light 0.6x to 1.4x across",
            corner_error(camera(), uneven, 12),
        ),
        (
            "k1 = -0.42",
            corner_error(fisheye_like, BoardRenderOptions::default(), 13),
        ),
    ] {
        println!("{name}: corner RMS {e:.4} px");
        assert!(e < 0.05, "{name}: {e:.4} px");
    }
}

#[test]
fn an_incomplete_or_larger_board_is_no_board() {
    let renderer = BoardRenderer::new(
        camera(),
        (640, 480),
        target(),
        BoardRenderOptions::default(),
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let pose = renderer.random_poses(1, 10.0, &mut rng)[0];
    // Shifted until a column of inner corners leaves the image.
    let mut shifted = pose;
    let outside = |p: &Pose| {
        renderer
            .corners(p)
            .iter()
            .filter(|c| c.x < 0.0 || c.x > 639.0 || c.y < 0.0 || c.y > 479.0)
            .count()
    };
    while outside(&shifted) < 6 {
        shifted.translation.x += 0.01 * pose.translation.z;
    }
    let img = renderer.render(&shifted, 1);
    assert!(
        detect_chessboard(&img.view(), target().size, &ChessboardOptions::default()).is_none(),
        "{} corners outside the image, yet a board",
        outside(&shifted)
    );
    // A 10 × 7 board is not a 9 × 6 one.
    let larger = BoardTarget {
        kind: Default::default(),
        size: BoardSize { cols: 10, rows: 7 },
        ..target()
    };
    let renderer =
        BoardRenderer::new(camera(), (640, 480), larger, BoardRenderOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for (i, pose) in renderer.random_poses(4, 30.0, &mut rng).iter().enumerate() {
        let img = renderer.render(pose, i as u64);
        assert!(
            detect_chessboard(&img.view(), larger.size, &ChessboardOptions::default()).is_some(),
            "view {i}: the 10 x 7 board itself is found"
        );
        assert!(
            detect_chessboard(&img.view(), target().size, &ChessboardOptions::default()).is_none(),
            "view {i}: a 9 x 6 board reported inside a 10 x 7 one"
        );
    }
}

/// One trial: `views` random views rendered at noise `noise`, detected, calibrated.
/// Returns (error / σ) of fx, cx and k1, or None when a view had no board.
fn trial(seed: u64, views: usize, noise: f64) -> Option<[f64; 3]> {
    let options = BoardRenderOptions {
        noise,
        ..BoardRenderOptions::default()
    };
    let renderer = BoardRenderer::new(camera(), (640, 480), target(), options).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses(views, 40.0, &mut rng);
    let views: Vec<BoardView> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let img = renderer.render(p, seed * 1000 + i as u64);
            let found =
                detect_chessboard(&img.view(), target().size, &ChessboardOptions::default())?;
            Some(BoardView::complete(format!("view {i}"), found.corners))
        })
        .collect::<Option<_>>()?;
    let board = board_points(9, 6, 25.0);
    let c = calibrate(&board, &views, (640, 480), &CalibrationOptions::default()).ok()?;
    let truth = camera();
    Some([
        (c.intrinsics.fx - truth.fx) / c.std.fx,
        (c.intrinsics.cx - truth.cx) / c.std.cx,
        (c.intrinsics.dist[0] - truth.dist[0]) / c.std.dist[0],
    ])
}

/// Runs `trials` trials per noise level and checks that fx, cx and k1 lie within 3σ
/// of the truth in at least 95 % of them.
fn honest_uncertainty(trials: u64, noises: &[f64]) {
    use rayon::prelude::*;
    for &noise in noises {
        let z: Vec<[f64; 3]> = (0..trials)
            .into_par_iter()
            .map(|t| {
                trial(100 + t, 10, noise).unwrap_or_else(|| panic!("trial {t}: a board was missed"))
            })
            .collect();
        for (k, name) in ["fx", "cx", "k1"].iter().enumerate() {
            let within = z.iter().filter(|e| e[k].abs() <= 3.0).count();
            let rms_z = (z.iter().map(|e| e[k] * e[k]).sum::<f64>() / z.len() as f64).sqrt();
            println!(
                "noise {noise}: {name} within 3σ in {within} of {trials} trials; RMS of error/σ {rms_z:.2}"
            );
            assert!(
                within as f64 >= 0.95 * trials as f64,
                "noise {noise}: {name} within 3σ in only {within} of {trials}"
            );
        }
    }
}

#[test]
fn reported_standard_deviations_are_honest() {
    honest_uncertainty(30, &[2.0]);
}

/// The figure: 100 trials at three noise levels (run with `--ignored`).
#[test]
#[ignore]
fn reported_standard_deviations_are_honest_100_trials() {
    honest_uncertainty(100, &[0.5, 2.0, 5.0]);
}

/// The right camera: 80 mm to the right, turned 3° towards the left one.
fn right_from_left() -> Pose {
    Pose {
        rotation: nalgebra::Rotation3::from_euler_angles(0.002, -0.05, 0.004),
        translation: nalgebra::Vector3::new(-80.0, 1.2, 0.5),
    }
}

/// A rendered stereo set: `views` board poses that both cameras see whole, each
/// camera's detections (None when a board was missed) and both cameras calibrated
/// alone.
struct StereoSet {
    pairs: Vec<StereoPair>,
    left: Calibration,
    right: Calibration,
}

fn stereo_set(seed: u64, views: usize, noise: f64, target: BoardTarget) -> Option<StereoSet> {
    let options = BoardRenderOptions {
        noise,
        ..BoardRenderOptions::default()
    };
    let mut right_camera = camera();
    right_camera.fx = 528.0;
    right_camera.cx = 318.0;
    let left = BoardRenderer::new(camera(), (640, 480), target, options).unwrap();
    let right = BoardRenderer::new(right_camera, (640, 480), target, options).unwrap();
    let rel = right_from_left();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (w, h) = (
        target.size.cols as f64 * target.square_mm,
        target.size.rows as f64 * target.square_mm,
    );
    // Poses the right camera also sees whole: its true corners inside the image.
    let poses: Vec<Pose> = left
        .random_poses(4 * views, 35.0, &mut rng)
        .into_iter()
        .filter(|p| {
            let pr = compose(&rel, p);
            let cam = Camera {
                intrinsics: right_camera,
                pose: pr,
            };
            [
                (-40.0, -40.0),
                (w + 15.0, -40.0),
                (w + 15.0, h + 15.0),
                (-40.0, h + 15.0),
            ]
            .iter()
            .all(|&(x, y)| {
                cam.project(&nalgebra::Vector3::new(x, y, 0.0))
                    .is_ok_and(|q| q.x > 10.0 && q.y > 10.0 && q.x < 629.0 && q.y < 469.0)
            })
        })
        .take(views)
        .collect();
    assert_eq!(
        poses.len(),
        views,
        "seed {seed}: too few poses seen by both"
    );
    let detect = |r: &BoardRenderer, pose: &Pose, s: u64| {
        detect_chessboard(
            &r.render(pose, s).view(),
            target.size,
            &ChessboardOptions::default(),
        )
        .map(|b| b.corners)
    };
    let mut pairs = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        pairs.push(StereoPair::complete(
            format!("pair {i}"),
            detect(&left, p, seed * 1000 + i as u64)?,
            detect(&right, &compose(&rel, p), seed * 1000 + 500 + i as u64)?,
        ));
    }
    let board = Board {
        kind: Default::default(),
        size: target.size,
        square_mm: target.square_mm,
    };
    let as_views = |side: fn(&StereoPair) -> &Vec<Vector2<f64>>| -> Vec<BoardView> {
        pairs
            .iter()
            .map(|p| BoardView::complete(p.name.clone(), side(p).clone()))
            .collect()
    };
    let o = CalibrationOptions::default();
    let cl = calibrate(
        &board.points_mm(),
        &as_views(|p| &p.left_px),
        (640, 480),
        &o,
    )
    .ok()?;
    let cr = calibrate(
        &board.points_mm(),
        &as_views(|p| &p.right_px),
        (640, 480),
        &o,
    )
    .ok()?;
    Some(StereoSet {
        pairs,
        left: cl,
        right: cr,
    })
}

/// The pair of `set` calibrated with both cameras' intrinsics refined with it.
fn joint_stereo(
    set: &StereoSet,
) -> Result<
    oscilens_core::calib::stereo::StereoCalibration,
    oscilens_core::calib::calibrate::CalibError,
> {
    stereo_of(set, true)
}

/// The pair of `set` calibrated with the intrinsics refined with it (`joint`) or held
/// as each camera's own calibration gave them.
fn stereo_of(
    set: &StereoSet,
    joint: bool,
) -> Result<
    oscilens_core::calib::stereo::StereoCalibration,
    oscilens_core::calib::calibrate::CalibError,
> {
    calibrate_stereo(
        &Board {
            kind: Default::default(),
            size: target().size,
            square_mm: 25.0,
        },
        &set.pairs,
        (set.left.intrinsics, set.right.intrinsics),
        (640, 480),
        &StereoOptions {
            joint,
            ..StereoOptions::default()
        },
    )
}

/// One stereo trial: both cameras calibrated alone, then the pair with the
/// intrinsics refined; returns (baseline error) / σ, or None when a board was missed.
fn stereo_trial(seed: u64, views: usize, noise: f64) -> Option<f64> {
    let set = stereo_set(seed, views, noise, target())?;
    // Intrinsics refined with the pair: the baseline's σ then includes theirs.
    let stereo = joint_stereo(&set).ok()?;
    Some((stereo.baseline_mm.0 - right_from_left().translation.norm()) / stereo.baseline_mm.1)
}

/// A 10 × 8 board (all four corner squares alike) looks the same turned by 180°: the
/// two cameras may label a pair in opposite orders. The pair's calibration turns the
/// right labelling to match, and the baseline is the truth's (views turned freely
/// about the board's normal, past 90° in the image).
#[test]
fn a_symmetric_boards_pairs_are_labelled_alike_and_give_the_true_baseline() {
    let symmetric = BoardTarget {
        kind: Default::default(),
        size: BoardSize { cols: 10, rows: 8 },
        square_mm: 20.0,
        margin_squares: 0.6,
    };
    let board = Board {
        kind: Default::default(),
        size: symmetric.size,
        square_mm: symmetric.square_mm,
    };
    let mut set = stereo_set(41, 12, 1.0, symmetric).expect("every board found");
    let truth = right_from_left().translation.norm();
    // The detector's labelling of a symmetric board follows how its lattice grew; in
    // these pairs the two cameras see the board turned alike, so turn the right
    // labelling of three pairs by 180°, as a camera seeing the board otherwise would.
    let half_turn = symmetric.size.turned(2).unwrap();
    let turned = [1, 4, 7];
    for &i in &turned {
        let px = &set.pairs[i].right_px;
        set.pairs[i].right_px = half_turn.iter().map(|&k| px[k]).collect();
    }
    let stereo = calibrate_stereo(
        &board,
        &set.pairs,
        (set.left.intrinsics, set.right.intrinsics),
        (640, 480),
        &StereoOptions::default(),
    )
    .unwrap();
    let error = (stereo.baseline_mm.0 - truth) / truth;
    println!(
        "symmetric 10×8 board: {} of {} pairs relabelled, RMS {:.4} px (alone {:.4}, {:.4}), \
         baseline {:.3} ± {:.3} mm (truth {truth:.3}, error {:.4} %)",
        stereo.relabelled.len(),
        set.pairs.len(),
        stereo.rms_px,
        stereo.own_rms_px.0,
        stereo.own_rms_px.1,
        stereo.baseline_mm.0,
        stereo.baseline_mm.1,
        100.0 * error
    );
    assert_eq!(
        stereo.relabelled, turned,
        "the pairs labelled in opposite orders"
    );
    assert!(stereo.left_out.is_empty(), "{:?}", stereo.left_out);
    assert!(
        error.abs() <= 0.001,
        "baseline error {:.4} %",
        100.0 * error
    );
    assert!(stereo.rms_px < 2.0 * stereo.own_rms_px.0.max(stereo.own_rms_px.1));
    assert!(
        Board {
            kind: Default::default(),
            size: symmetric.size,
            square_mm: 20.0
        }
        .symmetry_warning()
        .is_some()
    );
    assert!(
        Board {
            kind: Default::default(),
            size: target().size,
            square_mm: 25.0
        }
        .symmetry_warning()
        .is_none()
    );
}

/// Two images that were not taken together (the right image of one pair swapped with
/// another's) cannot share the pair's relative pose: they are left out by name, and
/// when most pairs disagree the calibration is refused.
#[test]
fn pairs_not_taken_together_are_left_out_or_refused() {
    let board = Board {
        kind: Default::default(),
        size: target().size,
        square_mm: 25.0,
    };
    let set = stereo_set(43, 8, 1.0, target()).expect("every board found");
    let truth = right_from_left().translation.norm();
    let intrinsics = (set.left.intrinsics, set.right.intrinsics);
    let mut swapped = set.pairs.clone();
    let (a, b) = (swapped[2].right_px.clone(), swapped[5].right_px.clone());
    (swapped[2].right_px, swapped[5].right_px) = (b, a);
    let stereo = calibrate_stereo(
        &board,
        &swapped,
        intrinsics,
        (640, 480),
        &StereoOptions::default(),
    )
    .unwrap();
    let out: Vec<usize> = stereo.left_out.iter().map(|l| l.pair).collect();
    println!("swapped pairs 2 and 5: left out {:?}", stereo.left_out);
    assert_eq!(out, vec![2, 5]);
    assert!(stereo.left_out[0].reason.starts_with("pair 2: "));
    assert!((stereo.baseline_mm.0 - truth).abs() / truth < 0.002);
    // Every right image one pair on: nothing agrees.
    let mut shifted = set.pairs.clone();
    for (i, p) in shifted.iter_mut().enumerate() {
        p.right_px = set.pairs[(i + 1) % set.pairs.len()].right_px.clone();
    }
    let refused = calibrate_stereo(
        &board,
        &shifted,
        intrinsics,
        (640, 480),
        &StereoOptions::default(),
    );
    let message = refused.expect_err("refused").to_string();
    println!("{message}");
    assert!(message.contains("do not agree"), "{message}");
}

fn compose(relative: &Pose, left: &Pose) -> Pose {
    Pose {
        rotation: relative.rotation * left.rotation,
        translation: relative.rotation * left.translation + relative.translation,
    }
}

fn honest_baseline(trials: u64, noises: &[f64]) {
    use rayon::prelude::*;
    for &noise in noises {
        let z: Vec<f64> = (0..trials)
            .into_par_iter()
            .map(|t| {
                stereo_trial(500 + t, 10, noise)
                    .unwrap_or_else(|| panic!("trial {t}: a board was missed"))
            })
            .collect();
        let within = z.iter().filter(|e| e.abs() <= 3.0).count();
        let rms_z = (z.iter().map(|e| e * e).sum::<f64>() / z.len() as f64).sqrt();
        println!(
            "noise {noise}: baseline within 3σ in {within} of {trials} trials; RMS of error/σ {rms_z:.2}"
        );
        assert!(
            within as f64 >= 0.95 * trials as f64,
            "noise {noise}: baseline within 3σ in only {within} of {trials}"
        );
    }
}

/// With the intrinsics held as each camera's own calibration gave them, the relative
/// pose's σ as the fit alone gives them leave out the intrinsics' error (a principal
/// point σ of 0.3 px turns the pair by 0.03°); taken in
/// (`StereoCalibration::include_intrinsics`), the true rotation vector and T lie within
/// 3σ in ≥ 95 % of the components over 20 rendered sets (held: under 60 %).
#[test]
fn the_held_intrinsics_error_is_in_the_pairs_sigma() {
    use rayon::prelude::*;
    let truth = right_from_left();
    let z: Vec<([f64; 6], [f64; 6])> = (0..20u64)
        .into_par_iter()
        .map(|t| {
            let set = stereo_set(700 + t, 10, 2.0, target()).expect("every board found");
            let mut stereo = stereo_of(&set, false).expect("the pair calibrates");
            let error = |s: &oscilens_core::calib::stereo::StereoCalibration| -> [f64; 6] {
                let dw = s.rotation.scaled_axis() - truth.rotation.scaled_axis();
                let dt = s.translation - truth.translation;
                let m = s.covariance.matrix();
                let n = m.nrows();
                std::array::from_fn(|i| {
                    let e = if i < 3 { dw[i] } else { dt[i - 3] };
                    e / m[(n - 6 + i, n - 6 + i)].sqrt()
                })
            };
            let held = error(&stereo);
            stereo.include_intrinsics(&set.left.covariance, &set.right.covariance);
            (held, error(&stereo))
        })
        .collect();
    type Scores = ([f64; 6], [f64; 6]);
    let within = |pick: &dyn Fn(&Scores) -> [f64; 6], k: f64| -> [usize; 6] {
        std::array::from_fn(|i| z.iter().filter(|e| pick(e)[i].abs() <= k).count())
    };
    let total = |w: [usize; 6]| w.iter().sum::<usize>() as f64;
    for k in [2.0, 3.0] {
        println!(
            "within {k}σ of 20 (rx ry rz tx ty tz): held {:?}, with the intrinsics' error {:?}",
            within(&|e| e.0, k),
            within(&|e| e.1, k)
        );
    }
    let (held, included) = (within(&|e| e.0, 3.0), within(&|e| e.1, 3.0));
    assert!(total(included) >= 0.95 * 120.0, "{included:?}");
    assert!(total(held) < 0.6 * 120.0, "{held:?}");
}

#[test]
fn the_stereo_baselines_standard_deviation_is_honest() {
    honest_baseline(20, &[2.0]);
}

/// The figure for the baseline: 100 trials at three noise levels.
#[test]
#[ignore]
fn the_stereo_baselines_standard_deviation_is_honest_100_trials() {
    honest_baseline(100, &[0.5, 2.0, 5.0]);
}

/// The share of (marker, axis) amplitudes whose truth lies within 2σ of the measured
/// one, with the calibration's σ and without (noise only), for one seed: the pair
/// calibrated (intrinsics refined with it) from rendered boards, twelve markers on a
/// plate at the boards' depth vibrating at 37 Hz by up to 8 mm, their pixels from the
/// true cameras with 0.005 px of noise, triangulated with the calibrated ones.
fn amplitude_coverage(seed: u64) -> [[usize; 3]; 3] {
    let set = stereo_set(seed, 10, 2.0, target()).expect("every board found");
    let stereo = joint_stereo(&set).expect("the pair calibrates");
    amplitude_coverage_with(seed, &set, &stereo, stereo.covariance.clone())
}

/// [`amplitude_coverage`] for the pair `stereo` calibrated from `set`, the rig's
/// calibration covariance `calibration`.
fn amplitude_coverage_with(
    seed: u64,
    set: &StereoSet,
    stereo: &oscilens_core::calib::stereo::StereoCalibration,
    calibration: oscilens_core::rig::uncertainty::CalibrationCovariance,
) -> [[usize; 3]; 3] {
    use oscilens_core::dynamics::analysis::{DynamicsSettings, Histories, analyse};
    use oscilens_core::pipeline::dynamics::calibration_sensitivity;
    use oscilens_core::pipeline::triangulate::{TriangulateOptions, triangulate_tracks};
    use oscilens_core::rig::{Grid, PoseJson, Rig, RigCamera};
    use oscilens_core::tracks::{MarkerObservation, Tracks2d};
    use rand_distr::{Distribution, Normal};
    let rig_camera = |name: &str, k: &Intrinsics, pose: &Pose| RigCamera {
        name: name.into(),
        width: 640,
        height: 480,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        skew: k.skew,
        dist: k.dist,
        pose: Some(PoseJson::from(pose)),
    };
    let relative = Pose {
        rotation: stereo.rotation,
        translation: stereo.translation,
    };
    let rig = Rig {
        fps: 1000.0,
        cameras: vec![
            rig_camera("left", &stereo.left, &Pose::identity()),
            rig_camera("right", &stereo.right, &relative),
        ],
        grid: Grid::none(),
        calibration: Some(calibration),
    };
    rig.validate("the calibrated pair").unwrap();
    let mut right_truth = camera();
    right_truth.fx = 528.0;
    right_truth.cx = 318.0;
    let truth = [
        Camera {
            intrinsics: camera(),
            pose: Pose::identity(),
        },
        Camera {
            intrinsics: right_truth,
            pose: right_from_left(),
        },
    ];
    let depth =
        set.left.poses.iter().map(|p| p.translation.z).sum::<f64>() / set.left.poses.len() as f64;
    let (freq, frames, markers) = (37.0, 1000, 12);
    let rest = |j: usize| {
        nalgebra::Vector3::new(
            -75.0 + 50.0 * (j % 4) as f64,
            -50.0 + 50.0 * (j / 4) as f64,
            depth + 10.0 * (j % 3) as f64,
        )
    };
    // Amplitude (mm) and phase (rad) of marker j along axis a.
    let amplitude =
        |j: usize, a: usize| [3.0, 2.0, 8.0][a] * (0.6 + 0.4 * ((j * 7 + a * 3) % 5) as f64 / 4.0);
    let phase = |j: usize, a: usize| 0.3 + 0.7 * a as f64 + 0.05 * j as f64;
    let noise = Normal::new(0.0, 0.005).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 7000);
    let mut tracks = Tracks2d::default();
    for f in 0..frames {
        let t = f as f64 / 1000.0;
        tracks.set_time(f, t);
        for j in 0..markers {
            let d = nalgebra::Vector3::from_fn(|a, _| {
                amplitude(j, a) * (2.0 * std::f64::consts::PI * freq * t + phase(j, a)).cos()
            });
            for (k, cam) in truth.iter().enumerate() {
                let px = cam.project(&(rest(j) + d)).unwrap();
                tracks.observations.push(MarkerObservation {
                    frame: f as u32,
                    camera: k as u16,
                    marker: j as u32,
                    pixel: px + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)),
                });
            }
        }
    }
    let triangulated = triangulate_tracks(
        &rig,
        &tracks,
        markers,
        TriangulateOptions::default(),
        &oscilens_core::progress::Silent,
    )
    .unwrap();
    assert!(
        triangulated
            .summary
            .calibration_uncertainty
            .starts_with("included")
    );
    let traj = triangulated.trajectories;
    let histories = Histories {
        calibration: calibration_sensitivity(&rig, &traj),
        variances: Some(
            triangulated
                .covariances
                .iter()
                .map(|c| c.map(|c| [0, 1, 2].map(|a| c.given_cameras[(a, a)])))
                .collect(),
        ),
        ..Histories::trajectories(traj)
    };
    let settings = DynamicsSettings {
        freq_hz: Some(freq),
        ..DynamicsSettings::default()
    };
    let result = analyse(&histories, &settings, None).unwrap();
    // Per axis: within 2σ with the calibration, within without it, amplitudes.
    let mut counts = [[0; 3]; 3];
    for h in &result.harmonics {
        let error = (h.harmonic.amplitude - amplitude(h.marker, h.axis)).abs();
        let c = &mut counts[h.axis];
        c[0] += (error <= 2.0 * h.amp_std()) as usize;
        c[1] += (error <= 2.0 * h.amp_std_noise.hypot(h.amp_std_datum)) as usize;
        c[2] += 1;
    }
    counts
}

/// The figure: over 20 seeds of rendered calibrations, the truth of each
/// marker's amplitude within 2σ for ≥ 90 % of markers with the calibration's σ, and
/// for fewer with the noise's alone.
#[test]
fn the_calibrations_uncertainty_covers_the_amplitudes_it_moves() {
    use rayon::prelude::*;
    let seeds: Vec<[[usize; 3]; 3]> = (0..20)
        .into_par_iter()
        .map(|s| amplitude_coverage(300 + s))
        .collect();
    let mut axes = [[0; 3]; 3];
    for seed in &seeds {
        for (a, c) in seed.iter().enumerate() {
            for k in 0..3 {
                axes[a][k] += c[k];
            }
        }
    }
    let share = |k: usize| {
        let (hit, n) = axes
            .iter()
            .fold((0, 0), |acc, c| (acc.0 + c[k], acc.1 + c[2]));
        hit as f64 / n as f64
    };
    let (with, without) = (share(0), share(1));
    for (a, c) in axes.iter().enumerate() {
        println!(
            "axis {}: {} amplitudes, truth within 2σ for {} with the calibration, {} with the noise alone",
            ["X", "Y", "Z"][a],
            c[2],
            c[0],
            c[1]
        );
    }
    println!(
        "20 seeds: truth within 2σ for {:.1} % of the amplitudes with the calibration, {:.1} % with the noise alone",
        100.0 * with,
        100.0 * without
    );
    assert!(with >= 0.9, "with the calibration {with:.3}");
    assert!(without < 0.9, "the noise alone covers {without:.3}");
}

/// The same coverage with the intrinsics held as each camera gave them (the default of
/// `calibrate-stereo`): the stereo file's joint covariance (the pose's sensitivity to
/// the intrinsics taken in) against the block-diagonal one written before (each
/// camera's covariance beside the pose's, the intrinsics taken as exact for the pose,
/// which overstates the amplitudes' σ: the pose moves to make up for an intrinsic's
/// error).
/// `cargo test --release -p oscilens-core --test rendered_boards -- --ignored held_intrinsics_amplitudes --nocapture`.
#[test]
#[ignore = "20 rendered seeds twice: about 10 s here"]
fn held_intrinsics_amplitudes_are_covered_by_the_joint_covariance() {
    use oscilens_core::rig::uncertainty::CalibrationCovariance;
    use rayon::prelude::*;
    /// Per axis: hits within 2σ, hits without the calibration, amplitudes.
    type Counts = [[usize; 3]; 3];
    let seeds: Vec<(Counts, Counts)> = (0..20)
        .into_par_iter()
        .map(|s| {
            let seed = 300 + s;
            let set = stereo_set(seed, 10, 2.0, target()).expect("every board found");
            let mut stereo = stereo_of(&set, false).expect("the pair calibrates");
            let block = CalibrationCovariance::block_diagonal(&[
                &set.left.covariance.prefixed("left"),
                &set.right.covariance.prefixed("right"),
                &stereo.covariance,
            ]);
            let before = amplitude_coverage_with(seed, &set, &stereo, block);
            stereo.include_intrinsics(&set.left.covariance, &set.right.covariance);
            let joint = stereo.covariance.clone();
            (before, amplitude_coverage_with(seed, &set, &stereo, joint))
        })
        .collect();
    let share = |pick: &dyn Fn(&(Counts, Counts)) -> Counts| {
        let (hit, n) = seeds
            .iter()
            .flat_map(pick)
            .fold((0, 0), |acc, c| (acc.0 + c[0], acc.1 + c[2]));
        hit as f64 / n as f64
    };
    let (before, after) = (share(&|s| s.0), share(&|s| s.1));
    println!(
        "held intrinsics: truth within 2σ for {:.1} % of the amplitudes with the joint covariance, {:.1} % with the block-diagonal one",
        100.0 * after,
        100.0 * before
    );
    // Neither too small nor too large: the block-diagonal one covered everything.
    assert!((0.9..0.99).contains(&after), "{after}");
}

/// The views from `poses` of a board whose points are printed at `printed` (mm): their
/// exact images through `camera()` plus Gaussian noise of `noise_px` on each axis.
fn projected_views(
    poses: &[Pose],
    printed: &[Vector2<f64>],
    noise_px: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<BoardView> {
    use rand_distr::{Distribution, Normal};
    let noise = Normal::new(0.0, noise_px).unwrap();
    poses
        .iter()
        .enumerate()
        .map(|(v, pose)| {
            let cam = Camera {
                intrinsics: camera(),
                pose: *pose,
            };
            let px = printed
                .iter()
                .map(|p| {
                    let q = cam.project(&nalgebra::Vector3::new(p.x, p.y, 0.0)).unwrap();
                    q + Vector2::new(noise.sample(rng), noise.sample(rng))
                })
                .collect();
            BoardView::complete(format!("view {v}"), px)
        })
        .collect()
}

/// A board whose printed points are not where its nominal geometry puts them: the
/// calibration names the pattern the views share, the board point it is largest at and
/// its size on the board; a true board's residuals share nothing beyond the noise.
#[test]
fn a_misprinted_board_is_named_by_the_residuals_every_view_shares() {
    let (_, poses) = clean_views(12, 21);
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let nominal = board_points(9, 6, 25.0);
    // The printer fed row 4 (points 36..45) 0.5 mm further than the rest.
    let misprinted: Vec<Vector2<f64>> = nominal
        .iter()
        .enumerate()
        .map(|(i, p)| p + Vector2::new(0.0, if i / 9 == 4 { 0.5 } else { 0.0 }))
        .collect();
    let calibrated = |printed: &[Vector2<f64>], rng: &mut ChaCha8Rng| {
        calibrate(
            &nominal,
            &projected_views(&poses, printed, 0.03, rng),
            (640, 480),
            &CalibrationOptions::default(),
        )
        .unwrap()
    };
    // The residual's length from noise of 0.03 px on each axis.
    let noise_px = 0.03 * 2f64.sqrt();
    let named = |c: &Calibration| c.warnings.iter().any(|w| w.contains("every view shares"));
    let figures = |what: &str,
                   c: &Calibration,
                   p: &oscilens_core::calib::residual_pattern::ResidualPattern| {
        println!(
            "{what}: fx {:+.3} % ± {:.3} %, RMS {:.4} px; shared {:.4} px (from noise {:.4}), scatter {:.4} px; largest {:.3} mm at point {}",
            100.0 * (c.intrinsics.fx / camera().fx - 1.0),
            100.0 * c.std.fx / camera().fx,
            c.rms_px,
            p.shared_rms_px,
            p.shared_from_noise_px,
            p.scatter_rms_px,
            p.largest_mm,
            p.largest_point
        )
    };

    let fine = calibrated(&nominal, &mut rng);
    let p = fine.residual_pattern.clone().unwrap();
    figures("true board", &fine, &p);
    assert!(!named(&fine), "{:?}", fine.warnings);
    assert!(p.shared_rms_px < 2.0 * p.shared_from_noise_px, "{p:?}");
    assert!((p.scatter_rms_px / noise_px - 1.0).abs() < 0.2, "{p:?}");

    let bad = calibrated(&misprinted, &mut rng);
    let p = bad.residual_pattern.clone().unwrap();
    figures("misprinted board", &bad, &p);
    assert!(named(&bad), "{:?}", bad.warnings);
    assert!(p.shared_rms_px > 3.0 * p.scatter_rms_px, "{p:?}");
    assert_eq!(p.largest_point / 9, 4, "{p:?}");
    // The fit takes up the part of the misprint a pose or the intrinsics can explain.
    // The poses take up a little of it in each view its own way: the scatter grows.
    assert!((0.3..0.55).contains(&p.largest_mm), "{p:?}");
    assert!(p.scatter_rms_px < 1.5 * noise_px, "{p:?}");
    // The shared part as each view images it (what the Calibration tab draws) leaves
    // the scatter.
    let ids: Vec<usize> = (0..nominal.len()).collect();
    let (mut left, mut n) = (0.0, 0);
    for (pose, residuals) in bad.poses.iter().zip(&bad.residuals) {
        for (e, s) in residuals
            .iter()
            .zip(p.in_view(&bad.intrinsics, pose, &nominal, &ids))
        {
            left += (e - s.unwrap()).norm_squared();
            n += 1;
        }
    }
    let left = (left / n as f64).sqrt();
    assert!(
        (left / p.scatter_rms_px - 1.0).abs() < 0.05,
        "{left} against {p:?}"
    );
}
