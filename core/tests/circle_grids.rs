//! Circle grids on rendered views with known truth: every dot found where the image of
//! its centre is (up to the ellipse-centre bias of a tilted circle), in the board's
//! order, and the camera calibrated back from them.

use nalgebra::Vector2;
use oscilens_core::calib::calibrate::{Calibration, CalibrationOptions, board_points};
use oscilens_core::calib::chessboard::ChessboardOptions;
use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
use oscilens_core::calib::circles::{detect_circle_grid, detect_circle_grid_dots};
use oscilens_core::camera::Intrinsics;
use oscilens_core::imgproc::GrayImage;
use oscilens_core::pipeline::calibration::{
    Corners, Detections, Found, calibrate_detections, detect,
};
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

/// One view's detected dots (with their areas) and the true images of the dots'
/// centres (px).
type DetectedAndTrue = (Found, Vec<Vector2<f64>>);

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
            let found = detect(board, &img.view(), &ChessboardOptions::default())
                .unwrap_or_else(|| panic!("view {i}: no circle grid"));
            let labelling = board
                .labellings()
                .into_iter()
                .min_by(|a, b| {
                    let d = |l: &Vec<usize>| (found.px[0] - truth[l[0]]).norm();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let truth = labelling.iter().map(|&k| truth[k]).collect();
            (found, truth)
        })
        .collect()
}

/// Each view's board (None: not found), the views named `view 0`, `view 1`, ….
fn named(found: impl Iterator<Item = Corners>) -> Detections {
    found
        .enumerate()
        .map(|(i, f)| (format!("view {i}").into(), f))
        .collect()
}

/// `board` calibrated from `detections` with the default options.
fn calibrated(detections: &Detections, board: &Board) -> Calibration {
    calibrate_detections(
        (640, 480),
        detections,
        board,
        &[],
        &CalibrationOptions::default(),
    )
    .unwrap()
}

/// [`calibrated`], and the same from the dots' centres as measured (no areas: no
/// perspective correction).
fn calibrated_with_and_without_correction(
    detections: &Detections,
    board: &Board,
) -> (Calibration, Calibration) {
    let plain: Detections = detections
        .iter()
        .map(|(p, f)| {
            let f = f.clone().map(|f| Found {
                dot_areas_px: None,
                ..f
            });
            (p.clone(), f)
        })
        .collect();
    (calibrated(detections, board), calibrated(&plain, board))
}

