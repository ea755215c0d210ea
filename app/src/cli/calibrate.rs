//! `oscilens calibrate`: one camera from images of a board (chessboard, circle grid,
//! ChArUco).

use std::path::PathBuf;

use anyhow::{Context, bail};
use oscilens_core::calib::calibrate::{CalibrationOptions, DistortionModel, MIN_PARTIAL_POINTS};
use oscilens_core::calib::chessboard::{BoardKind, BoardSize};
use oscilens_core::pipeline::calibration::{
    Board, calibrate_images, found_summary, sample_board_frames,
};

use super::StderrProgress;

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The target: `chessboard:COLSxROWS` inner corners, e.g. chessboard:9x6; `circles:COLSxROWS` dots (dark on white, a square grid; --square-mm is their pitch); `acircles:COLSxROWS`, OpenCV's asymmetric grid (COLS dots per row, 2 × --square-mm apart, odd rows shifted by --square-mm), e.g. acircles:4x11; or `charuco:COLSxROWS:DICT` squares, OpenCV's ChArUco board with --marker-mm markers of dictionary DICT, e.g. charuco:5x7:DICT_4X4_50 (`:legacy` after it: OpenCV's layout before 4.6); or `donut-dots:COLSxROWS,origin=C:R,x-marker=N,y-marker=M` dots, a stereo-DIC plate (--square-mm the pitch) whose hollow dots mark the origin (column C, row R, from 0) and the x and y axes, N and M dots from the origin counting both ends (as DICe counts them); `,white-on-black` after it for white dots.
    #[arg(long)]
    board: String,
    /// Side of a square (mm).
    #[arg(long)]
    square_mm: f64,
    /// Side of a ChArUco board's markers (mm).
    #[arg(long)]
    marker_mm: Option<f64>,
    /// The board images, or videos of a moving board sampled every --every frames;
    /// images without a complete board are listed and left out.
    #[arg(required = true, long_help = super::recording_help(
        "The board images (PNG, TIFF, JPEG, BMP), or videos of a moving board sampled every --every frames \
         (images without a complete board are listed and left out); a video is any of"
    ))]
    images: Vec<PathBuf>,
    /// Use every this many frames of a video.
    #[arg(long, default_value_t = 10)]
    every: usize,
    /// The camera file to write: JSON (the camera schema of rig.json), or OpenCV's
    /// YAML / XML for .yml, .yaml, .xml.
    #[arg(long)]
    out: PathBuf,
    /// Distortion model: k1k2, k1k2p1p2 or k1k2p1p2k3.
    #[arg(long, default_value = "k1k2p1p2k3")]
    model: String,
    /// Keep fy = fx.
    #[arg(long)]
    fix_aspect: bool,
    /// Keep the principal point at the image centre.
    #[arg(long)]
    fix_principal_point: bool,
    /// The camera's name in the file.
    #[arg(long, default_value = "camera")]
    name: String,
    /// Print the camera file as one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Parses `chessboard:9x6`, `circles:7x6`, `acircles:4x11` or
/// `charuco:5x7:DICT_4X4_50[:legacy]` (with `marker_mm`).
pub fn parse_board(text: &str, square_mm: f64, marker_mm: Option<f64>) -> anyhow::Result<Board> {
    if !(square_mm > 0.0 && square_mm.is_finite()) {
        bail!("--square-mm {square_mm}: must be positive");
    }
    if let Some(rest) = text.strip_prefix("charuco:") {
        return parse_charuco(text, rest, square_mm, marker_mm);
    }
    if marker_mm.is_some() {
        bail!("--marker-mm: only a ChArUco board (--board charuco:COLSxROWS:DICT) has markers");
    }
    if let Some(rest) = text.strip_prefix("donut-dots:") {
        use oscilens_core::calib::board::DonutMarkers;
        let (size, options) = rest.split_once(',').unwrap_or((rest, ""));
        let size: BoardSize = size
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--board {text:?}: {e}"))?;
        let markers =
            DonutMarkers::parse(options).map_err(|e| anyhow::anyhow!("--board {text:?}: {e}"))?;
        if let Some(e) = markers.problem(size) {
            bail!("--board {text:?}: {e}");
        }
        return Ok(Board {
            kind: BoardKind::DonutDots(markers),
            size,
            square_mm,
        });
    }
    let found = text.split_once(':').and_then(|(name, size)| {
        BoardKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .map(|k| (k, size))
    });
    let Some((kind, size)) = found else {
        bail!(
            "--board {text:?}: expected chessboard:COLSxROWS (inner corners), circles:COLSxROWS or \
             acircles:COLSxROWS (dots; an asymmetric grid's COLS dots per row), \
             charuco:COLSxROWS:DICT (squares) or \
             donut-dots:COLSxROWS,origin=C:R,x-marker=N,y-marker=M (a DIC dot plate), e.g. chessboard:9x6"
        );
    };
    let size: BoardSize = size
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--board: {e}"))?;
    Ok(Board {
        kind,
        size,
        square_mm,
    })
}

