//! ChArUco boards on rendered views with known truth: the markers decoded, every
//! corner whose two markers are seen found where its true image is, views cut by the
//! image's edge giving the corners they show, and the camera calibrated back.

use nalgebra::Vector2;
use oscilens_core::calib::aruco::{Dictionary, detect_markers};
use oscilens_core::calib::charuco::{CharucoBoard, detect_charuco};
use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize, CharucoMarkers};
use oscilens_core::synth::boards::{
    BoardRenderOptions, BoardRenderer, BoardTarget, default_camera,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 5 × 7-square board of 30 mm squares and 22 mm DICT_4X4_50 markers.
fn board() -> Board {
    Board {
        kind: BoardKind::Charuco(CharucoMarkers {
            dictionary: Dictionary::named("DICT_4X4_50").unwrap(),
            marker_mm: 22.0,
            legacy: false,
        }),
        size: BoardSize { cols: 4, rows: 6 },
        square_mm: 30.0,
    }
}

fn renderer(board: &Board) -> BoardRenderer {
    let target = BoardTarget::of(board);
    BoardRenderer::new(
        default_camera().intrinsics(),
        (640, 480),
        target,
        BoardRenderOptions::default(),
    )
    .unwrap()
}

/// Views of `board` tilted up to `tilt_deg`, each with its markers' ids, its found
/// corners and the true images of all corners.
type View = (Vec<usize>, Vec<(usize, Vector2<f64>)>, Vec<Vector2<f64>>);

fn views(board: &Board, count: usize, tilt_deg: f64, seed: u64) -> Vec<View> {
    let charuco = CharucoBoard::of(board).unwrap();
    let renderer = renderer(board);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    renderer
        .random_poses(count, tilt_deg, &mut rng)
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let img = renderer.render(pose, seed * 100 + i as u64);
            let ids = detect_markers(&img.view(), &charuco.dictionary)
                .iter()
                .map(|m| m.id)
                .collect();
            (
                ids,
                detect_charuco(&img.view(), &charuco),
                renderer.corners(pose),
            )
        })
        .collect()
}

/// RMS and worst distance (px) of found corners to their true images.
fn errors(views: &[View]) -> (f64, f64, usize) {
    let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
    for (_, found, truth) in views {
        for (k, p) in found {
            let e = (p - truth[*k]).norm();
            sq += e * e;
            n += 1;
            worst = worst.max(e);
        }
    }
    ((sq / n as f64).sqrt(), worst, n)
}

#[test]
fn rendered_charuco_boards_give_their_corners_where_the_truth_is() {
    let board = board();
    // Up to 40°: every marker read, every corner found.
    let upright = views(&board, 8, 40.0, 3);
    for (i, (ids, found, _)) in upright.iter().enumerate() {
        assert_eq!(ids, &(0..17).collect::<Vec<_>>(), "view {i}");
        assert_eq!(found.len(), 24, "view {i}");
    }
    // Up to 60°: the corners found where they are, none elsewhere.
    let tilted = views(&board, 12, 60.0, 4);
    let found: usize = tilted.iter().map(|v| v.1.len()).sum();
    let (rms, worst, n) = errors(&upright.into_iter().chain(tilted).collect::<Vec<_>>());
    println!(
        "corners: RMS {rms:.4} px, worst {worst:.4} px over {n}; {found} of 288 in the views to 60°"
    );
    assert!(rms < 0.03 && worst < 0.15, "RMS {rms} px, worst {worst} px");
    assert!(found >= 200, "{found} of 288 corners");
}

