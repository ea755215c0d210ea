//! Calibrating a camera from image files: every image read and searched for the board
//! (in parallel, one image in memory per core), the views with the board calibrated
//! (a ChArUco board's also where part of it is seen), the camera file written; a pair
//! from the points both of its views show. The CLI's `calibrate` and the workbench call
//! this.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::Vector2;
use rayon::prelude::*;

use super::PipelineError;
use crate::calib::calibrate::{
    BoardView, Calibration, CalibrationOptions, calibrate, partial_problem,
};
use crate::calib::chessboard::{BoardKind, ChessboardOptions, detect_chessboard};
use crate::calib::circles::detect_circle_grid_dots;
use crate::calib::dot_centres::dot_correction;
use crate::calib::files::{CameraFile, DetectedPoints, StereoFile};
use crate::calib::opencv_files;
use crate::calib::stereo::{StereoCalibration, StereoOptions, StereoPair, calibrate_stereo, rows};
use crate::imgproc::read_image;
use crate::progress::Progress;

pub use crate::calib::chessboard::Board;

/// The points of a board found in one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// Where they are (px).
    pub px: Vec<Vector2<f64>>,
    /// Which board points they are (indices into [`Board::points_mm`], in the order of
    /// `px`) when the image shows part of the board (ChArUco); None: every point, in
    /// order.
    pub ids: Option<Vec<usize>>,
    /// A dot target's dots' areas (px², in the order of `px`), for the perspective
    /// correction of their centres (`calib::dot_centres`); None for corners.
    pub dot_areas_px: Option<Vec<f64>>,
}

impl Found {
    /// Every point of the board, in the order of [`Board::points_mm`].
    pub fn complete(px: Vec<Vector2<f64>>) -> Self {
        Self {
            px,
            ids: None,
            dot_areas_px: None,
        }
    }

    /// The view of these points for the calibration, named `name`.
    pub fn view(&self, name: String) -> BoardView {
        BoardView {
            name,
            image_px: self.px.clone(),
            points: self.ids.clone(),
        }
    }

    /// The board point of each found point.
    pub fn point_ids(&self) -> Vec<usize> {
        self.ids
            .clone()
            .unwrap_or_else(|| (0..self.px.len()).collect())
    }
}

/// The board found in an image; None: no board, or too little of it to use.
pub type Corners = Option<Found>;

/// Every image's detection: its path and its corners.
pub type Detections = Vec<(PathBuf, Corners)>;

/// The points of `board` found in one image, or None when too little of the board is
/// seen to calibrate from (a ChArUco view or a dot plate's with fewer than
/// [`MIN_PARTIAL_POINTS`](crate::calib::calibrate::MIN_PARTIAL_POINTS) corners, or all
/// in one row).
pub fn detect(
    board: &Board,
    img: &crate::imgproc::ImageView,
    options: &ChessboardOptions,
) -> Corners {
    match board.kind {
        BoardKind::Chessboard => {
            detect_chessboard(img, board.size, options).map(|b| Found::complete(b.corners))
        }
        BoardKind::Circles | BoardKind::AsymmetricCircles => {
            let dots = detect_circle_grid_dots(img, board)?;
            Some(Found {
                px: dots.iter().map(|d| d.centre_px).collect(),
                ids: None,
                dot_areas_px: Some(dots.iter().map(|d| d.area_px).collect()),
            })
        }
        BoardKind::Charuco(_) => {
            let charuco = crate::calib::charuco::CharucoBoard::of(board)?;
            let (ids, px) = crate::calib::charuco::detect_charuco(img, &charuco)
                .into_iter()
                .unzip();
            usable_part(board, ids, px, None)
        }
        BoardKind::DonutDots(_) => {
            let found = crate::calib::dot_grid::detect_dot_grid(img, board);
            let areas = found.iter().map(|(_, d)| d.area_px).collect();
            let (ids, px) = found.into_iter().map(|(k, d)| (k, d.centre_px)).unzip();
            usable_part(board, ids, px, Some(areas))
        }
    }
}

/// The points of a board found by index (`ids`, ascending; their pixels `px`, a dot
/// target's areas `dot_areas_px`), as the view of the whole board when every point is
/// there, else as a part when it is usable.
fn usable_part(
    board: &Board,
    ids: Vec<usize>,
    px: Vec<Vector2<f64>>,
    dot_areas_px: Option<Vec<f64>>,
) -> Corners {
    let complete = ids.len() == board.size.corners();
    if !complete && partial_problem(&ids, &board.points_mm()).is_some() {
        return None;
    }
    Some(Found {
        px,
        ids: (!complete).then_some(ids),
        dot_areas_px,
    })
}

