//! Camera calibration from chessboards: detection of the inner corners
//! (`chessboard`), Zhang's closed-form initialisation (`zhang`) and the
//! Levenberg–Marquardt refinement with parameter uncertainties (`calibrate`); the
//! camera file (`files`).

pub mod calibrate;
pub mod chessboard;
pub mod files;
pub mod zhang;
