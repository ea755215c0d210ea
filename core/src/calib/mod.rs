//! Camera calibration from chessboards, circle grids and ChArUco boards: detection of
//! the inner corners (`chessboard`), the dots' centres (`circles`, over the dark
//! regions of `regions`) or the ArUco markers (`aruco`), Zhang's closed-form
//! initialisation (`zhang`) and the Levenberg–Marquardt refinement with parameter
//! uncertainties (`calibrate`); the camera file (`files`) and OpenCV's YAML/XML files
//! (`opencv_files`); the relative pose of a pair and its rectification (`stereo`).

pub mod aruco;
pub mod board;
pub mod calibrate;
pub mod charuco;
pub mod chessboard;
pub mod circles;
pub mod dot_centres;
pub mod dot_grid;
pub mod files;
pub mod opencv_files;
mod regions;
pub mod residual_pattern;
pub mod stereo;
pub mod zhang;