/// How many of `images` showed the board, e.g. "13 of 14 images with a complete 9x6
/// board"; for a board that may be seen in part, "… with the whole 12x9-dot plate" or,
/// when `partial` of the `found` show part of it, "… with the 5x7-square ChArUco
/// board, 4 of them part of it".
pub fn found_summary(board: &Board, images: usize, found: usize, partial: usize) -> String {
    let (cols, rows) = (board.size.cols, board.size.rows);
    let what = match board.kind {
        BoardKind::Charuco(_) => format!("{}x{}-square ChArUco board", cols + 1, rows + 1),
        BoardKind::DonutDots(_) => format!("{cols}x{rows}-dot plate"),
        _ => return format!("{found} of {images} images with a complete {cols}x{rows} board"),
    };
    match partial {
        0 => format!("{found} of {images} images with the whole {what}"),
        _ => format!("{found} of {images} images with the {what}, {partial} of them part of it"),
    }
}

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
            // One view of a side-by-side image (`pair.png#left`) is read as that view.
            let img = if crate::frames::split::parse(path).is_some() {
                crate::frames::open(path)?.read(0)?
            } else {
                read_image(path)?.0
            };
            let corners = detect(board, &img.view(), &options);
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

/// Board images from a mixed list: still images (PNG, TIFF, JPEG, BMP) are kept; every
/// other input is opened as a recording (a video of a moving board: AVI, Photron,
/// CINE, an image folder) and every `every`-th frame is written as PNG into a folder
/// of its own under `cache` (`<name>_frames/frame_NNNNNN.png`), in the list's place.
pub fn sample_board_frames(
    inputs: &[PathBuf],
    every: usize,
    cache: &Path,
    progress: &dyn Progress,
) -> Result<Vec<PathBuf>, PipelineError> {
    let every = every.max(1);
    let mut out = Vec::new();
    for input in inputs {
        let still = input.is_file()
            && input.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                crate::imgproc::IMAGE_EXTENSIONS
                    .iter()
                    .any(|k| e.eq_ignore_ascii_case(k))
            });
        if still {
            out.push(input.clone());
            continue;
        }
        let mut source = crate::frames::open(input)?;
        let name = input
            .file_name()
            .map_or("video".into(), |n| n.to_string_lossy().into_owned());
        let picked: Vec<usize> = (0..source.frames()).step_by(every).collect();
        out.extend(super::recordings::write_frames(
            source.as_mut(),
            &cache.join(format!("{name}_frames")),
            &picked,
            "sampling board frames",
            progress,
        )?);
    }
    Ok(out)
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
    let used: Vec<(&PathBuf, &Found)> = used_views(detections, excluded);
    let views: Vec<BoardView> = used
        .iter()
        .map(|(path, found)| found.view(path.display().to_string()))
        .collect();
    let board_mm = board.points_mm();
    let mut calibration = calibrate(&board_mm, &views, size, options)?;
    // Dots: their centres moved to the images of the circles' centres by the
    // calibration, which is then made again from them (twice: the second pass's
    // shifts differ from the first's by a small fraction of theirs).
    let areas: Option<Vec<Vec<f64>>> = used.iter().map(|(_, f)| f.dot_areas_px.clone()).collect();
    if let Some(areas) = areas {
        for _ in 0..2 {
            let Some(correction) = dot_correction(&board_mm, &views, &areas, &calibration) else {
                break;
            };
            let corrected: Vec<BoardView> = views
                .iter()
                .zip(&correction.shifts_px)
                .map(|(v, shifts)| BoardView {
                    image_px: v.image_px.iter().zip(shifts).map(|(p, s)| p + s).collect(),
                    ..v.clone()
                })
                .collect();
            calibration = calibrate(&board_mm, &corrected, size, options)?;
            calibration.dot_correction = Some(correction);
        }
    }
    calibration.warnings.extend(board.symmetry_warning());
    Ok(calibration)
}

