//! A rig from calibration files (`oscilens rig`): each camera from a camera file (ours,
//! or OpenCV's YAML/XML) or from one side of a stereo file (ours, or OpenCV's: `M1`,
//! `D1`, `M2`, `D2`, `R`, `T`); a stereo file's relative pose becomes the two cameras'
//! poses with the left camera's frame as the world frame (x_right = R·x_left + T), so a
//! calibrated pair triangulates without a grid. T is taken in mm: an OpenCV file holds
//! it in whatever unit its board's squares were given in, which the file does not say. The target is a marker grid (marker 0 at
//! the origin, S mm between columns along X, SY mm between rows along Y, in the Z = 0
//! plane) or natural keypoints (a rig without a grid).

use std::path::{Path, PathBuf};

use super::PipelineError;
use crate::calib::files::{CameraFile, StereoFile};
use crate::calib::opencv_files;
use crate::rig::{Grid, PoseJson, Rig, RigCamera};

/// Which camera of a stereo file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// The left (first) camera: the world frame.
    Left,
    /// The right (second) camera.
    Right,
}

/// One camera of the rig and the file it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSource {
    /// Its name in the rig.
    pub name: String,
    /// The camera or stereo file.
    pub file: PathBuf,
    /// For a stereo file: which of its cameras.
    pub side: Option<Side>,
}

impl std::str::FromStr for CameraSource {
    type Err = String;
    /// `NAME=FILE` or `NAME=FILE:left|right`.
    fn from_str(text: &str) -> Result<Self, String> {
        let (name, rest) = text
            .split_once('=')
            .filter(|(n, r)| !n.is_empty() && !r.is_empty())
            .ok_or_else(|| format!("{text:?}: expected NAME=FILE or NAME=FILE:left|right"))?;
        let (file, side) = match rest.rsplit_once(':') {
            Some((file, "left")) => (file, Some(Side::Left)),
            Some((file, "right")) => (file, Some(Side::Right)),
            _ => (rest, None),
        };
        Ok(Self {
            name: name.to_string(),
            file: PathBuf::from(file),
            side,
        })
    }
}

/// What the cameras look at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A marker grid: rows × cols markers, `spacing_mm` = (between columns, between
    /// rows), markers `marker_mm` across.
    Grid {
        /// Rows (along Y).
        rows: usize,
        /// Columns (along X).
        cols: usize,
        /// (S, SY) in mm.
        spacing_mm: (f64, f64),
        /// Marker diameter (mm).
        marker_mm: f64,
        /// Markers darker than the face.
        dark_markers: bool,
    },
    /// Natural keypoints: no grid.
    Keypoints,
}

fn invalid(path: &Path, what: String) -> PipelineError {
    PipelineError::Invalid {
        path: path.display().to_string(),
        what,
    }
}

/// A stereo file named without a side.
fn needs_side(path: &Path, name: &str) -> PipelineError {
    invalid(
        path,
        format!("a stereo file: name the camera {name}=FILE:left or :right"),
    )
}

/// A single camera's file named with a side.
fn no_side(path: &Path) -> PipelineError {
    invalid(
        path,
        "a single camera's file: :left / :right is for stereo files".into(),
    )
}

/// The camera (and pose, from a stereo file) a source names.
pub fn read_source(source: &CameraSource) -> Result<(RigCamera, Option<PoseJson>), PipelineError> {
    let path = &source.file;
    let name = &source.name;
    if opencv_files::is_opencv_path(path) {
        let storage = opencv_files::read(path)?;
        return match (opencv_files::is_stereo(&storage), source.side) {
            (true, Some(side)) => {
                let (camera, pose) =
                    opencv_files::read_stereo_camera(path, name, side == Side::Right)?;
                Ok((camera, Some(pose)))
            }
            (true, None) => Err(needs_side(path, name)),
            (false, None) => Ok((opencv_files::read_camera(path, name)?, None)),
            (false, Some(_)) => Err(no_side(path)),
        };
    }
    let text = crate::text::read_text(path).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| invalid(path, format!("not JSON: {e}")))?;
    let stereo = value.get("left").is_some() && value.get("right").is_some();
    match (stereo, source.side) {
        (true, Some(side)) => {
            let file: StereoFile = serde_json::from_value(value)
                .map_err(|e| invalid(path, format!("not a stereo file: {e}")))?;
            let (camera, pose) = match side {
                Side::Left => (
                    file.left.camera,
                    PoseJson {
                        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                        t: [0.0; 3],
                    },
                ),
                Side::Right => (
                    file.right.camera,
                    PoseJson {
                        r: file.r,
                        t: file.t,
                    },
                ),
            };
            Ok((
                RigCamera {
                    name: name.clone(),
                    ..camera
                },
                Some(pose),
            ))
        }
        (true, None) => Err(needs_side(path, name)),
        (false, None) => {
            let file: CameraFile = serde_json::from_value(value)
                .map_err(|e| invalid(path, format!("not a camera file: {e}")))?;
            Ok((
                RigCamera {
                    name: name.clone(),
                    ..file.camera
                },
                None,
            ))
        }
        (false, Some(_)) => Err(no_side(path)),
    }
}