/// `COLSxROWS:DICT[:legacy]` of `--board charuco:…`: squares, OpenCV's dictionary.
fn parse_charuco(
    text: &str,
    rest: &str,
    square_mm: f64,
    marker_mm: Option<f64>,
) -> anyhow::Result<Board> {
    use oscilens_core::calib::aruco::Dictionary;
    use oscilens_core::calib::charuco::CharucoBoard;
    use oscilens_core::calib::chessboard::CharucoMarkers;
    let mut parts = rest.split(':');
    let (size, dict) = (parts.next().unwrap_or(""), parts.next());
    let legacy = match parts.next() {
        None => false,
        Some("legacy") => true,
        Some(other) => {
            bail!("--board {text:?}: {other:?} after the dictionary: expected legacy or nothing")
        }
    };
    let Some(dict) = dict else {
        bail!("--board {text:?}: expected charuco:COLSxROWS:DICT, e.g. charuco:5x7:DICT_4X4_50");
    };
    let dictionary = Dictionary::named(dict).map_err(|e| anyhow::anyhow!("--board: {e}"))?;
    let squares = size
        .split_once(['x', 'X', '×'])
        .and_then(|(c, r)| {
            Some((
                c.trim().parse::<usize>().ok()?,
                r.trim().parse::<usize>().ok()?,
            ))
        })
        .filter(|&(c, r)| c >= 3 && r >= 3);
    let Some((cols, rows)) = squares else {
        bail!(
            "--board {text:?}: expected COLSxROWS squares, at least 3x3, e.g. charuco:5x7:DICT_4X4_50"
        );
    };
    let Some(marker_mm) = marker_mm else {
        bail!("--board {text:?}: a ChArUco board needs --marker-mm, the side of its markers");
    };
    CharucoBoard::new((cols, rows), square_mm, marker_mm, dictionary, legacy)
        .map_err(|e| anyhow::anyhow!("--board {text:?}: {e}"))?;
    Ok(Board {
        kind: BoardKind::Charuco(CharucoMarkers {
            dictionary,
            marker_mm,
            legacy,
        }),
        size: BoardSize {
            cols: cols - 1,
            rows: rows - 1,
        },
        square_mm,
    })
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<()> {
    let board = parse_board(&a.board, a.square_mm, a.marker_mm)?;
    let model: DistortionModel = a
        .model
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--model {e}"))?;
    let options = CalibrationOptions {
        model,
        fix_aspect: a.fix_aspect,
        fix_principal_point: a.fix_principal_point,
    };
    let progress = StderrProgress::new();
    let cache = std::env::temp_dir().join("oscilens-board-frames");
    let images = sample_board_frames(&a.images, a.every, &cache, &progress)?;
    let (c, file) = calibrate_images(
        &images,
        &board,
        &options,
        &a.name,
        Some(&a.out),
        &StderrProgress::new(),
    )
    .context("calibration failed")?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&file)?);
        return Ok(());
    }
    let k = &c.intrinsics;
    let s = &c.std;
    let used = file.views.iter().filter(|v| v.rms_px.is_some()).count();
    let partial = file.views.iter().filter(|v| v.corner_ids.is_some()).count();
    println!(
        "{}; RMS reprojection error {:.4} px",
        found_summary(&board, file.views.len(), used, partial),
        c.rms_px
    );
    println!(
        "fx {:.3} ± {:.3} px   fy {:.3} ± {:.3} px",
        k.fx, s.fx, k.fy, s.fy
    );
    println!(
        "cx {:.3} ± {:.3} px   cy {:.3} ± {:.3} px",
        k.cx, s.cx, k.cy, s.cy
    );
    let names = ["k1", "k2", "p1", "p2", "k3"];
    let dist: Vec<String> = names
        .iter()
        .zip(k.dist.iter().zip(&s.dist))
        .filter(|(n, _)| {
            options
                .model
                .coefficients()
                .iter()
                .any(|&i| names[i] == **n)
        })
        .map(|(n, (v, sd))| format!("{n} {v:.5} ± {sd:.5}"))
        .collect();
    println!(
        "distortion ({}): {}",
        options.model.name(),
        dist.join("   ")
    );
    println!("per-view RMS (px):");
    for v in &file.views {
        match v.rms_px {
            Some(r) => println!(
                "  {:.4}  {}{}{}",
                r,
                v.image,
                match &v.corner_ids {
                    Some(ids) => format!("   ({} of {} points)", ids.len(), board.size.corners()),
                    None => String::new(),
                },
                if v.outlier {
                    "   <- stands out: consider dropping it"
                } else {
                    ""
                }
            ),
            None if matches!(board.kind, BoardKind::Charuco(_)) => println!(
                "  ------  {}   (too little of the board found: fewer than {MIN_PARTIAL_POINTS} corners, or one row)",
                v.image
            ),
            None => println!("  ------  {}   (no complete board found)", v.image),
        }
    }
    for w in &file.warnings {
        println!("warning: {w}");
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct CalibrateStereoArgs {
    /// The target: `chessboard:COLSxROWS` inner corners, e.g. chessboard:9x6; `circles:COLSxROWS` dots (dark on white, a square grid; --square-mm is their pitch); `acircles:COLSxROWS`, OpenCV's asymmetric grid (COLS dots per row, 2 × --square-mm apart, odd rows shifted by --square-mm), e.g. acircles:4x11; or `charuco:COLSxROWS:DICT` squares, OpenCV's ChArUco board with --marker-mm markers of dictionary DICT, e.g. charuco:5x7:DICT_4X4_50 (`:legacy` after it: OpenCV's layout before 4.6); or `donut-dots:COLSxROWS,origin=C:R,x-marker=N,y-marker=M` dots, a stereo-DIC plate (--square-mm the pitch) whose hollow dots mark the origin (column C, row R, from 0) and the x and y axes, N and M dots from the origin counting both ends (as DICe counts them); `,white-on-black` after it for white dots.
    #[arg(long)]
    board: String,
    /// Side of a square (mm).
    #[arg(long)]
    square_mm: f64,
    /// Side of a ChArUco board's markers (mm).
    #[arg(long)]
    marker_mm: Option<f64>,
    /// The left camera's images.
    #[arg(long, num_args = 1.., required = true)]
    left: Vec<PathBuf>,
    /// The right camera's images, taken with the left ones, in the same order.
    #[arg(long, num_args = 1.., required = true)]
    right: Vec<PathBuf>,
    /// The stereo file to write: JSON (both cameras, R, T, rectification), or OpenCV's
    /// YAML / XML (M1, D1, M2, D2, R, T, R1, R2, P1, P2) for .yml, .yaml, .xml.
    #[arg(long)]
    out: PathBuf,
    /// Distortion model: k1k2, k1k2p1p2 or k1k2p1p2k3.
    #[arg(long, default_value = "k1k2p1p2k3")]
    model: String,
    /// Refine both cameras' intrinsics with the pair (default: fixed, as calibrated
    /// alone).
    #[arg(long)]
    joint: bool,
    /// Print the stereo file as one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run_stereo(a: CalibrateStereoArgs) -> anyhow::Result<()> {
    use oscilens_core::calib::stereo::StereoOptions;
    use oscilens_core::pipeline::calibration::calibrate_stereo_images;
    let board = parse_board(&a.board, a.square_mm, a.marker_mm)?;
    let model: DistortionModel = a
        .model
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--model {e}"))?;
    let options = StereoOptions {
        joint: a.joint,
        intrinsics: CalibrationOptions {
            model,
            ..CalibrationOptions::default()
        },
    };
    let (s, file) = calibrate_stereo_images(
        &a.left,
        &a.right,
        &board,
        &options,
        Some(&a.out),
        &StderrProgress::new(),
    )
    .context("stereo calibration failed")?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&file)?);
        return Ok(());
    }
    let t = s.translation;
    let sd = s.translation_std_mm;
    println!(
        "{} image pairs with the board in both; intrinsics {}",
        file.pairs,
        if a.joint {
            "refined with the pair"
        } else {
            "fixed (each camera calibrated alone)"
        }
    );
    println!(
        "RMS reprojection error {:.4} px (left {:.4}, right {:.4} px alone)",
        s.rms_px, file.left.rms_px, file.right.rms_px
    );
    println!(
        "baseline {:.3} ± {:.3} mm",
        s.baseline_mm.0, s.baseline_mm.1
    );
    println!(
        "T ({:.3} ± {:.3}, {:.3} ± {:.3}, {:.3} ± {:.3}) mm",
        t.x, sd.x, t.y, sd.y, t.z, sd.z
    );
    println!(
        "rotation {:.4}° ± {:.4}°",
        s.angle_rad.0.to_degrees(),
        s.angle_rad.1.to_degrees()
    );
    let r = &s.rectification;
    println!(
        "rectified: f {:.3} px, principal point ({:.3}, {:.3}) px, tx {:.3} mm",
        r.f_px, r.c_px.x, r.c_px.y, r.tx_mm
    );
    for w in &file.warnings {
        println!("warning: {w}");
    }
    for (side, camera) in [("left", &file.left), ("right", &file.right)] {
        for w in &camera.warnings {
            println!("warning ({side} camera): {w}");
        }
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct SynthBoardsArgs {
    /// Output folder: view_NN.png and truth.json.
    #[arg(long)]
    out: PathBuf,
    /// Number of views.
    #[arg(long, default_value_t = 15)]
    views: usize,
    /// Gaussian noise σ (grey levels).
    #[arg(long, default_value_t = 2.0)]
    noise: f64,
    /// Optical blur σ (px).
    #[arg(long, default_value_t = 0.7)]
    blur_px: f64,
    /// The camera: a camera file or one camera of a rig.json (JSON), or an OpenCV
    /// YAML / XML file; default a 640 × 480 camera with barrel distortion.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// The board: chessboard:COLSxROWS inner corners, circles:COLSxROWS or acircles:COLSxROWS dots (--square-mm their pitch), charuco:COLSxROWS:DICT squares (with --marker-mm), or donut-dots:COLSxROWS,origin=C:R,x-marker=N,y-marker=M (a DIC dot plate), as calibrate reads it.
    #[arg(long, default_value = "chessboard:9x6")]
    board: String,
    /// Side of a square (mm).
    #[arg(long, default_value_t = 25.0)]
    square_mm: f64,
    /// Side of a ChArUco board's markers (mm).
    #[arg(long)]
    marker_mm: Option<f64>,
    /// Seed of the poses and the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run_synth_boards(a: SynthBoardsArgs) -> anyhow::Result<()> {
    use oscilens_core::pipeline::calibration::write_synthetic_boards;
    use oscilens_core::synth::boards::{
        BoardRenderOptions, BoardTarget, default_camera, default_target,
    };
    let board = parse_board(&a.board, a.square_mm, a.marker_mm)?;
    let camera = match &a.camera {
        Some(path) if oscilens_core::calib::opencv_files::is_opencv_path(path) => {
            oscilens_core::calib::opencv_files::read_camera(path, "camera")?
        }
        Some(path) => {
            let text = oscilens_core::text::read_text(path)
                .with_context(|| format!("--camera {}", path.display()))?;
            serde_json::from_str(&text).with_context(|| {
                format!(
                    "--camera {}: not a camera (name, width, height, fx, fy, cx, cy, dist)",
                    path.display()
                )
            })?
        }
        None => default_camera(),
    };
    if !(a.noise >= 0.0 && a.blur_px >= 0.0) {
        bail!("--noise and --blur-px must not be negative");
    }
    let target = BoardTarget {
        kind: board.kind,
        size: board.size,
        square_mm: board.square_mm,
        ..default_target()
    };
    let options = BoardRenderOptions {
        noise: a.noise,
        blur_px: a.blur_px,
        ..BoardRenderOptions::default()
    };
    let truth = write_synthetic_boards(
        &a.out,
        &camera,
        &target,
        &options,
        a.views,
        a.seed,
        &StderrProgress::new(),
    )?;
    println!(
        "wrote {} views of a {}x{} board ({} mm squares) and truth.json to {}",
        truth.views.len(),
        board.size.cols,
        board.size.rows,
        board.square_mm,
        a.out.display()
    );
    Ok(())
}