/// The detections a calibration from `detections` uses, in its order: those with a
/// board that are not `excluded`.
fn used_views<'a>(detections: &'a Detections, excluded: &[usize]) -> Vec<(&'a PathBuf, &'a Found)> {
    detections
        .iter()
        .enumerate()
        .filter(|(i, _)| !excluded.contains(i))
        .filter_map(|(_, (path, found))| Some((path, found.as_ref()?)))
        .collect()
}

/// `detections` with the dot centres a calibration from them corrected
/// ([`Calibration::dot_correction`]) moved as it moved them; as they are otherwise.
fn corrected_detections(
    detections: &Detections,
    excluded: &[usize],
    calibration: &Calibration,
) -> Detections {
    let Some(correction) = &calibration.dot_correction else {
        return detections.clone();
    };
    let mut out = detections.clone();
    let used = out
        .iter_mut()
        .enumerate()
        .filter(|(i, _)| !excluded.contains(i))
        .filter_map(|(_, (_, found))| found.as_mut());
    for (found, shifts) in used.zip(&correction.shifts_px) {
        for (p, s) in found.px.iter_mut().zip(shifts) {
            *p += s;
        }
    }
    out
}

/// The camera file of a calibration from `detections`.
fn camera_file(
    name: &str,
    calibration: &Calibration,
    options: &CalibrationOptions,
    detections: &Detections,
) -> CameraFile {
    let views: Vec<(String, Option<DetectedPoints>)> = detections
        .iter()
        .map(|(p, c)| {
            (
                p.display().to_string(),
                c.as_ref().map(|c| DetectedPoints {
                    px: c.px.iter().map(|q| [q.x, q.y]).collect(),
                    ids: c.ids.clone(),
                }),
            )
        })
        .collect();
    CameraFile::new(name, calibration, options.model.name(), &views)
}

/// Writes the camera file of a calibration from `detections` (OpenCV's YAML or XML
/// for `.yml`, `.yaml`, `.xml`, else JSON).
pub fn save_camera(
    path: &Path,
    name: &str,
    calibration: &Calibration,
    options: &CalibrationOptions,
    detections: &Detections,
) -> Result<CameraFile, PipelineError> {
    let file = camera_file(name, calibration, options, detections);
    if opencv_files::is_opencv_path(path) {
        opencv_files::write(path, &opencv_files::camera_storage(&file))?;
    } else {
        file.write(path)?;
    }
    Ok(file)
}

/// Writes a calibration's intrinsics into camera `name` of the rig file `rig`
/// (atomically; the pose and the other cameras are kept).
pub fn assign_to_rig(
    rig: &Path,
    name: &str,
    calibration: &Calibration,
) -> Result<(), PipelineError> {
    let mut r = crate::rig::Rig::read(rig)?;
    let k = r.camera_index(name).ok_or_else(|| PipelineError::Session {
        what: format!("{}: no camera {name:?}", rig.display()),
    })?;
    let cam = &mut r.cameras[k];
    if (cam.width, cam.height) != (calibration.width, calibration.height) {
        return Err(PipelineError::Session {
            what: format!(
                "{}: camera {name} is {}×{} px, the calibration images {}×{} px",
                rig.display(),
                cam.width,
                cam.height,
                calibration.width,
                calibration.height
            ),
        });
    }
    let i = &calibration.intrinsics;
    (cam.fx, cam.fy, cam.cx, cam.cy, cam.skew, cam.dist) = (i.fx, i.fy, i.cx, i.cy, i.skew, i.dist);
    r.write(rig)?;
    Ok(())
}

/// Detects, calibrates and writes `out` (a camera file named `name`; OpenCV's YAML or
/// XML for `.yml`, `.yaml`, `.xml`); returns the calibration and the file.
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
    let file = match out {
        Some(path) => save_camera(path, name, &calibration, options, &detections)?,
        None => camera_file(name, &calibration, options, &detections),
    };
    Ok((calibration, file))
}

