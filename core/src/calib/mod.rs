//! Camera calibration from chessboards: detection of the inner corners
//! (`chessboard`), Zhang's closed-form initialisation (`zhang`) and the
//! Levenberg–Marquardt refinement with parameter uncertainties (`calibrate`); the
//! camera file (`files`); the relative pose of a pair and its rectification
//! (`stereo`).

pub mod calibrate;
pub mod chessboard;
pub mod files;
pub mod stereo;
pub mod zhang;
