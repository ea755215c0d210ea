//! Calibrating a camera from image files: every image read and searched for the board
//! (in parallel, one image in memory per core), the views with a complete board
//! calibrated, the camera file written. The CLI's `calibrate` and the workbench call
//! this.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use super::PipelineError;
use crate::calib::calibrate::{
    BoardView, Calibration, CalibrationOptions, board_points, calibrate,
};
use crate::calib::chessboard::{BoardSize, ChessboardOptions, detect_chessboard};
use crate::calib::files::CameraFile;
use crate::imgproc::read_image;
use crate::progress::Progress;

/// A calibration target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Inner corners.
    pub size: BoardSize,
    /// Side of a square (mm).
    pub square_mm: f64,
}

/// Corners of a board found in an image (px), row-major; None: no complete board.
pub type Corners = Option<Vec<nalgebra::Vector2<f64>>>;

/// Every image's detection: its path and its corners.
pub type Detections = Vec<(PathBuf, Corners)>;

/// Reads every image and finds the board in it; checks that all have one size.
pub fn detect_boards(
    images: &[PathBuf],
    board: &Board,
    progress: &dyn Progress,
) -> Result<((u32, u32), Detections), PipelineError> {
    let done = AtomicUsize::new(0);
    let options = ChessboardOptions::default();
    let found: Vec<(PathBuf, (usize, usize), Corners)> = images
        .par_iter()
        .map(|path| {
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            let (img, _) = read_image(path)?;
            let corners = detect_chessboard(&img.view(), board.size, &options).map(|b| b.corners);
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress.update("detecting boards", n as f64 / images.len() as f64);
            Ok((path.clone(), (img.width(), img.height()), corners))
        })
        .collect::<Result<_, PipelineError>>()?;
    let Some((_, (w, h), _)) = found.first() else {
        return Err(PipelineError::Session {
            what: "no images given".into(),
        });
    };
    let (w, h) = (*w, *h);
    if let Some((path, (fw, fh), _)) = found.iter().find(|(_, s, _)| *s != (w, h)) {
        return Err(PipelineError::ImageSize {
            path: path.display().to_string(),
            found_w: *fw,
            found_h: *fh,
            w,
            h,
        });
    }
    let detections = found.into_iter().map(|(p, _, c)| (p, c)).collect();
    Ok(((w as u32, h as u32), detections))
}

/// Calibrates from the detected views; `excluded` are indices into `detections` left
/// out by the user.
pub fn calibrate_detections(
    size: (u32, u32),
    detections: &Detections,
    board: &Board,
    excluded: &[usize],
    options: &CalibrationOptions,
) -> Result<Calibration, PipelineError> {
    let views: Vec<BoardView> = detections
        .iter()
        .enumerate()
        .filter(|(i, _)| !excluded.contains(i))
        .filter_map(|(_, (path, corners))| {
            Some(BoardView {
                name: path.display().to_string(),
                image_px: corners.clone()?,
            })
        })
        .collect();
    let points = board_points(board.size.cols, board.size.rows, board.square_mm);
    Ok(calibrate(&points, &views, size, options)?)
}

/// Detects, calibrates and writes `out` (a camera file named `name`); returns the
/// calibration and the detections.
pub fn calibrate_images(
    images: &[PathBuf],
    board: &Board,
    options: &CalibrationOptions,
    name: &str,
    out: Option<&Path>,
    progress: &dyn Progress,
) -> Result<(Calibration, CameraFile), PipelineError> {
    let (size, detections) = detect_boards(images, board, progress)?;
    progress.update("calibrating", 0.0);
    let calibration = calibrate_detections(size, &detections, board, &[], options)?;
    progress.update("calibrating", 1.0);
    let views: Vec<(String, Option<Vec<[f64; 2]>>)> = detections
        .iter()
        .map(|(p, c)| {
            (
                p.display().to_string(),
                c.as_ref().map(|c| c.iter().map(|q| [q.x, q.y]).collect()),
            )
        })
        .collect();
    let file = CameraFile::new(name, &calibration, options.model.name(), &views);
    if let Some(path) = out {
        file.write(path)?;
    }
    Ok((calibration, file))
}