/// Calibrates a pair from `left[i]` and `right[i]`, images taken at the same time:
/// each camera alone from all its views, then the pair from the views where both
/// found the board; writes `out` (a stereo file; OpenCV's YAML or XML for `.yml`,
/// `.yaml`, `.xml`) when given.
pub fn calibrate_stereo_images(
    left: &[PathBuf],
    right: &[PathBuf],
    board: &Board,
    options: &StereoOptions,
    out: Option<&Path>,
    progress: &dyn Progress,
) -> Result<(StereoCalibration, StereoFile), PipelineError> {
    if left.len() != right.len() {
        return Err(unpaired(left.len(), right.len()));
    }
    let (size_l, det_l) = detect_boards(left, board, progress)?;
    let (size_r, det_r) = detect_boards(right, board, progress)?;
    if size_l != size_r {
        return Err(PipelineError::Session {
            what: format!(
                "left images are {}×{} px, right images {}×{} px",
                size_l.0, size_l.1, size_r.0, size_r.1
            ),
        });
    }
    progress.update("calibrating each camera", 0.0);
    let cal_l = calibrate_detections(size_l, &det_l, board, &[], &options.intrinsics)?;
    let cal_r = calibrate_detections(size_r, &det_r, board, &[], &options.intrinsics)?;
    progress.update("calibrating the pair", 0.0);
    let pair = PairInput {
        size: size_l,
        board,
        detections: (&det_l, &det_r),
        excluded: (&[], &[]),
        calibrations: (&cal_l, &cal_r),
    };
    let (stereo, file) = calibrate_pair(&pair, options)?;
    progress.update("calibrating the pair", 1.0);
    if let Some(path) = out {
        save_stereo(path, &file)?;
    }
    Ok((stereo, file))
}

/// The error for left and right image lists of different lengths.
fn unpaired(left: usize, right: usize) -> PipelineError {
    PipelineError::Session {
        what: format!(
            "{left} left and {right} right images: give one right image per left image, in the same order"
        ),
    }
}

/// Both cameras' detections and calibrations, for [`calibrate_pair`].
pub struct PairInput<'a> {
    /// Image size of both cameras (px).
    pub size: (u32, u32),
    /// The board.
    pub board: &'a Board,
    /// Left and right detections, image `i` of one taken with image `i` of the other.
    pub detections: (&'a Detections, &'a Detections),
    /// Images left out of each camera's calibration (and so of the pair).
    pub excluded: (&'a [usize], &'a [usize]),
    /// Each camera calibrated alone.
    pub calibrations: (&'a Calibration, &'a Calibration),
}

/// The pair from the views where both cameras found the board (and neither was left
/// out), starting from each camera's calibration; with its stereo file.
pub fn calibrate_pair(
    input: &PairInput,
    options: &StereoOptions,
) -> Result<(StereoCalibration, StereoFile), PipelineError> {
    let (det_l, det_r) = input.detections;
    if det_l.len() != det_r.len() {
        return Err(unpaired(det_l.len(), det_r.len()));
    }
    let (cal_l, cal_r) = input.calibrations;
    // Dot centres as each camera's calibration corrected them.
    let det_l = &corrected_detections(det_l, input.excluded.0, cal_l);
    let det_r = &corrected_detections(det_r, input.excluded.1, cal_r);
    let board = input.board;
    let board_mm = board.points_mm();
    let mut too_little = Vec::new();
    let pairs: Vec<StereoPair> = det_l
        .iter()
        .zip(det_r)
        .enumerate()
        .filter(|(i, _)| !input.excluded.0.contains(i) && !input.excluded.1.contains(i))
        .filter_map(|(_, ((path_l, a), (path_r, b)))| {
            let name = format!("{} + {}", file_name(path_l), file_name(path_r));
            let (a, b) = (a.as_ref()?, b.as_ref()?);
            let pair = shared_points(name, a, b);
            if let Some(ids) = &pair.points
                && let Some(why) = partial_problem(ids, &board_mm)
            {
                too_little.push(format!(
                    "left out {}: the points both cameras see are too few ({why})",
                    pair.name
                ));
                return None;
            }
            Some(pair)
        })
        .collect();
    let mut stereo = calibrate_stereo(
        board,
        &pairs,
        (cal_l.intrinsics, cal_r.intrinsics),
        input.size,
        options,
    )?;
    let mut left_file = camera_file("left", cal_l, &options.intrinsics, det_l);
    let mut right_file = camera_file("right", cal_r, &options.intrinsics, det_r);
    if options.joint {
        for (file, k) in [
            (&mut left_file, &stereo.left),
            (&mut right_file, &stereo.right),
        ] {
            (
                file.camera.fx,
                file.camera.fy,
                file.camera.cx,
                file.camera.cy,
            ) = (k.fx, k.fy, k.cx, k.cy);
            file.camera.dist = k.dist;
        }
    }
    // Fixed intrinsics: each camera's own covariance, and what it does to the pose.
    stereo.include_intrinsics(&cal_l.covariance, &cal_r.covariance);
    let covariance = stereo.covariance.clone();
    let t = stereo.translation;
    let rect = &stereo.rectification;
    let file = StereoFile {
        left: left_file,
        right: right_file,
        r: rows(&stereo.rotation),
        t: [t.x, t.y, t.z],
        t_std_mm: [
            stereo.translation_std_mm.x,
            stereo.translation_std_mm.y,
            stereo.translation_std_mm.z,
        ],
        baseline_mm: stereo.baseline_mm.0,
        baseline_std_mm: stereo.baseline_mm.1,
        angle_deg: stereo.angle_rad.0.to_degrees(),
        angle_std_deg: stereo.angle_rad.1.to_degrees(),
        rms_px: stereo.rms_px,
        joint: options.joint,
        pairs: stereo.used.len(),
        warnings: [pair_warnings(board, &stereo, &pairs), too_little].concat(),
        rectification: rect.into(),
        covariance: Some(covariance),
    };
    Ok((stereo, file))
}