#[test]
fn a_charuco_board_cut_by_the_image_edge_gives_the_corners_it_shows() {
    let board = board();
    let charuco = CharucoBoard::of(&board).unwrap();
    let renderer = renderer(&board);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let pose = renderer.random_poses(1, 20.0, &mut rng)[0];
    let mut img = renderer.render(&pose, 1);
    let truth = renderer.corners(&pose);
    // The image's left half blanked to the background.
    for y in 0..480 {
        for x in 0..320 {
            img.set(x, y, 100.0);
        }
    }
    let found = detect_charuco(&img.view(), &charuco);
    // Every corner given is right of the cut, where it is; some are given.
    assert!(found.len() >= 6, "{} corners", found.len());
    assert!(found.len() < 24);
    for (k, p) in &found {
        assert!(
            p.x > 320.0 && (p - truth[*k]).norm() < 0.1,
            "corner {k}: {p:?} vs {:?}",
            truth[*k]
        );
    }
    // A corner is given only where both of its markers are right of the cut.
    let seen = truth.iter().filter(|t| t.x > 340.0).count();
    assert!(
        found.len() <= seen,
        "{} found, {seen} right of the cut",
        found.len()
    );
}

#[test]
fn opencvs_layouts_place_the_markers_and_name_the_dictionaries() {
    let dict = Dictionary::named("4x4_50").unwrap();
    assert_eq!(dict.name(), "DICT_4X4_50");
    assert!(Dictionary::named("DICT_4X4_51").is_err());
    // OpenCV 4.6+: the top-left square black, marker 0 in square (1, 0).
    let board = CharucoBoard::new((5, 4), 40.0, 30.0, dict, false).unwrap();
    assert_eq!(board.marker_squares()[..3], [(1, 0), (3, 0), (0, 1)]);
    assert_eq!(board.marker_count(), 10);
    // OpenCV's marker 0 corners (0.045, 0.005) … in its frame, one square up-left.
    let c = board.marker_corners_mm(0).unwrap();
    assert!((c[0] - Vector2::new(45.0 - 40.0, 5.0 - 40.0)).norm() < 1e-9);
    assert!((c[2] - Vector2::new(75.0 - 40.0, 35.0 - 40.0)).norm() < 1e-9);
    // The legacy layout of an even row count: marker 0 in the top-left square.
    let legacy = CharucoBoard::new((5, 4), 40.0, 30.0, dict, true).unwrap();
    assert_eq!(legacy.marker_squares()[0], (0, 0));
    // … and of an odd row count as today's.
    let odd = CharucoBoard::new((5, 5), 40.0, 30.0, dict, true).unwrap();
    assert_eq!(odd.marker_squares()[0], (1, 0));
    // Too many markers for the dictionary, or a marker larger than its square.
    assert!(CharucoBoard::new((11, 11), 40.0, 30.0, dict, false).is_err());
    assert!(CharucoBoard::new((5, 4), 40.0, 40.0, dict, false).is_err());
}

