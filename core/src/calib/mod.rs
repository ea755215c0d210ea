//! Camera calibration from chessboards: detection of the inner corners
//! (`chessboard`), Zhang's closed-form initialisation (`zhang`) and the
//! Levenberg–Marquardt refinement with parameter uncertainties (`calibrate`).

pub mod calibrate;
pub mod chessboard;
pub mod zhang;