/// The rig of `cameras` looking at `target`, recorded at `fps` frames/s. Cameras from
/// two different stereo files would put two world frames in one rig: refused.
pub fn build_rig(cameras: &[CameraSource], target: Target, fps: f64) -> Result<Rig, PipelineError> {
    let mut out = Vec::new();
    let mut stereo_file: Option<&Path> = None;
    for source in cameras {
        let (mut camera, pose) = read_source(source)?;
        if pose.is_some() {
            match stereo_file {
                Some(first) if first != source.file.as_path() => {
                    return Err(invalid(
                        &source.file,
                        format!(
                            "a second stereo file (the first is {}): their cameras' poses are in different frames",
                            first.display()
                        ),
                    ));
                }
                _ => stereo_file = Some(&source.file),
            }
        }
        camera.pose = pose;
        out.push(camera);
    }
    let grid = match target {
        Target::Grid {
            rows,
            cols,
            spacing_mm: (s, sy),
            marker_mm,
            dark_markers,
        } => {
            if rows == 0 || cols == 0 || rows * cols < 4 {
                return Err(PipelineError::Session {
                    what: format!("a grid of {rows}×{cols} markers: it needs at least 2×2"),
                });
            }
            for (what, v) in [
                ("spacing", s),
                ("row spacing", sy),
                ("marker diameter", marker_mm),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(PipelineError::Session {
                        what: format!("the grid's {what} must be a positive number of mm, not {v}"),
                    });
                }
            }
            Grid {
                rows,
                cols,
                nominal_mm: (0..rows * cols)
                    .map(|j| [(j % cols) as f64 * s, (j / cols) as f64 * sy, 0.0])
                    .collect(),
                marker_diameter_mm: Some(marker_mm),
                beam: None,
                dark_markers,
            }
        }
        Target::Keypoints => Grid::none(),
    };
    let calibration = match stereo_file {
        Some(path) => stereo_covariance(path, cameras)?,
        None => None,
    };
    let rig = Rig {
        fps,
        cameras: out,
        grid,
        calibration,
    };
    rig.validate("the rig")?;
    Ok(rig)
}

/// The covariance of the parameters of the cameras that `cameras` take from the stereo
/// file `path` (ours; OpenCV's files hold none), named as the rig names them.
fn stereo_covariance(
    path: &Path,
    cameras: &[CameraSource],
) -> Result<Option<crate::rig::uncertainty::CalibrationCovariance>, PipelineError> {
    if opencv_files::is_opencv_path(path) {
        return Ok(None);
    }
    let text = crate::text::read_text(path).map_err(|source| PipelineError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let file: StereoFile = serde_json::from_str(&text)
        .map_err(|e| invalid(path, format!("not a stereo file: {e}")))?;
    let Some(covariance) = file.covariance else {
        return Ok(None);
    };
    let name_of = |side: Side| {
        cameras
            .iter()
            .find(|c| c.file == path && c.side == Some(side))
            .map(|c| c.name.clone())
    };
    let (left, right) = (name_of(Side::Left), name_of(Side::Right));
    let mut selected = covariance.select(|p| {
        let (side, parameter) = p.split_once('.')?;
        let name = match side {
            "left" => left.as_ref(),
            "right" => right.as_ref(),
            _ => None,
        }?;
        Some(format!("{name}.{parameter}"))
    });
    if let Some(c) = &mut selected {
        c.source = path.display().to_string();
    }
    Ok(selected)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_sources_parse_with_and_without_a_side() {
        let s: CameraSource = "left=cal/stereo.yml:left".parse().unwrap();
        assert_eq!((s.name.as_str(), s.side), ("left", Some(Side::Left)));
        assert_eq!(s.file, PathBuf::from("cal/stereo.yml"));
        let s: CameraSource = "cam3=C:/cal/cam3.json".parse().unwrap();
        assert_eq!((s.file, s.side), (PathBuf::from("C:/cal/cam3.json"), None));
        assert!("cam3".parse::<CameraSource>().is_err());
        assert!("=x.json".parse::<CameraSource>().is_err());
    }
}
