//! Camera calibration from chessboards and circle grids: detection of the inner
//! corners (`chessboard`) or the dots' centres (`circles`), Zhang's closed-form initialisation (`zhang`) and the
//! Levenberg–Marquardt refinement with parameter uncertainties (`calibrate`); the
//! camera file (`files`) and OpenCV's YAML/XML files (`opencv_files`); the relative pose of a pair and its rectification
//! (`stereo`).

pub mod calibrate;
pub mod chessboard;
pub mod circles;
pub mod files;
pub mod opencv_files;
pub mod stereo;
pub mod zhang;