/// The pair of two views of one board pose: every point when both show the whole
/// board, else the points both show, in the order of the board.
fn shared_points(name: String, left: &Found, right: &Found) -> StereoPair {
    if left.ids.is_none() && right.ids.is_none() {
        return StereoPair::complete(name, left.px.clone(), right.px.clone());
    }
    let right_ids = right.point_ids();
    let (mut ids, mut left_px, mut right_px) = (Vec::new(), Vec::new(), Vec::new());
    for (k, p) in left.point_ids().into_iter().zip(&left.px) {
        if let Some(j) = right_ids.iter().position(|&r| r == k) {
            ids.push(k);
            left_px.push(*p);
            right_px.push(right.px[j]);
        }
    }
    StereoPair {
        name,
        left_px,
        right_px,
        points: Some(ids),
    }
}

/// The file name of a path, for messages.
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// What a stereo file says besides its figures: the board's symmetry, pairs whose right
/// corner order was turned, pairs left out.
fn pair_warnings(board: &Board, stereo: &StereoCalibration, pairs: &[StereoPair]) -> Vec<String> {
    let mut out = Vec::new();
    if !stereo.relabelled.is_empty() {
        let names: Vec<&str> = stereo
            .relabelled
            .iter()
            .map(|&i| pairs[i].name.as_str())
            .collect();
        out.push(format!(
            "the {}×{} board looks the same turned: the right camera's corner order was turned to match the left one in {} of {} pairs ({})",
            board.size.cols,
            board.size.rows,
            names.len(),
            stereo.used.len(),
            names.join(", ")
        ));
    }
    out.extend(
        stereo
            .left_out
            .iter()
            .map(|l| format!("left out {}", l.reason)),
    );
    out
}

/// Writes a stereo file (OpenCV's YAML or XML for `.yml`, `.yaml`, `.xml`, else JSON).
pub fn save_stereo(path: &Path, file: &StereoFile) -> Result<(), PipelineError> {
    if opencv_files::is_opencv_path(path) {
        opencv_files::write(path, &opencv_files::stereo_storage(file))?;
    } else {
        file.write(path)?;
    }
    Ok(())
}

/// One rendered view's truth.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ViewTruth {
    /// The image file, relative to the folder.
    pub image: String,
    /// Board → camera pose.
    pub pose: crate::rig::PoseJson,
    /// True pixel positions of the inner corners, row-major (corner 0 beside the dark
    /// outer square).
    pub corners_px: Vec<[f64; 2]>,
}

/// `truth.json` of `synth boards`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct BoardsTruth {
    /// The camera that took the views.
    pub camera: crate::rig::RigCamera,
    /// The target as `--board` names it, e.g. `acircles:4x11`.
    #[serde(default)]
    pub board: String,
    /// A ChArUco board's marker side (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_mm: Option<f64>,
    /// The target's points on its plane (mm), in the order of `corners_px`.
    #[serde(default)]
    pub points_mm: Vec<[f64; 2]>,
    /// Inner corners per row.
    pub cols: usize,
    /// Inner corners per column.
    pub rows: usize,
    /// Side of a square (mm).
    pub square_mm: f64,
    /// Every view.
    pub views: Vec<ViewTruth>,
}