/// Detects `board` in 12 views tilted to 60°, checks the centres against the truth
/// and calibrates: focal lengths within 0.05 %, the principal point within 0.3 px,
/// the RMS at the noise level.
fn found_in_order_and_calibrated_back(board: &Board, seed: u64) {
    let views = views(board, 12, 60.0, seed);
    let errors = |shifts: Option<&[Vec<Vector2<f64>>]>| {
        let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
        for (v, (found, truth)) in views.iter().enumerate() {
            for (k, (p, t)) in found.px.iter().zip(truth).enumerate() {
                let e = (p + shifts.map_or(Vector2::zeros(), |s| s[v][k]) - t).norm();
                sq += e * e;
                n += 1;
                worst = worst.max(e);
            }
        }
        ((sq / n as f64).sqrt(), worst, n)
    };
    let (rms, worst, n) = errors(None);
    println!("circle centres: RMS {rms:.4} px, worst {worst:.4} px over {n} dots");
    // Centres within the ellipse-centre bias of views tilted to 60°, in order.
    assert!(
        rms < 0.1 && worst < 0.3,
        "RMS {rms:.4} px, worst {worst:.4} px"
    );
    let detections = named(views.iter().map(|(found, _)| Some(found.clone())));
    let (c, c0) = calibrated_with_and_without_correction(&detections, board);
    let correction = c.dot_correction.as_ref().expect("the centres corrected");
    let (fixed, fixed_worst, _) = errors(Some(&correction.shifts_px));
    println!(
        "corrected for perspective (radius {:.3} mm from the areas, true {:.3}): RMS {fixed:.4} px, worst {fixed_worst:.4} px",
        correction.radius_mm,
        board.square_mm * 0.25
    );
    let truth = camera();
    for (name, c) in [("as measured", &c0), ("corrected", &c)] {
        let k = c.intrinsics;
        println!(
            "calibrated, centres {name}: fx {:.3} ({:+.4} %), fy {:.3}, cx {:.3} ({:+.3} px), cy {:.3} ({:+.3} px), RMS {:.4} px",
            k.fx,
            100.0 * (k.fx / truth.fx - 1.0),
            k.fy,
            k.cx,
            k.cx - truth.cx,
            k.cy,
            k.cy - truth.cy,
            c.rms_px
        );
    }
    let k = c.intrinsics;
    assert!((k.fx / truth.fx - 1.0).abs() < 5e-4, "fx {}", k.fx);
    assert!((k.fy / truth.fy - 1.0).abs() < 5e-4, "fy {}", k.fy);
    assert!((k.cx - truth.cx).abs() < 0.3 && (k.cy - truth.cy).abs() < 0.3);
    // At the noise level: 2 grey levels on a 180-level edge.
    assert!(c.rms_px < 0.05, "RMS {} px", c.rms_px);
    assert!(
        fixed < 0.5 * rms,
        "corrected {fixed} px vs {rms} px as measured"
    );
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
            .px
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

/// A dark mark of a dot's size beside the grid that is nearly but not quite an ellipse
/// (a half disc, its area 0.946 of its moments' ellipse; on BoofCV's real photos a
/// piece of the clipboard's edge, 0.915) is not taken for a dot: the grid is found as
/// without it. With the looser test of before (0.85–1.15) it displaced a real dot.
#[test]
fn a_nearly_elliptic_mark_beside_a_circle_grid_is_not_taken_for_a_dot() {
    let renderer = renderer(&SYMMETRIC);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pose = renderer.random_poses(1, 40.0, &mut rng)[0];
    let img = renderer.render(&pose, 3);
    let clean = detect_circle_grid_dots(&img.view(), &SYMMETRIC).expect("the grid");
    let mut areas: Vec<f64> = clean.iter().map(|d| d.area_px).collect();
    areas.sort_by(f64::total_cmp);
    // Of the size of the grid's larger dots (those of the near side).
    let r = (2.0 * 0.9 * areas[areas.len() - 1] / std::f64::consts::PI).sqrt();
    // A white label in the emptiest corner with the half disc on it.
    let corners = [(0.0, 0.0), (639.0, 0.0), (0.0, 479.0), (639.0, 479.0)];
    let far = |c: &(f64, f64)| {
        clean
            .iter()
            .map(|d| (d.centre_px - Vector2::new(c.0, c.1)).norm())
            .fold(f64::MAX, f64::min)
    };
    let corner = corners
        .iter()
        .max_by(|a, b| far(a).total_cmp(&far(b)))
        .unwrap();
    assert!(far(corner) > 5.0 * r, "no room for the mark");
    let centre = Vector2::new(
        corner.0 + if corner.0 > 0.0 { -2.5 * r } else { 2.5 * r },
        corner.1 + if corner.1 > 0.0 { -2.5 * r } else { 2.5 * r },
    );
    let mut marked = img.clone();
    for y in 0..480 {
        for x in 0..640 {
            let d = Vector2::new(x as f64, y as f64) - centre;
            if d.x.abs() < 2.2 * r && d.y.abs() < 2.2 * r {
                let half_disc = d.norm() < r && d.y < 0.0;
                marked.set(x, y, if half_disc { 35.0 } else { 215.0 });
            }
        }
    }
    let found =
        detect_circle_grid_dots(&marked.view(), &SYMMETRIC).expect("the grid, mark beside it");
    for (a, b) in found.iter().zip(&clean) {
        assert!((a.centre_px - b.centre_px).norm() < 0.01);
    }
}

/// The bounds on a calibration from renders: focal lengths within 0.05 % and
/// the principal point within 0.3 px of `synth boards`' camera.
fn assert_near_the_camera(k: &Intrinsics) {
    let truth = camera();
    assert!((k.fx / truth.fx - 1.0).abs() < 5e-4 && (k.fy / truth.fy - 1.0).abs() < 5e-4);
    assert!((k.cx - truth.cx).abs() < 0.3 && (k.cy - truth.cy).abs() < 0.3);
}

/// A stereo-DIC dot plate of 16 × 12 dots, 10 mm apart, its origin marker at dot
/// (4, 3), the x marker 6 places along and the y marker 4 places down (7 and 5 dots
/// from the origin, both counted).
fn plate(white_on_black: bool) -> Board {
    use oscilens_core::calib::board::DonutMarkers;
    Board {
        kind: BoardKind::DonutDots(DonutMarkers {
            origin: (4, 3),
            x_marker: 7,
            y_marker: 5,
            white_on_black,
        }),
        size: BoardSize { cols: 16, rows: 12 },
        square_mm: 10.0,
    }
}

/// Views of a plate larger than the image (1.1–1.5 times its width across), the
/// markers in view, tilted up to `tilt_deg`: per view the plate found (None: not
/// read) and the true images of every dot.
fn plate_views(
    board: &Board,
    count: usize,
    tilt_deg: f64,
    seed: u64,
) -> Vec<(Corners, Vec<Vector2<f64>>)> {
    plate_views_rendered(board, BoardRenderOptions::default(), count, tilt_deg, seed)
}

/// [`plate_views`] rendered with `options`.
fn plate_views_rendered(
    board: &Board,
    options: BoardRenderOptions,
    count: usize,
    tilt_deg: f64,
    seed: u64,
) -> Vec<(Corners, Vec<Vector2<f64>>)> {
    plate_views_edited(board, options, count, tilt_deg, seed, |_, img, _| img)
}

/// [`plate_views_rendered`], each view's image and true dot images changed by `edit`
/// (given the view's index) before the plate is looked for.
fn plate_views_edited(
    board: &Board,
    options: BoardRenderOptions,
    count: usize,
    tilt_deg: f64,
    seed: u64,
    edit: impl Fn(usize, GrayImage, &mut [Vector2<f64>]) -> GrayImage,
) -> Vec<(Corners, Vec<Vector2<f64>>)> {
    let renderer =
        BoardRenderer::new(camera(), (640, 480), BoardTarget::of(board), options).unwrap();
    let BoardKind::DonutDots(m) = board.kind else {
        unreachable!()
    };
    // The markers with a dot's margin around them stay in view.
    let (c, r) = (m.origin.0 as f64, m.origin.1 as f64);
    let (x, y) = m.steps();
    let p = board.square_mm;
    let keep = [
        Vector2::new(c - 1.0, r - 1.0) * p,
        Vector2::new(c + x as f64 + 1.0, r - 1.0) * p,
        Vector2::new(c - 1.0, r + y as f64 + 1.0) * p,
        Vector2::new(c + x as f64 + 1.0, r + y as f64 + 1.0) * p,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses_showing(count, tilt_deg, 1.1..1.5, &keep, &mut rng);
    assert_eq!(poses.len(), count);
    poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            let mut truth = renderer.corners(pose);
            let img = edit(i, renderer.render(pose, seed * 100 + i as u64), &mut truth);
            let found = detect(board, &img.view(), &ChessboardOptions::default());
            (found, truth)
        })
        .collect()
}

