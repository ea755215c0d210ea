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
            BoardView::complete(name, board.corners)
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

#[test]
fn the_pair_calibrates_to_opencvs_baseline_and_rectifies_rows() {
    use oscilens_core::calib::chessboard::Board;
    use oscilens_core::calib::stereo::{StereoOptions, StereoPair, calibrate_stereo};
    let (left, right) = (calibrated("left"), calibrated("right"));
    let corners = |side| -> Vec<_> { views(side).into_iter().map(|v| v.image_px).collect() };
    let (l, r) = (corners("left"), corners("right"));
    let board = Board {
        kind: Default::default(),
        size: size(),
        square_mm: 25.0,
    };
    let pairs: Vec<StereoPair> = l
        .iter()
        .zip(&r)
        .enumerate()
        .map(|(i, (a, b))| StereoPair::complete(format!("pair {i}"), a.clone(), b.clone()))
        .collect();
    let s = calibrate_stereo(
        &board,
        &pairs,
        (left.intrinsics, right.intrinsics),
        (640, 480),
        &StereoOptions::default(),
    )
    .unwrap();
    println!(
        "stereo: RMS {:.4} px, baseline {:.3} ± {:.3} mm, T {:.3?} mm, angle {:.3}° ± {:.3}°",
        s.rms_px,
        s.baseline_mm.0,
        s.baseline_mm.1,
        s.translation,
        s.angle_rad.0.to_degrees(),
        s.angle_rad.1.to_degrees()
    );
    assert!(s.rms_px <= 0.27, "RMS {:.4} px", s.rms_px);
    assert!(
        (s.baseline_mm.0 - 82.9).abs() <= 0.5,
        "baseline {:.3} mm",
        s.baseline_mm.0
    );
    // Rectified, the two images of a corner lie on the same row.
    let rect = &s.rectification;
    let mut worst: f64 = 0.0;
    for (lv, rv) in l.iter().zip(&r) {
        for (a, b) in lv.iter().zip(rv) {
            let pa = rect
                .left_px(s.left.normalised_from_pixel(*a).unwrap())
                .unwrap();
            let pb = rect
                .right_px(s.right.normalised_from_pixel(*b).unwrap())
                .unwrap();
            worst = worst.max((pa.y - pb.y).abs());
        }
    }
    println!(
        "rectified: f {:.2} px, c {:.2?}, tx {:.3} mm; worst row difference {worst:.3} px",
        rect.f_px, rect.c_px, rect.tx_mm
    );
    assert!(worst < 1.0, "rows differ by {worst:.3} px");
    assert!((rect.tx_mm.abs() - s.baseline_mm.0).abs() < 1e-9);
    // Refining the intrinsics with the pair: the baseline's σ then carries theirs.
    assert!(s.left_out.is_empty() && s.relabelled.is_empty());
    let joint = calibrate_stereo(
        &board,
        &pairs,
        (left.intrinsics, right.intrinsics),
        (640, 480),
        &StereoOptions {
            joint: true,
            ..StereoOptions::default()
        },
    )
    .unwrap();
    println!(
        "joint: RMS {:.4} px, baseline {:.3} ± {:.3} mm",
        joint.rms_px, joint.baseline_mm.0, joint.baseline_mm.1
    );
    assert!(joint.rms_px <= s.rms_px + 1e-9);
    assert!(joint.baseline_mm.1 > s.baseline_mm.1);
}

#[test]
fn opencvs_own_calibration_files_are_read() {
    use oscilens_core::calib::opencv_files::{Node, intrinsics, read};
    let path = data().join("left_intrinsics.yml");
    let s = read(&path).unwrap();
    assert_eq!(s["image_width"], Node::Number(640.0));
    let k = intrinsics(&s, "camera_matrix", "distortion_coefficients", &path).unwrap();
    assert!((k.fx - 535.915_733_961_632).abs() < 1e-9 && (k.cy - 235.570_829_097_882).abs() < 1e-9);
    assert!((k.dist[4] - 0.23839153080878486).abs() < 1e-12);
    let path = data().join("intrinsics.yml");
    let s = read(&path).unwrap();
    let k2 = intrinsics(&s, "M2", "D2", &path).unwrap();
    assert!((k2.cx - 334.55744527912015).abs() < 1e-9);
    assert_eq!(k2.dist[2..], [0.0; 3]);
}

/// The sample's board is not where its nominal geometry puts it: both cameras, each
/// calibrated alone through its own lens, find the same displacement of each corner on
/// the board (a lens's error would sit at different places of two images), and the
/// calibration says so.
#[test]
fn both_cameras_find_the_same_misprint_of_the_samples_board() {
    let (left, right) = (calibrated("left"), calibrated("right"));
    let (l, r) = (
        left.residual_pattern.as_ref().unwrap(),
        right.residual_pattern.as_ref().unwrap(),
    );
    let pairs: Vec<_> = l
        .shift_mm
        .iter()
        .zip(&r.shift_mm)
        .map(|(a, b)| (a.unwrap(), b.unwrap()))
        .collect();
    type Pair = (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>);
    let norm =
        |f: &dyn Fn(&Pair) -> f64| (pairs.iter().map(f).sum::<f64>() / pairs.len() as f64).sqrt();
    let (rms_l, rms_r) = (norm(&|p| p.0.norm_squared()), norm(&|p| p.1.norm_squared()));
    let apart = norm(&|p| (p.0 - p.1).norm_squared());
    let correlation = pairs.iter().map(|(a, b)| a.dot(b)).sum::<f64>()
        / pairs
            .iter()
            .map(|(a, _)| a.norm_squared())
            .sum::<f64>()
            .sqrt()
        / pairs
            .iter()
            .map(|(_, b)| b.norm_squared())
            .sum::<f64>()
            .sqrt();
    println!(
        "shared displacement RMS: left {:.1} µm, right {:.1} µm, apart {:.1} µm, correlation {correlation:.3}; \
         largest at points {} and {}",
        1e3 * rms_l,
        1e3 * rms_r,
        1e3 * apart,
        l.largest_point,
        r.largest_point
    );
    for c in [&left, &right] {
        assert!(
            c.warnings.iter().any(|w| w.contains("every view shares")),
            "{:?}",
            c.warnings
        );
    }
    assert!(correlation > 0.8, "correlation {correlation}");
    assert!(apart < 0.6 * rms_l.min(rms_r), "apart {apart} mm");
}