/// Renders `views` random views of `target` seen by `camera` into `dir`
/// (`view_NN.png`) with `truth.json`; every draw from `seed`.
pub fn write_synthetic_boards(
    dir: &Path,
    camera: &crate::rig::RigCamera,
    target: &crate::synth::boards::BoardTarget,
    options: &crate::synth::boards::BoardRenderOptions,
    views: usize,
    seed: u64,
    progress: &dyn Progress,
) -> Result<BoardsTruth, PipelineError> {
    use rand::SeedableRng;
    super::files::ensure_dir(dir)?;
    let renderer = crate::synth::boards::BoardRenderer::new(
        camera.intrinsics(),
        (camera.width as usize, camera.height as usize),
        *target,
        *options,
    )?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let poses = renderer.random_poses(views, 40.0, &mut rng);
    if poses.len() < views {
        return Err(PipelineError::Session {
            what: format!(
                "only {} of {views} random poses show the whole board in a {}×{} px image",
                poses.len(),
                camera.width,
                camera.height
            ),
        });
    }
    let done = AtomicUsize::new(0);
    let truth: Vec<ViewTruth> = poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| {
            if progress.cancelled() {
                return Err(PipelineError::Cancelled);
            }
            let image = format!("view_{i:02}.png");
            let img = renderer.render(pose, seed.wrapping_mul(7919).wrapping_add(i as u64));
            crate::imgproc::write_png(&dir.join(&image), &img, crate::imgproc::BitDepth::Eight)?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress.update("rendering boards", n as f64 / views as f64);
            Ok(ViewTruth {
                image,
                pose: pose.into(),
                corners_px: renderer.corners(pose).iter().map(|p| [p.x, p.y]).collect(),
            })
        })
        .collect::<Result<_, PipelineError>>()?;
    let truth = BoardsTruth {
        camera: camera.clone(),
        board: target.board().spec(),
        marker_mm: match target.kind {
            crate::calib::chessboard::BoardKind::Charuco(m) => Some(m.marker_mm),
            _ => None,
        },
        points_mm: target
            .board()
            .points_mm()
            .iter()
            .map(|p| [p.x, p.y])
            .collect(),
        cols: target.size.cols,
        rows: target.size.rows,
        square_mm: target.square_mm,
        views: truth,
    };
    let path = dir.join("truth.json");
    let text = serde_json::to_string_pretty(&truth).expect("the truth serialises");
    crate::report::write_atomic(&path, text.as_bytes()).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::Silent;
    use crate::synth::boards::{BoardRenderOptions, default_camera, default_target};

    /// Calibrates from images of the rendered `target` with the default options.
    fn calibrate_rendered(
        images: &[PathBuf],
        target: &crate::synth::boards::BoardTarget,
    ) -> crate::calib::calibrate::Calibration {
        let board = Board {
            kind: Default::default(),
            size: target.size,
            square_mm: target.square_mm,
        };
        calibrate_images(
            images,
            &board,
            &CalibrationOptions::default(),
            "c",
            None,
            &Silent,
        )
        .unwrap()
        .0
    }

    #[test]
    fn a_pair_of_partial_views_keeps_the_points_both_show_in_the_left_order() {
        let px = |xs: &[f64]| xs.iter().map(|&x| Vector2::new(x, 0.0)).collect::<Vec<_>>();
        let left = Found {
            px: px(&[1.0, 2.0, 3.0, 5.0]),
            ids: Some(vec![1, 2, 3, 5]),
            dot_areas_px: None,
        };
        let right = Found {
            px: px(&[10.0, 30.0, 50.0, 60.0]),
            ids: Some(vec![1, 3, 5, 6]),
            dot_areas_px: None,
        };
        let pair = shared_points("a + b".into(), &left, &right);
        assert_eq!(pair.points, Some(vec![1, 3, 5]));
        assert_eq!(pair.left_px, px(&[1.0, 3.0, 5.0]));
        assert_eq!(pair.right_px, px(&[10.0, 30.0, 50.0]));
        // A complete view beside a partial one: the partial one's points.
        let whole = Found::complete(px(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        let pair = shared_points("c + d".into(), &whole, &right);
        assert_eq!(pair.points, Some(vec![1, 3, 5, 6]));
        assert_eq!(pair.left_px, px(&[1.0, 3.0, 5.0, 6.0]));
        // Too few, or all in one row, is not a usable part of a board.
        let board = Board {
            kind: Default::default(),
            size: crate::calib::chessboard::BoardSize { cols: 6, rows: 4 },
            square_mm: 10.0,
        };
        let mm = board.points_mm();
        assert!(
            partial_problem(&[1, 3, 5, 6], &mm)
                .unwrap()
                .contains("at least 6")
        );
        let row = partial_problem(&[0, 1, 2, 3, 4, 5], &mm).unwrap();
        assert!(row.contains("one line"), "{row}");
        assert!(partial_problem(&[0, 1, 2, 6, 7, 8], &mm).is_none());
    }

    #[test]
    fn a_video_of_a_moving_board_is_sampled_and_calibrates() {
        let dir = std::env::temp_dir().join(format!("oscilens-board-video-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let camera = default_camera();
        let target = default_target();
        let truth = write_synthetic_boards(
            &dir,
            &camera,
            &target,
            &BoardRenderOptions::default(),
            16,
            3,
            &Silent,
        )
        .unwrap();
        // The 16 views as the frames of an 8-bit grey AVI (rows bottom-up, padded to 4).
        let frames: Vec<Vec<u8>> = truth
            .views
            .iter()
            .map(|v| {
                let (img, _) = read_image(&dir.join(&v.image)).unwrap();
                let (w, h) = (img.width(), img.height());
                let stride = w.div_ceil(4) * 4;
                let mut rows = vec![0u8; stride * h];
                for y in 0..h {
                    for x in 0..w {
                        rows[(h - 1 - y) * stride + x] = img.get(x, y).round() as u8;
                    }
                }
                rows
            })
            .collect();
        let (w, h) = (camera.width as i32, camera.height as i32);
        let video = dir.join("moving_board.avi");
        std::fs::write(
            &video,
            crate::video::avi::tests::avi(w, h, 8, &[0; 4], &frames),
        )
        .unwrap();
        let cache = dir.join("cache");
        let images = sample_board_frames(&[video], 2, &cache, &Silent).unwrap();
        assert_eq!(images.len(), 8);
        assert!(images[1].ends_with("moving_board.avi_frames/frame_000002.png"));
        let cal = calibrate_rendered(&images, &target);
        // The sampled frames are the rendered views: the camera comes back.
        assert!(
            (cal.intrinsics.fx - camera.fx).abs() < 0.01 * camera.fx,
            "fx {}",
            cal.intrinsics.fx
        );
        assert!(cal.rms_px < 0.1, "RMS {}", cal.rms_px);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_calibration_goes_into_a_rig_camera_of_the_same_size_only() {
        let dir = std::env::temp_dir().join(format!("oscilens-assign-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let camera = default_camera();
        let target = default_target();
        let truth = write_synthetic_boards(
            &dir,
            &camera,
            &target,
            &BoardRenderOptions::default(),
            6,
            2,
            &Silent,
        )
        .unwrap();
        let images: Vec<PathBuf> = truth.views.iter().map(|v| dir.join(&v.image)).collect();
        let cal = calibrate_rendered(&images, &target);
        let rec = crate::synth::synthesize(&crate::synth::SynthOptions::default()).unwrap();
        let mut rig = rec.rig.clone();
        rig.cameras[1].width = 640;
        rig.cameras[1].height = 480;
        rig.cameras[2].width = 800;
        let path = dir.join("rig.json");
        rig.write(&path).unwrap();
        let name = rig.cameras[1].name.clone();
        assign_to_rig(&path, &name, &cal).unwrap();
        let back = crate::rig::Rig::read(&path).unwrap();
        // (JSON keeps a value to its last bit or so.)
        assert!((back.cameras[1].fx - cal.intrinsics.fx).abs() < 1e-9);
        for (a, b) in back.cameras[1].dist.iter().zip(&cal.intrinsics.dist) {
            assert!((a - b).abs() < 1e-15);
        }
        assert_eq!(
            back.cameras[0], rig.cameras[0],
            "the other cameras are kept"
        );
        let e = assign_to_rig(&path, &rig.cameras[2].name, &cal)
            .unwrap_err()
            .to_string();
        assert!(e.contains("800×480 px") && e.contains("640×480 px"), "{e}");
        let e = assign_to_rig(&path, "nope", &cal).unwrap_err().to_string();
        assert!(e.contains("no camera \"nope\""), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