/// RMS and worst distance (px) of found points, moved by `shifts` (per view, in the
/// view's order) when given, to their true images.
fn plate_errors(
    views: &[(Corners, Vec<Vector2<f64>>)],
    shifts: Option<&[Vec<Vector2<f64>>]>,
) -> (f64, f64, usize) {
    let (mut sq, mut n, mut worst) = (0.0, 0, 0.0f64);
    let found = views.iter().filter_map(|(f, t)| Some((f.as_ref()?, t)));
    for (v, (found, truth)) in found.enumerate() {
        for (j, (k, q)) in found.point_ids().into_iter().zip(&found.px).enumerate() {
            let shift = shifts.map_or(Vector2::zeros(), |s| s[v][j]);
            let e = (q + shift - truth[k]).norm();
            sq += e * e;
            n += 1;
            worst = worst.max(e);
        }
    }
    ((sq / n as f64).sqrt(), worst, n)
}

#[test]
fn dot_plates_larger_than_the_view_label_their_dots_and_calibrate_back() {
    for white_on_black in [false, true] {
        let board = plate(white_on_black);
        let views = plate_views(&board, 12, 60.0, 31 + u64::from(white_on_black));
        let mut unread = Vec::new();
        for (i, (found, truth)) in views.iter().enumerate() {
            // Every dot found is the one its index names; most of those in view are
            // found, or none where a marker is too small to read as hollow.
            let in_view = truth
                .iter()
                .filter(|t| t.x > 8.0 && t.y > 8.0 && t.x < 631.0 && t.y < 471.0)
                .count();
            let Some(found) = found else {
                unread.push(i);
                continue;
            };
            assert!(
                found.px.len() >= in_view * 3 / 4 && found.ids.is_some(),
                "view {i}: {} of {in_view} dots in view",
                found.px.len()
            );
            for (k, q) in found.point_ids().into_iter().zip(&found.px) {
                let e = (q - truth[k]).norm();
                // A wrong label is a pitch (30 px or more) off; the ellipse's own
                // perspective bias reaches 0.6 px on the far side of a 60° view.
                assert!(e < 1.0, "view {i}: dot {k} {e:.2} px from its truth");
            }
        }
        println!("white on black: {white_on_black}: views {unread:?} unread");
        assert!(unread.len() <= 3, "views {unread:?} unread");
        let detections = named(views.iter().map(|(f, _)| f.clone()));
        let (c, c0) = calibrated_with_and_without_correction(&detections, &board);
        let correction = c.dot_correction.as_ref().expect("dot centres corrected");
        let (raw, raw_worst, n) = plate_errors(&views, None);
        let (fixed, fixed_worst, _) = plate_errors(&views, Some(&correction.shifts_px));
        let truth = camera();
        for (name, c) in [("as measured", &c0), ("corrected", &c)] {
            let k = c.intrinsics;
            println!(
                "plate (white on black: {white_on_black}), centres {name}: fx {:+.4} %, fy {:+.4} %, cx {:+.3} px, cy {:+.3} px, RMS {:.4} px",
                100.0 * (k.fx / truth.fx - 1.0),
                100.0 * (k.fy / truth.fy - 1.0),
                k.cx - truth.cx,
                k.cy - truth.cy,
                c.rms_px
            );
        }
        println!(
            "{n} dots from the truth: RMS {raw:.4} px (worst {raw_worst:.3}) as measured, {fixed:.4} px (worst {fixed_worst:.3}) corrected; radius {:.3} mm (true 2.5)",
            correction.radius_mm
        );
        let k = c.intrinsics;
        assert_near_the_camera(&k);
        assert!(c.rms_px < 0.05, "RMS {} px", c.rms_px);
        assert!(
            fixed < 0.5 * raw,
            "corrected {fixed} px vs {raw} px as measured"
        );
        // The worst, 0.11 px: a dot of the plate's last column, its box reaching the
        // plate's border in a 60° view.
        assert!(fixed_worst < 0.15, "corrected, worst {fixed_worst} px");
    }
}

