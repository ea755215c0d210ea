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

/// The camera rendering a 9 × 6 circle grid of 20 mm pitch.
fn renderer() -> BoardRenderer {
    let target = BoardTarget {
        kind: BoardKind::Circles,
        size: SIZE,
        square_mm: 20.0,
        margin_squares: 0.6,
    };
    BoardRenderer::new(camera(), (640, 480), target, BoardRenderOptions::default()).unwrap()
}

/// One view's detected dots and the true images of the dots' centres (px).
type DetectedAndTrue = (Vec<Vector2<f64>>, Vec<Vector2<f64>>);

/// Views at random poses tilted up to `tilt_deg`, their detected dots and the true
/// images of the dots' centres, the truth turned by a half turn where the grid's
/// symmetry took the other labelling.
fn views(count: usize, tilt_deg: f64, seed: u64) -> Vec<DetectedAndTrue> {
    let renderer = renderer();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses(count, tilt_deg, &mut rng);
    assert_eq!(poses.len(), count);
    poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let img = renderer.render(pose, seed * 100 + i as u64);
            let truth = renderer.corners(pose);
            let found = detect_circle_grid(&img.view(), SIZE)
                .unwrap_or_else(|| panic!("view {i}: no circle grid"));
            let n = truth.len();
            let turned = (found[0] - truth[n - 1]).norm() < (found[0] - truth[0]).norm();
            let truth = if turned {
                truth.into_iter().rev().collect()
            } else {
                truth
            };
            (found, truth)
        })
        .collect()
}

#[test]
fn rendered_circle_grids_are_found_in_order_and_calibrate_back_to_their_camera() {
    let views = views(12, 60.0, 5);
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
        .map(|(i, (found, _))| BoardView {
            name: format!("view {i}"),
            image_px: found.clone(),
        })
        .collect();
    let board = Board {
        kind: BoardKind::Circles,
        size: SIZE,
        square_mm: 20.0,
    };
    assert_eq!(board.points_mm(), board_points(9, 6, 20.0));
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
fn a_grid_cut_by_the_image_edge_or_of_another_size_is_not_taken_for_the_grid() {
    let renderer = renderer();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let pose = renderer.random_poses(1, 20.0, &mut rng)[0];
    let img = renderer.render(&pose, 1);
    assert!(detect_circle_grid(&img.view(), SIZE).is_some());
    assert!(detect_circle_grid(&img.view(), BoardSize { cols: 10, rows: 6 }).is_none());
    // The left third of the image blanked to white: part of the grid is out of view.
    let mut cut = img.clone();
    for y in 0..480 {
        for x in 0..640 / 3 {
            cut.set(x, y, 215.0);
        }
    }
    assert!(detect_circle_grid(&cut.view(), SIZE).is_none());
}
