//! Chessboard detection on OpenCV's 640×480 stereo sample (one image per iteration,
//! the 26 images in turn, JPEG decoding excluded) and the whole calibration of the 13
//! left views from detected corners (Zhang + Levenberg–Marquardt with covariances);
//! a circle grid found on a rendered 2448 × 2048 view.
//!
//! Run: `cargo bench -p oscilens-core --bench calibration` (the data folder is found as
//! in the tests: OSCILENS_DATA or ../shared/data).

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use oscilens_core::calib::calibrate::{BoardView, CalibrationOptions, board_points, calibrate};
use oscilens_core::calib::chessboard::{BoardSize, ChessboardOptions, detect_chessboard};
use oscilens_core::imgproc::{GrayImage, read_image};

const VIEWS: [usize; 13] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14];

fn data() -> PathBuf {
    std::env::var_os("OSCILENS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
        .join("opencv_stereo_chessboard")
}

fn images() -> Vec<GrayImage> {
    ["left", "right"]
        .iter()
        .flat_map(|side| VIEWS.iter().map(move |v| format!("{side}{v:02}.jpg")))
        .map(|name| read_image(&data().join(name)).expect("sample image").0)
        .collect()
}

fn size() -> BoardSize {
    BoardSize { cols: 9, rows: 6 }
}

fn main() {
    divan::main();
}

#[divan::bench]
fn detect_one_image(bencher: divan::Bencher) {
    let images = images();
    let next = AtomicUsize::new(0);
    let options = ChessboardOptions::default();
    bencher.bench(|| {
        let i = next.fetch_add(1, Ordering::Relaxed) % images.len();
        detect_chessboard(&images[i].view(), size(), &options).expect("board")
    });
}

#[divan::bench]
fn calibrate_13_left_views(bencher: divan::Bencher) {
    let options = ChessboardOptions::default();
    let views: Vec<BoardView> = images()[..13]
        .iter()
        .enumerate()
        .map(|(i, img)| {
            BoardView::complete(
                format!("view {i}"),
                detect_chessboard(&img.view(), size(), &options)
                    .expect("board")
                    .corners,
            )
        })
        .collect();
    let board = board_points(9, 6, 25.0);
    bencher.bench(|| {
        calibrate(&board, &views, (640, 480), &CalibrationOptions::default()).expect("calibration")
    });
}

/// `board` rendered on a 2448 × 2048 image (a 5 MP machine-vision camera, the view
/// tilted up to 40°).
fn view_2448_by_2048(
    board: &oscilens_core::calib::chessboard::Board,
) -> oscilens_core::imgproc::GrayImage {
    use oscilens_core::synth::boards::{BoardRenderOptions, BoardRenderer, BoardTarget};
    use rand::SeedableRng;
    let camera = oscilens_core::camera::Intrinsics {
        fx: 2400.0,
        fy: 2400.0,
        cx: 1224.0,
        cy: 1024.0,
        skew: 0.0,
        dist: [-0.1, 0.02, 0.0, 0.0, 0.0],
    };
    let target = BoardTarget::of(board);
    let renderer = BoardRenderer::new(
        camera,
        (2448, 2048),
        target,
        BoardRenderOptions {
            supersampling: 2,
            ..BoardRenderOptions::default()
        },
    )
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let pose = renderer.random_poses(1, 40.0, &mut rng)[0];
    renderer.render(&pose, 2)
}

/// `board` detected once per iteration on [`view_2448_by_2048`].
fn bench_circle_grid(bencher: divan::Bencher, board: oscilens_core::calib::chessboard::Board) {
    let img = view_2448_by_2048(&board);
    bencher.bench(|| {
        oscilens_core::calib::circles::detect_circle_grid(&img.view(), &board).expect("grid")
    });
}

/// A 9 × 6 circle grid on a 2448 × 2048 view.
#[divan::bench(sample_count = 20)]
fn detect_circle_grid_2448_by_2048(bencher: divan::Bencher) {
    use oscilens_core::calib::chessboard::{Board, BoardKind};
    bench_circle_grid(
        bencher,
        Board {
            kind: BoardKind::Circles,
            size: size(),
            square_mm: 20.0,
        },
    );
}

/// OpenCV's asymmetric 4 × 11 circle grid on a 2448 × 2048 view.
#[divan::bench(sample_count = 20)]
fn detect_asymmetric_circle_grid_2448_by_2048(bencher: divan::Bencher) {
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
    bench_circle_grid(
        bencher,
        Board {
            kind: BoardKind::AsymmetricCircles,
            size: BoardSize { cols: 4, rows: 11 },
            square_mm: 15.0,
        },
    );
}

/// A 5 × 7-square ChArUco board (DICT_4X4_50) on a 2448 × 2048 view: the markers
/// and the corners.
#[divan::bench(sample_count = 20)]
fn detect_charuco_2448_by_2048(bencher: divan::Bencher) {
    use oscilens_core::calib::aruco::Dictionary;
    use oscilens_core::calib::charuco::{CharucoBoard, detect_charuco};
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize, CharucoMarkers};
    let board = Board {
        kind: BoardKind::Charuco(CharucoMarkers {
            dictionary: Dictionary::named("DICT_4X4_50").expect("a dictionary"),
            marker_mm: 22.0,
            legacy: false,
        }),
        size: BoardSize { cols: 4, rows: 6 },
        square_mm: 30.0,
    };
    let img = view_2448_by_2048(&board);
    let charuco = CharucoBoard::of(&board).expect("a ChArUco board");
    bencher.bench(|| detect_charuco(&img.view(), &charuco));
}