/// A plate as a real photo shows it (DICe's 2448 × 2048 calibration set): lit from
/// above its centre, the ground falling from 190 there to 55 at the bottom corners
/// (3.3 : 1, as measured on DICe's photos), so that a global threshold between dots
/// and ground cuts through the dim ground, and printed with y 90° anticlockwise of x
/// as the camera sees it (here every other image mirrored left to right). Every view
/// is read, 90 % of the dots in it each named as its truth, and the views calibrate
/// back.
#[test]
fn an_unevenly_lit_plate_with_its_y_axis_either_way_is_read_and_calibrates_back() {
    let board = plate(false);
    let (w, h) = (640.0f64, 480.0f64);
    let lit = |i: usize, img: GrayImage, truth: &mut [Vector2<f64>]| {
        let mirrored = i % 2 == 1;
        if mirrored {
            for t in truth.iter_mut() {
                t.x = w - 1.0 - t.x;
            }
        }
        GrayImage::from_fn(img.width(), img.height(), |x, y| {
            let source = if mirrored { img.width() - 1 - x } else { x };
            let across = (x as f64 - w / 2.0) / (w / 2.0);
            let light = (1.0 - 0.55 * y as f64 / h) * (1.0 - 0.45 * across * across);
            img.get(source, y) * light as f32
        })
    };
    // Dots and ground of DICe's photos' contrast (about 10 and 190 where brightest).
    let options = BoardRenderOptions {
        levels: [100.0, 10.0, 190.0],
        ..BoardRenderOptions::default()
    };
    let views = plate_views_edited(&board, options, 12, 50.0, 57, lit);
    for (i, (found, truth)) in views.iter().enumerate() {
        let found = found
            .as_ref()
            .unwrap_or_else(|| panic!("view {i} not read"));
        let in_view = truth
            .iter()
            .filter(|t| t.x > 8.0 && t.y > 8.0 && t.x < 631.0 && t.y < 471.0)
            .count();
        println!("view {i}: {} of {in_view}", found.px.len());
        assert!(
            found.px.len() * 10 >= in_view * 9,
            "view {i}: {} of {in_view} dots in view",
            found.px.len()
        );
        for (k, q) in found.point_ids().into_iter().zip(&found.px) {
            let e = (q - truth[k]).norm();
            assert!(e < 1.0, "view {i}: dot {k} {e:.2} px from its truth");
        }
    }
    // The unmirrored views calibrate back to the camera.
    let unmirrored = views.iter().step_by(2).map(|(f, _)| f.clone());
    let c = calibrated(&named(unmirrored), &board);
    let (k, truth) = (c.intrinsics, camera());
    println!(
        "unevenly lit plate: fx {:+.4} %, cx {:+.3} px, cy {:+.3} px, RMS {:.4} px",
        100.0 * (k.fx / truth.fx - 1.0),
        k.cx - truth.cx,
        k.cy - truth.cy,
        c.rms_px
    );
    assert_near_the_camera(&k);
    assert!(c.rms_px < 0.05, "RMS {} px", c.rms_px);
}

