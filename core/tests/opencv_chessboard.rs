//! Chessboard detection and calibration on OpenCV's stereo sample images
//! (../shared/data/opencv_stereo_chessboard), against OpenCV's own figures there:
//! `findChessboardCornersSB` + `calibrateCamera` (5 coefficients, 13 views) reach
//! RMS 0.235 px (left) and 0.236 px (right), f ≈ 532.3 px, principal point
//! ≈ (342.4, 233.2) px on the left.

use std::path::PathBuf;

use oscilens_core::calib::calibrate::{
    BoardView, Calibration, CalibrationOptions, board_points, calibrate,
};
use oscilens_core::calib::chessboard::{BoardSize, ChessboardOptions, detect_chessboard};
use oscilens_core::imgproc::read_image;

fn data() -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("opencv_stereo_chessboard")
}

/// The sample's views (there is no pair 10).
const VIEWS: [usize; 13] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14];

fn size() -> BoardSize {
    "9x6".parse().unwrap()
}

/// Every view of one camera, detected.
fn views(side: &str) -> Vec<BoardView> {
    VIEWS
        .iter()
        .map(|v| {
            let name = format!("{side}{v:02}.jpg");
            let (img, _) = read_image(&data().join(&name)).unwrap();
            let board = detect_chessboard(&img.view(), size(), &ChessboardOptions::default())
                .unwrap_or_else(|| panic!("{name}: no board found"));
            assert_eq!(board.corners.len(), 54, "{name}");
            BoardView {
                name,
                image_px: board.corners,
            }
        })
        .collect()
}

fn calibrated(side: &str) -> Calibration {
    let board = board_points(size().cols, size().rows, 25.0);
    let c = calibrate(
        &board,
        &views(side),
        (640, 480),
        &CalibrationOptions::default(),
    )
    .unwrap();
    let k = &c.intrinsics;
    println!(
        "{side}: RMS {:.4} px; fx {:.2} ± {:.2}, fy {:.2} ± {:.2}, c ({:.2} ± {:.2}, {:.2} ± {:.2}); dist {:.4?}",
        c.rms_px, k.fx, c.std.fx, k.fy, c.std.fy, k.cx, c.std.cx, k.cy, c.std.cy, k.dist
    );
    println!(
        "  warnings {:?}, outlier views {:?}",
        c.warnings, c.outlier_views
    );
    c
}

#[test]
fn the_left_camera_calibrates_at_least_as_well_as_opencv_sb() {
    let c = calibrated("left");
    assert!(c.rms_px <= 0.24, "RMS {:.4} px", c.rms_px);
    let k = &c.intrinsics;
    for f in [k.fx, k.fy] {
        assert!((f / 532.3 - 1.0).abs() <= 0.005, "focal length {f:.2} px");
    }
    let off = ((k.cx - 342.4).powi(2) + (k.cy - 233.2).powi(2)).sqrt();
    assert!(off <= 2.0, "principal point ({:.2}, {:.2})", k.cx, k.cy);
    assert!(c.outlier_views.is_empty());
}

#[test]
fn the_right_camera_calibrates_at_least_as_well_as_opencv_sb() {
    let c = calibrated("right");
    assert!(c.rms_px <= 0.24, "RMS {:.4} px", c.rms_px);
}
