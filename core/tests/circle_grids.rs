//! Circle grids on rendered views with known truth: every dot found where the image of
//! its centre is (up to the ellipse-centre bias of a tilted circle), in the board's
//! order, and the camera calibrated back from them.

use nalgebra::Vector2;
use oscilens_core::calib::calibrate::{BoardView, CalibrationOptions, board_points, calibrate};
use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
use oscilens_core::calib::circles::detect_circle_grid;
use oscilens_core::camera::Intrinsics;
use oscilens_core::synth::boards::{
    BoardRenderOptions, BoardRenderer, BoardTarget, default_camera,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// `synth boards`' camera: 640 × 480 px, barrel distortion.
fn camera() -> Intrinsics {
    default_camera().intrinsics()
}

const SIZE: BoardSize = BoardSize { cols: 9, rows: 6 };

/// A 9 × 6 symmetric circle grid of 20 mm pitch.
const SYMMETRIC: Board = Board {
    kind: BoardKind::Circles,
    size: SIZE,
    square_mm: 20.0,
};

/// OpenCV's asymmetric 4 × 11 grid (its sample's pattern) of 15 mm pitch.
const ASYMMETRIC: Board = Board {
    kind: BoardKind::AsymmetricCircles,
    size: BoardSize { cols: 4, rows: 11 },
    square_mm: 15.0,
};

/// The camera rendering `board`.
fn renderer(board: &Board) -> BoardRenderer {
    let target = BoardTarget::of(board);
    BoardRenderer::new(camera(), (640, 480), target, BoardRenderOptions::default()).unwrap()
}

/// One view's detected dots and the true images of the dots' centres (px).
type DetectedAndTrue = (Vec<Vector2<f64>>, Vec<Vector2<f64>>);

/// Views of `board` at random poses tilted up to `tilt_deg`, their detected dots and
/// the true images of the dots' centres, the truth relabelled where the grid's
/// symmetry took another labelling (the one whose dot 0 is nearest the truth's).
fn views(board: &Board, count: usize, tilt_deg: f64, seed: u64) -> Vec<DetectedAndTrue> {
    let renderer = renderer(board);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses(count, tilt_deg, &mut rng);
    assert_eq!(poses.len(), count);
    poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let img = renderer.render(pose, seed * 100 + i as u64);
            let truth = renderer.corners(pose);
            let found = detect_circle_grid(&img.view(), board)
                .unwrap_or_else(|| panic!("view {i}: no circle grid"));
            let labelling = board
                .labellings()
                .into_iter()
                .min_by(|a, b| {
                    let d = |l: &Vec<usize>| (found[0] - truth[l[0]]).norm();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let truth = labelling.iter().map(|&k| truth[k]).collect();
            (found, truth)
        })
        .collect()
}

/// Detects `board` in 12 views tilted to 60°, checks the centres against the truth
/// and calibrates: focal lengths within 0.05 %, the principal point within 0.3 px,
/// the RMS at the noise level.
fn found_in_order_and_calibrated_back(board: &Board, seed: u64) {
    let views = views(board, 12, 60.0, seed);
    let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
    for (v, (found, truth)) in views.iter().enumerate() {
        for (k, (p, t)) in found.iter().zip(truth).enumerate() {
            let e = (p - t).norm();
            if e > 0.3 {
                println!(
                    "view {v} dot {k}: ({:.2}, {:.2}) vs ({:.2}, {:.2}): {e:.3} px",
                    p.x, p.y, t.x, t.y
                );
            }
            sq += e * e;
            n += 1;
            worst = worst.max(e);
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("circle centres: RMS {rms:.4} px, worst {worst:.4} px over {n} dots");
    // Centres within the ellipse-centre bias of views tilted to 60°, in order.
    assert!(
        rms < 0.1 && worst < 0.3,
        "RMS {rms:.4} px, worst {worst:.4} px"
    );
    let board_views: Vec<BoardView> = views
        .iter()
        .enumerate()
        .map(|(i, (found, _))| BoardView::complete(format!("view {i}"), found.clone()))
        .collect();
    let c = calibrate(
        &board.points_mm(),
        &board_views,
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let k = c.intrinsics;
    let truth = camera();
    println!(
        "calibrated: fx {:.3} ({:+.4} %), fy {:.3}, cx {:.3} ({:+.3} px), cy {:.3} ({:+.3} px), RMS {:.4} px",
        k.fx,
        100.0 * (k.fx / truth.fx - 1.0),
        k.fy,
        k.cx,
        k.cx - truth.cx,
        k.cy,
        k.cy - truth.cy,
        c.rms_px
    );
    assert!((k.fx / truth.fx - 1.0).abs() < 5e-4, "fx {}", k.fx);
    assert!((k.fy / truth.fy - 1.0).abs() < 5e-4, "fy {}", k.fy);
    assert!((k.cx - truth.cx).abs() < 0.3 && (k.cy - truth.cy).abs() < 0.3);
    // At the noise level: 2 grey levels on a 180-level edge.
    assert!(c.rms_px < 0.05, "RMS {} px", c.rms_px);
}

#[test]
fn rendered_circle_grids_are_found_in_order_and_calibrate_back_to_their_camera() {
    assert_eq!(SYMMETRIC.points_mm(), board_points(9, 6, 20.0));
    found_in_order_and_calibrated_back(&SYMMETRIC, 5);
}

#[test]
fn rendered_asymmetric_grids_are_found_in_order_and_calibrate_back_to_their_camera() {
    // OpenCV's object points: (2c + r mod 2, r) × the pitch.
    let points = ASYMMETRIC.points_mm();
    assert_eq!(points[5], Vector2::new(45.0, 15.0));
    assert_eq!(points[43], Vector2::new(90.0, 150.0));
    // An odd row count: one labelling, no warning.
    assert_eq!(ASYMMETRIC.labellings().len(), 1);
    assert!(ASYMMETRIC.symmetry_warning().is_none());
    found_in_order_and_calibrated_back(&ASYMMETRIC, 6);
}

#[test]
fn an_asymmetric_grid_of_an_even_row_count_is_found_in_both_of_its_labellings() {
    let even = Board {
        size: BoardSize { cols: 4, rows: 10 },
        ..ASYMMETRIC
    };
    assert_eq!(even.labellings().len(), 2);
    assert!(even.symmetry_warning().unwrap().contains("half turn"));
    let views = views(&even, 6, 45.0, 9);
    for (found, truth) in &views {
        let worst = found
            .iter()
            .zip(truth)
            .map(|(p, t)| (p - t).norm())
            .fold(0.0, f64::max);
        assert!(worst < 0.3, "{worst} px");
    }
}

#[test]
fn a_grid_cut_by_the_image_edge_or_of_another_size_is_not_taken_for_the_grid() {
    let renderer = renderer(&SYMMETRIC);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let pose = renderer.random_poses(1, 20.0, &mut rng)[0];
    let img = renderer.render(&pose, 1);
    assert!(detect_circle_grid(&img.view(), &SYMMETRIC).is_some());
    assert!(
        detect_circle_grid(
            &img.view(),
            &Board {
                size: BoardSize { cols: 10, rows: 6 },
                ..SYMMETRIC
            }
        )
        .is_none()
    );
    // The left third of the image blanked to white: part of the grid is out of view.
    let mut cut = img.clone();
    for y in 0..480 {
        for x in 0..640 / 3 {
            cut.set(x, y, 215.0);
        }
    }
    assert!(detect_circle_grid(&cut.view(), &SYMMETRIC).is_none());
}