#[test]
fn spots_between_dots_and_a_glint_on_a_dot_do_not_move_a_label() {
    let board = plate(false);
    let renderer = renderer(&board);
    let BoardKind::DonutDots(m) = board.kind else {
        unreachable!()
    };
    let keep = [
        Vector2::new(2.0, 1.0) * 10.0,
        Vector2::new(12.0, 9.0) * 10.0,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pose = renderer.random_poses_showing(1, 30.0, 1.0..1.2, &keep, &mut rng)[0];
    let mut img = renderer.render(&pose, 77);
    let truth = renderer.corners(&pose);
    let cols = board.size.cols;
    let at = |c: usize, r: usize| truth[r * cols + c];
    let pitch_px = (at(6, 5) - at(5, 5)).norm();
    let mut disc = |centre: Vector2<f64>, radius: f64, level: f32| {
        for y in 0..480 {
            for x in 0..640 {
                if (Vector2::new(x as f64, y as f64) - centre).norm() < radius {
                    img.set(x, y, level);
                }
            }
        }
    };
    // Dust: dark spots two thirds of a dot across halfway between dots (one beside
    // the origin marker) and one close beside a dot; a glint on a dot beside the x
    // axis.
    for (a, b) in [
        ((5, 5), (6, 5)),
        ((7, 6), (7, 7)),
        ((4, 3), (5, 4)),
        ((9, 2), (10, 2)),
    ] {
        disc(0.5 * (at(a.0, a.1) + at(b.0, b.1)), 0.17 * pitch_px, 35.0);
    }
    disc(
        at(8, 6) + Vector2::new(0.3, 0.3) * pitch_px,
        0.15 * pitch_px,
        35.0,
    );
    disc(
        at(7, 4) + Vector2::new(0.05, 0.05) * pitch_px,
        0.07 * pitch_px,
        230.0,
    );
    let found = detect(&board, &img.view(), &ChessboardOptions::default()).expect("the plate");
    let ids = found.point_ids();
    for (k, q) in ids.iter().zip(&found.px) {
        // The dots the dust or the glint touch are left out, the others where they are.
        let e = (q - truth[*k]).norm();
        assert!(e < 0.5, "dot {k}: {e:.2} px from its truth");
    }
    let in_view = truth
        .iter()
        .filter(|t| t.x > 8.0 && t.y > 8.0 && t.x < 631.0 && t.y < 471.0)
        .count();
    assert!(ids.len() >= in_view * 9 / 10, "{} of {in_view}", ids.len());
    assert!(ids.contains(&(m.origin.1 * cols + m.origin.0)));
}

#[test]
fn a_stereo_pair_calibrates_from_a_dot_plate_larger_than_both_views() {
    use oscilens_core::calib::stereo::StereoOptions;
    use oscilens_core::camera::Pose;
    use oscilens_core::pipeline::calibration::{PairInput, calibrate_pair};
    let board = plate(false);
    let renderer = renderer(&board);
    // A DIC pair: the right camera 40 mm to the right of the left one, turned 19.3°
    // towards the plate about 114 mm in front of both.
    let turn = nalgebra::Rotation3::from_euler_angles(0.003, 0.337, 0.002);
    let rel = Pose {
        rotation: turn,
        translation: -(turn * nalgebra::Vector3::new(40.0, 0.5, 0.0)),
    };
    let keep = [
        Vector2::new(4.0, 3.0) * 10.0,
        Vector2::new(10.0, 7.0) * 10.0,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let poses = renderer.random_poses_showing(10, 40.0, 1.1..1.4, &keep, &mut rng);
    let options = ChessboardOptions::default();
    let (mut left, mut right): (Detections, Detections) = (Vec::new(), Vec::new());
    for (i, pose) in poses.iter().enumerate() {
        let pose_r = Pose {
            rotation: rel.rotation * pose.rotation,
            translation: rel.rotation * pose.translation + rel.translation,
        };
        let l = renderer.render(pose, 700 + i as u64);
        let r = renderer.render(&pose_r, 750 + i as u64);
        left.push((format!("l{i}").into(), detect(&board, &l.view(), &options)));
        right.push((format!("r{i}").into(), detect(&board, &r.view(), &options)));
    }
    let (cal_l, cal_r) = (calibrated(&left, &board), calibrated(&right, &board));
    let input = PairInput {
        size: (640, 480),
        board: &board,
        detections: (&left, &right),
        excluded: (&[], &[]),
        calibrations: (&cal_l, &cal_r),
    };
    let (stereo, file) = calibrate_pair(&input, &StereoOptions::default()).unwrap();
    let t_error = (stereo.translation - rel.translation).norm();
    let r_error = (stereo.rotation * rel.rotation.inverse())
        .angle()
        .to_degrees();
    println!(
        "dot plate pair: {} pairs, T off by {t_error:.3} mm, R by {r_error:.4}°, stereo RMS {:.4} px; {:?}",
        file.pairs, stereo.rms_px, file.warnings
    );
    assert!(file.pairs >= 8, "{} pairs", file.pairs);
    assert!(
        t_error < 0.3 && r_error < 0.03,
        "T {t_error} mm, R {r_error}°"
    );
    assert!(stereo.rms_px < 0.05, "stereo RMS {} px", stereo.rms_px);
}

#[test]
fn a_blurred_noisy_unevenly_lit_dot_plate_calibrates_back() {
    let board = plate(false);
    let options = BoardRenderOptions {
        blur_px: 1.5,
        noise: 6.0,
        gradient: 0.4,
        ..BoardRenderOptions::default()
    };
    let views = plate_views_rendered(&board, options, 12, 50.0, 41);
    let read = views.iter().filter(|v| v.0.is_some()).count();
    let detections = named(views.iter().map(|(f, _)| f.clone()));
    let c = calibrated(&detections, &board);
    let correction = c.dot_correction.as_ref().unwrap();
    let (fixed, worst, n) = plate_errors(&views, Some(&correction.shifts_px));
    let (k, truth) = (c.intrinsics, camera());
    println!(
        "blurred plate: {read} of 12 views, {n} dots {fixed:.4} px RMS (worst {worst:.3}) from the truth; \
         fx {:+.4} %, fy {:+.4} %, cx {:+.3} px, cy {:+.3} px, RMS {:.4} px",
        100.0 * (k.fx / truth.fx - 1.0),
        100.0 * (k.fy / truth.fy - 1.0),
        k.cx - truth.cx,
        k.cy - truth.cy,
        c.rms_px
    );
    assert!(read >= 10, "{read} views read");
    assert_near_the_camera(&k);
    // At the noise level: the centres' own scatter.
    assert!(
        c.rms_px < 1.5 * fixed,
        "RMS {} px, centres {fixed} px",
        c.rms_px
    );
}