/// A 16 × 12 DIC dot plate of 10 mm pitch, its origin marker at dot (4, 3), 7 dots to
/// the x marker and 5 to the y marker.
fn plate_16_by_12() -> oscilens_core::calib::chessboard::Board {
    use oscilens_core::calib::board::DonutMarkers;
    use oscilens_core::calib::chessboard::{Board, BoardKind, BoardSize};
    Board {
        kind: BoardKind::DonutDots(DonutMarkers {
            origin: (4, 3),
            x_marker: 7,
            y_marker: 5,
            white_on_black: false,
        }),
        size: BoardSize { cols: 16, rows: 12 },
        square_mm: 10.0,
    }
}

/// A 16 × 12 DIC dot plate (hollow origin, x and y markers) on a 2448 × 2048 view: the
/// dots, the markers' walks and the grid grown from them (the whole plate in view:
/// 192 dots).
#[divan::bench(sample_count = 20)]
fn detect_dot_plate_2448_by_2048(bencher: divan::Bencher) {
    let board = plate_16_by_12();
    let img = view_2448_by_2048(&board);
    let found = oscilens_core::calib::dot_grid::detect_dot_grid(&img.view(), &board);
    assert_eq!(found.len(), 192, "the whole plate");
    bencher.bench(|| oscilens_core::calib::dot_grid::detect_dot_grid(&img.view(), &board));
}

/// The plate of [`detect_dot_plate_2448_by_2048`] lit as DICe's photos are (brightest
/// above the centre, 3.3 : 1 to the bottom corners): the lighting fitted and divided
/// out before the dots are found.
#[divan::bench(sample_count = 20)]
fn detect_dot_plate_unevenly_lit_2448_by_2048(bencher: divan::Bencher) {
    let board = plate_16_by_12();
    let even = view_2448_by_2048(&board);
    let (w, h) = (even.width() as f64, even.height() as f64);
    let img = oscilens_core::imgproc::GrayImage::from_fn(even.width(), even.height(), |x, y| {
        let across = (x as f64 - w / 2.0) / (w / 2.0);
        let light = (1.0 - 0.55 * y as f64 / h) * (1.0 - 0.45 * across * across);
        even.get(x, y) * light as f32
    });
    let found = oscilens_core::calib::dot_grid::detect_dot_grid(&img.view(), &board);
    assert_eq!(found.len(), 192, "the whole plate");
    bencher.bench(|| oscilens_core::calib::dot_grid::detect_dot_grid(&img.view(), &board));
}