#[test]
fn partial_charuco_views_calibrate_back_to_their_camera() {
    use oscilens_core::calib::calibrate::{BoardView, CalibrationOptions, calibrate};
    let board = board();
    let charuco = CharucoBoard::of(&board).unwrap();
    let renderer = renderer(&board);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let poses = renderer.random_poses(12, 50.0, &mut rng);
    let mut partial = 0;
    let views: Vec<BoardView> = poses
        .iter()
        .enumerate()
        .filter_map(|(i, pose)| {
            let mut img = renderer.render(pose, 500 + i as u64);
            // Every other view loses its left or right third to the background.
            if i % 2 == 1 {
                let xs = if i % 4 == 1 { 0..213 } else { 427..640 };
                for y in 0..480 {
                    for x in xs.clone() {
                        img.set(x, y, 100.0);
                    }
                }
            }
            let found = detect_charuco(&img.view(), &charuco);
            partial += usize::from(found.len() < 24);
            (found.len() >= 6).then(|| BoardView {
                name: format!("view {i}"),
                image_px: found.iter().map(|f| f.1).collect(),
                points: Some(found.iter().map(|f| f.0).collect()),
            })
        })
        .collect();
    assert!(
        views.len() >= 10 && partial >= 5,
        "{} views, {partial} partial",
        views.len()
    );
    let c = calibrate(
        &board.points_mm(),
        &views,
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let (k, truth) = (c.intrinsics, default_camera().intrinsics());
    println!(
        "{} views ({partial} partial): fx {:+.4} %, fy {:+.4} %, cx {:+.3} px, cy {:+.3} px, RMS {:.4} px",
        views.len(),
        100.0 * (k.fx / truth.fx - 1.0),
        100.0 * (k.fy / truth.fy - 1.0),
        k.cx - truth.cx,
        k.cy - truth.cy,
        c.rms_px
    );
    assert!((k.fx / truth.fx - 1.0).abs() < 5e-4 && (k.fy / truth.fy - 1.0).abs() < 5e-4);
    assert!((k.cx - truth.cx).abs() < 0.3 && (k.cy - truth.cy).abs() < 0.3);
    assert!(c.rms_px < 0.05, "RMS {} px", c.rms_px);
    // A partial view's residuals are its own points'.
    assert_eq!(c.residuals[1].len(), views[1].image_px.len());
    assert!(
        c.warnings.iter().all(|w| !w.contains("reprojection")),
        "{:?}",
        c.warnings
    );
    // A corner 2 px off its place is named (the fit takes 0.4 px of it; its neighbours
    // pulled by up to 0.32 px are not).
    let mut moved = views.clone();
    moved[2].image_px[3].x += 2.0;
    let id = moved[2].points.as_ref().unwrap()[3];
    let e = calibrate(
        &board.points_mm(),
        &moved,
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap();
    assert!(
        e.warnings
            .iter()
            .any(|w| w.starts_with(&format!("view 2: point {id} 1.6"))),
        "{:?}",
        e.warnings
    );
    // A point off the board, or given twice, is refused by name.
    let mut bad = views.clone();
    bad[0].points.as_mut().unwrap()[0] = 24;
    let e = calibrate(
        &board.points_mm(),
        &bad,
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("view 0: point 24 of a board of 24"),
        "{e}"
    );
    let mut twice = views.clone();
    let p = twice[0].points.as_mut().unwrap();
    p[1] = p[0];
    let e = calibrate(
        &board.points_mm(),
        &twice,
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("given twice"), "{e}");
}

/// The right camera of the pair: 80 mm to the left camera's right, turned 3° inwards.
fn right_from_left() -> oscilens_core::camera::Pose {
    oscilens_core::camera::Pose {
        rotation: nalgebra::Rotation3::from_euler_angles(0.002, -0.05, 0.004),
        translation: nalgebra::Vector3::new(-80.0, 1.2, 0.5),
    }
}

#[test]
fn partial_charuco_pairs_calibrate_a_stereo_rig_through_the_image_files() {
    use oscilens_core::calib::stereo::StereoOptions;
    use oscilens_core::imgproc::{BitDepth, write_png};
    use oscilens_core::pipeline::calibration::calibrate_stereo_images;
    let board = board();
    let renderer = renderer(&board);
    let rel = right_from_left();
    let dir = std::env::temp_dir().join(format!("oscilens-charuco-pairs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for (i, pose) in renderer.random_poses(10, 45.0, &mut rng).iter().enumerate() {
        let pose_r = oscilens_core::camera::Pose {
            rotation: rel.rotation * pose.rotation,
            translation: rel.rotation * pose.translation + rel.translation,
        };
        let mut l = renderer.render(pose, 900 + i as u64);
        let mut r = renderer.render(&pose_r, 950 + i as u64);
        // Every other pair: the left image loses the board's left 30 %, the right image
        // its top 30 %; the pair shares the rest.
        if i % 2 == 1 {
            let cut = |corners: Vec<Vector2<f64>>, axis: usize| {
                let (lo, hi) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
                    (a.min(p[axis]), b.max(p[axis]))
                });
                lo + 0.3 * (hi - lo)
            };
            let (x_cut, y_cut) = (
                cut(renderer.corners(pose), 0),
                cut(renderer.corners(&pose_r), 1),
            );
            for y in 0..480 {
                for x in 0..640 {
                    if (x as f64) < x_cut {
                        l.set(x, y, 100.0);
                    }
                    if (y as f64) < y_cut {
                        r.set(x, y, 100.0);
                    }
                }
            }
        }
        for (img, side, list) in [(&l, "l", &mut left), (&r, "r", &mut right)] {
            let path = dir.join(format!("{side}_{i:02}.png"));
            write_png(&path, img, BitDepth::Eight).unwrap();
            list.push(path);
        }
    }
    let options = StereoOptions::default();
    let out = dir.join("stereo.json");
    let (stereo, file) = calibrate_stereo_images(
        &left,
        &right,
        &board,
        &options,
        Some(&out),
        &oscilens_core::progress::Silent,
    )
    .unwrap();
    let partial = file
        .left
        .views
        .iter()
        .filter(|v| v.corner_ids.as_ref().is_some_and(|ids| ids.len() < 24))
        .count();
    let t_error = (stereo.translation - rel.translation).norm();
    let r_error = (stereo.rotation * rel.rotation.inverse())
        .angle()
        .to_degrees();
    println!(
        "{} pairs ({partial} left views partial): T off by {t_error:.3} mm, R by {r_error:.4}°, RMS {:.4} px; warnings {:?}",
        file.pairs, stereo.rms_px, file.warnings
    );
    assert!(partial >= 4, "{partial} partial left views");
    assert_eq!(file.pairs, 10, "every pair used: {:?}", file.warnings);
    assert!(
        t_error < 0.5 && r_error < 0.05,
        "T {t_error} mm, R {r_error}°"
    );
    assert!(stereo.rms_px < 0.05, "RMS {} px", stereo.rms_px);
    // Each camera calibrated alone from its views, the partial ones included.
    let truth = default_camera().intrinsics();
    for k in [&file.left.camera, &file.right.camera] {
        println!(
            "fx {:+.4} %, cx {:+.3} px, cy {:+.3} px",
            100.0 * (k.fx / truth.fx - 1.0),
            k.cx - truth.cx,
            k.cy - truth.cy
        );
        assert!((k.fx / truth.fx - 1.0).abs() < 5e-4, "fx {}", k.fx);
        assert!((k.cx - truth.cx).abs() < 0.3 && (k.cy - truth.cy).abs() < 0.3);
    }
    // The files say which points each partial view shows.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("corner_ids"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_large_image_is_searched_at_half_its_size_and_its_corners_found_at_full() {
    let board = board();
    let charuco = CharucoBoard::of(&board).unwrap();
    let camera = oscilens_core::camera::Intrinsics {
        fx: 1500.0,
        fy: 1500.0,
        cx: 800.0,
        cy: 600.0,
        skew: 0.0,
        dist: [-0.1, 0.02, 0.0, 0.0, 0.0],
    };
    let options = BoardRenderOptions {
        supersampling: 4,
        ..BoardRenderOptions::default()
    };
    let renderer =
        BoardRenderer::new(camera, (1600, 1200), BoardTarget::of(&board), options).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let pose = renderer.random_poses(1, 40.0, &mut rng)[0];
    let img = renderer.render(&pose, 3);
    let truth = renderer.corners(&pose);
    let found = detect_charuco(&img.view(), &charuco);
    assert_eq!(found.len(), 24);
    let worst = found
        .iter()
        .map(|(k, p)| (p - truth[*k]).norm())
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "worst corner {worst} px from its truth");
}

#[test]
fn blurred_noisy_unevenly_lit_charuco_views_give_their_corners() {
    let board = board();
    let charuco = CharucoBoard::of(&board).unwrap();
    let options = BoardRenderOptions {
        blur_px: 1.5,
        noise: 6.0,
        gradient: 0.4,
        ..BoardRenderOptions::default()
    };
    let renderer = BoardRenderer::new(
        default_camera().intrinsics(),
        (640, 480),
        BoardTarget::of(&board),
        options,
    )
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
    for (i, pose) in renderer.random_poses(8, 45.0, &mut rng).iter().enumerate() {
        let img = renderer.render(pose, 300 + i as u64);
        let truth = renderer.corners(pose);
        for (k, p) in detect_charuco(&img.view(), &charuco) {
            let e = (p - truth[k]).norm();
            sq += e * e;
            n += 1;
            worst = worst.max(e);
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("blurred ChArUco: {n} of 192 corners, RMS {rms:.4} px, worst {worst:.3} px");
    assert!(n >= 170, "{n} of 192 corners");
    assert!(rms < 0.08 && worst < 0.3, "RMS {rms} px, worst {worst} px");
}
